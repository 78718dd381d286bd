"""The SMPL-style 24-joint skeleton: names, parents, bones and key bone lengths.

Frame convention (as SMPL): Y up, X to the performer's left, Z forward (the
direction the performer faces in the rest pose), metres. The rest pose is a
T-pose and every joint's rest frame is aligned with the world axes, so a local
rotation of identity everywhere is the T-pose and SMPL/AMASS axis-angle poses
mean the same thing here.
"""
from __future__ import annotations

import numpy as np

JOINT_NAMES = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee",
    "spine2", "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot",
    "neck", "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)
NUM_JOINTS = len(JOINT_NAMES)
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}


def joint_index(name: str) -> int:
    try:
        return JOINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown joint {name!r}; joints are {', '.join(JOINT_NAMES)}") from None


def _mirror_name(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


# Index of each joint's left-right counterpart (itself on the midline), for mirroring.
MIRROR = np.array([JOINT_INDEX[_mirror_name(n)] for n in JOINT_NAMES])

# The child that each joint's bone points at (its tail). Leaves (feet, head,
# hands) have none: bone_tails() extends them along a fixed direction instead.
BONE_CHILD = {
    "pelvis": "spine1", "left_hip": "left_knee", "right_hip": "right_knee",
    "spine1": "spine2", "left_knee": "left_ankle", "right_knee": "right_ankle",
    "spine2": "spine3", "left_ankle": "left_foot", "right_ankle": "right_foot",
    "spine3": "neck", "neck": "head", "left_collar": "left_shoulder",
    "right_collar": "right_shoulder", "left_shoulder": "left_elbow",
    "right_shoulder": "right_elbow", "left_elbow": "left_wrist",
    "right_elbow": "right_wrist", "left_wrist": "left_hand", "right_wrist": "right_hand",
}
# Leaf bones: (direction in the rest frame, length in metres).
LEAF_TAILS = {
    "left_foot": ((0.0, 0.0, 1.0), 0.06), "right_foot": ((0.0, 0.0, 1.0), 0.06),
    "head": ((0.0, 1.0, 0.0), 0.18),
    "left_hand": ((1.0, 0.0, 0.0), 0.08), "right_hand": ((-1.0, 0.0, 0.0), 0.08),
}

# Euler order per joint for the refiner's angle parameters (Blender naming, see
# rotations.py). The axis with the smallest range of motion sits in the middle,
# keeping gimbal lock (middle angle +-90 degrees) out of the physical range.
EULER_ORDER = tuple(
    "YXZ" if n.endswith(("_shoulder", "_collar")) else   # twist about the arm (X) is smallest
    "YZX" if n.endswith(("_elbow", "_wrist", "_hand")) else  # elbow bends about Y
    "XZY" if n.endswith("_hip") else                     # hip: flexion X, twist Y middle-range
    "XYZ"                                                # spine, knees, ankles, neck, head
    for n in JOINT_NAMES
)

# The paper's seven key bone lengths, each the mean over left and right where
# the body has two. "spine" is the path length pelvis -> spine1 -> spine2 ->
# spine3 -> neck; "clavicle" is collar -> shoulder.
KEY_BONES = (
    ("upper_arm", (("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow"))),
    ("lower_arm", (("left_elbow", "left_wrist"), ("right_elbow", "right_wrist"))),
    ("upper_leg", (("left_hip", "left_knee"), ("right_hip", "right_knee"))),
    ("lower_leg", (("left_knee", "left_ankle"), ("right_knee", "right_ankle"))),
    ("foot", (("left_ankle", "left_foot"), ("right_ankle", "right_foot"))),
    ("clavicle", (("left_collar", "left_shoulder"), ("right_collar", "right_shoulder"))),
    ("spine", (("pelvis", "spine1"), ("spine1", "spine2"), ("spine2", "spine3"), ("spine3", "neck"))),
)
KEY_BONE_NAMES = tuple(name for name, _ in KEY_BONES)


def bone_lengths(rest_joints: np.ndarray) -> np.ndarray:
    """Distance of every joint to its parent, (..., 24, 3) -> (..., 24); 0 for the root."""
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    offsets = rest_joints[..., 1:, :] - rest_joints[..., PARENTS[1:], :]
    lengths = np.linalg.norm(offsets, axis=-1)
    return np.concatenate([np.zeros(lengths.shape[:-1] + (1,)), lengths], -1)


def key_bone_lengths(joints: np.ndarray) -> np.ndarray:
    """The 7 key bone lengths of the paper, (..., 24, 3) -> (..., 7), metres."""
    joints = np.asarray(joints, dtype=np.float64)
    out = []
    for name, segments in KEY_BONES:
        lens = [np.linalg.norm(joints[..., JOINT_INDEX[b], :] - joints[..., JOINT_INDEX[a], :], axis=-1)
                for a, b in segments]
        out.append(sum(lens) if name == "spine" else sum(lens) / len(lens))
    return np.stack(out, -1)


def bone_tails(rest_joints: np.ndarray) -> np.ndarray:
    """Tail point of each joint's bone in the rest pose, (24, 3) -> (24, 3).

    Used to draw the skeleton and to build Blender bones (head = joint)."""
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    tails = np.empty_like(rest_joints)
    for i, name in enumerate(JOINT_NAMES):
        if name in BONE_CHILD:
            tails[i] = rest_joints[JOINT_INDEX[BONE_CHILD[name]]]
        else:
            direction, length = LEAF_TAILS[name]
            tails[i] = rest_joints[i] + length * np.asarray(direction)
    return tails


def children(joint: int) -> list[int]:
    return [int(c) for c in np.flatnonzero(PARENTS == joint)]


def ancestors(parents: np.ndarray = PARENTS) -> np.ndarray:
    """(J, J) bool: A[i, k] when joint k is i itself or above it."""
    A = np.eye(len(parents), dtype=bool)
    for i in range(len(parents)):
        p = parents[i]
        while p >= 0:
            A[i, p] = True
            p = parents[p]
    return A


def depth_levels(parents: np.ndarray = PARENTS) -> list[np.ndarray]:
    """The joints below the root grouped by depth (each level after its parents'): forward
    kinematics can then do a whole level at once."""
    depth = np.zeros(len(parents), int)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    return [np.flatnonzero(depth == d) for d in range(1, depth.max() + 1)]


def pointer_jumps(parents: np.ndarray = PARENTS) -> list[np.ndarray]:
    """Tables for composing every joint's chain of transforms by pointer doubling: entry k maps
    each joint to its 2^k-th ancestor, with index J (one past the joints) standing for "above
    the root" and mapping to itself; as many entries as the deepest chain needs."""
    n = len(parents)
    jump = np.append(np.where(parents < 0, n, parents), n)
    depth = int(ancestors(parents).sum(1).max())          # joints in the longest chain
    tables = [jump]
    while 2 ** len(tables) < depth:
        tables.append(tables[-1][tables[-1]])
    return tables


ANCESTORS = ancestors()
LEVELS = depth_levels()
