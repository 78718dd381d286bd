"""Synthetic training data: sharded on disk, streamed back one shard at a time.

A sequence is a window of a retargeted, augmented clip, seen by several
cameras (training/cameras.py) with detector-like 2D keypoints, and carrying 17 virtual IMUs.
Shards are .npz files of up to `per_shard` sequences; index.json lists them.
Generation is deterministic given the seed: every sequence draws from its
own generator seeded by (seed, clip, copy, window).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from core.camera import project
from core.imu_sites import SITE_NAMES
from core.markers import LANDMARK_JOINT, build_marker_set, landmark_joint
from core.motion import Motion
from core.skeleton import key_bone_lengths
from core.template import load_template

from . import augment, motion_edits
from .cameras import capture_cameras
from .imu_synth import ImuNoise, synthesize_imus
from .keypoint_noise import KeypointNoise, apply_noise
from .occlusion import occluded

FORMAT = 1


class ScaledBody:
    """The template's markers and IMU sites on another skeleton (a synthetic performer):
    offsets from their joints scale with the body's height (pelvis to head). The markers
    are built on this skeleton (core.markers.build_marker_set, with the detector marker
    model: keypoints re-attached to a parent joint sit on this body's joint)."""

    def __init__(self, rest_joints: np.ndarray):
        template = load_template()
        self.rest_joints = np.asarray(rest_joints, dtype=np.float64)
        self.key_bone_lengths = key_bone_lengths(self.rest_joints)
        self.scale = float(np.linalg.norm(self.rest_joints[15] - self.rest_joints[0]) /
                           np.linalg.norm(template.rest_joints[15] - template.rest_joints[0]))
        self._template = template

    def marker_set(self, name: str = "blazepose33", detector_model: bool = True):
        t = self._template
        landmarks = {lm: self.rest_joints[landmark_joint(lm)] + self.scale * (p - t.rest_joints[landmark_joint(lm)])
                     for lm, p in t.landmarks.items() if lm in LANDMARK_JOINT}
        return build_marker_set(name, self.rest_joints, landmarks, detector_model)

    def imu_sites(self, names=None):
        sites = self._template.imu_sites(names)
        return type(sites)(sites.names, sites.bones, sites.offsets * self.scale)


@dataclass
class GenerationConfig:
    seq_len: int = 360               # frames (6 s at 60 fps), as the paper trains
    stride: int = 180
    views: int = 6                   # cameras stored per sequence (of 14; capture_cameras)
    copies: int = 2                  # augmented copies of each clip
    marker_set: str = "blazepose33"
    per_shard: int = 32
    seed: int = 0
    fps: float = 60.0
    time_scale: tuple = (0.8, 1.2)
    mirror_prob: float = 0.5
    keypoint_noise: dict = field(default_factory=dict)    # overrides of KeypointNoise
    imu_noise: dict = field(default_factory=dict)
    # Wider motion (training/augment.py, motion_edits.squat), each off at 0. A copy of a clip
    # takes, with these probabilities: the upper body of another clip of the split (its own
    # root path and legs kept), a torso lean (degrees forward, and to the side either way, in
    # a window), squats in a window, a turn (a root yaw ramp of turn_deg either way); and with
    # perturb_deg > 0 every joint moves by smooth offsets of that size inside its limits.
    combine_prob: float = 0.0
    perturb_deg: float = 0.0
    lean_prob: float = 0.0
    lean_forward_deg: tuple = (-15.0, 35.0)
    lean_side_deg: float = 15.0
    squat_prob: float = 0.0
    turn_prob: float = 0.0
    turn_deg: tuple = (60.0, 180.0)


def make_sequence(motion: Motion, cfg: GenerationConfig, rng: np.random.Generator) -> dict:
    """One window of motion -> arrays of a training sequence (float32)."""
    G, J = motion.forward()
    centre = J[:, 0].mean(0) * [1.0, 0.0, 1.0] + [0.0, 1.0, 0.0]
    all_views = capture_cameras(rng, centre)
    pick = rng.choice(len(all_views), size=cfg.views, replace=False)
    views = [all_views[i] for i in pick]
    body = ScaledBody(motion.rest_joints)
    ms = body.marker_set(cfg.marker_set)                     # where the detector sees the keypoints
    landmarks = body.marker_set(cfg.marker_set, detector_model=False)   # what the body hides
    sites = body.imu_sites(SITE_NAMES)
    knoise = KeypointNoise(**{**asdict(KeypointNoise.load()), **cfg.keypoint_noise})
    markers = ms.positions(G, J)
    px, conf, K, R, t = [], [], [], [], []
    for v in views:
        hidden = occluded(G, J, landmarks, motion.rest_joints, v.ext.center)
        true_px, _ = project(v.ext.to_camera(markers), v.intr)
        p, c = apply_noise(true_px, hidden, v.intr.width, v.intr.height, ms.mirror_permutation(), rng, knoise)
        px.append(p)
        conf.append(c)
        K.append(v.intr.K)
        R.append(v.ext.R)
        t.append(v.ext.t)
    ori, acc = synthesize_imus(G, J, sites, motion.fps, rng, ImuNoise(**cfg.imu_noise))
    f32 = np.float32
    return {
        "poses": motion.poses.astype(f32), "trans": motion.trans.astype(f32), "joints": J.astype(f32),
        "rest_joints": motion.rest_joints.astype(f32), "key_bones": key_bone_lengths(motion.rest_joints).astype(f32),
        "imu_ori": ori.astype(f32), "imu_acc": acc.astype(f32),
        "kp_pixels": np.stack(px).astype(f32), "kp_conf": np.stack(conf).astype(f32),
        "cam_K": np.stack(K).astype(f32), "cam_R": np.stack(R).astype(f32), "cam_t": np.stack(t).astype(f32),
        "image_size": np.array([[v.intr.width, v.intr.height] for v in views], np.int32),
    }


def widened(motion: Motion, cfg: GenerationConfig, rng: np.random.Generator, partners=()) -> Motion:
    """The wider-motion augmentations the config turns on (none draws from rng when off, so a
    config without them generates what it did before they existed). `partners`: other clips
    of the split, for the upper body."""
    m = motion
    dur = len(m) / m.fps
    if cfg.combine_prob > 0 and len(partners) and rng.random() < cfg.combine_prob:
        upper = partners[int(rng.integers(len(partners)))]
        start = int(rng.integers(0, max(len(upper) - len(m), 0) + 1))
        m = augment.combine_bodies(upper, m, start)
        dur = len(m) / m.fps
    if cfg.perturb_deg > 0:
        m = augment.perturb_joints(m, rng, cfg.perturb_deg)
    if cfg.squat_prob > 0 and rng.random() < cfg.squat_prob:
        length = min(rng.uniform(2.0, 6.0), dur)
        m = motion_edits.squat(m, start_s=rng.uniform(0.0, dur - length), length_s=length,
                               period_s=rng.uniform(1.2, 2.5), depth_deg=rng.uniform(30.0, 70.0))
    if cfg.lean_prob > 0 and rng.random() < cfg.lean_prob:
        length = rng.uniform(min(1.5, dur), dur)
        m = augment.lean(m, rng.uniform(*cfg.lean_forward_deg), rng.uniform(-1, 1) * cfg.lean_side_deg,
                         start_s=rng.uniform(0.0, dur - length), length_s=length)
    if cfg.turn_prob > 0 and rng.random() < cfg.turn_prob:
        duration = rng.uniform(0.8, 2.5)
        m = augment.turn(m, rng.choice([-1.0, 1.0]) * rng.uniform(*cfg.turn_deg),
                         start_s=rng.uniform(0.0, max(dur - duration, 0.0)), duration_s=duration)
    return m


def augmented(motion: Motion, cfg: GenerationConfig, rng: np.random.Generator, partners=()) -> Motion:
    motion = widened(motion, cfg, rng, partners)
    m = augment.mirror(motion) if rng.random() < cfg.mirror_prob else motion
    m = augment.time_scale(m, rng.uniform(*cfg.time_scale))
    m = augment.rotate_heading(m, rng.uniform(0, 2 * np.pi))
    body = augment.random_body(rng, m.rest_joints)
    h = body[15, 1] / m.rest_joints[15, 1] if m.rest_joints[15, 1] else 1.0
    trans = (m.trans + m.rest_joints[0]) * [1.0, h, 1.0] - body[0]     # taller people stand taller
    return Motion(m.local_rots, trans, m.fps, body, m.frame, dict(m.meta))


def generate(clips: list[tuple[str, Motion]], out_dir, cfg: GenerationConfig, progress=None) -> dict:
    """Write shards of sequences from (name, motion) clips; returns the index."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("shard_*.npz"):
        old.unlink()
    jobs = []
    for c, (name, motion) in enumerate(clips):
        for copy in range(cfg.copies):
            jobs.append((c, name, motion, copy))
    buffer, shards, count = [], [], 0

    def flush():
        nonlocal buffer
        if not buffer:
            return
        path = out / f"shard_{len(shards):05d}.npz"
        np.savez(path, **{k: np.stack([s[k] for s in buffer]) for k in buffer[0]})
        shards.append({"file": path.name, "sequences": len(buffer)})
        buffer = []

    for k, (c, name, motion, copy) in enumerate(jobs):
        rng = np.random.default_rng([cfg.seed, c, copy])
        partners = [other for i, (_, other) in enumerate(clips) if i != c] if cfg.combine_prob > 0 else ()
        m = augmented(motion, cfg, rng, partners)
        starts = range(0, max(len(m) - cfg.seq_len, 0) + 1, cfg.stride) if len(m) >= cfg.seq_len else []
        for w, start in enumerate(starts):
            seq_rng = np.random.default_rng([cfg.seed, c, copy, w])
            buffer.append(make_sequence(m.slice(start, start + cfg.seq_len), cfg, seq_rng))
            count += 1
            if len(buffer) == cfg.per_shard:
                flush()
        if progress is not None:
            progress(k + 1, len(jobs))
    flush()
    index = {"format": FORMAT, "config": asdict(cfg), "sequences": count, "shards": shards,
             "clips": [name for name, _ in clips]}
    (out / "index.json").write_text(json.dumps(index, indent=2))
    return index


def read_index(data_dir) -> dict:
    return json.loads((Path(data_dir) / "index.json").read_text())


def data_folders(data) -> list[Path]:
    """A dataset folder, or a list of them (e.g. two generations with different seeds)."""
    return [Path(d) for d in ([data] if isinstance(data, (str, Path)) else data)]


def sequence_count(data) -> int:
    return sum(read_index(d)["sequences"] for d in data_folders(data))


def iter_sequences(data, shuffle_rng: np.random.Generator | None = None) -> Iterator[dict]:
    """Sequences one at a time from a dataset folder or a list of them (their shards shuffled
    together); only one shard is in memory at once."""
    shards = [folder / shard["file"] for folder in data_folders(data) for shard in read_index(folder)["shards"]]
    order = list(range(len(shards)))
    if shuffle_rng is not None:
        shuffle_rng.shuffle(order)
    for i in order:
        with np.load(shards[i]) as shard:
            arrays = {k: shard[k] for k in shard.files}
        seqs = list(range(len(next(iter(arrays.values())))))
        if shuffle_rng is not None:
            shuffle_rng.shuffle(seqs)
        for s in seqs:
            yield {k: v[s] for k, v in arrays.items()}
