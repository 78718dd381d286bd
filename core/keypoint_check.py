# SPDX-License-Identifier: GPL-3.0-or-later
"""Keypoints the IMUs contradict: a detector's gross failures, set aside before the capture.

Now and then MediaPipe misplaces a limb, or the whole person, with high confidence (a camera
looking down on the dancer, a body partly out of a near, wide picture, an arm behind the back).
On the rendered set such frames cost up to 20 mm of MPJPE (docs/evaluation_varied.md, "what
the detector costs"). The calibrated IMUs say which way each forearm and shin points: where a
limb's far keypoint lies well off the image line that direction draws from its near keypoint
(core.limb_planes.image_line_residual, which does not depend on the limb's depth), the
keypoints are not that limb. Per frame:

- a limb off by more than THRESHOLD torso lengths (the take's median torso in the image,
  shoulders' centre to hips' centre): its keypoints (its two ends, and the hand's or the
  foot's below them) are set aside;
- two limbs or more off: the whole frame's keypoints are (the detector has lost the person,
  and its torso is not to be trusted either), unless every limb fits with left and right
  exchanged: then the detector took the person's left for their right (common when they
  turn), and the frame is read exchanged.

Set aside means confidence 0 for the network, the root track and the refiner, which carry
the frame on the IMUs and the motion around it, as through an occlusion. Each frame is judged
on its own and the IMU directions of WINDOW frames either side, so a live stream would need
that much look-ahead (core.capture runs the check over the take before either mode). Where
more than MAX_OFF of the limbs seen are off, the calibration is more likely wrong than the
detector: nothing is set aside, and the note says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .limb_planes import image_line_residual
from .skeleton import ANCESTORS

THRESHOLD = 0.12      # torso lengths (5 cm on the template's 0.44 m torso; MediaPipe's good frames on
                      # the rendered set: 0.037 at the 90th percentile, 0.098 at the 99th)
MIN_CONFIDENCE = 0.5  # a limb is judged where both its keypoints are at least this sure
WINDOW = 2            # frames: a limb is off only if no IMU direction within +-WINDOW frames fits it (a
                      # detector lagging a fast swing, or a sync error of a frame, is not a failure)
MAX_OFF = 0.5         # more limbs than this fraction off: suspect the calibration, set nothing aside
TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")


@dataclass
class KeypointCheck:
    set_aside: np.ndarray        # (F, M) keypoints not to use
    swapped: np.ndarray          # (F,) frames to read with left and right exchanged
    note: str | None = None

    @classmethod
    def nothing(cls, frames: int, keypoints: int, note: str | None = None) -> "KeypointCheck":
        return cls(np.zeros((frames, keypoints), bool), np.zeros(frames, bool), note)

    @property
    def used(self) -> bool:
        return bool(self.set_aside.any() or self.swapped.any())


def _frame_ranges(frames: np.ndarray, most: int = 6) -> str:
    """'3-7, 12, 40-41' for sorted frame indices (the first `most` runs, then a count)."""
    runs, start = [], None
    for i, f in enumerate(frames):
        if start is None:
            start = f
        if i + 1 == len(frames) or frames[i + 1] != f + 1:
            runs.append(f"{start}" if start == f else f"{start}-{f}")
            start = None
    more = f" and {len(runs) - most} more runs" if len(runs) > most else ""
    return ", ".join(runs[:most]) + more


def limb_keypoints(marker_set, segment: tuple[int, int], child_joint: int) -> np.ndarray:
    """The keypoints of one sensor's limb: its two ends and every keypoint that moves with the
    limb's far joint or a joint below it (the hand's, the foot's)."""
    below = ANCESTORS[:, child_joint]            # the far joint and every joint under it
    return np.array(sorted(set(segment) | set(np.flatnonzero(below[marker_set.joints]))))


def torso_length(canonical: np.ndarray, confidence: np.ndarray, torso: list[int]) -> float | None:
    """The median image length (Z=1 units) of the torso, shoulders' centre to hips' centre, over
    the frames that see all four; None where none does."""
    seen = (confidence[:, torso] >= MIN_CONFIDENCE).all(1)
    if not seen.any():
        return None
    p = canonical[seen][:, torso]
    return float(np.median(np.linalg.norm(p[:, :2].mean(1) - p[:, 2:].mean(1), axis=1)))


def _limbs_off(canonical, confidence, limb_directions, observed, segments, limit: float):
    """(F, N) limbs whose far keypoint lies more than `limit` (Z=1 units) off the line every IMU
    direction within +-WINDOW frames draws from its near one, and (F, N) the limbs judged."""
    F = len(confidence)
    off = np.zeros((F, len(segments)), bool)
    judged = np.zeros_like(off)
    for n, seg in enumerate(segments):
        if seg is None:
            continue
        a, b = seg
        judged[:, n] = (confidence[:, a] >= MIN_CONFIDENCE) & (confidence[:, b] >= MIN_CONFIDENCE) & observed[:, n]
        t = np.flatnonzero(judged[:, n])
        residual = np.full(len(t), np.inf)
        for shift in range(-WINDOW, WINDOW + 1):       # the IMU's direction a few frames either side
            u = np.clip(t + shift, 0, F - 1)
            r = np.abs(image_line_residual(limb_directions[u, n], canonical[t, a], canonical[t, b]))
            residual = np.minimum(residual, np.where(observed[u, n], r, np.inf))
        off[t, n] = residual > limit
    return off, judged


def check_keypoints(canonical: np.ndarray, confidence: np.ndarray, limb_directions: np.ndarray,
                    observed: np.ndarray, segments: list, limb_kps: list, torso: list[int],
                    mirror: np.ndarray | None = None) -> KeypointCheck:
    """canonical (F, M, 2) keypoints on the Z=1 plane and their confidences (F, M); per sensor
    (N), its limb's direction in the same camera frame (F, N, 3) from the calibrated IMU, where
    the IMU observed it (F, N), the limb's two keypoints (segments: (near, far) or None where
    the layout has none) and its keypoints to set aside (limb_kps); torso: the indices of
    TORSO's keypoints (fewer, in a layout without them: nothing is checked). mirror (M,):
    each keypoint's left/right counterpart; given, a frame with two limbs or more off whose
    keypoints all fit with left and right exchanged (the detector took the person's left for
    their right) is marked swapped rather than set aside."""
    F, M = confidence.shape
    scale = torso_length(canonical, confidence, torso) if len(torso) == len(TORSO) else None
    if scale is None or scale <= 0:
        return KeypointCheck.nothing(F, M)
    off, judged = _limbs_off(canonical, confidence, limb_directions, observed, segments, THRESHOLD * scale)
    if judged.sum() and off.sum() > MAX_OFF * judged.sum():
        return KeypointCheck.nothing(F, M, f"the IMUs contradict {off.sum()} of {judged.sum()} limbs' keypoints: "
                                     "the calibration is suspect, so no keypoints were set aside")
    swapped = np.zeros(F, bool)
    if mirror is not None:
        off_m, judged_m = _limbs_off(canonical[:, mirror], confidence[:, mirror], limb_directions, observed,
                                     segments, THRESHOLD * scale)
        swapped = (off.sum(1) >= 2) & (judged_m.sum(1) >= 2) & ~off_m.any(1)
        off[swapped] = False
    whole = off.sum(1) >= 2
    mask = np.zeros((F, M), bool)
    mask[whole] = True
    for n, kps in enumerate(limb_kps):
        if kps is not None:
            mask[np.ix_(off[:, n] & ~whole, kps)] = True
    notes = []
    if mask.any():
        single = off.any(1) & ~whole
        notes.append(f"keypoints the IMUs contradict set aside (more than {THRESHOLD:g} torso lengths off the "
                     f"line the limb's IMU draws): one limb in {single.sum()} frames"
                     + (f" ({_frame_ranges(np.flatnonzero(single))})" if single.any() else "")
                     + f", the whole person in {whole.sum()}"
                     + (f" ({_frame_ranges(np.flatnonzero(whole))})" if whole.any() else ""))
    if swapped.any():
        notes.append(f"left and right keypoints exchanged in {swapped.sum()} frames where the IMUs show the "
                     f"detector took one for the other ({_frame_ranges(np.flatnonzero(swapped))})")
    return KeypointCheck(mask, swapped, "; ".join(notes) or None)
