"""Export the trained runs and write the model card (docs/model_card.md).

    python -m training.model_card --main runs/small --rgb runs/small_rgb_only --imu runs/small_imu_only

Exports the main run to core/data/hybridcap_net.npz (shipped) and the
ablations to runs/*/net.npz, evaluates all three with numpy inference on the
held-out synthetic dance split (test) seen by one camera, and writes the
figures into the card.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .dataset import data_folders, read_index, sequence_count
from .evaluate import evaluate_weights
from .export import export_arrays, load_checkpoint

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "core" / "data" / "hybridcap_net.npz"


def _export(run: Path, out: Path, meta: dict) -> None:
    arrays = export_arrays(load_checkpoint(run / "checkpoint.pt"), meta)
    np.savez_compressed(out, **{k: (v.astype(np.float32) if v.dtype.kind == "f" else v) for k, v in arrays.items()})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--main", type=Path, default=Path("runs/small"))
    ap.add_argument("--rgb", type=Path, default=Path("runs/small_rgb_only"))
    ap.add_argument("--imu", type=Path, default=Path("runs/small_imu_only"))
    ap.add_argument("--test", type=Path, default=Path("datasets/synth/test"))
    ap.add_argument("--card", type=Path, default=REPO / "docs" / "model_card.md")
    args = ap.parse_args(argv)
    cfg = json.loads((args.main / "config.json").read_text())
    log = [json.loads(line) for line in (args.main / "metrics.jsonl").read_text().splitlines()]
    train_index = read_index(data_folders(cfg["train_data"])[0]) | {"sequences": sequence_count(cfg["train_data"])}
    meta = {"data": "CMU Graphics Lab Motion Capture Database (train split), synthetic observations",
            "licence": "weights: GPL-3.0-or-later with the code; trained only on CMU data, whose terms allow products",
            "epochs": len(log), "train_sequences": train_index["sequences"]}
    rows = {}
    for name, run, out in (("HybridCap (4 IMUs + RGB)", args.main, SHIPPED),
                           ("RGB only", args.rgb, args.rgb / "net.npz"),
                           ("4 IMUs only", args.imu, args.imu / "net.npz")):
        _export(run, out, meta)
        rows[name] = evaluate_weights(out, args.test)
        print(name, {k: round(v, 1) for k, v in rows[name].items()})
    ours, rgb, imu = (rows[k]["mpjpe_mm"] for k in rows)
    card = ["# Model card: HybridCap network (shipped weights)", "",
            f"`core/data/hybridcap_net.npz`, exported from `{args.main}` by `python -m training.model_card`.", "",
            "## Data", "",
            f"- Training: {train_index['sequences']} synthetic sequences of {train_index['config']['seq_len']} frames "
            "(60 fps) from the CMU train split (`docs/data_card.md`): capture cameras (`training/cameras.py`), detector-like BlazePose-33 "
            "keypoints, 17 virtual IMUs. Nothing non-commercial (Bandai Namco) was used.",
            f"- Evaluation: the held-out synthetic dance test split ({rows['HybridCap (4 IMUs + RGB)']['sequences']:.0f} sequences), "
            "one camera (view 0), 4 IMUs, numpy inference (`core/network.py`), network only (no refiner).", "",
            "## Licence", "", "The weights are distributed with the code under GPL-3.0-or-later; the CMU data terms allow "
            "their use in products (`docs/data_card.md`).", "",
            "## Training", "",
            f"Configuration `training/configs/small.json`: hidden {cfg['net'].get('hidden')}, "
            f"{cfg['net'].get('layers', 2)} LSTM layers per block, phases "
            + ", ".join(f"{p} {e}" for p, e in cfg["phases"]) + f" epochs ({len(log)} in all), batch {cfg['batch_size']}, "
            f"crops of {cfg['seq_len']} frames, Adam lr {cfg['lr']} x {cfg['lr_decay']}/epoch. "
            f"Wall time on this 2-core CPU: {sum(e['seconds'] for e in log) / 60:.0f} min.", "",
            "## Results (synthetic test split, one camera)", "",
            "| inputs | MPJPE (mm) | PA-MPJPE (mm) | PCK@0.2 (%) | accel error (m/s^2) | root error (mm) |",
            "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, r in rows.items():
        card.append(f"| {name} | {r['mpjpe_mm']:.1f} | {r['pa_mpjpe_mm']:.1f} | {r['pck_0.2']:.1f} | "
                    f"{r['accel_err']:.1f} | {r['root_err_mm']:.0f} |")
    card += ["", f"HybridCap vs RGB only: {100 * (1 - ours / rgb):.0f} % lower MPJPE (the paper's Table 4 ordering "
             f"needs at least 30 %); vs IMU only: {100 * (1 - ours / imu):.0f} % lower.",
             "These are synthetic figures, not comparable one to one with the paper's real-data 43.3 mm.", "",
             "## Known weaknesses", "",
             "- The margin over IMU only is thin: synthetic IMU orientations are near-perfect (3 deg mounting, "
             "1 deg noise), which flatters the IMU-only variant; it also has the lower acceleration error.",
             "- The root tracker has not learnt depth in this small run (root error about 1 m); the capture pipeline "
             "starts the refiner from a closed-form root solved from the keypoints (core/root_solve.py).",
             "- Trained on 21 minutes of CMU motion, 80 epochs of the joint phase, on a 2-core CPU: a small model."]
    args.card.write_text("\n".join(card) + "\n")
    print(f"wrote {args.card}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
