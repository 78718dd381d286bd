"""A 2D detector's errors, applied to projected markers.

Per keypoint: pixel noise proportional to the person's size in the image
(temporally correlated, as a video-mode detector's is), larger and less
confident where the body hides the keypoint; occasional bursts of left/right
swaps and of missed frames; keypoints outside the image get confidence 0.
The parameters are fitted to MediaPipe on renders of the template body by
training/calibrate_noise.py and stored in training/noise_model.json; the spread
is measured around the detector marker model's markers (core.markers), so the
detector's systematic offsets are in the markers, not in this noise.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from core.keypoints import inside_image

NOISE_MODEL = Path(__file__).resolve().parent / "noise_model.json"


@dataclass(frozen=True)
class KeypointNoise:
    std_visible: float = 0.010         # pixel noise / person height, visible keypoints
    std_hidden: float = 0.035          # ... hidden by the body
    conf_visible: float = 0.95         # mean confidence of visible keypoints
    conf_hidden: float = 0.55
    conf_spread: float = 0.08
    correlation: float = 0.8           # AR(1) coefficient of the noise from frame to frame
    swap_rate: float = 0.004           # per frame: a left/right swap burst starts
    swap_frames: int = 6
    miss_rate: float = 0.003           # per frame: the detector loses the person
    miss_frames: int = 4

    @classmethod
    def load(cls, path: Path = NOISE_MODEL) -> "KeypointNoise":
        if not Path(path).exists():
            return cls()
        data = json.loads(Path(path).read_text())
        return cls(**{k: v for k, v in data.get("parameters", data).items() if k in cls.__dataclass_fields__})

    def save(self, path: Path, **measured) -> None:
        Path(path).write_text(json.dumps({"parameters": asdict(self), "measured": measured}, indent=2))


def _bursts(rng, frames: int, rate: float, length: int) -> np.ndarray:
    on = np.zeros(frames, bool)
    for start in np.flatnonzero(rng.random(frames) < rate):
        on[start:start + length] = True
    return on


def apply_noise(pixels: np.ndarray, hidden: np.ndarray, width: int, height: int, mirror_perm: np.ndarray,
                rng: np.random.Generator, noise: KeypointNoise = KeypointNoise()) -> tuple[np.ndarray, np.ndarray]:
    """True pixels (F, M, 2) and hidden mask (F, M) -> detected pixels and confidence."""
    F, M, _ = pixels.shape
    finite = np.isfinite(pixels).all(-1)
    px = np.where(finite[..., None], pixels, 0.0)
    vis = finite & ~hidden
    ys = np.where(vis, px[..., 1], np.nan)
    size = np.nanmax(ys, axis=1) - np.nanmin(ys, axis=1)            # person height in pixels
    size = np.where(np.isfinite(size) & (size > 10), size, height * 0.5)
    white = rng.normal(size=(F, M, 2))
    corr = np.empty_like(white)
    corr[0] = white[0]
    a = noise.correlation
    for t in range(1, F):
        corr[t] = a * corr[t - 1] + np.sqrt(1 - a * a) * white[t]
    std = np.where(hidden, noise.std_hidden, noise.std_visible)[..., None] * size[:, None, None]
    out = px + corr * std
    conf = np.where(hidden, noise.conf_hidden, noise.conf_visible) + rng.normal(scale=noise.conf_spread, size=(F, M))
    swap = _bursts(rng, F, noise.swap_rate, noise.swap_frames)
    out[swap] = out[swap][:, mirror_perm]
    conf[swap] = conf[swap][:, mirror_perm]
    conf = np.where(finite & inside_image(out, width, height), np.clip(conf, 0.0, 1.0), 0.0)
    miss = _bursts(rng, F, noise.miss_rate, noise.miss_frames)
    conf[miss] = 0.0
    out[conf == 0] = 0.0
    return out, conf
