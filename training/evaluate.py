"""Evaluate exported weights on a synthetic split with one camera (view 0) and numpy inference,
the view levelled as the capture's stages see a take (training.data.view_arrays).

    python -m training.evaluate core/data/hybridcap_net.npz --data datasets/synth/test
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from core.metrics import summary, torso_lean_mm
from core.network import HybridCapNetwork

from .data import view_arrays
from .dataset import iter_sequences


def evaluate_weights(weights, data_dir, max_sequences: int = 0, fps: float = 60.0) -> dict:
    net = HybridCapNetwork(weights)
    rows = []
    for k, seq in enumerate(iter_sequences(data_dir)):
        if max_sequences and k >= max_sequences:
            break
        a = view_arrays(seq, 0, net.num_imus, level=True)
        out, _ = net.run(a["x"], a["rest"])
        rows.append(summary(out.fk_joints, a["joints"], fps) | {
            "tracker_mpjpe_mm": summary(out.tracked_joints, a["joints"], fps)["mpjpe_mm"],
            "lean_mm": torso_lean_mm(out.fk_joints, a["joints"]),     # + away from the camera
            "root_err_mm": float(np.linalg.norm(out.root - a["root"], axis=-1).mean() * 1000)})
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]} | {"sequences": len(rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", type=Path, nargs="+")
    ap.add_argument("--data", type=Path, default=Path("datasets/synth/test"))
    ap.add_argument("--max-sequences", type=int, default=0)
    args = ap.parse_args(argv)
    for w in args.weights:
        print(w, json.dumps({k: round(v, 2) for k, v in evaluate_weights(w, args.data, args.max_sequences).items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
