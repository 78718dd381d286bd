# SPDX-License-Identifier: GPL-3.0-or-later
"""What the detector costs: each rendered take calibrated and captured from MediaPipe's
keypoints and again from ideal ones.

    python -m training.eval_detector TAKES [--noise-px 0] [--md F] [--json F] [--workers 2]

Ideal keypoints are the truth's markers projected with the take's intrinsics: the
performer's own skeleton from gt.npz with the template's markers on it
(training.dataset.ScaledBody) and the detector marker model (core.markers: where MediaPipe
sees each landmark on average), so what is left between them and MediaPipe's is the
detector's noise and its pose-dependent bias. They keep the detector's confidences, so a
keypoint it did not see stays unseen. --noise-px adds Gaussian noise (seed 0).

Both are calibrated blind from their own keypoints and captured offline, and captured
again with the true calibration (training.eval_calibration.evaluate_take). What the two
rows share (the network, the refiner, the four IMUs, the body's depth) is the method's
own error; their difference is the detector's.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from core.camera import project
from core.keypoints import Keypoints, load_keypoints
from core.motion import load_motion
from core.take import load_take
from core.take_calibration import take_keypoints

from .dataset import ScaledBody
from .eval_calibration import evaluate_take

IDEAL_SOURCE = "ideal: the truth's markers projected (training.eval_detector)"


def ideal_keypoints(take_dir: Path, noise_px: float = 0.0, seed: int = 0) -> Keypoints:
    """The take's keypoints as a detector without noise or pose-dependent bias would give
    them: the truth (gt.npz, camera frame) through its own skeleton's markers in the
    detector's layout, projected; confidences the detector's, frame for frame."""
    take = load_take(take_dir)
    detected, _ = take_keypoints(take)
    truth = load_motion(take_dir / "gt.npz")
    if truth.frame != "camera":
        raise ValueError(f"{take_dir / 'gt.npz'}: the truth is in the {truth.frame} frame, not the camera's")
    n = min(len(truth), len(detected))
    G, J = truth.slice(0, n).forward()
    markers = ScaledBody(truth.rest_joints).marker_set(detected.marker_set).positions(G, J)
    pixels, _ = project(markers, take.intrinsics(detected.width, detected.height))
    if noise_px > 0:
        pixels = pixels + np.random.default_rng(seed).normal(0.0, noise_px, pixels.shape)
    confidence = np.where(np.isfinite(pixels).all(-1), detected.confidence[:n], 0.0)
    return Keypoints(detected.marker_set, np.nan_to_num(pixels), confidence, detected.width, detected.height,
                     detected.fps, IDEAL_SOURCE)


def with_ideal_keypoints(take_dir: Path, out_dir: Path, noise_px: float = 0.0) -> Path:
    """A copy of the take (without its calibration and capture) whose keypoints file holds
    ideal_keypoints; returns the copy's folder."""
    shutil.copytree(take_dir, out_dir, ignore=shutil.ignore_patterns("calibration.json", "hybridcap_motion.npz"))
    take = load_take(out_dir)
    kp = ideal_keypoints(take_dir, noise_px)
    _, meta = load_keypoints(take.keypoints) if take.keypoints.exists() else (None, {})
    kp.save(take.keypoints, **meta)
    return out_dir


def evaluate(take_dir: Path, noise_px: float, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        ideal = with_ideal_keypoints(take_dir, Path(tmp) / take_dir.name, noise_px)
        return {"take": take_dir.name, "detector": evaluate_take(take_dir, workers),
                "ideal": evaluate_take(ideal, workers)}


def _figures(c: dict) -> dict:
    """One calibration-and-capture row (evaluate_take) as the table's numbers."""
    return {"i2c": c["i2c_deg"], "heading": c["heading_err_deg"], "s2b": max(c["s2b_deg"].values()),
            "mpjpe": c["own"]["mpjpe_mm"], "pa": c["own"]["pa_mpjpe_mm"], "exact": c["exact"]["mpjpe_mm"],
            "lean": c["own"]["lean_mm"]}


def _row(name: str, d: dict, i: dict, heading: str = "+.1f") -> str:
    return (f"| {name} | {d['i2c']:.1f} / {i['i2c']:.1f} | {d['heading']:{heading}} / {i['heading']:{heading}} | "
            f"{d['s2b']:.1f} / {i['s2b']:.1f} | {d['mpjpe']:.1f} / {d['pa']:.1f} | {i['mpjpe']:.1f} / {i['pa']:.1f} | "
            f"{d['exact']:.1f} / {i['exact']:.1f} | {d['lean']:+.1f} / {i['lean']:+.1f} |")


def markdown(rows: list[dict], noise_px: float) -> list[str]:
    ideal = "ideal" + (f" + {noise_px:g} px noise" if noise_px else "")
    lines = [f"| take | R_I2C error (deg): MediaPipe / {ideal} | heading error (deg) | R_S2B error, max (deg) | "
             f"MPJPE / PA-MPJPE (mm), MediaPipe | MPJPE / PA-MPJPE (mm), {ideal} | "
             "MPJPE with the true calibration (mm) | torso lean (mm) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    figures = [(r["take"], _figures(r["detector"]), _figures(r["ideal"])) for r in rows]
    lines += [_row(*f) for f in figures]
    if figures:
        def mean(k: int) -> dict:
            return {key: float(np.mean([abs(f[k][key]) if key == "heading" else f[k][key] for f in figures]))
                    for key in figures[0][k]}
        lines.append(_row(f"mean of {len(figures)} (heading: its size)", mean(1), mean(2), ".1f"))
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("takes", type=Path, nargs="+")
    ap.add_argument("--noise-px", type=float, default=0.0, help="Gaussian noise on the ideal keypoints (pixels)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write every figure here")
    ap.add_argument("--md", type=Path, help="write the table here")
    args = ap.parse_args(argv)
    rows = []
    for take in args.takes:
        if not (take / "gt.json").exists() or not (take / "gt.npz").exists():
            print(f"skipped {take}: no gt.json / gt.npz")
            continue
        rows.append(evaluate(take, args.noise_px, args.workers))
        r = rows[-1]
        print(f"{take.name}: MPJPE {r['detector']['own']['mpjpe_mm']:.1f} mm from MediaPipe, "
              f"{r['ideal']['own']['mpjpe_mm']:.1f} from ideal keypoints", flush=True)
    lines = markdown(rows, args.noise_px)
    print("\n".join(lines))
    if args.md:
        args.md.write_text("\n".join(lines) + "\n")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
