"""Fit the keypoint noise model (training.keypoint_noise) to MediaPipe on renders.

    python -m training.calibrate_noise [--clips 4] [--views 2] [--frames 24] [--out training/noise_model.json]

Renders validation clips played by the dressed template body from random
chest-height cameras, runs the detector over each short sequence (video
mode), and compares with the projected markers, split by the occlusion model
into visible and hidden keypoints. Prints and stores what it measured.
"""
from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.camera import project

from .cameras import evaluation_camera
from .keypoint_noise import NOISE_MODEL, KeypointNoise
from .occlusion import occluded


MIN_MISS_FRACTION = 0.01


def measure(clips, views: int, frames: int, seed: int = 0, progress=None) -> dict:
    from core.detector import PoseDetector
    from core.template import load_template
    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy
    render = addon_module("render")
    rng = np.random.default_rng(seed)
    template = load_template()
    ms = template.marker_set("blazepose33")
    perm = ms.mirror_permutation()
    rows = {"err_vis": [], "err_hid": [], "conf_vis": [], "conf_hid": [], "swapped": [], "missed": [], "lag1": []}
    done = 0
    for motion in clips:
        G, J = motion.forward()
        for _ in range(views):
            start = int(rng.integers(0, max(1, len(motion) - frames * 2)))
            idx = np.arange(start, start + frames * 2, 2)[:frames]             # 30 fps from 60
            view = evaluation_camera(rng, J[idx, 0].mean(0) * [1, 0, 1] + [0, 1.0, 0])
            bpy.ops.wm.read_homefile(use_empty=True)
            rig, _, _ = render.build_scene(bpy.context, template, view.intr, view.ext)
            truth, _ = project(view.ext.to_camera(ms.positions(G[idx], J[idx])), view.intr)
            hidden = occluded(G[idx], J[idx], ms, motion.rest_joints, view.ext.center)
            with tempfile.TemporaryDirectory() as tmp, PoseDetector(video_mode=True) as det:
                detected = [det.process(rgb) for rgb in
                            render.render_sequence(bpy.context.scene, rig, motion.local_rots[idx], motion.trans[idx], tmp)]
            px = np.stack([d[0] for d in detected])
            conf = np.stack([d[1] for d in detected])
            height = np.ptp(truth[..., 1], axis=1)[:, None]
            found = conf.max(1) > 0
            rows["missed"] += list(~found)
            err = np.linalg.norm(px - truth, axis=-1) / height
            err_swapped = np.linalg.norm(px[:, perm] - truth, axis=-1) / height
            limbs = [ms.index(n) for n in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
            rows["swapped"] += list(found & (err_swapped[:, limbs].mean(1) < 0.5 * err[:, limbs].mean(1)))
            ok = found[:, None] & np.isfinite(truth).all(-1)
            rows["err_vis"] += list((px - truth)[ok & ~hidden].ravel() / np.repeat(height, ms.joints.size, 1)[ok & ~hidden].repeat(2))
            rows["err_hid"] += list((px - truth)[ok & hidden].ravel() / np.repeat(height, ms.joints.size, 1)[ok & hidden].repeat(2))
            rows["conf_vis"] += list(conf[ok & ~hidden])
            rows["conf_hid"] += list(conf[ok & hidden])
            e = (px - truth)[:, :, 0] / height
            rows["lag1"].append(np.nanmean([np.corrcoef(e[:-1, m], e[1:, m])[0, 1] for m in range(e.shape[1])
                                            if np.std(e[:, m]) > 0]))
            done += 1
            if progress:
                progress(done, len(clips) * views)
    robust = lambda x: float(np.median(np.abs(x)) / 0.6745) if len(x) else float("nan")  # noqa: E731
    return {
        "frames": int(len(rows["missed"])),
        "std_visible": robust(np.array(rows["err_vis"])), "std_hidden": robust(np.array(rows["err_hid"])),
        "conf_visible": float(np.mean(rows["conf_vis"])), "conf_hidden": float(np.mean(rows["conf_hid"]) if rows["conf_hid"] else np.nan),
        "hidden_fraction": float(len(rows["conf_hid"]) / max(len(rows["conf_hid"]) + len(rows["conf_vis"]), 1)),
        "swap_fraction": float(np.mean(rows["swapped"])), "miss_fraction": float(np.mean(rows["missed"])),
        "correlation": float(np.nanmean(rows["lag1"])),
    }


def fitted(measured: dict, base: KeypointNoise = KeypointNoise()) -> KeypointNoise:
    """Noise parameters from measurements (bursts: rate = fraction / burst length)."""
    def keep(value, default):
        return default if not np.isfinite(value) else value
    return replace(base,
                   std_visible=keep(measured["std_visible"], base.std_visible),
                   std_hidden=keep(measured["std_hidden"], base.std_hidden),
                   conf_visible=keep(measured["conf_visible"], base.conf_visible),
                   conf_hidden=keep(measured["conf_hidden"], base.conf_hidden),
                   correlation=float(np.clip(keep(measured["correlation"], base.correlation), 0.0, 0.95)),
                   swap_rate=measured["swap_fraction"] / base.swap_frames,
                   # Clean renders rarely lose the body; real video does (motion blur, clutter),
                   # so keep some misses for the network to ride through.
                   miss_rate=max(measured["miss_fraction"], MIN_MISS_FRACTION) / base.miss_frames)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=4)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=NOISE_MODEL)
    args = ap.parse_args(argv)
    from tqdm import tqdm

    from .sources import catalogue, load_clip
    clips = [load_clip(c) for c in catalogue() if c.split == "val"][: args.clips]
    with tqdm(total=args.clips * args.views, desc="render+detect", unit="view") as bar:
        m = measure(clips, args.views, args.frames, args.seed, lambda d, t: bar.update(d - bar.n))
    model = fitted(m)
    model.save(args.out, **m)
    for k, v in m.items():
        print(f"{k:16s} {v:.4f}" if isinstance(v, float) else f"{k:16s} {v}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
