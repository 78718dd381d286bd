# SPDX-License-Identifier: GPL-3.0-or-later
"""One captured take -> a shot in the current scene: camera and video, a rig,
the baked action, and the overlay preview. The operators call the pieces one
at a time; the batch command calls build_shot, so both build the same thing."""
from dataclasses import dataclass

from mathutils import Matrix

from ..core.camera import blender_matrix_world
from ..core.motion import in_world, standing_camera
from ..core.template import load_template
from . import bake, preview, scene_setup, template_rig

CAMERA_TAG = "hybridcap_camera"          # custom property of cameras made here (others are never moved)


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


def world_view(motion_cam, frame="world"):
    """A camera-frame Motion placed in the scene: (extrinsics world -> camera, world Motion).
    frame 'world': on the floor the capture found; 'camera': as the camera saw it, the camera
    at the origin (core.motion.standing_camera)."""
    ext = standing_camera(motion_cam, frame)
    return ext, in_world(motion_cam, ext)


def take_camera(scene):
    """The camera this extension made for the take, if any."""
    return next((o for o in scene.objects if o.type == "CAMERA" and o.get(CAMERA_TAG)), None)


def place_camera(context, intr, ext, n_frames, fps, video=None, frame_start=1):
    """Move the take's camera to `ext`, or set up the take scene if it has none yet."""
    cam = take_camera(context.scene)
    if cam is None:
        cam, clip = scene_setup.setup_take_scene(context, intr, ext, n_frames, fps, video, frame_start)
        cam[CAMERA_TAG] = 1
        return cam, clip
    cam.matrix_world = Matrix(blender_matrix_world(ext, world_is_core=True).tolist())
    bg = next(iter(cam.data.background_images), None)
    return cam, bg.clip if bg is not None else None


def add_preview(context, kp, intr, ext, world, frame_start=1, body=None, name="HybridCap Preview"):
    """The Grease Pencil preview of keypoints `kp` (seen through `intr`) and the solved `world` motion."""
    G, J = world.forward()
    markers = (body or load_template()).marker_set(kp.marker_set).positions(G, J)
    n = len(world)
    return preview.build_preview(context, ext, kp.canonical(intr)[:n], kp.confidence[:n], J,
                                 markers, frame_start, name=name)


def build_shot(context, result, name, video=None, rig=None, frame_start=1, bone_map=None, body=None,
               frame="world"):
    """Scene, rig (the template body unless `rig` is given), bake and preview for a CaptureResult.

    body: the Template the capture ran with (for the solved markers); default the shipped one.
    frame: 'world' (the motion on the floor the capture found) or 'camera' (see world_view)."""
    ext, world = world_view(result.motion, frame)
    cam, clip = place_camera(context, result.intrinsics, ext, len(world), world.fps, video, frame_start)
    mesh = None
    if rig is None:
        rig, mesh = template_rig.add_template_body(context, load_template(), name=f"{name} Rig")
    baked = bake.bake_motion(rig, world, name, frame_start=frame_start, bone_map=bone_map)
    ov = add_preview(context, result.keypoints, result.intrinsics, ext, world, frame_start, body, name=f"{name} Preview")
    context.scene.frame_set(frame_start)
    return Shot(rig, mesh, cam, clip, ov, baked, world, ext)
