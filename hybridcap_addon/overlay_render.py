# SPDX-License-Identifier: GPL-3.0-or-later
"""Render the overlay: the video behind the render (body and Grease Pencil
preview) through the 5.0 compositor, written as an MP4 or a PNG sequence.

Camera background images are viewport-only, so the video goes in through a
MovieClip node scaled to the render size under an Alpha Over, with a
transparent film.
"""
from pathlib import Path

import bpy

TREE_NAME = "HybridCap Overlay"


def setup_compositor(scene, clip):
    tree = bpy.data.node_groups.get(TREE_NAME)
    if tree is None:
        tree = bpy.data.node_groups.new(TREE_NAME, "CompositorNodeTree")
        tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    tree.nodes.clear()
    layers = tree.nodes.new("CompositorNodeRLayers")
    layers.scene = scene
    movie = tree.nodes.new("CompositorNodeMovieClip")
    movie.clip = clip
    scale = tree.nodes.new("CompositorNodeScale")
    scale.inputs["Type"].default_value = "Render Size"
    over = tree.nodes.new("CompositorNodeAlphaOver")
    out = tree.nodes.new("NodeGroupOutput")
    links = tree.links
    links.new(movie.outputs["Image"], scale.inputs["Image"])
    links.new(scale.outputs["Image"], over.inputs["Background"])
    links.new(layers.outputs["Image"], over.inputs["Foreground"])
    links.new(over.outputs["Image"], out.inputs[0])
    scene.compositing_node_group = tree
    # "Standard": the video comes out as it went in (AgX, 5.0's default, would regrade it).
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.film_transparent = True
    scene.render.use_compositing = True
    return tree


def use_workbench(scene):
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light, shading.color_type = "STUDIO", "VERTEX"
    shading.show_cavity = False


def render_overlay(scene, clip, output, frame_start=None, frame_end=None, show_body=True, body=None):
    """Write the overlay for frames frame_start..frame_end (default: the scene's).

    output ending in .mp4 -> one H.264 video; otherwise a folder of PNG frames.
    show_body=False hides `body` so only the video and the preview are drawn."""
    setup_compositor(scene, clip)
    if scene.render.engine not in ("BLENDER_WORKBENCH", "CYCLES"):
        use_workbench(scene)            # EEVEE needs a GPU context: minutes per frame headless
    if body is not None:
        body.hide_render = not show_body
    r = scene.render
    old = (scene.frame_start, scene.frame_end, r.filepath)
    scene.frame_start = frame_start if frame_start is not None else scene.frame_start
    scene.frame_end = frame_end if frame_end is not None else scene.frame_end
    output = Path(output)
    if output.suffix.lower() == ".mp4":
        output.parent.mkdir(parents=True, exist_ok=True)
        r.image_settings.media_type = "VIDEO"
        r.image_settings.file_format = "FFMPEG"
        r.ffmpeg.format, r.ffmpeg.codec = "MPEG4", "H264"
        r.ffmpeg.constant_rate_factor = "MEDIUM"
        r.filepath = str(output)
        r.use_file_extension = False
    else:
        output.mkdir(parents=True, exist_ok=True)
        r.image_settings.media_type = "IMAGE"
        r.image_settings.file_format = "PNG"
        r.filepath = str(output / "overlay_")
        r.use_file_extension = True
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
    finally:
        scene.frame_start, scene.frame_end, r.filepath = old
    return output
