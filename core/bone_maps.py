"""Bone maps: which bone of a target armature plays each of the 24 joints.

A map is {joint name: bone name}; joints left out are not driven. Presets:

- "hybridcap": our own template rig (bone name = joint name).
- "mixamo": Adobe Mixamo characters ("mixamorig:Hips", ...). Mixamo's hands
  are the wrists (SMPL's left_hand/right_hand have no Mixamo bone).
- "rigify": the bone names of Rigify's Human metarig, which its generated rig
  keeps for the ORG- bones ("spine", "upper_arm.L", ...). To drive a generated
  rig's FK controls or DEF- bones, write a map of your own (JSON, below).

A custom map is a JSON object {"joint": "bone", ...} with joint names from
core.skeleton.JOINT_NAMES.
"""
from __future__ import annotations

import json
from pathlib import Path

from .errors import InputError
from .skeleton import JOINT_NAMES


def _sided(table: dict[str, str], left: str, right: str) -> dict[str, str]:
    out = {}
    for joint, bone in table.items():
        if "{side}" in bone:
            out["left_" + joint] = bone.format(side=left)
            out["right_" + joint] = bone.format(side=right)
        else:
            out[joint] = bone
    return out


PRESETS: dict[str, dict[str, str]] = {
    "hybridcap": {j: j for j in JOINT_NAMES},
    "mixamo": _sided({
        "pelvis": "mixamorig:Hips", "spine1": "mixamorig:Spine", "spine2": "mixamorig:Spine1",
        "spine3": "mixamorig:Spine2", "neck": "mixamorig:Neck", "head": "mixamorig:Head",
        "hip": "mixamorig:{side}UpLeg", "knee": "mixamorig:{side}Leg", "ankle": "mixamorig:{side}Foot",
        "foot": "mixamorig:{side}ToeBase", "collar": "mixamorig:{side}Shoulder",
        "shoulder": "mixamorig:{side}Arm", "elbow": "mixamorig:{side}ForeArm", "wrist": "mixamorig:{side}Hand",
    }, "Left", "Right"),
    "rigify": _sided({
        "pelvis": "spine", "spine1": "spine.001", "spine2": "spine.002", "spine3": "spine.003",
        "neck": "spine.004", "head": "spine.006",
        "hip": "thigh.{side}", "knee": "shin.{side}", "ankle": "foot.{side}", "foot": "toe.{side}",
        "collar": "shoulder.{side}", "shoulder": "upper_arm.{side}", "elbow": "forearm.{side}",
        "wrist": "hand.{side}",
    }, "L", "R"),
}


def detect_preset(bone_names) -> str | None:
    """The preset whose pelvis bone and most bones the armature has, or None."""
    names = set(bone_names)
    best, best_hits = None, 0
    for preset, table in PRESETS.items():
        hits = sum(b in names for b in table.values())
        if table["pelvis"] in names and hits > best_hits:
            best, best_hits = preset, hits
    return best


def load_bone_map(path) -> dict[str, str]:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the bone map ({exc})", path=str(path)) from None
    if not isinstance(data, dict) or not all(isinstance(v, str) for v in data.values()):
        raise InputError('a bone map is a JSON object {"joint": "bone", ...}', path=str(path))
    unknown = sorted(set(data) - set(JOINT_NAMES))
    if unknown:
        raise InputError(f"unknown joint names {unknown}; joints are {', '.join(JOINT_NAMES)}", path=str(path))
    return dict(data)


def resolve_bone_map(bone_map: str | dict | None, bone_names) -> dict[str, str]:
    """A preset name, a map, or None (detect) -> a map restricted to bones the rig has.

    Raises InputError when the pelvis is not mapped (nothing to carry the root)."""
    names = list(bone_names)
    if bone_map is None:
        preset = detect_preset(names)
        if preset is None:
            raise InputError("the armature's bone names match no preset (hybridcap, mixamo, rigify); "
                             "choose a bone map")
        table = PRESETS[preset]
    elif isinstance(bone_map, str):
        if bone_map not in PRESETS:
            raise InputError(f"unknown bone map preset {bone_map!r}; presets are {', '.join(PRESETS)}")
        table = PRESETS[bone_map]
    else:
        table = dict(bone_map)
    present = {j: b for j, b in table.items() if b in set(names)}
    if "pelvis" not in present:
        raise InputError(f"the armature has no bone {table.get('pelvis', '(unmapped)')!r} for the pelvis")
    return present
