"""How good is the calibration on rendered takes with a known truth, and what does it cost the capture?

    python -m training.eval_calibration takes/varied/* [--json calibration_eval.json] [--workers 2]
        [--weights W] [--exact-only | --own-only] [--no-capture]

For each take (a folder with gt.json and gt.npz, as training.render_take and
training.varied_set write them), in a temporary copy so the take itself is not
touched: `hybridcap calibrate`'s own calibration (core.take_calibration) against
the true R_I2C, R_S2B and camera tilt, then an offline capture with that
calibration and with the true one, both scored against the ground truth from
the clip's first frame. Prints a markdown table (per take and the mean).
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from core.calibration import Calibration, tilt_from_up
from core.capture import capture
from core.limb_planes import heading_of
from core.metrics import summary, torso_lean_mm
from core.motion import load_motion
from core.network import NETWORK_PATH
from core.rotations import angle_between
from core.take import load_take
from core.take_calibration import calibrate_take

UP_INERTIAL = np.array([0.0, 0.0, 1.0])       # render_take writes Z-up inertial frames


def heading_error_deg(R_i2c: np.ndarray, R_true: np.ndarray) -> float:
    """The signed error of R_I2C's heading about gravity (core.limb_planes.heading_of), degrees in
    (-180, 180]: the part of its error the limbs solve, its tilt taken out."""
    d = heading_of(R_i2c, UP_INERTIAL) - heading_of(R_true, UP_INERTIAL)
    return float(np.degrees(np.arctan2(np.sin(d), np.cos(d))))


def _score(take_dir: Path, workers: int, weights=NETWORK_PATH) -> dict:
    result = capture(load_take(take_dir), mode="offline", workers=workers, weights=weights)
    gt = load_motion(take_dir / "gt.npz")
    first = int(gt.meta.get("first_clip_frame", 0))
    n = min(len(gt), len(result.motion))
    pred, truth = result.motion.joints[first:n], gt.joints[first:n]
    return summary(pred, truth, gt.fps) | {"lean_mm": torso_lean_mm(pred, truth)}


def evaluate_take(take: Path, workers: int = 2, weights=NETWORK_PATH, exact_only: bool = False,
                  capture: bool = True, own_only: bool = False) -> dict:
    truth = json.loads((take / "gt.json").read_text())
    R_true = np.array(truth["R_i2c"])
    pitch_true, roll_true = tilt_from_up(R_true @ UP_INERTIAL)
    row = {"take": take.name, "conditions": truth.get("conditions", {}).get("axes", []),
           "pitch_true": pitch_true, "roll_true": roll_true}
    with tempfile.TemporaryDirectory() as tmp:
        own = Path(tmp) / "own"
        shutil.copytree(take, own, ignore=shutil.ignore_patterns("calibration.json", "hybridcap_motion.npz"))
        c = calibrate_take(load_take(own)).calibration
        row |= {"pitch": c.pitch_deg, "roll": c.roll_deg, "tilt_source": c.tilt_source,
                "i2c_deg": float(np.degrees(angle_between(c.R_i2c, R_true))),
                "heading_err_deg": heading_error_deg(c.R_i2c, R_true),
                "s2b_deg": {s: float(np.degrees(angle_between(c.R_s2b[s], np.array(R))))
                            for s, R in truth["R_s2b"].items()},
                "held_deviation_deg": c.held_deviation_deg, "warnings": len(c.warnings)}
        if not capture:
            return row
        if not exact_only:
            row["own"] = _score(own, workers, weights)
        if own_only:
            return row
        exact = Path(tmp) / "exact"
        shutil.copytree(take, exact, ignore=shutil.ignore_patterns("calibration.json", "hybridcap_motion.npz"))
        Calibration(R_true, {s: np.array(R) for s, R in truth["R_s2b"].items()}, offset_s=truth["imu_offset_s"],
                    apose_frame=truth["apose_frame"], tpose_frame=truth["tpose_frame"], pitch_deg=pitch_true,
                    roll_deg=roll_true, tilt_source="given").save(exact / "calibration.json")
        row["exact"] = _score(exact, workers, weights)
    return row


def _mm(row: dict, key: str) -> str:
    return f"{row[key]['mpjpe_mm']:.1f}" if key in row else "-"


def _mean_mm(rows: list[dict], key: str) -> str:
    return f"{np.mean([r[key]['mpjpe_mm'] for r in rows]):.1f}" if all(key in r for r in rows) else "-"


def markdown(rows: list[dict]) -> list[str]:
    lines = ["| take | varied | camera pitch / roll, true (deg) | used (deg) | R_I2C error (deg) | "
             "R_S2B error, max (deg) | MPJPE, own calibration (mm) | MPJPE, true calibration (mm) |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['take']} | {', '.join(r['conditions']) or 'none'} | {r['pitch_true']:+.1f} / "
                     f"{r['roll_true']:+.1f} | {r['pitch']:+.1f} / {r['roll']:+.1f} ({r['tilt_source']}) | "
                     f"{r['i2c_deg']:.1f} | {max(r['s2b_deg'].values()):.1f} | {_mm(r, 'own')} | {_mm(r, 'exact')} |")
    if rows:
        mean = {k: np.mean([r[k] for r in rows]) for k in ("i2c_deg",)}
        lines.append(f"| mean of {len(rows)} | | | | {mean['i2c_deg']:.1f} | "
                     f"{np.mean([max(r['s2b_deg'].values()) for r in rows]):.1f} | "
                     f"{_mean_mm(rows, 'own')} | {_mean_mm(rows, 'exact')} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("takes", type=Path, nargs="+")
    ap.add_argument("--json", type=Path, help="write every figure here")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--weights", type=Path, default=NETWORK_PATH, help="network weights (default: the shipped)")
    ap.add_argument("--exact-only", action="store_true", help="capture only with the true calibration "
                    "(to compare networks)")
    ap.add_argument("--own-only", action="store_true", help="capture only with the take's own calibration "
                    "(to compare networks as the product runs them)")
    ap.add_argument("--no-capture", action="store_true", help="the calibration against its truth only")
    args = ap.parse_args(argv)
    if args.exact_only and args.own_only:
        ap.error("--exact-only and --own-only leave nothing to capture: give one")
    rows = []
    for take in args.takes:
        if not (take / "gt.json").exists():
            print(f"skipped {take}: no gt.json")
            continue
        rows.append(evaluate_take(take, args.workers, args.weights, args.exact_only, not args.no_capture,
                                  args.own_only))
        r = rows[-1]
        own = f"MPJPE {r['own']['mpjpe_mm']:.1f} mm " if "own" in r else ""
        exact = f"(true calibration {r['exact']['mpjpe_mm']:.1f})" if "exact" in r else ""
        print(f"{take.name}: R_I2C {r['i2c_deg']:.1f} deg, {own}{exact}", flush=True)
    if not args.exact_only:
        print("\n".join(markdown(rows)))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
