"""The paper's orderings with the ablation networks: network-only variants, and the refiner on 'ours'.

    python -m training.eval_orderings --runs runs/ablation_v2 --takes takes/varied/* samples/demo_take \
        --work /tmp/orderings_work --val datasets/synth_v2/val --json OUT.json [--val-refine N]

A cheaper companion of training.eval_tables (which also runs the optimisation-only, no-inertial and
refined 2/12-IMU rows on every source). Here, on the rendered takes: rgb_only, imu_only, imu2 (the
left lower arm and right lower leg of the take's 4 sensors) and ours as networks alone, and ours with
the refiner; on the synthetic split (one camera, view 0): imu2, ours (4) and imu12 as networks
alone, and with the refiner on the first N sequences (--val-refine; 0 by default). Takes are copied
into --work first and run there, so the MediaPipe cache and anything else the capture writes stay out
of the take folders; each take's inputs (keypoints, calibration, IMU frames: core.capture.load_inputs)
are kept there as inputs.pkl with the commit they were made at, so every network of a later run sees
the same calibration (--fresh makes them again). Only finished takes count (a folder with gt.json; *.partial folders are left
out). Prints per-source tables and writes every number to --json.
"""
from __future__ import annotations

import argparse
import json
import pickle
import shutil
import subprocess
import time
from pathlib import Path

from core.network import HybridCapNetwork

from .dataset import iter_sequences
from .eval_tables import Row, evaluate, freshly_calibrated, source_of, synthetic_inputs

TAKE_ROWS = (
    Row("takes", "rgb_only", "rgb_only", None),
    Row("takes", "imu_only", "imu_only", None),
    Row("takes", "imu2", "imu2", None),
    Row("takes", "ours", "ours", None),
    Row("takes", "ours + refiner", "ours", "full"),
)
VAL_ROWS = (
    Row("val", "imu2", "imu2", None),
    Row("val", "ours (4)", "ours", None),
    Row("val", "imu12", "imu12", None),
)
VAL_REFINE_ROWS = (
    Row("val", "imu2 + refiner", "imu2", "full"),
    Row("val", "ours (4) + refiner", "ours", "full"),
    Row("val", "imu12 + refiner", "imu12", "full"),
)
NETWORKS = ("ours", "rgb_only", "imu_only", "imu2", "imu12")
KEYS = ("mpjpe_mm", "pa_mpjpe_mm", "pck_0.2", "accel_err", "jitter", "frames")


def finished(takes: list[Path]) -> list[Path]:
    return [t for t in takes if t.is_dir() and not t.name.endswith(".partial") and (t / "gt.json").exists()]


def working_copy(take: Path, work: Path) -> Path:
    """A copy of the take under work (made once; the detector's cache is written there)."""
    dst = work / take.name
    if not dst.exists():
        shutil.copytree(take, dst.with_name(dst.name + ".copying"))
        dst.with_name(dst.name + ".copying").rename(dst)
    return dst


def _git(*cmd) -> str:
    return subprocess.run(["git", *cmd], check=False, capture_output=True, text=True).stdout.strip()


def cached_take_inputs(take_dir: Path, fresh: bool = False) -> tuple[dict, dict]:
    """training.eval_tables.take_inputs, with core.capture.load_inputs's result kept in
    take_dir/inputs.pkl; returns the inputs and where they came from (commit, time)."""
    from core.capture import load_inputs
    cache = take_dir / "inputs.pkl"
    if cache.exists() and not fresh:
        made = pickle.loads(cache.read_bytes())
    else:
        made = {"inputs": load_inputs(freshly_calibrated(take_dir)), "commit": _git("rev-parse", "HEAD"),
                "core_uncommitted": _git("status", "--porcelain", "--", "core").splitlines(),
                "made": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        cache.write_bytes(pickle.dumps(made))
    return source_of(made["inputs"], take_dir), {k: made[k] for k in ("commit", "core_uncommitted", "made")}


def _slim(per_source: dict, labels) -> dict:
    return {label: [None if m is None else {k: m[k] for k in KEYS} for m in per_source.get(label, [])]
            for label in labels}


def _table(names: list[str], per_source: dict, means: dict, labels) -> list[str]:
    labels = [l for l in labels if l in means]
    lines = ["| source | " + " | ".join(labels) + " |", "| --- |" + " ---: |" * len(labels)]

    def cell(m):
        return "n/a" if m is None else f"{m['mpjpe_mm']:.1f} / {m['pa_mpjpe_mm']:.1f} / {m['pck_0.2']:.1f}"
    for k, name in enumerate(names):
        lines.append(f"| {name} | " + " | ".join(cell(per_source[l][k]) for l in labels) + " |")
    lines.append("| **mean (frame-weighted)** | " + " | ".join(cell(means[l]) for l in labels) + " |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/ablation_v2"))
    ap.add_argument("--takes", type=Path, nargs="*", default=[])
    ap.add_argument("--work", type=Path, required=True, help="folder the takes are copied into and run from")
    ap.add_argument("--val", type=Path, help="a synthetic split for the 2/4/12-IMU comparison")
    ap.add_argument("--val-refine", type=int, default=0, help="also refine the first N sequences of --val")
    ap.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--fresh", action="store_true", help="make the takes' inputs again (not from inputs.pkl)")
    ap.add_argument("--networks", nargs="*", help="only these networks (default: every one in --runs)")
    args = ap.parse_args(argv)
    nets = {n: HybridCapNetwork(args.runs / n / "weights.npz") for n in NETWORKS
            if (args.runs / n / "weights.npz").exists() and (not args.networks or n in args.networks)}
    commit, dirty = _git("rev-parse", "HEAD"), _git("status", "--porcelain", "--", "core")
    report = {"commit": commit, "core_uncommitted": dirty.splitlines(), "networks": sorted(nets),
              "mode": args.mode, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    print(f"main at {commit}; networks {', '.join(sorted(nets))}" + (f"; core/ changes not committed: {dirty}"
                                                                   if dirty else ""), flush=True)
    args.work.mkdir(parents=True, exist_ok=True)
    if args.takes:
        takes = finished(args.takes)
        t0 = time.perf_counter()
        sources, made = [], {}
        for t in takes:
            inputs, made[t.name] = cached_take_inputs(working_copy(t, args.work), args.fresh)
            sources.append(inputs)
            print(f"  {t.name}: inputs ready ({time.perf_counter() - t0:.0f} s; made {made[t.name]['made']} "
                  f"at {made[t.name]['commit'][:7]})", flush=True)
        per: dict = {}
        means = evaluate(TAKE_ROWS, nets, sources, args.mode, per)
        report["takes"] = {"names": [t.name for t in takes], "inputs_made": made, "mean": means,
                           "per_take": _slim(per, [r.label for r in TAKE_ROWS]),
                           "seconds": round(time.perf_counter() - t0)}
        print("\nRendered takes: MPJPE / PA-MPJPE (mm) / PCK@0.2 (%)\n")
        print("\n".join(_table([t.name for t in takes], per, means, [r.label for r in TAKE_ROWS])), flush=True)
    if args.val:
        t0 = time.perf_counter()
        seqs = [synthetic_inputs(s) for s in iter_sequences(args.val)]
        per = {}
        means = evaluate(VAL_ROWS, nets, seqs, args.mode, per)
        names = [f"seq {k}" for k in range(len(seqs))]
        report["val"] = {"sequences": len(seqs), "mean": means, "per_sequence": _slim(per, [r.label for r in VAL_ROWS])}
        print(f"\nSynthetic {args.val} ({len(seqs)} sequences, view 0), networks alone: mean\n")
        print("\n".join(_table([], per, means, [r.label for r in VAL_ROWS])), flush=True)
        if args.val_refine:
            per_r: dict = {}
            sub = seqs[: args.val_refine]
            means_r = evaluate(VAL_REFINE_ROWS + VAL_ROWS, nets, sub, args.mode, per_r)
            report["val_refined"] = {"sequences": len(sub), "mean": means_r,
                                     "per_sequence": _slim(per_r, [r.label for r in VAL_REFINE_ROWS + VAL_ROWS])}
            print(f"\nThe first {len(sub)} sequences, networks and networks + refiner\n")
            print("\n".join(_table(names[: len(sub)], per_r, means_r,
                                   [r.label for r in VAL_ROWS + VAL_REFINE_ROWS])), flush=True)
        report["val_seconds"] = round(time.perf_counter() - t0)
    report["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
