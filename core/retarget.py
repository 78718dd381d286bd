"""Retarget a SourceMotion (any skeleton) onto the 24-joint template.

Each template joint j names the source point it sits on (a joint, or a
weighted mix of joints) and the source joint whose rotation drives it. At a
reference frame (a T-pose when the source has one) we find, per joint, the
rotation A_j that turns the template's rest bone directions onto the source's
(the smallest turn for one child; a Kabsch fit for joints with several). Then

    G_j(t) = R_src(t) @ R_src(ref)^T @ A_j,

so every template bone points where the source's does in every frame, while
bone lengths stay the template's. Then spine1-spine3 turn together about
spine1 until the pelvis-to-neck line points as the source's (_match_torso):
the template divides the spine into other segments than most sources, and
bone by bone the whole torso leaned 5-8 degrees back (ASF, Daz, FBX). The root follows the source's pelvis,
scaled by the ratio of leg lengths. Finally the motion is resampled to 60 fps.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import forward_kinematics, global_to_local
from .motion import Motion
from .motion_io.source import SourceMotion
from .rotations import nearest_rotation, rotation_between_vectors
from .skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS, children

TARGET_FPS = 60.0


@dataclass(frozen=True)
class JointMap:
    """template joint -> (source position: name or ((name, weight), ...), source rotation driver)."""
    name: str
    joints: dict
    reference: str = "first"     # 'first' frame, or 'rest' (the skeleton's zero pose: ASF, BVH offsets)


def _side(table: dict, left: str, right: str) -> dict:
    """Expand '{s}' rows per side ({S}: the source's side prefix); {L} and {R} name both sides in any row."""
    out = {}

    def fill(x, S):
        return x.format(S=S, L=left, R=right) if isinstance(x, str) else tuple((fill(n, S), w) for n, w in x)

    for k, v in table.items():
        if "{s}" in k:
            for s, S in (("left", left), ("right", right)):
                out[k.format(s=s)] = tuple(fill(x, S) for x in v)
        else:
            out[k] = tuple(fill(x, "") for x in v)
    return out


# CMU ASF: a joint is the start of the ASF bone; bones drive themselves.
# The ASF skeleton's neck, head and limbs, shared by its ASF/AMC and BVH forms (CMU_ASF_BVH).
_CMU_ASF_LIMBS = {
    "neck": ("upperneck", "upperneck"),
    "head": ("head", "head"),
    "{s}_hip": ("{S}femur", "{S}femur"), "{s}_knee": ("{S}tibia", "{S}tibia"),
    "{s}_ankle": ("{S}foot", "{S}foot"), "{s}_foot": ("{S}toes", "{S}toes"),
    # ASF clavicles start on the midline at the neck; SMPL's collars sit a fifth of the way out.
    "{s}_collar": ((("{S}clavicle", 0.8), ("{S}humerus", 0.2)), "{S}clavicle"),
    "{s}_shoulder": ("{S}humerus", "{S}humerus"),
    "{s}_elbow": ("{S}radius", "{S}radius"), "{s}_wrist": ("{S}wrist", "{S}wrist"),
}

CMU_ASF = JointMap("cmu_asf", _side({
    # The ASF root sits well above the hip joints; SMPL's pelvis just above them.
    "pelvis": ((("lfemur", 0.375), ("rfemur", 0.375), ("root", 0.25)), "root"),
    "spine1": ("upperback", "upperback"),
    "spine2": ("thorax", "thorax"),
    "spine3": ((("thorax", 0.5), ("lowerneck", 0.5)), "thorax"),
    **_CMU_ASF_LIMBS,
    "{s}_hand": ("{S}hand", "{S}hand"),
}, "l", "r"), reference="rest")

# CMU retargeted to Reallusion CC_Base (the bvh_cc_base clips): frame 0 is a T-pose in some files
# only; training.sources passes a standing reference (retarget's `reference`).
CC_BASE = JointMap("cc_base", _side({
    "pelvis": ("CC_Base_Pelvis", "CC_Base_Pelvis"),
    "spine1": ("CC_Base_Waist", "CC_Base_Waist"),
    "spine2": ("CC_Base_Spine01", "CC_Base_Spine01"),
    "spine3": ("CC_Base_Spine02", "CC_Base_Spine02"),
    "neck": ("CC_Base_NeckTwist01", "CC_Base_NeckTwist01"),
    "head": ("CC_Base_Head", "CC_Base_Head"),
    "{s}_hip": ("CC_Base_{S}_Thigh", "CC_Base_{S}_Thigh"), "{s}_knee": ("CC_Base_{S}_Calf", "CC_Base_{S}_Calf"),
    "{s}_ankle": ("CC_Base_{S}_Foot", "CC_Base_{S}_Foot"), "{s}_foot": ("CC_Base_{S}_ToeBase", "CC_Base_{S}_ToeBase"),
    "{s}_collar": ("CC_Base_{S}_Clavicle", "CC_Base_{S}_Clavicle"),
    "{s}_shoulder": ("CC_Base_{S}_Upperarm", "CC_Base_{S}_Upperarm"),
    "{s}_elbow": ("CC_Base_{S}_Forearm", "CC_Base_{S}_Forearm"),
    "{s}_wrist": ("CC_Base_{S}_Hand", "CC_Base_{S}_Hand"), "{s}_hand": ("CC_Base_{S}_Mid1", "CC_Base_{S}_Hand"),
}, "L", "R"))

# Bandai Namco Research Motion Dataset (22 bones, 30 fps). No T-pose frame, and the zero pose
# puts every bone along its parent's X: the reference is a standing first frame (training.sources
# passes one, retarget's `reference`; else the clip's own first frame).
BANDAI_NAMCO = JointMap("bandai_namco", _side({
    "pelvis": ("Hips", "Hips"),
    "spine1": ("Spine", "Spine"),
    "spine2": ((("Spine", 0.5), ("Chest", 0.5)), "Spine"),
    "spine3": ("Chest", "Chest"),
    "neck": ("Neck", "Neck"),
    "head": ("Head", "Head"),
    "{s}_hip": ("UpperLeg_{S}", "UpperLeg_{S}"), "{s}_knee": ("LowerLeg_{S}", "LowerLeg_{S}"),
    "{s}_ankle": ("Foot_{S}", "Foot_{S}"), "{s}_foot": ("Toes_{S}", "Toes_{S}"),
    "{s}_collar": ("Shoulder_{S}", "Shoulder_{S}"), "{s}_shoulder": ("UpperArm_{S}", "UpperArm_{S}"),
    "{s}_elbow": ("LowerArm_{S}", "LowerArm_{S}"), "{s}_wrist": ("Hand_{S}", "Hand_{S}"),
    "{s}_hand": ("Hand_{S}_end", "Hand_{S}"),
}, "L", "R"))

# CMU in the widely shared Daz-named BVH conversion (the bvh_daz clips; 120 fps). The rest pose
# of the offsets is a T-pose with the forearms a little forward; frame 0 is that pose (to a few
# degrees) and frames 1-5 blend from it into the motion, so the offsets' zero pose is the
# reference. `hip` sits 2.6 cm below the thigh joints and `abdomen` at the waist, 18 cm above
# them: spine1 goes halfway between (moving with `hip`), spine2 at the abdomen, spine3 at the chest.
DAZ = JointMap("daz", _side({
    "pelvis": ((("{L}Thigh", 0.45), ("{R}Thigh", 0.45), ("abdomen", 0.1)), "hip"),
    "spine1": ((("hip", 0.5), ("abdomen", 0.5)), "hip"),
    "spine2": ("abdomen", "abdomen"),
    "spine3": ("chest", "chest"),
    "neck": ("neck", "neck"),
    "head": ("head", "head"),
    "{s}_hip": ("{S}Thigh", "{S}Thigh"), "{s}_knee": ("{S}Shin", "{S}Shin"),
    "{s}_ankle": ("{S}Foot", "{S}Foot"), "{s}_foot": ("{S}Foot_end", "{S}Foot"),
    "{s}_collar": ("{S}Collar", "{S}Collar"), "{s}_shoulder": ("{S}Shldr", "{S}Shldr"),
    "{s}_elbow": ("{S}ForeArm", "{S}ForeArm"), "{s}_wrist": ("{S}Hand", "{S}Hand"),
    "{s}_hand": ("{S}Mid1", "{S}Hand"),
}, "l", "r"), reference="rest")

# Two clips of the same BVH collection (CMU 16_01, 16_02; 30 fps) are on the ASF skeleton with
# its bone names (hip, lhipjoint, lfemur, ..., upperneck, lclavicle, lhumerus, ...): a BVH
# joint sits where its ASF bone starts, as in CMU_ASF, but the thorax and the wrists have no
# length (lowerneck and the clavicles start where the thorax does, the hand at the wrist). So
# the spine moves one bone down (spine1 halfway up lowerback, spine2 at upperback, spine3
# halfway up upperback, turning with the thorax: the template's collars sit well above its
# spine3; 2.7 cm mean from the source's directions, CMU_ASF's 3.9) and the hand sits at the
# fingers' start.
CMU_ASF_BVH = JointMap("cmu_asf_bvh", _side({
    "pelvis": ((("lfemur", 0.375), ("rfemur", 0.375), ("hip", 0.25)), "hip"),
    "spine1": ((("hip", 0.5), ("upperback", 0.5)), "lowerback"),
    "spine2": ("upperback", "upperback"),
    "spine3": ((("upperback", 0.5), ("thorax", 0.5)), "thorax"),
    **_CMU_ASF_LIMBS,
    "{s}_hand": ("{S}fingers", "{S}hand"),
}, "l", "r"), reference="rest")

# keijiro/CMUMocap's FBX clips on its "Neo" rig, as training/fbx_motion.py samples them: rotations
# from the rig's T-pose (Base.fbx), so the rest pose is the reference; `Neo_*Hand_end` are the
# points it adds beyond the wrists. Neo_Hips sits 4 cm above the thighs (SMPL's pelvis 2.4 cm);
# its collar bones start 9 cm out and 5 cm above the shoulder joints, so the template's collars
# go 40 % of the way towards the chest (Spine2), which keeps its clavicles level.
KEIJIRO_NEO = JointMap("keijiro_neo", _side({
    "pelvis": ((("Neo_Hips", 0.6), ("Neo_{L}UpLeg", 0.2), ("Neo_{R}UpLeg", 0.2)), "Neo_Hips"),
    "spine1": ("Neo_Spine", "Neo_Spine"),
    "spine2": ("Neo_Spine1", "Neo_Spine1"),
    "spine3": ("Neo_Spine2", "Neo_Spine2"),
    "neck": ("Neo_Neck", "Neo_Neck"),
    "head": ("Neo_Head", "Neo_Head"),
    "{s}_hip": ("Neo_{S}UpLeg", "Neo_{S}UpLeg"), "{s}_knee": ("Neo_{S}Leg", "Neo_{S}Leg"),
    "{s}_ankle": ("Neo_{S}Foot", "Neo_{S}Foot"), "{s}_foot": ("Neo_{S}ToeBase", "Neo_{S}ToeBase"),
    "{s}_collar": ((("Neo_{S}Shoulder", 0.6), ("Neo_Spine2", 0.4)), "Neo_{S}Shoulder"),
    "{s}_shoulder": ("Neo_{S}Arm", "Neo_{S}Arm"), "{s}_elbow": ("Neo_{S}ForeArm", "Neo_{S}ForeArm"),
    "{s}_wrist": ("Neo_{S}Hand", "Neo_{S}Hand"), "{s}_hand": ("Neo_{S}Hand_end", "Neo_{S}Hand"),
}, "Left", "Right"), reference="rest")

JOINT_MAPS = {m.name: m for m in (CMU_ASF, CC_BASE, BANDAI_NAMCO, DAZ, CMU_ASF_BVH, KEIJIRO_NEO)}


def mapped_positions(src: SourceMotion, jmap: JointMap, rest: bool = False) -> np.ndarray:
    """(F, 24, 3) source positions of the template joints; (24, 3) of the zero pose with rest=True."""
    pos = src.rest_positions if rest else src.positions
    out = []
    for name in JOINT_NAMES:
        spec = jmap.joints[name][0]
        parts = ((spec, 1.0),) if isinstance(spec, str) else spec
        out.append(sum(w * pos[..., src.index(n), :] for n, w in parts))
    return np.stack(out, axis=-2)


SPINE = [JOINT_INDEX[n] for n in ("spine1", "spine2", "spine3")]


def _match_torso(G: np.ndarray, P: np.ndarray, rest: np.ndarray, turns: int = 3) -> np.ndarray:
    """G (F, 24, 3, 3): global rotations whose bones each point as the source's; P (F, 24, 3): the
    source's positions of our joints. The template divides the spine into segments of other
    lengths than most sources do, so bone by bone the torso as a whole leaned 5-8 degrees off the
    source's (ASF, Daz, FBX; torso_pitch_deg): spine1-spine3 turn together about spine1 until
    the pelvis-to-neck line points as the source's does. The neck, the head and the arms keep
    their bones' directions (a few turns: the pelvis-to-spine1 segment does not turn)."""
    neck = JOINT_INDEX["neck"]
    target = P[:, neck] - P[:, 0]
    G = G.copy()
    for _ in range(turns):
        J = forward_kinematics(global_to_local(G), rest)[1]
        C = rotation_between_vectors(J[:, neck] - J[:, 0], target)
        G[:, SPINE] = C[:, None] @ G[:, SPINE]
    return G


def torso_pitch_deg(joints: np.ndarray) -> np.ndarray:
    """(..., 24, 3) joints in the template's layout, Y up (a retargeted Motion's, or a source's
    mapped_positions) -> (...,) degrees the pelvis-to-head line leans from vertical towards the
    front (+) or the back (-), the front being across the hips' line. The bones' directions are
    matched segment by segment, so where a source divides its spine differently from the template
    the whole torso's lean can change: compare a retarget's with its source's."""
    pelvis, head = joints[..., JOINT_INDEX["pelvis"], :], joints[..., JOINT_INDEX["head"], :]
    across = joints[..., JOINT_INDEX["left_hip"], :] - joints[..., JOINT_INDEX["right_hip"], :]
    front = np.cross(across, [0.0, 1.0, 0.0])
    front[..., 1] = 0.0
    front /= np.linalg.norm(front, axis=-1, keepdims=True)
    torso = head - pelvis
    return np.degrees(np.arctan2(np.sum(torso * front, axis=-1), torso[..., 1]))


def _subtree_size(j: int) -> int:
    return 1 + sum(_subtree_size(k) for k in children(j))


def _leg_length(J: np.ndarray) -> float:
    i = JOINT_NAMES.index
    return float(np.mean([np.linalg.norm(J[i(f"{s}_hip")] - J[i(f"{s}_knee")]) +
                          np.linalg.norm(J[i(f"{s}_knee")] - J[i(f"{s}_ankle")]) for s in ("left", "right")]))


def retarget(src: SourceMotion, jmap: JointMap, rest_joints: np.ndarray, fps: float = TARGET_FPS,
             reference: SourceMotion | None = None) -> Motion:
    """reference: a standing frame (its first) of a skeleton with src's mapped joints and bone axes,
    for a source whose zero pose is no pose and whose first frame may be far from standing (CC_Base
    and Bandai Namco: each bone along its parent's Y or X; Bandai's kicks and punches begin in a
    guard, some CC_Base clips with a bent arm). The smallest turns A_j then start from a neutral
    stand, so each limb's twist is the performer's: from a guard's first frame they turned the
    forearm's frame about itself, and the elbows lay 108-139 degrees outside their limits
    (core.joint_limits) on every frame of those clips (training.sources, CC_BASE_STANDING)."""
    rest = np.asarray(rest_joints, dtype=np.float64)
    F = len(src)
    P = mapped_positions(src, jmap)                                   # (F, 24, 3)
    drivers = [jmap.joints[n][1] for n in JOINT_NAMES]                # the source joint turning each of ours
    R_src = src.rotations[:, [src.index(d) for d in drivers]]         # (F, 24, 3, 3)
    if reference is not None:                                         # (SourceMotion.index names a missing joint)
        R_ref = reference.rotations[0, [reference.index(d) for d in drivers]]
        P_ref = mapped_positions(reference, jmap)[0]
    elif jmap.reference == "rest":
        if src.rest_positions is None:
            raise ValueError(f"{src.source}: joint map {jmap.name} needs the skeleton's zero pose")
        R_ref = np.tile(np.eye(3), (len(JOINT_NAMES), 1, 1))         # zero pose: every frame at identity
        P_ref = mapped_positions(src, jmap, rest=True)
    else:
        R_ref, P_ref = R_src[0], P[0]
    A = np.empty((len(JOINT_NAMES), 3, 3))
    for j in range(len(JOINT_NAMES)):
        kids = children(j)
        if not kids:
            A[j] = A[PARENTS[j]] if PARENTS[j] >= 0 else np.eye(3)    # leaves keep the parent's frame
            continue
        target = np.array([rest[k] - rest[j] for k in kids])
        source = np.array([P_ref[k] - P_ref[j] for k in kids])
        keep = np.linalg.norm(source, axis=1) > 1e-4             # zero-length source bones say nothing
        target, source = target[keep], source[keep]
        if not keep.any():
            A[j] = A[PARENTS[j]] if PARENTS[j] >= 0 else np.eye(3)
        elif len(target) == 1:
            A[j] = rotation_between_vectors(target[0], source[0])
        else:
            # Kabsch fit of unit directions, A @ target ~ source. A child carrying a bigger
            # part of the body weighs more: a misfit there moves more joints.
            length = np.linalg.norm(target, axis=1, keepdims=True)
            w = length * np.array([[_subtree_size(k)] for k in np.array(kids)[keep]])
            unit_s = source / np.linalg.norm(source, axis=1, keepdims=True)
            A[j] = nearest_rotation((unit_s * w).T @ (target / length))
    G = _match_torso(R_src @ np.swapaxes(R_ref, -1, -2) @ A, P, rest)   # (F, 24, 3, 3)
    local = global_to_local(G)
    scale = _leg_length(rest) / _leg_length(P_ref if reference is None else P[0])   # the performer's legs
    trans = P[:, 0] * scale - rest[0]
    motion = Motion(local, trans, src.fps, rest, "world",
                    {"source": src.source, "joint_map": jmap.name, "scale": scale})
    return motion.resampled(fps) if fps and abs(fps - src.fps) > 1e-9 else motion
