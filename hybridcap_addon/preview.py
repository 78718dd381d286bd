# SPDX-License-Identifier: GPL-3.0-or-later
"""The capture preview: a Grease Pencil v3 object (it renders headless, unlike
draw handlers or camera backgrounds) with the detected 2D keypoints and the
solved skeleton, one drawing per frame, on core.overlay's plane in front of the camera.
"""
import bpy
import numpy as np

from ..core.frames import points_yup_to_zup
from ..core.overlay import BONE_SEGMENTS, canonical_on_plane, world_on_plane

KEYPOINT_COLOUR = (0.1, 1.0, 0.2, 1.0)
SKELETON_COLOUR = (1.0, 0.0, 0.0, 1.0)
MIN_CONFIDENCE = 0.5


def _material(name, colour):
    mat = bpy.data.materials.get(name)
    if mat is None or not mat.is_grease_pencil:
        mat = bpy.data.materials.new(name)
        bpy.data.materials.create_gpencil_data(mat)
    mat.grease_pencil.color = colour
    return mat


def _set_points(drawing, sizes, points, radius):
    drawing.add_strokes(list(sizes))
    attrs = drawing.attributes
    # Missing radius/opacity attributes read as 0 in a render: create them.
    for name in ("radius", "opacity"):
        if name not in attrs:
            attrs.new(name, "FLOAT", "POINT")
    n = len(points)
    attrs["position"].data.foreach_set("vector", np.asarray(points, dtype=np.float32).ravel())
    attrs["radius"].data.foreach_set("value", np.full(n, radius, dtype=np.float32))
    attrs["opacity"].data.foreach_set("value", np.ones(n, dtype=np.float32))


def _set_material(drawing, index):
    attrs = drawing.attributes
    if "material_index" not in attrs:
        attrs.new("material_index", "INT", "CURVE")
    attrs["material_index"].data.foreach_set("value", np.full(len(drawing.strokes), index, dtype=np.int32))


def build_preview(context, ext, canonical, confidence, joints_world, markers_world=None, frame_start=1,
                  name="HybridCap Preview", dot_radius=0.003, line_radius=0.001):
    """A Grease Pencil object: detected keypoints (green dots), solved bones (red lines)
    and, if given, the solved model's markers (red dots, the points the keypoints should hit).

    ext: world -> camera (core Y-up world); canonical (F, K, 2) and confidence (F, K)
    of the keypoints; joints_world (F, 24, 3) and markers_world (F, K, 3), Y-up."""
    gp = bpy.data.grease_pencils.new(name)
    obj = bpy.data.objects.new(name, gp)
    context.collection.objects.link(obj)
    for mat in (_material("HybridCap Keypoints", KEYPOINT_COLOUR), _material("HybridCap Skeleton", SKELETON_COLOUR)):
        gp.materials.append(mat)
    keypoints = points_yup_to_zup(canonical_on_plane(canonical, ext))
    bones = points_yup_to_zup(world_on_plane(joints_world, ext))
    markers = None if markers_world is None else points_yup_to_zup(world_on_plane(markers_world, ext))
    kp_layer, bone_layer = gp.layers.new("keypoints"), gp.layers.new("skeleton")
    marker_layer = gp.layers.new("markers") if markers is not None else None
    for layer in (kp_layer, bone_layer, marker_layer):
        if layer is not None:
            layer.use_lights = False
    for f in range(len(bones)):
        frame = frame_start + f
        seen = confidence[f] >= MIN_CONFIDENCE
        if seen.any():
            d = kp_layer.frames.new(frame).drawing
            _set_points(d, [1] * int(seen.sum()), keypoints[f, seen], dot_radius)
        segs = bones[f][BONE_SEGMENTS].reshape(-1, 3)
        if np.isfinite(segs).all():
            d = bone_layer.frames.new(frame).drawing
            _set_points(d, [2] * len(BONE_SEGMENTS), segs, line_radius)
            _set_material(d, 1)
        if markers is not None and np.isfinite(markers[f]).all():
            d = marker_layer.frames.new(frame).drawing
            _set_points(d, [1] * len(markers[f]), markers[f], dot_radius * 0.5)
            _set_material(d, 1)
    return obj
