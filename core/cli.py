"""The `hybridcap` command line. Subcommands grow as the pipeline lands."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .errors import HybridCapError


def _cmd_info(args) -> int:
    from .imu_sites import subset
    from .skeleton import JOINT_NAMES, KEY_BONE_NAMES
    from .template import load_template

    t = load_template()
    print(f"HybridCap {__version__}")
    print(f"template: {t.source}")
    print(f"  {len(t.vertices)} vertices, {len(t.faces)} triangles, {len(JOINT_NAMES)} joints, "
          f"height {t.height:.3f} m")
    print("  key bone lengths (m): " + ", ".join(
        f"{n} {v:.3f}" for n, v in zip(KEY_BONE_NAMES, t.key_bone_lengths)))
    for name in ("body25", "coco18", "blazepose33"):
        print(f"  marker set {name}: {len(t.marker_set(name))} keypoints")
    print(f"  default IMU sites: {', '.join(subset('4'))}")
    return 0


DEMO_TAKE = Path(__file__).resolve().parents[1] / "samples" / "demo_take"


def _headless(argv: list[str]) -> int:
    """Run the Blender batch command (hybridcap_addon.batch) on pip's bpy module, in a
    child process: core itself never imports bpy."""
    import subprocess
    return subprocess.call([sys.executable, "-m", "hybridcap_addon.headless", *argv])


def _cmd_bake(args) -> int:
    return _headless(args.args)


def _cmd_demo(args) -> int:
    import shutil
    import time

    from .metrics import summary
    from .motion import load_motion
    if not (DEMO_TAKE / "take.json").exists():
        raise HybridCapError(f"the demo take is missing: {DEMO_TAKE}")
    out = Path(args.out)
    take = out / "take"
    if take.exists():
        shutil.rmtree(take)
    shutil.copytree(DEMO_TAKE, take)            # detection cache and calibration land in the copy
    blend, overlay, motion = out / "demo.blend", out / "overlay.mp4", out / "motion.npz"
    print(f"hybridcap demo: capturing {DEMO_TAKE.name} ({DEMO_TAKE})")
    start = time.perf_counter()
    rc = _headless(["capture", str(take), "--out", str(blend), "--force", "--motion", str(motion),
                    "--name", DEMO_TAKE.name, "--overlay", str(overlay), "--overlay-percent", str(args.overlay_percent)])
    if rc != 0:
        return rc
    gt = load_motion(take / "gt.npz")
    pred = load_motion(motion)
    first = int(gt.meta.get("first_clip_frame", 0))
    n = min(len(gt), len(pred))
    m = summary(pred.joints[first:n], gt.joints[first:n], gt.fps)
    print(f"accuracy against the ground truth (frames {first}-{n - 1}, the dance after the calibration "
          f"routine): MPJPE {m['mpjpe_mm']:.1f} mm, PA-MPJPE {m['pa_mpjpe_mm']:.1f} mm, "
          f"PCK@0.2 {m['pck_0.2']:.1f} %, accel error {m['accel_err']:.2f} m/s^2")
    print(f"wrote {blend} (rig, baked action, camera with the video, preview) and {overlay} "
          f"in {time.perf_counter() - start:.0f} s")
    return 0


class _Bar:
    """tqdm progress bar as a core progress callback (done, total); a new bar, named by
    the next of `stages`, whenever the total changes (detection, then refinement)."""

    def __init__(self, *stages: str):
        from tqdm import tqdm
        self._tqdm, self._bar, self._stages = tqdm, None, list(stages)

    def __call__(self, done: int, total: int) -> None:
        if self._bar is None or self._bar.total != total:
            self.close()
            desc = self._stages.pop(0) if len(self._stages) > 1 else self._stages[0]
            self._bar = self._tqdm(total=total, desc=desc, unit="frame")
        self._bar.update(done - self._bar.n)

    def close(self):
        if self._bar is not None:
            self._bar.close()


def _cmd_detect(args) -> int:
    import time

    from .detector import detect_cached, detect_video
    bar = _Bar("detect")
    start = time.perf_counter()
    try:
        if args.force:
            kp, cached = detect_video(args.video, bar), False
            kp.save(args.output)
        else:
            kp, cached = detect_cached(args.video, args.output, bar)
    finally:
        bar.close()
    took = time.perf_counter() - start
    found = int(kp.detected.sum())
    print(f"{len(kp)} frames, person found in {found} ({100 * found / max(len(kp), 1):.0f} %)"
          + (", from cache" if cached else f", {1000 * took / max(len(kp), 1):.1f} ms/frame")
          + f" -> {args.output}")
    return 0


def _cmd_calibrate(args) -> int:
    from .take import load_take
    from .take_calibration import calibrate_take
    take = load_take(args.take)
    offset = None if args.offset is None else (args.offset if args.offset == "auto" else float(args.offset))
    bar = _Bar("detect")
    try:
        result = calibrate_take(take, args.apose_frame, args.tpose_frame, args.yaw, args.pitch, args.window,
                                offset, bar)
    finally:
        bar.close()
    c = result.calibration
    for note in result.notes:
        print(note)
    print(f"IMU offset {result.offset_s:+.3f} s; A-pose frame {c.apose_frame}, T-pose frame {c.tpose_frame}")
    print(f"{'sensor site':18s} {'A-pose':>8s} {'T-pose':>8s}   residual (deg)")
    for site, (a, t) in c.residual_deg.items():
        print(f"{site:18s} {a:8.2f} {t:8.2f}")
    for w in c.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {take.calibration_path}")
    return 0


def _cmd_capture(args) -> int:
    from .capture import capture
    from .take import load_take
    take = load_take(args.take)
    bar = _Bar("detect", "refine")
    try:
        result = capture(take, args.mode, refine=not args.no_refine, progress=bar, workers=args.workers)
    finally:
        bar.close()
    result.motion.save(args.output)
    for note in result.notes:
        print(note)
    busy = ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
    print(f"{result.frames} frames at {result.motion.fps:g} fps, {args.mode}: {result.fps_achieved:.0f} frames/s "
          f"(network + refiner); {busy}")
    print(f"frames with no person: {len(result.no_person)}"
          + (f" (first: {result.no_person[:10]})" if result.no_person else ""))
    for site, frames in result.imu_unobserved.items():
        print(f"IMU {site}: {len(frames)} frames unobserved")
    print("calibration residuals (deg): " + ", ".join(f"{s} {max(r):.1f}" for s, r in result.residual_deg.items()))
    print(f"wrote {args.output}")
    return 0


def _cmd_eval(args) -> int:
    from .metrics import summary
    from .motion import load_motion
    pred, gt = load_motion(args.motion), load_motion(args.gt)
    n = min(len(pred), len(gt))
    if len(pred) != len(gt):
        print(f"note: {len(pred)} predicted and {len(gt)} ground-truth frames; comparing the first {n}")
    start = int(args.start if args.start is not None else gt.meta.get("first_clip_frame", 0))
    m = summary(pred.joints[start:n], gt.joints[start:n], gt.fps)
    print(f"frames {start}-{n - 1}: MPJPE {m['mpjpe_mm']:.1f} mm, PA-MPJPE {m['pa_mpjpe_mm']:.1f} mm, "
          f"PCK@0.2 {m['pck_0.2']:.1f} %, accel error {m['accel_err']:.2f} m/s^2, jitter {m['jitter']:.2f} (100 m/s^3)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hybridcap", description="HybridCap: one camera + four IMUs motion capture")
    ap.add_argument("--version", action="version", version=f"hybridcap {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="describe the shipped template body and marker sets").set_defaults(fn=_cmd_info)
    p = sub.add_parser("demo", help="run the main job on the shipped sample take")
    p.add_argument("--out", default="demo_output", help="folder for the .blend, overlay and motion")
    p.add_argument("--overlay-percent", type=int, default=50, help="overlay size, percent of the video's")
    p.set_defaults(fn=_cmd_demo)
    p = sub.add_parser("bake", help="the Blender batch command on pip's bpy module "
                                    "(hybridcap bake capture TAKE --out shot.blend; --help for more)",
                       add_help=False)
    p.add_argument("args", nargs=argparse.REMAINDER)
    p.set_defaults(fn=_cmd_bake)
    p = sub.add_parser("detect", help="2D keypoints of a video with MediaPipe (cached)")
    p.add_argument("video")
    p.add_argument("-o", "--output", required=True, help="keypoints file to write (.npz)")
    p.add_argument("--force", action="store_true", help="detect again even if the file matches the video")
    p.set_defaults(fn=_cmd_detect)
    p = sub.add_parser("calibrate", help="solve R_I2C and each R_S2B from an A-pose and a T-pose frame")
    p.add_argument("take", help="take folder (with take.json)")
    p.add_argument("--apose-frame", type=int)
    p.add_argument("--tpose-frame", type=int)
    p.add_argument("--yaw", type=float, help="performer's turn from facing the camera, degrees (default 0)")
    p.add_argument("--pitch", type=float, help="camera tilt downwards, degrees (default 0)")
    p.add_argument("--window", type=int, help="frames either side of each pose frame to average (default 5)")
    p.add_argument("--offset", help="IMU time minus video time in seconds, or 'auto' (default: take.json)")
    p.set_defaults(fn=_cmd_calibrate)
    p = sub.add_parser("capture", help="take folder -> network -> refiner -> motion (.npz)")
    p.add_argument("take")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    p.add_argument("--no-refine", action="store_true", help="the network alone")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="offline: refine windows of the take in this many processes (default: up to 2)")
    p.set_defaults(fn=_cmd_capture)
    p = sub.add_parser("eval", help="accuracy of a motion against ground truth")
    p.add_argument("motion")
    p.add_argument("--gt", required=True)
    p.add_argument("--start", type=int, help="first frame to score (default: the ground truth's first clip frame)")
    p.set_defaults(fn=_cmd_eval)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return args.fn(args)
    except HybridCapError as exc:
        print(f"hybridcap: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
