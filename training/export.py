"""Export trained weights for the product: a small npz that core.network runs with numpy.

    python -m training.export runs/small/checkpoint.pt -o core/data/hybridcap_net.npz
    python -m training.export --members a.npz b.npz -o ensemble.npz     # an ensemble of exported networks

Keys: `config` (JSON of NetConfig), and per block ('limb', 'body', 'ik', 'root')
its LSTM layers `<block>.<k>.w_ih|w_hh|b` (PyTorch gate order i, f, g, o; the
two biases summed) and its head: `<block>.head.*` as an LSTM, or
`<block>.head.weight|bias` for the TransPose-style linear head. An ensemble: `members` (JSON
list of prefixes "m0", "m1", ...), each member's keys under `<prefix>/`, its own `meta` kept
there; the top-level `meta` describes the ensemble (core.network averages the members).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from core.atomic import atomic_write
from core.network import load_weight_arrays, member_arrays

from .model import HybridCapNet, NetConfig


def _lstm(prefix: str, lstm: torch.nn.LSTM) -> dict:
    return {f"{prefix}.w_ih": lstm.weight_ih_l0.detach().numpy(), f"{prefix}.w_hh": lstm.weight_hh_l0.detach().numpy(),
            f"{prefix}.b": (lstm.bias_ih_l0 + lstm.bias_hh_l0).detach().numpy()}


def export_arrays(model: HybridCapNet, meta: dict | None = None) -> dict:
    arrays = {"config": np.array(json.dumps(model.cfg.to_dict())), "meta": np.array(json.dumps(meta or {}))}
    for name in ("limb", "body", "ik", "root"):
        block = getattr(model, name)
        for k, lstm in enumerate(block.body):
            arrays.update(_lstm(f"{name}.{k}", lstm))
        if block.fc_head:
            arrays[f"{name}.head.weight"] = block.head.weight.detach().numpy()
            arrays[f"{name}.head.bias"] = block.head.bias.detach().numpy()
        else:
            arrays.update(_lstm(f"{name}.head", block.head))
    return arrays


def ensemble_arrays(paths: list[Path], meta: dict | None = None) -> dict:
    """One weights file's arrays holding the exported networks at `paths` (core.network.member_arrays
    reads them back)."""
    arrays = {"members": np.array(json.dumps([f"m{k}" for k in range(len(paths))])),
              "meta": np.array(json.dumps(meta or {}))}
    for k, path in enumerate(paths):
        member = member_arrays(load_weight_arrays(path))
        if len(member) != 1:
            raise SystemExit(f"{path}: already an ensemble; give its member networks instead")
        arrays.update({f"m{k}/{name}": v for name, v in member[0].items()})
    return arrays


def load_checkpoint(path) -> HybridCapNet:
    ckpt = torch.load(path, weights_only=False)
    model = HybridCapNet(NetConfig(**ckpt["net"]))
    model.load_state_dict(ckpt["model"])
    return model.eval()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path, nargs="?")
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--meta", type=Path, help="JSON of facts for the model card (data, epochs, MPJPE)")
    ap.add_argument("--members", type=Path, nargs="+", help="exported weights to pack as one ensemble")
    args = ap.parse_args(argv)
    if (args.checkpoint is None) == (args.members is None):
        ap.error("give a checkpoint or --members, not both")
    meta = json.loads(args.meta.read_text()) if args.meta else {}
    if args.members:
        arrays = ensemble_arrays(args.members, meta)
    else:
        model = load_checkpoint(args.checkpoint)
        arrays = {k: (v.astype(np.float32) if v.dtype.kind == "f" else v)
                  for k, v in export_arrays(model, meta).items()}
    # Through a temporary file (np.savez keeps a name ending .npz), so a failed export leaves the old one whole.
    atomic_write(args.output, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")
    print(f"wrote {args.output} ({args.output.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
