"""Render the README's quick-start pictures headless from the demo's .blend.

    .venv/bin/hybridcap demo --out demo_output
    .venv/bin/python tools/readme_images.py demo_output/demo.blend -o docs/images

Writes overlay.png (camera view: the video behind, the baked body, keypoints in green and the
solved skeleton in red, through the same compositor set-up as Render Overlay) and
scene.png (the baked rig and body seen from the side, the camera and floor in view).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("blend", type=Path)
    ap.add_argument("-o", "--out", type=Path, default=REPO / "docs" / "images")
    ap.add_argument("--frame", type=int, default=200)
    args = ap.parse_args(argv)
    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy
    from mathutils import Euler, Vector
    bpy.ops.wm.open_mainfile(filepath=str(args.blend))
    overlay_render = addon_module("overlay_render")
    scene = bpy.context.scene
    cam = scene.camera
    clip = cam.data.background_images[0].clip
    args.out.mkdir(parents=True, exist_ok=True)
    scene.render.resolution_percentage = 100
    overlay_render.render_overlay(scene, clip, args.out / "frames", args.frame, args.frame, quiet=True)
    (args.out / "frames" / f"overlay_{args.frame:04d}.png").replace(args.out / "overlay.png")
    (args.out / "frames").rmdir()
    # A side view: a second camera looking at the performer from 45 degrees, without the video.
    rig = next(o for o in scene.objects if o.type == "ARMATURE")
    scene.frame_set(args.frame)
    target = rig.matrix_world @ rig.pose.bones["spine2"].head
    side = bpy.data.objects.new("README side view", bpy.data.cameras.new("README side view"))
    scene.collection.objects.link(side)
    side.location = target + Vector((3.6, -3.6, 0.4))
    side.rotation_euler = Euler((math.radians(82), 0.0, math.radians(45)), "XYZ")
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(target.x, target.y, 0.0))
    scene.camera = side
    scene.render.use_compositing = False
    scene.render.film_transparent = False
    scene.render.image_settings.media_type = "IMAGE"
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(args.out / "scene.png")
    bpy.ops.render.render(write_still=True)
    print(f"wrote {args.out / 'overlay.png'} and {args.out / 'scene.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
