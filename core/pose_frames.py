"""Find the calibration A-pose and T-pose frames in 2D keypoints, for takes
whose take.json does not give them (or gives frames outside the video).

Per frame, from confident shoulders, elbows, wrists and hips: each arm's angle
from the torso's downward direction in the image (T-pose 90 degrees, A-pose
90 - core.poses.APOSE_ARM_DROP_DEG), whether the elbows are straight, and how
still the arms are. The frame whose arms best match each pose while still
wins (the middle of the longest such hold); none within `tolerance_deg` -> None. Assumes the performer faces the
camera, as calibration does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .keypoints import Keypoints
from .markers import MARKER_SETS
from .poses import APOSE_ARM_DROP_DEG

ARM_POINTS = {"blazepose33": ("shoulder", "elbow", "wrist", "hip"), "body25": ("Shoulder", "Elbow", "Wrist", "Hip"),
              "coco18": ("Shoulder", "Elbow", "Wrist", "Hip")}
SIDES = {"blazepose33": ("left_", "right_"), "body25": ("L", "R"), "coco18": ("L", "R")}


@dataclass
class PoseFrames:
    apose: int | None
    tpose: int | None
    arm_angle_deg: np.ndarray      # (F, 2) left/right arm angle from the torso's down direction (NaN unseen)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1) + 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def find_pose_frames(kp: Keypoints, min_confidence: float = 0.5, tolerance_deg: float = 15.0,
                     still_fraction: float = 0.02) -> PoseFrames:
    names = [k for k, _ in MARKER_SETS[kp.marker_set]]
    sh, el, wr, hip = ARM_POINTS[kp.marker_set]
    arms, hips = [], []
    for side in SIDES[kp.marker_set]:
        idx = [names.index(side + p) for p in (sh, el, wr)]
        arms.append(idx)
        hips.append(names.index(side + hip))
    px, conf = kp.pixels, kp.confidence
    seen = (conf[:, [i for a in arms for i in a] + hips] >= min_confidence).all(1)
    shoulders = px[:, [a[0] for a in arms]].mean(1)
    down = px[:, hips].mean(1) - shoulders                         # torso, shoulders -> hips
    torso = np.linalg.norm(down, axis=-1)
    angle = np.stack([_angle(px[:, a[2]] - px[:, a[0]], down) for a in arms], 1)      # (F, 2)
    straight = np.stack([_angle(px[:, a[0]] - px[:, a[1]], px[:, a[2]] - px[:, a[1]]) for a in arms], 1) > 150
    # Stillness (the IMUs must be at rest too): the largest movement of the arm and hip
    # points over +-3 frames, relative to the torso's length.
    pts = px[:, [i for a in arms for i in a] + hips]
    speed = np.full(len(kp), np.inf)
    if len(kp) > 6:
        speed[3:-3] = np.linalg.norm(pts[6:] - pts[:-6], axis=-1).max(1) / np.maximum(torso[3:-3], 1e-6)
    ok = seen & straight.all(1) & (speed < still_fraction * 6)
    angle = np.where(seen[:, None], angle, np.nan)

    def best(target: float) -> int | None:
        """The middle of the longest run of still frames in the pose (the hold)."""
        match = ok & (np.nan_to_num(np.abs(angle - target), nan=np.inf).max(1) <= tolerance_deg)
        if not match.any():
            return None
        edges = np.diff(np.concatenate([[0], match.astype(int), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        k = int(np.argmax(ends - starts))
        return int((starts[k] + ends[k] - 1) // 2)

    return PoseFrames(best(90.0 - APOSE_ARM_DROP_DEG), best(90.0), angle)
