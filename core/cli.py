"""The `hybridcap` command line. Subcommands grow as the pipeline lands."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .errors import Cancelled, HybridCapError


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
    child process: core itself never imports bpy.

    SIGTERM (what `timeout` and schedulers send) and SIGINT are passed on to the child,
    and the child is waited for, so it never goes on writing after this process is gone;
    its exit status (130 when stopped) is this command's."""
    return run_child([sys.executable, "-m", "hybridcap_addon.headless", *argv])


def run_child(cmd: list[str]) -> int:
    """Run `cmd`, passing SIGTERM and SIGINT on to it and waiting for it to end."""
    import signal
    import subprocess
    child = subprocess.Popen(cmd)
    received: list[int] = []

    def forward(signum, _frame):
        received.append(signum)
        if child.poll() is None:
            child.send_signal(signum)

    previous = {sig: signal.signal(sig, forward) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        while True:
            try:
                rc = child.wait()
                break
            except KeyboardInterrupt:       # a handler that raised before ours was installed
                continue
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if received and rc < 0:               # the child died of the signal itself
        return EXIT_CANCELLED
    return rc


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

    def __init__(self, *stages: str, unit: str = "frame"):
        from tqdm import tqdm
        self._tqdm, self._bar, self._stages, self._unit = tqdm, None, list(stages), unit

    def __call__(self, done: int, total: int) -> None:
        if self._bar is None or self._bar.total != total:
            self.close()
            desc = self._stages.pop(0) if len(self._stages) > 1 else self._stages[0]
            scale = dict(unit="B", unit_scale=True, unit_divisor=1024) if self._unit == "B" else dict(unit=self._unit)
            self._bar = self._tqdm(total=total, desc=desc, **scale)
        self._bar.update(done - self._bar.n)

    def close(self):
        if self._bar is not None:
            self._bar.close()


def _cmd_detect(args) -> int:
    import time

    from .atomic import check_writable
    from .detector import detect_cached, detect_video, is_detector_cache
    from .video import probe
    probe(args.video)                                     # a bad video stops before anything else
    # Only the detector's own cache is replaced without --force (never a file the user made).
    output = check_writable(args.output, args.force, "keypoints file", ours=is_detector_cache)
    bar = _Bar("detect")
    start = time.perf_counter()
    try:
        if args.force:
            kp, cached = detect_video(args.video, bar), False
            kp.save(output)
        else:
            kp, cached = detect_cached(args.video, output, bar)
    finally:
        bar.close()
    took = time.perf_counter() - start
    found = int(kp.detected.sum())
    print(f"{len(kp)} frames, person found in {found} ({100 * found / max(len(kp), 1):.0f} %)"
          + (", from cache" if cached else f", {1000 * took / max(len(kp), 1):.1f} ms/frame")
          + f" -> {output}")
    if found == 0:
        print("warning: no person was found in any frame", file=sys.stderr)
    return 0


def _cmd_calibrate(args) -> int:
    from .take import load_take
    from .take_calibration import calibrate_take
    take = load_take(args.take)
    offset = args.offset
    log = _Bar("read IMU log", unit="B")
    try:
        take.load_imu(log)                # read once, with progress; calibration reuses it
    finally:
        log.close()
    bar = _Bar("detect")
    try:
        result = calibrate_take(take, args.apose_frame, args.tpose_frame, args.yaw, args.pitch, args.window,
                                offset, bar, roll_deg=args.roll, tilt=args.tilt,
                                scene_lines=not args.no_room_lines)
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


MADE_BY_CAPTURE = "hybridcap capture"


def _made_by_capture(path) -> bool:
    from .motion import motion_meta
    return (motion_meta(path) or {}).get("made_by") == MADE_BY_CAPTURE


def _cmd_capture(args) -> int:
    from .atomic import check_writable
    from .capture import capture
    from .take import load_take
    # Checked before the work: a missing folder is created, and an existing file is replaced
    # only with --force or when an earlier capture wrote it.
    output = check_writable(args.output, args.force, "motion file", ours=_made_by_capture)
    take = load_take(args.take)
    bar = _Bar("detect", "refine")
    try:
        result = capture(take, args.mode, refine=not args.no_refine, progress=bar, workers=args.workers,
                         smooth_s=args.smooth)
    finally:
        bar.close()
    result.motion.meta["made_by"] = MADE_BY_CAPTURE
    written = result.motion.save(output)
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
    print(f"wrote {written}")
    return 0


def _cmd_eval(args) -> int:
    from .errors import InputError
    from .metrics import summary
    from .motion import load_motion
    pred, gt = load_motion(args.motion), load_motion(args.gt)
    if pred.frame != gt.frame:
        raise InputError(f"the motion is in {pred.frame} coordinates and the ground truth ({args.gt}) in "
                         f"{gt.frame} coordinates: joint positions in different frames cannot be compared",
                         path=str(args.motion))
    # The ground truth's first clip frame is in its own frames; --start in the motion's.
    gt_start = int(gt.meta.get("first_clip_frame", 0))
    if abs(pred.fps - gt.fps) > 1e-6 * pred.fps:
        print(f"note: the ground truth is at {gt.fps:g} fps and the motion at {pred.fps:g} fps: "
              f"the ground truth is resampled to {pred.fps:g} fps")
        gt_start = int(round(gt_start * pred.fps / gt.fps))
        gt = gt.resampled(pred.fps)
    n = min(len(pred), len(gt))
    if len(pred) != len(gt):
        print(f"note: {len(pred)} predicted and {len(gt)} ground-truth frames; comparing the first {n}")
    start = args.start if args.start is not None else gt_start
    if start >= n:
        raise InputError(f"nothing to score: the first frame to score is {start}"
                         f"{'' if args.start is not None else ' (the ground truth first_clip_frame)'}, but only "
                         f"{n} frames can be compared; pass a smaller --start", path=str(args.motion))
    p, g = pred.joints[start:n], gt.joints[start:n]
    ok = np.isfinite(p).all((1, 2)) & np.isfinite(g).all((1, 2))
    if not ok.any():
        raise InputError(f"no frame from {start} to {n - 1} has finite joints in both files "
                         "(NaN or infinite values)", path=str(args.gt if np.isfinite(p).all() else args.motion))
    if not ok.all():
        print(f"note: {int((~ok).sum())} frame(s) with NaN joints left out "
              f"(first: frame {start + int(np.flatnonzero(~ok)[0])})")
    m = summary(p[ok], g[ok], pred.fps)
    print(f"frames {start}-{n - 1}: MPJPE {m['mpjpe_mm']:.1f} mm, PA-MPJPE {m['pa_mpjpe_mm']:.1f} mm, "
          f"PCK@0.2 {m['pck_0.2']:.1f} %, accel error {m['accel_err']:.2f} m/s^2, jitter {m['jitter']:.2f} (100 m/s^3)")
    return 0


def _offset(text: str):
    """--offset: seconds, or 'auto'."""
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds or 'auto'") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number of seconds")
    return value


def _frame(text: str) -> int:
    """A frame number: a whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative: frames count from 0")
    return value


def add_smooth_argument(parser: argparse.ArgumentParser) -> None:
    """--smooth, as `hybridcap capture` and the Blender batch take it (None: the default)."""
    from .smoothing import DEFAULT_SIGMA_S
    parser.add_argument("--smooth", type=non_negative_seconds, default=None,
                        help="offline: smooth the refined motion over time by a centred Gaussian of this sigma, "
                             f"seconds (default {DEFAULT_SIGMA_S:g}; 0: off)")


def non_negative_seconds(text: str) -> float:
    """--smooth: a number of seconds, at least 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not np.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: give 0 or more seconds")
    return value


def _count(text: str) -> int:
    value = _frame(text)
    if value == 0:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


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
    p.add_argument("--force", action="store_true", help="detect again even if the file matches the video, "
                                                        "and replace a file the detector did not write")
    p.set_defaults(fn=_cmd_detect)
    p = sub.add_parser("calibrate", help="solve R_I2C and each R_S2B from an A-pose and a T-pose frame")
    p.add_argument("take", help="take folder (with take.json)")
    p.add_argument("--apose-frame", type=_frame)
    p.add_argument("--tpose-frame", type=_frame)
    p.add_argument("--yaw", type=float, help="performer's turn from facing the camera, degrees (default 0)")
    p.add_argument("--pitch", type=float, help="camera tilt downwards, degrees (default: take.json, else "
                   "estimated from the take)")
    p.add_argument("--roll", type=float, help="camera roll, degrees, positive: the world's up leans to the image's "
                   "right (default: take.json, else estimated)")
    p.add_argument("--tilt", choices=("auto", "estimate", "level"),
                   help="without --pitch/--roll: auto = the estimate where it stands out of its uncertainty, "
                        "level elsewhere (default); estimate = the estimate as it is; level = 0")
    p.add_argument("--no-room-lines", action="store_true",
                   help="do not read the camera's tilt from the room's straight lines (as take.json's "
                        "calibration.room_lines false)")
    p.add_argument("--window", type=_frame, help="frames either side of each pose frame to average (default 5)")
    p.add_argument("--offset", type=_offset, help="IMU time minus video time in seconds, or 'auto' (default: take.json)")
    p.set_defaults(fn=_cmd_calibrate)
    p = sub.add_parser("capture", help="take folder -> network -> refiner -> motion (.npz)")
    p.add_argument("take")
    p.add_argument("-o", "--output", required=True, help="motion file to write (.npz; the folder is created)")
    p.add_argument("--force", action="store_true", help="replace an existing file that capture did not write")
    p.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    p.add_argument("--no-refine", action="store_true", help="the network alone")
    p.add_argument("--workers", type=_count, default=min(2, os.cpu_count() or 1),
                   help="offline: refine windows of the take in this many processes (default: up to 2)")
    add_smooth_argument(p)
    p.set_defaults(fn=_cmd_capture)
    p = sub.add_parser("eval", help="accuracy of a motion against ground truth")
    p.add_argument("motion")
    p.add_argument("--gt", required=True)
    p.add_argument("--start", type=_frame, help="first frame to score (default: the ground truth's first clip frame)")
    p.set_defaults(fn=_cmd_eval)
    return ap


EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_CANCELLED = 0, 1, 2, 130


def main(argv: list[str] | None = None) -> int:
    """Exit status: 0 done, 1 the input or an output cannot be used (one sentence on
    stderr), 2 bad arguments (argparse), 130 stopped by Ctrl-C (nothing half-written)."""
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return args.fn(args)
    except (KeyboardInterrupt, Cancelled) as exc:
        why = f": {exc}" if isinstance(exc, Cancelled) and str(exc) else ""
        print(f"hybridcap: stopped{why} (no file was left half-written)", file=sys.stderr)
        return EXIT_CANCELLED
    except HybridCapError as exc:
        print(f"hybridcap: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:                   # e.g. a disk that filled up under a writer
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"hybridcap: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    raise SystemExit(main())
