"""2D keypoint tracks: pixels and confidences per frame, saved as .npz.

A frame where no person was found has confidence 0 for every keypoint and
`detected` False; its pixels are 0 and must not be used.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .camera import Intrinsics, canonicalize
from .errors import InputError
from .markers import MARKER_SETS

FORMAT_VERSION = 1


@dataclass
class Keypoints:
    marker_set: str            # 'blazepose33', 'body25' or 'coco18'
    pixels: np.ndarray         # (F, M, 2) float, image pixels (top-left corner = 0, 0)
    confidence: np.ndarray     # (F, M) in [0, 1]
    width: int
    height: int
    fps: float
    source: str = ""           # detector or importer that made them

    def __post_init__(self):
        self.pixels = np.asarray(self.pixels, dtype=np.float64)
        self.confidence = np.asarray(self.confidence, dtype=np.float64)
        if self.marker_set not in MARKER_SETS:
            raise ValueError(f"unknown marker set {self.marker_set!r}")
        m = len(MARKER_SETS[self.marker_set])
        if self.pixels.shape[1:] != (m, 2) or self.confidence.shape != self.pixels.shape[:2]:
            raise ValueError(f"keypoints of {self.marker_set} need shapes (F, {m}, 2) and (F, {m}); "
                             f"got {self.pixels.shape} and {self.confidence.shape}")

    def __len__(self) -> int:
        return len(self.pixels)

    @property
    def detected(self) -> np.ndarray:
        return self.confidence.max(axis=1) > 0

    @property
    def timestamps(self) -> np.ndarray:
        return np.arange(len(self)) / self.fps

    def canonical(self, intr: Intrinsics) -> np.ndarray:
        """Keypoints on the Z=1 camera plane (the network's input), (F, M, 2)."""
        return canonicalize(self.pixels, intr)

    @property
    def inside(self) -> np.ndarray:
        """(F, M) the points inside the image (inside_image)."""
        return inside_image(self.pixels, self.width, self.height)

    def save(self, path: str | Path, **meta: str) -> Path:
        """Write the file atomically (core.atomic) under exactly the name given; returns it."""
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:          # a file object: numpy adds no ".npz" of its own
                np.savez_compressed(f, format_version=FORMAT_VERSION, marker_set=self.marker_set,
                                    pixels=self.pixels.astype(np.float32),
                                    confidence=self.confidence.astype(np.float32), width=self.width,
                                    height=self.height, fps=self.fps, source=self.source,
                                    **{f"meta_{k}": v for k, v in meta.items()})
        return atomic_write(path, write)


def inside_image(pixels: np.ndarray, width: int, height: int) -> np.ndarray:
    """(..., 2) pixels -> (...) whether each lies inside a width x height image. A detector's
    point outside it is a guess at a limb it does not see; the training keypoints
    (training.keypoint_noise) give such points confidence 0, and so do the capture's stages."""
    x, y = pixels[..., 0], pixels[..., 1]
    return np.isfinite(x) & np.isfinite(y) & (x >= 0) & (x < width) & (y >= 0) & (y < height)


def load_keypoints(path: str | Path) -> tuple[Keypoints, dict]:
    """Read a keypoints .npz; returns the track and its metadata strings."""
    try:
        with np.load(path, allow_pickle=False) as d:
            if int(d["format_version"]) != FORMAT_VERSION:
                raise InputError(f"keypoints format version {int(d['format_version'])} is not supported", path=str(path))
            kp = Keypoints(str(d["marker_set"]), d["pixels"], d["confidence"], int(d["width"]), int(d["height"]),
                           float(d["fps"]), str(d["source"]))
            meta = {k[5:]: str(d[k]) for k in d.files if k.startswith("meta_")}
    except InputError:
        raise
    except Exception as exc:   # a damaged zip/npz raises zlib, zipfile, EOF, key and value errors alike
        raise InputError(f"not a HybridCap keypoints file ({type(exc).__name__}: {str(exc)[:80]})",
                         path=str(path)) from None
    return kp, meta


# Landmarks one layout has and another lacks, with the nearest one it has: BlazePose's toe tip
# from OpenPose's big toe, its eye corners from the eye (1-3 cm apart on the template), its
# hand points from the wrist and its mouth from the nose (5-9 cm). The network was trained
# with every BlazePose point seen: on the demo take's motion (projected, 2 px noise) BODY_25
# captures at 99 mm with only the shared points, 73 with the near ones at half confidence
# and 62.5 with them as they are (BlazePose itself: 63.2).
NEAR_LANDMARKS = {f"{side}_{a}": f"{side}_{b}" for side in ("left", "right")
                  for a, b in (("foot_index", "big_toe"), ("eye_inner", "eye"), ("eye_outer", "eye"),
                               ("pinky", "wrist"), ("index", "wrist"), ("thumb", "wrist"))}
NEAR_LANDMARKS |= {"mouth_left": "nose", "mouth_right": "nose"}


def remap_keypoints(kp: Keypoints, marker_set: str) -> tuple[Keypoints, int]:
    """The keypoints in another layout: each target point that is the same body landmark
    in kp's layout (core.markers: OpenPose's "RWrist" and BlazePose's "right_wrist" are both
    the wrist) takes its track, one with a near landmark (NEAR_LANDMARKS) that one's; the
    others are unseen (confidence 0). Returns them and how many points were the same landmark."""
    if marker_set not in MARKER_SETS:
        raise KeyError(f"unknown marker set {marker_set!r}; choose from {', '.join(MARKER_SETS)}")
    source = {landmark: i for i, (_, landmark) in enumerate(MARKER_SETS[kp.marker_set])}
    target = [landmark for _, landmark in MARKER_SETS[marker_set]]
    F = len(kp)
    pixels, confidence = np.zeros((F, len(target), 2)), np.zeros((F, len(target)))
    carried = 0
    for j, landmark in enumerate(target):
        i = source.get(landmark)
        carried += i is not None
        if i is None:
            i = source.get(NEAR_LANDMARKS.get(landmark))
        if i is not None:
            pixels[:, j], confidence[:, j] = kp.pixels[:, i], kp.confidence[:, i]
    return Keypoints(marker_set, pixels, confidence, kp.width, kp.height, kp.fps, kp.source), carried

