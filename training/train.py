"""Train the HybridCap network in the paper's phases.

    python -m training.train --config training/configs/small.json [--resume] [--out runs/small]
    torchrun --nproc_per_node 4 -m training.train --config training/configs/full.json

Phases run in order (names from training.losses.phase_loss): 'limb' trains
the limb tracker, 'body' adds the body tracker, 'ik' pretrains the IK solver
and root tracker with the trackers frozen, 'all' trains everything. Each
epoch ends with a checkpoint (resumable), a line in metrics.jsonl and the
validation MPJPE. Seeds are fixed by the config. Several processes
(torchrun) train with DistributedDataParallel, each on its share of the data.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from core.imu_sites import SITE_NAMES
from core.template import load_template

from .data import batches, collate, view_arrays
from .dataset import iter_sequences, sequence_count
from .losses import phase_loss
from .model import HybridCapNet, NetConfig


@dataclass
class TrainConfig:
    train_data: str | list = "datasets/synth/train"   # a dataset folder, or a list of them
    val_data: str = "datasets/synth/val"
    out: str = "runs/small"
    net: dict = field(default_factory=dict)
    phases: list = field(default_factory=lambda: [["limb", 20], ["body", 20], ["ik", 10], ["all", 100]])
    batch_size: int = 16
    seq_len: int = 360
    lr: float = 1e-4
    lr_decay: float = 0.98              # per epoch
    seed: int = 0
    fps: float = 60.0
    val_sequences: int = 32
    max_steps_per_epoch: int = 0        # 0: a full pass
    # GenerationConfig fields the training data is generated with (python -m training.generate
    # --config reads this section of a training config); {} for the defaults.
    generation: dict = field(default_factory=dict)
    # A checkpoint (e.g. training/checkpoints/capture_cameras.pt) whose weights a new run
    # starts from: fine-tuning on new data. Its network shape must match `net`.
    init_from: str = ""
    # Train on each view levelled (training.data.view_arrays), as the capture's stages see a take.
    level_view: bool = False

    @classmethod
    def load(cls, path) -> "TrainConfig":
        return cls(**json.loads(Path(path).read_text()))


def _schedule(cfg: TrainConfig) -> list[str]:
    return [name for name, epochs in cfg.phases for _ in range(int(epochs))]


def _trainable(model: HybridCapNet, phase: str) -> None:
    for name, block in (("limb", model.limb), ("body", model.body), ("ik", model.ik), ("root", model.root)):
        on = {"limb": name == "limb", "body": name in ("limb", "body"), "ik": name in ("ik", "root"),
              "all": True, "root": name == "root"}[phase]
        for p in block.parameters():
            p.requires_grad_(on)


@torch.no_grad()
def evaluate(model: HybridCapNet, data_dir, cfg: TrainConfig) -> dict:
    """Root-aligned MPJPE (mm) of the refined joints, and of the tracked joints, on view 0."""
    model.eval()
    errs, errs_track = [], []
    for k, seq in enumerate(iter_sequences(data_dir)):
        if k >= cfg.val_sequences:
            break
        b = collate([view_arrays(seq, 0, model.cfg.num_imus, level=cfg.level_view)])
        out, _ = model(b["x"], b["rest"])
        errs.append(float((out["refined"] - b["joints"]).norm(dim=-1).mean()) * 1000)
        errs_track.append(float((out["joints"] - b["joints"]).norm(dim=-1).mean()) * 1000)
    model.train()
    return {"val_mpjpe_mm": float(np.mean(errs)) if errs else float("nan"),
            "val_tracker_mpjpe_mm": float(np.mean(errs_track)) if errs_track else float("nan")}


def train(cfg: TrainConfig, resume: bool = False) -> dict:
    rank, world = int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))
    if world > 1:
        torch.distributed.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    torch.manual_seed(cfg.seed + rank)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    net_cfg = NetConfig(**cfg.net)
    model = HybridCapNet(net_cfg)
    ddp = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=True) if world > 1 else model
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    template = load_template()
    sites = template.imu_sites(SITE_NAMES)
    markers = template.marker_set("blazepose33")
    schedule = _schedule(cfg)
    start_epoch = 0
    ckpt_path = out / "checkpoint.pt"
    if resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        start_epoch = ckpt["epoch"] + 1
    elif cfg.init_from:
        init = torch.load(cfg.init_from, weights_only=False)
        # (a checkpoint older than a NetConfig field has that field's default)
        if init.get("net") and NetConfig(**init["net"]).to_dict() != net_cfg.to_dict():
            raise ValueError(f"{cfg.init_from}: a network {init['net']}, the config asks for {net_cfg.to_dict()}")
        model.load_state_dict(init["model"])
    if rank == 0:
        (out / "config.json").write_text(json.dumps({**cfg.__dict__, "net": net_cfg.to_dict()}, indent=2))
    steps_total = sequence_count(cfg.train_data) // (cfg.batch_size * world) + 1
    metrics = {}
    for epoch in range(start_epoch, len(schedule)):
        phase = schedule[epoch]
        if phase == "root" and (epoch == 0 or schedule[epoch - 1] != "root"):
            # The root tracker starts afresh: under the acceleration term of the joint phases
            # its output gates tend to close (a still root has no jitter) and never reopen.
            for layer in model.root.modules():
                if isinstance(layer, (torch.nn.LSTM, torch.nn.Linear)):
                    layer.reset_parameters()
            opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        _trainable(model, phase)
        for group in opt.param_groups:
            group["lr"] = cfg.lr * cfg.lr_decay ** epoch
        rng = np.random.default_rng([cfg.seed, epoch])
        sums, n, t0 = {}, 0, time.time()
        limit = cfg.max_steps_per_epoch or steps_total
        bar = tqdm(total=min(limit, steps_total), desc=f"epoch {epoch + 1}/{len(schedule)} {phase}",
                   disable=rank != 0, leave=False)
        for batch in batches(cfg.train_data, cfg.batch_size, cfg.seq_len, net_cfg.num_imus, rng, rank, world,
                             cfg.level_view):
            out_, _ = ddp(batch["x"], batch["rest"])
            loss, logs = phase_loss(phase, out_, batch, sites, markers, cfg.fps)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            for k, v in logs.items():
                sums[k] = sums.get(k, 0.0) + v
            n += 1
            bar.update(1)
            bar.set_postfix(loss=f"{logs['total']:.4f}")
            if n >= limit:
                break
        bar.close()
        if rank == 0:
            metrics = {"epoch": epoch + 1, "phase": phase, "seconds": round(time.time() - t0, 1),
                       **{k: v / max(n, 1) for k, v in sums.items()}, **evaluate(model, cfg.val_data, cfg)}
            with open(out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(metrics) + "\n")
            torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch,
                        "net": net_cfg.to_dict()}, ckpt_path)
            print(f"epoch {epoch + 1} {phase}: loss {metrics['total']:.4f}, val MPJPE {metrics['val_mpjpe_mm']:.1f} mm "
                  f"({metrics['seconds']:.0f} s)", flush=True)
    if world > 1:
        torch.distributed.destroy_process_group()
    return metrics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, required=True)
    ap.add_argument("--out", help="override the config's output folder")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--threads", type=int, help="torch threads per process (default: the CPU count over the "
                                                 "processes; 1 trains far faster on a CPU other work shares)")
    args = ap.parse_args(argv)
    cfg = TrainConfig.load(args.config)
    if args.out:
        cfg.out = args.out
    torch.set_num_threads(args.threads or max(1, (os.cpu_count() or 1) // int(os.environ.get("WORLD_SIZE", 1))))
    train(cfg, args.resume)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
