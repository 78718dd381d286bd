"""A Motion -> pose-bone channels of any armature (ours, Mixamo, Rigify, ...).

Pure math on the target's rest data, so the Blender bake stays a thin writer.
Blender's pose model, per bone b with rest frame B_b (bone.matrix_local, 3x3,
armature space, Z-up) and parent p:

    P_b = P_p @ B_p^T @ B_b @ basis_b          (P: posed armature-space rotation)

A mapped bone takes its joint's global rotation G_j (relative to our T-pose),
after turning our rest bone direction onto the target's (D_j, the smallest
rotation; twist about the bone is kept from the target's rest):

    P_b = G_j @ D_j^T @ B_b

Unmapped bones keep their rest pose relative to their parent (basis = I).
The root bone's location carries the pelvis path, scaled by leg length.
For our own template rig D_j = I and this equals core.bone_space.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import YUP_TO_ZUP, rotations_yup_to_zup
from .motion import Motion
from .rotations import matrix_to_quat, quat_align_signs, rotation_between_vectors
from .skeleton import JOINT_INDEX, bone_tails


@dataclass
class RigRest:
    """What the retarget needs of an armature, in armature space (Z-up)."""
    names: list[str]                  # bones, parents before children
    parents: np.ndarray               # index into names, -1 for roots
    matrices: np.ndarray              # (N, 4, 4) bone.matrix_local

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclass
class BoneChannels:
    quats: dict[str, np.ndarray]      # bone -> (F, 4) rotation_quaternion (w, x, y, z)
    root_bone: str
    root_location: np.ndarray         # (F, 3) location channel of root_bone
    scale: float                      # target leg length / ours


def _leg_length(points: dict[str, np.ndarray]) -> float | None:
    try:
        return float(np.mean([np.linalg.norm(points[f"{s}_knee"] - points[f"{s}_hip"])
                              + np.linalg.norm(points[f"{s}_ankle"] - points[f"{s}_knee"])
                              for s in ("left", "right")]))
    except KeyError:
        return None


def retarget_to_rig(motion: Motion, rig: RigRest, bone_map: dict[str, str]) -> BoneChannels:
    """Channels that pose `rig` like `motion` (a world-frame Motion, Y-up)."""
    if motion.frame != "world":
        raise ValueError("retarget_to_rig takes a world-frame motion (see Motion.in_world)")
    G, J = motion.forward()
    Gz = rotations_yup_to_zup(G)                                   # (F, 24, 3, 3)
    rest = motion.rest_joints
    ours_dir = (bone_tails(rest) - rest) @ YUP_TO_ZUP.T            # our rest bone directions, Z-up
    B = rig.matrices[:, :3, :3]
    B = B / np.linalg.norm(B, axis=1, keepdims=True)               # drop any bone scale
    joint_of = {bone: JOINT_INDEX[j] for j, bone in bone_map.items()}
    n_frames = len(motion)
    posed = np.empty((len(rig.names), n_frames, 3, 3))
    quats = {}
    for b, name in enumerate(rig.names):
        p = int(rig.parents[b])
        if name in joint_of:
            j = joint_of[name]
            D = rotation_between_vectors(ours_dir[j], B[b][:, 1])
            posed[b] = Gz[:, j] @ D.T @ B[b]
        elif p >= 0:
            posed[b] = posed[p] @ B[p].T @ B[b]
        else:
            posed[b] = B[b]
        if name not in joint_of:
            continue
        # basis_b = B_b^T (P_p B_p^T)^T P_b
        rel = posed[b] if p < 0 else np.swapaxes(posed[p] @ B[p].T, -1, -2) @ posed[b]
        basis = B[b].T @ rel
        quats[name] = quat_align_signs(matrix_to_quat(basis), axis=0)
    root_bone = bone_map["pelvis"]
    r = rig.index(root_bone)
    heads = {j: rig.matrices[rig.index(b), :3, 3] for j, b in bone_map.items()}
    ours = {j: rest[JOINT_INDEX[j]] for j in bone_map}
    target_leg, our_leg = _leg_length(heads), _leg_length(ours)
    scale = target_leg / our_leg if target_leg and our_leg else 1.0
    path = (J[:, 0] - rest[0]) @ YUP_TO_ZUP.T * scale              # pelvis displacement, armature space
    return BoneChannels(quats, root_bone, path @ B[r], scale)
