"""Detector speed on this machine: MediaPipe 0.10.21 pose (model_complexity=1, video mode).

    .venv/bin/python benchmarks/bench_detector.py [VIDEO] [--frames N]

Without VIDEO it renders a short clip of the template body with Blender
(Workbench, 640x480) first, then times detection only (decoding excluded).
Prints ms/frame (median and mean) and the share of frames with a person.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def render_clip(path: Path, frames: int) -> None:
    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy

    from core import camera as cam
    from core import video
    from core.poses import canonical_pose
    from core.template import load_template
    render = addon_module("render")
    bpy.ops.wm.read_homefile(use_empty=True)
    template = load_template()
    intr = cam.Intrinsics.from_fov(640, 480, 55.0)
    ext = cam.look_at(eye=[0.0, 0.9, 3.5], target=[0.0, 0.1, 0.0])
    rig, _, _ = render.build_scene(bpy.context, template, intr, ext)
    images = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(frames):
            drop = 45.0 * (0.5 + 0.5 * np.cos(2 * np.pi * k / frames))
            render.render_pose(bpy.context.scene, rig, canonical_pose("apose", drop),
                               np.array([0.3 * np.sin(2 * np.pi * k / frames), 0.0, 0.0]), Path(tmp) / "f.png")
            images.append(render.load_rgb(Path(tmp) / "f.png")[:, :, ::-1])
    video.write_video(path, images, 30.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", nargs="?")
    ap.add_argument("--frames", type=int, default=60)
    args = ap.parse_args(argv)
    from core.detector import PoseDetector
    from core.video import iter_frames, probe
    path = Path(args.video) if args.video else Path(tempfile.mkdtemp()) / "template_clip.mp4"
    if not args.video:
        print(f"rendering a {args.frames}-frame clip of the template body ...", flush=True)
        render_clip(path, args.frames)
    info = probe(path)
    times, found = [], 0
    with PoseDetector(video_mode=True) as det:
        for i, rgb in iter_frames(path, stop=args.frames, rgb=True):
            start = time.perf_counter()
            _, conf = det.process(rgb)
            times.append(time.perf_counter() - start)
            found += conf.max() > 0
    ms = 1000 * np.array(times[1:] if len(times) > 1 else times)    # the first frame includes warm-up
    print(f"video {info.width}x{info.height}, {len(times)} frames")
    print(f"detector: {np.median(ms):.1f} ms/frame median, {ms.mean():.1f} mean "
          f"(first frame {1000 * times[0]:.0f} ms); person in {found}/{len(times)} frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
