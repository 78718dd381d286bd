# SPDX-License-Identifier: GPL-3.0-or-later
"""One captured take -> a shot in the current scene: camera and video, a rig,
the baked action, and the overlay preview. Shared by the operators and the
batch command so both build the same thing."""
from dataclasses import dataclass

from ..core.motion import in_world, standing_camera
from ..core.template import load_template
from . import bake, preview, scene_setup, template_rig


@dataclass
class Shot:
    rig: object
    body: object
    camera: object
    clip: object
    preview: object
    bake: object
    world_motion: object
    extrinsics: object


def build_shot(context, result, name, video=None, rig=None, frame_start=1, bone_map=None):
    """Scene, rig (the template body unless `rig` is given), bake and preview for a CaptureResult."""
    motion_cam = result.motion
    ext = standing_camera(motion_cam)
    world = in_world(motion_cam, ext)
    cam, clip = scene_setup.setup_take_scene(context, result.intrinsics, ext, len(world), world.fps, video,
                                             frame_start)
    body = None
    if rig is None:
        rig, body = template_rig.add_template_body(context, load_template(), name=f"{name} Rig")
    baked = bake.bake_motion(rig, world, name, frame_start=frame_start, bone_map=bone_map)
    G, J = world.forward()
    markers = load_template().marker_set(result.keypoints.marker_set).positions(G, J)
    kp = result.keypoints
    ov = preview.build_preview(context, ext, kp.canonical(result.intrinsics)[:len(world)],
                               kp.confidence[:len(world)], J, markers, frame_start, name=f"{name} Preview")
    context.scene.frame_set(frame_start)
    return Shot(rig, body, cam, clip, ov, baked, world, ext)
