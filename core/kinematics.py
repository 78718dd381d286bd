"""Forward kinematics, points attached to bones, and linear blend skinning.

Batched over any leading axes (frames, sequences). Rotations are local to the
parent in the world-aligned rest frames of core.skeleton, so for joint j with
parent p:  G_j = G_p @ R_j  and  J_j = J_p + G_p @ (rest_j - rest_p).
"""
from __future__ import annotations

import numpy as np

from .skeleton import LEVELS, PARENTS, depth_levels, pointer_jumps

# Up to this many poses, forward kinematics composes every joint's chain by pointer doubling
# (log2 of the tree's depth steps, 4 for the 24 joints) instead of one step per level (8): fewer
# numpy calls, which is what a single pose costs (the refiner's one-frame pose: 230 -> 100 us).
# Beyond it the doubling's extra products cost more than the calls they save.
POINTER_DOUBLING_MAX_POSES = 4
JUMPS = pointer_jumps(PARENTS)


def forward_kinematics(local_rots: np.ndarray, rest_joints: np.ndarray,
                       trans: np.ndarray | None = None,
                       parents: np.ndarray = PARENTS) -> tuple[np.ndarray, np.ndarray]:
    """local_rots (..., J, 3, 3), rest_joints (J, 3) or (..., J, 3), trans (..., 3).

    Returns global rotations (..., J, 3, 3) and joint positions (..., J, 3). The
    root joint sits at rest_joints[0] + trans, as in SMPL."""
    local_rots = np.asarray(local_rots, dtype=np.float64)
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    batch = np.broadcast_shapes(local_rots.shape[:-3], rest_joints.shape[:-2])
    offsets = rest_joints - rest_joints[..., np.maximum(parents, 0), :]      # broadcast in the products
    root = rest_joints[..., 0, :] + (0.0 if trans is None else np.asarray(trans, dtype=np.float64))
    if parents is PARENTS and int(np.prod(batch)) <= POINTER_DOUBLING_MAX_POSES:
        return _forward_kinematics_doubling(local_rots, offsets, root, batch)
    n = len(parents)
    G = np.empty(batch + (n, 3, 3))
    J = np.empty(batch + (n, 3))
    G[..., 0, :, :] = local_rots[..., 0, :, :]
    J[..., 0, :] = root
    # One level of the tree at a time: a whole level's joints in each product.
    for level in (LEVELS if parents is PARENTS else depth_levels(parents)):
        p = parents[level]
        Gp = G[..., p, :, :]
        G[..., level, :, :] = Gp @ local_rots[..., level, :, :]
        J[..., level, :] = J[..., p, :] + (Gp @ offsets[..., level, :, None])[..., 0]
    return G, J


def _forward_kinematics_doubling(local_rots, offsets, root, batch):
    """forward_kinematics by pointer doubling: every joint's transform (rotation, position in
    its parent's frame) is composed with its 2^k-th ancestor's at step k; index J is an identity
    every finished chain points at (core.skeleton.pointer_jumps)."""
    n = len(PARENTS)
    G = np.empty(batch + (n + 1, 3, 3))
    J = np.zeros(batch + (n + 1, 3, 1))
    G[..., :n, :, :] = local_rots
    G[..., n, :, :] = np.eye(3)
    J[..., 1:n, :, 0] = offsets[..., 1:, :]
    J[..., 0, :, 0] = root
    for jump in JUMPS:
        G_up = G[..., jump, :, :]
        J = J[..., jump, :, :] + G_up @ J
        G = G_up @ G
    return G[..., :n, :, :], J[..., :n, :, 0]


def global_to_local(global_rots: np.ndarray, parents: np.ndarray = PARENTS) -> np.ndarray:
    """Inverse of the rotation half of forward_kinematics: R_j = G_p^T G_j."""
    global_rots = np.asarray(global_rots, dtype=np.float64)
    local = global_rots.copy()
    local[..., 1:, :, :] = np.swapaxes(global_rots[..., parents[1:], :, :], -1, -2) @ global_rots[..., 1:, :, :]
    return local


def attached_points(global_rots: np.ndarray, joints: np.ndarray,
                    attach: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Points rigidly attached to bones: markers, virtual IMU sites.

    attach (M,) joint indices, offsets (M, 3) in the rest frame (point minus
    joint, T-pose). Returns (..., M, 3)."""
    attach = np.asarray(attach)
    return joints[..., attach, :] + np.einsum("...mab,mb->...ma", global_rots[..., attach, :, :],
                                              np.asarray(offsets, dtype=np.float64))


def skinning_transforms(global_rots: np.ndarray, joints: np.ndarray,
                        rest_joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint rigid transforms from rest to posed space: x' = G x + t."""
    t = joints - np.einsum("...jab,...jb->...ja", global_rots, np.asarray(rest_joints, dtype=np.float64))
    return global_rots, t


def linear_blend_skinning(vertices: np.ndarray, weights: np.ndarray, global_rots: np.ndarray,
                          joints: np.ndarray, rest_joints: np.ndarray) -> np.ndarray:
    """Pose rest vertices (V, 3) with weights (V, J) -> (..., V, 3)."""
    G, t = skinning_transforms(global_rots, joints, rest_joints)
    # Blend the 3x4 transforms per vertex, then apply them once.
    A = np.concatenate([G, t[..., None]], -1).reshape(G.shape[:-2] + (12,))
    blended = np.einsum("vj,...jk->...vk", np.asarray(weights, dtype=np.float64), A)
    blended = blended.reshape(blended.shape[:-1] + (3, 4))
    v = np.asarray(vertices, dtype=np.float64)
    return np.einsum("...vab,vb->...va", blended[..., :3], v) + blended[..., 3]
