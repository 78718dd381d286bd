"""How far the captured joints' rotations are from the truth's, joint group by joint group.

    python -m training.eval_rotations samples/demo_take takes/varied/* [--mode offline] [--json F] [--md F]

The bake keys rotations, so what an artist sees on a character's head, hands and feet is
their rotations; MPJPE does not see those (their turn moves no joint). For each take (a folder
with gt.npz, as training.render_take and training.varied_set write them), in a temporary copy
so the take itself is not touched: `hybridcap capture` (its own calibration), then each
non-root joint's local rotation against the truth's, the geodesic angle in degrees, for the
network alone and the refined capture, from the clip's first frame. Prints a markdown table of
the median per joint group and take, and the mean over takes.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from core.capture import capture
from core.metrics import mpjpe, rotation_errors_deg
from core.motion import load_motion
from core.skeleton import JOINT_INDEX
from core.take import load_take

GROUPS = {
    "spine": ("spine1", "spine2", "spine3"),
    "neck, head": ("neck", "head"),
    "shoulders, elbows": ("left_collar", "right_collar", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow"),
    "wrists, hands": ("left_wrist", "right_wrist", "left_hand", "right_hand"),
    "hips, knees": ("left_hip", "right_hip", "left_knee", "right_knee"),
    "ankles, feet": ("left_ankle", "right_ankle", "left_foot", "right_foot"),
}


def group_medians(errors: np.ndarray) -> dict:
    """(F, 24) degrees -> the median over each group's joints and frames."""
    return {g: float(np.median(errors[:, [JOINT_INDEX[n] for n in names]])) for g, names in GROUPS.items()}


def evaluate_take(take: Path, mode: str = "offline", workers: int = 2) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / take.name
        shutil.copytree(take, copy, ignore=shutil.ignore_patterns("calibration.json", "hybridcap_motion.npz"))
        result = capture(load_take(copy), mode=mode, workers=workers)
    gt = load_motion(take / "gt.npz")
    first = int(gt.meta.get("first_clip_frame", 0))
    n = min(len(gt), len(result.motion))
    row = {"take": take.name, "frames": n - first}
    for label, motion in (("network", result.network_motion), ("refined", result.motion)):
        errors = rotation_errors_deg(motion.local_rots[first:n], gt.local_rots[first:n])
        row[label] = group_medians(errors) | {"mpjpe_mm": mpjpe(motion.joints[first:n], gt.joints[first:n])}
    return row


def markdown(rows: list[dict]) -> str:
    head = "| take | | " + " | ".join(GROUPS) + " | MPJPE (mm) |"
    lines = [head, "|" + " --- |" * 2 + " ---: |" * (len(GROUPS) + 1)]
    for row in rows + [mean_row(rows)]:
        for label in ("network", "refined"):
            values = " | ".join(f"{row[label][g]:.1f}" for g in GROUPS)
            lines.append(f"| {row['take'] if label == 'network' else ''} | {label} | {values} | {row[label]['mpjpe_mm']:.1f} |")
    return "\n".join(lines) + "\n"


def mean_row(rows: list[dict]) -> dict:
    return {"take": f"mean of {len(rows)}", **{label: {k: float(np.mean([r[label][k] for r in rows]))
                                                         for k in rows[0][label]} for label in ("network", "refined")}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("takes", nargs="+", type=Path)
    ap.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the rows here")
    ap.add_argument("--md", type=Path, help="write the markdown table here")
    args = ap.parse_args(argv)
    takes = [t for t in args.takes if (t / "gt.npz").exists()]
    if not takes:
        print("no take with a gt.npz among those given")
        return 1
    rows = []
    for take in takes:
        rows.append(evaluate_take(take, args.mode, args.workers))
        print(f"{take.name}: refined ends (wrists, hands / ankles, feet) {rows[-1]['refined']['wrists, hands']:.1f} / "
              f"{rows[-1]['refined']['ankles, feet']:.1f} deg", flush=True)
    table = markdown(rows)
    print(table)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.md:
        args.md.write_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
