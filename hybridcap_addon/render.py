# SPDX-License-Identifier: GPL-3.0-or-later
"""Render the template body headless: the synthetic video behind tests and takes.

A scene holds the dressed template (core.template), a camera matching core
intrinsics/extrinsics, and Workbench settings (fast, no GPU, no GL context).
Poses come from core (local rotations + root translation, Y-up world).
"""
import bpy
import numpy as np

from . import scene_setup, template_rig


def build_scene(context, template, intr, ext, name="HybridCap Render"):
    """Template rig, dressed mesh and camera in the current scene; returns (rig, body, camera)."""
    scene = context.scene
    rig, body = template_rig.add_template_body(context, template, name=f"{name} Rig")
    cam = scene_setup.add_camera(context, intr, ext, name=f"{name} Camera")
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light, shading.color_type = "STUDIO", "VERTEX"
    shading.show_cavity = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new(f"{name} World")
    scene.world.color = (0.55, 0.55, 0.5)
    r.film_transparent = False
    r.image_settings.file_format = "PNG"
    return rig, body, cam


def render_pose(scene, rig, local_rots, trans, path):
    """Pose the rig and write one PNG frame to `path`."""
    template_rig.apply_pose(rig, local_rots, trans)
    bpy.context.view_layer.update()
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def load_rgb(path):
    """A rendered PNG as an (H, W, 3) uint8 RGB array (top row first)."""
    img = bpy.data.images.load(str(path))
    try:
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    rgb = px.reshape(h, w, 4)[::-1, :, :3]
    return (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)


def render_sequence(scene, rig, local_rots, trans, tmp_dir, progress=None):
    """Yield one RGB frame (H, W, 3) uint8 per pose; frames go through `tmp_dir`."""
    from pathlib import Path
    path = Path(tmp_dir) / "frame.png"
    for i in range(len(local_rots)):
        render_pose(scene, rig, local_rots[i], trans[i], path)
        yield load_rgb(path)
        if progress is not None:
            progress(i + 1, len(local_rots))
