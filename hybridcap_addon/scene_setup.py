# SPDX-License-Identifier: GPL-3.0-or-later
"""The take's scene: frame rate and range, render size, a camera with the
video's intrinsics, and the video as a movie clip behind it (viewport only;
the overlay render puts it behind the render through the compositor)."""
import bpy
from mathutils import Matrix

from ..core.camera import blender_from_intrinsics, blender_matrix_world


def set_frame_rate(scene, fps):
    """fps as Blender's fps / fps_base pair (29.97 -> 30 / 1.001)."""
    whole = max(1, round(fps))
    scene.render.fps, scene.render.fps_base = whole, whole / fps


def add_camera(context, intr, ext, name="HybridCap Camera"):
    b = blender_from_intrinsics(intr)
    data = bpy.data.cameras.new(name)
    data.lens, data.sensor_width, data.sensor_height = b.lens, b.sensor_width, b.sensor_height
    data.sensor_fit, data.shift_x, data.shift_y = b.sensor_fit, b.shift_x, b.shift_y
    data.clip_start, data.clip_end = 0.1, 100.0
    obj = bpy.data.objects.new(name, data)
    context.collection.objects.link(obj)
    obj.matrix_world = Matrix(blender_matrix_world(ext, world_is_core=True).tolist())
    r = context.scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = b.resolution_x, b.resolution_y, 100
    r.pixel_aspect_x, r.pixel_aspect_y = b.pixel_aspect_x, b.pixel_aspect_y
    context.scene.camera = obj
    return obj


def load_clip(camera_obj, video_path):
    """The video as a movie clip, shown behind the camera view."""
    clip = bpy.data.movieclips.load(str(video_path), check_existing=True)
    data = camera_obj.data
    data.show_background_images = True
    bg = data.background_images.new()
    bg.source, bg.clip = "MOVIE_CLIP", clip
    bg.alpha = 1.0
    return clip


def setup_take_scene(context, intr, ext, n_frames, fps, video=None, frame_start=1):
    scene = context.scene
    set_frame_rate(scene, fps)
    scene.frame_start, scene.frame_end = frame_start, frame_start + n_frames - 1
    cam = add_camera(context, intr, ext)
    clip = load_clip(cam, video) if video is not None else None
    if clip is not None:
        clip.frame_start = frame_start
    return cam, clip
