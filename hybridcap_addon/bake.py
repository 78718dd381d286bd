# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake a Motion onto an armature as a NEW slotted action, and an NLA strip per take.

The channels come from core.rig_retarget (pure math); this module only writes
keys, with keyframe_points.add + foreach_set (about 100x faster than
keyframe_insert). An existing action is never touched: Blender gives a new
action a free name ("take.001") when the name is taken, and the caller reports it.
"""
from dataclasses import dataclass

import bpy
import numpy as np
from bpy_extras import anim_utils

from ..core.bone_maps import resolve_bone_map
from ..core.rig_retarget import RigRest, retarget_to_rig

LINEAR = 1          # keyframe interpolation enum as foreach_set wants it


@dataclass
class BakeResult:
    action: "bpy.types.Action"
    track: "bpy.types.NlaTrack"
    frame_start: float
    frame_end: float
    bones: list
    changed_rotation_mode: list


def rig_rest(obj) -> RigRest:
    bones = list(obj.data.bones)
    index = {b.name: i for i, b in enumerate(bones)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones])
    matrices = np.array([np.array(b.matrix_local) for b in bones])
    return RigRest([b.name for b in bones], parents, matrices)


def _add_curve(channelbag, data_path, index, group, frames, values):
    fc = channelbag.fcurves.new(data_path, index=index, group_name=group)
    n = len(frames)
    fc.keyframe_points.add(n)
    co = np.empty(2 * n, dtype=np.float32)
    co[0::2], co[1::2] = frames, values
    fc.keyframe_points.foreach_set("co", co)
    fc.keyframe_points.foreach_set("interpolation", np.full(n, LINEAR, dtype=np.int32))
    fc.update()
    return fc


def bake_motion(obj, motion, name, frame_start=1, scene_fps=None, bone_map=None, first=0, last=None):
    """Write frames first..last of a world-frame Motion onto armature `obj`.

    Keys land at frame_start + (i - first) * scene_fps / motion.fps, so a motion
    at another frame rate plays at its own speed. Returns a BakeResult."""
    if obj is None or obj.type != "ARMATURE":
        raise ValueError("bake needs an armature object")
    last = len(motion) - 1 if last is None else min(last, len(motion) - 1)
    if not 0 <= first <= last:
        raise ValueError(f"frame range {first}-{last} is outside the motion's 0-{len(motion) - 1}")
    part = motion.slice(first, last + 1)
    bone_map = resolve_bone_map(bone_map, [b.name for b in obj.data.bones])
    channels = retarget_to_rig(part, rig_rest(obj), bone_map)
    step = 1.0 if scene_fps is None else scene_fps / motion.fps
    frame_start = int(frame_start)          # NLA strips start on whole frames
    frames = frame_start + np.arange(len(part)) * step

    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    bag = anim_utils.action_ensure_channelbag_for_slot(action, slot)
    changed = []
    for bone, q in channels.quats.items():
        pb = obj.pose.bones[bone]
        if pb.rotation_mode != "QUATERNION":
            pb.rotation_mode = "QUATERNION"
            changed.append(bone)
        path = f'pose.bones["{bone}"].rotation_quaternion'
        for i in range(4):
            _add_curve(bag, path, i, bone, frames, q[:, i])
    path = f'pose.bones["{channels.root_bone}"].location'
    for i in range(3):
        _add_curve(bag, path, i, channels.root_bone, frames, channels.root_location[:, i])

    adt = obj.animation_data or obj.animation_data_create()
    track = adt.nla_tracks.new()
    track.name = action.name
    strip = track.strips.new(action.name, int(np.floor(frame_start)), action)
    strip.action_slot = slot
    return BakeResult(action, track, float(frames[0]), float(frames[-1]), list(channels.quats), changed)
