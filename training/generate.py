"""Generate the synthetic dataset from the motion catalogue.

    python -m training.generate --split train --out datasets/synth/train [--limit N] [--seed 0]
    python -m training.generate --config training/configs/wide_motion.json --split train --out datasets/synth_wide/train

Clips come from training.sources (retargeted at 60 fps, cached); each split
gets its own folder of shards (training.dataset).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

from .dataset import GenerationConfig, generate
from .sources import catalogue, load_clip


def generation_fields(config: dict) -> dict:
    """GenerationConfig fields from a generation config, or from a training config's 'generation'."""
    return dict(config.get("generation", {})) if "generation" in config or "train_data" in config else config


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="train", choices=("train", "val", "test", "eval_nc"))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--config", type=Path, help="JSON file of GenerationConfig fields, or a training config "
                                                  "(training/configs/*.json: its 'generation' section)")
    ap.add_argument("--seed", type=int)
    ap.add_argument("--copies", type=int)
    ap.add_argument("--limit", type=int, help="use only the first N clips")
    args = ap.parse_args(argv)
    cfg = GenerationConfig(**generation_fields(json.loads(args.config.read_text()) if args.config else {}))
    if args.seed is not None:
        cfg.seed = args.seed
    if args.copies is not None:
        cfg.copies = args.copies
    clips = [c for c in catalogue() if c.split == args.split][: args.limit]
    if not clips:
        print(f"no clips in split {args.split!r} (is the mocap folder there?)")
        return 1
    motions = [(c.name, load_clip(c)) for c in tqdm(clips, desc="retarget", unit="clip")]
    with tqdm(total=len(motions) * cfg.copies, desc="generate", unit="clip") as bar:
        index = generate(motions, args.out, cfg, progress=lambda done, total: bar.update(done - bar.n))
    print(f"{index['sequences']} sequences of {cfg.seq_len} frames in {len(index['shards'])} shards -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
