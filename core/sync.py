"""Time offset between video and IMUs from a jump or clap at the start of a take.

The IMUs' mean vertical free acceleration (along the inertial frame's up
axis) and the torso keypoints' vertical acceleration in the image (in body
heights per s^2, sign flipped since image y points down) both swing hard at
take-off and landing. Their normalised cross-correlation over candidate
offsets peaks at the true offset. Signed signals give a sharper, unique peak
than magnitudes, whose double bumps fit at several lags. This assumes an
upright performer and a roughly level camera, as calibration does.
Convention everywhere: IMU time = video time + offset.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .acceleration import second_difference
from .errors import HybridCapError, InputError
from .imu_log import SensorStream
from .keypoints import Keypoints

# BlazePose-33 / BODY_25 torso keypoints used for the body's vertical motion.
TORSO = {"blazepose33": ("left_shoulder", "right_shoulder", "left_hip", "right_hip"),
         "body25": ("LShoulder", "RShoulder", "LHip", "RHip"),
         "coco18": ("LShoulder", "RShoulder", "LHip", "RHip")}
MIN_CONFIDENCE = 0.5
MIN_CORRELATION = 0.25     # below this the "peak" is noise (real jumps correlate at 0.5 to 0.95)


@dataclass(frozen=True)
class SyncEstimate:
    offset_s: float
    correlation: float      # peak normalised cross-correlation, -1..1
    margin: float           # peak minus the best correlation outside +-0.25 s of it

    @property
    def confidence(self) -> float:
        """0..1: high when the peak is both strong and unique."""
        return float(np.clip(self.correlation, 0, 1) * np.clip(self.margin / 0.2, 0, 1))


def _torso_indices(kp: Keypoints) -> list[int]:
    """The indices of TORSO's keypoints (shoulders, then hips) in the keypoints' layout."""
    from .markers import MARKER_SETS
    names = [k for k, _ in MARKER_SETS[kp.marker_set]]
    return [names.index(n) for n in TORSO[kp.marker_set]]


def torso_centre(kp: Keypoints) -> np.ndarray:
    """(F, 2) image pixels of the torso's centre (the mean of TORSO's keypoints); NaN on frames
    where any of them is below MIN_CONFIDENCE."""
    idx = _torso_indices(kp)
    seen = (kp.confidence[:, idx] >= MIN_CONFIDENCE).all(1)
    return np.where(seen[:, None], kp.pixels[:, idx].mean(1), np.nan)


def keypoint_vertical_acceleration(kp: Keypoints) -> np.ndarray:
    """Upward acceleration of the torso centre in body heights per s^2, (F,); NaN where unseen."""
    idx = _torso_indices(kp)
    y = torso_centre(kp)[:, 1]
    if len(y) < 3 or not np.isfinite(y).any():
        return np.full(len(kp), np.nan)
    size = np.abs(kp.pixels[:, idx[2:], 1].mean(1) - kp.pixels[:, idx[:2], 1].mean(1))   # shoulders to hips
    scale = np.nanmedian(np.where(np.isfinite(y), size, np.nan)) * 3.0                  # ~ body height
    acc = -second_difference(y, kp.fps) / scale             # image y points down
    return np.concatenate([[np.nan], acc, [np.nan]])


def opening_burst(video_acc: np.ndarray, fps: float, burst_within_s: float = 3.0) -> int:
    """The frame at the peak of the first strong burst of the torso's vertical acceleration
    (keypoint_vertical_acceleration): the calibration routine's jump (or clap). "Strong" is
    relative to the first `burst_within_s` seconds only: a dance later on can swing far harder
    than the jump (and keypoint glitches add spikes of their own)."""
    energy = np.convolve(np.nan_to_num(video_acc) ** 2, np.ones(int(fps // 3) | 1), mode="same")
    opening = energy[: max(3, int(round(burst_within_s * fps)))]
    strong = energy > 0.3 * opening.max()
    first = int(np.argmax(strong))
    end = first + (int(np.argmin(strong[first:])) if not strong[first:].all() else len(strong) - first)
    return first + int(np.argmax(energy[first:end]))


def imu_vertical_acceleration(streams: list[SensorStream], times: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Mean over sensors of the upward free acceleration at `times` (linear interpolation).
    Only the part of each log around `times` is touched, so a long log costs nothing extra."""
    total = np.zeros(len(times))
    for s in streams:
        v = s.valid
        if v.sum() < 2:
            raise InputError(f"IMU sensor {s.name!r} has no valid samples (every value is missing), so the "
                             "IMU offset cannot be estimated: give sync.offset_s in take.json or --offset")
        tv = s.times[v]
        lo = max(int(np.searchsorted(tv, times[0])) - 1, 0)
        hi = min(int(np.searchsorted(tv, times[-1])) + 1, len(tv) - 1)
        rows = np.flatnonzero(v)[lo:hi + 1]
        total += np.interp(times, s.times[rows], s.acc[rows] @ up, left=np.nan, right=np.nan)
    return total / max(len(streams), 1)


def _corr_all(video: np.ndarray, imu: np.ndarray, min_overlap: int) -> np.ndarray:
    """Normalised cross-correlation of `video` (F,) with each row of `imu` (L, F) over the
    samples finite in both; -1 where fewer than `min_overlap` overlap (a short overlap at
    the log's edge proves nothing)."""
    ok = np.isfinite(imu) & np.isfinite(video)[None]
    count = ok.sum(1)
    a = np.where(ok, video[None], 0.0)
    b = np.where(ok, imu, 0.0)
    n = np.maximum(count, 1)
    a = np.where(ok, a - (a.sum(1) / n)[:, None], 0.0)
    b = np.where(ok, b - (b.sum(1) / n)[:, None], 0.0)
    den = np.sqrt((a * a).sum(1) * (b * b).sum(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = (a * b).sum(1) / den
    return np.where((count >= min_overlap) & (den > 0), corr, -1.0)


def estimate_offset(kp: Keypoints, streams: list[SensorStream], up=(0.0, 0.0, 1.0), window_s: float = 10.0,
                    max_offset_s: float = 5.0, oversample: int = 4, event_s: float = 3.0,
                    burst_within_s: float = 3.0) -> SyncEstimate:
    """Search offsets in [-max_offset_s, max_offset_s] at 1/(fps * oversample) steps, comparing
    `event_s` seconds around the first strong burst of the video (the jump, which the
    calibration routine puts in its first `burst_within_s` seconds).

    The IMU signal is resampled once, on a grid of that step spanning every candidate
    offset, and blurred once; each offset then reads it at whole-step shifts, so the
    search costs one pass over the needed seconds of the log, not one per offset."""
    video = keypoint_vertical_acceleration(kp)
    search = video[: int(round(window_s * kp.fps))]
    if np.isfinite(search).sum() < 10:
        raise HybridCapError("too few frames with the torso in view to estimate the IMU offset")
    # Compare around the first strong burst (the jump or clap at the start): elsewhere the
    # limbs' sensors move without the torso (arms rising to the T-pose, dancing) and blur the peak.
    centre = opening_burst(search, kp.fps, burst_within_s)
    half = int(round(event_s * kp.fps / 2))
    frames = np.arange(max(0, centre - half), min(len(kp), centre + half + 1))
    video = video[frames]
    up_axis = np.asarray(up, dtype=np.float64)
    step = 1.0 / (kp.fps * oversample)
    n_lags = int(np.floor(2 * max_offset_s / step + 0.5)) + 1
    lags = -max_offset_s + np.arange(n_lags) * step
    # Grid sample j is at time frames[0] / fps - max_offset_s + (j - oversample) * step; the
    # video frame k under lag i reads sample i + k * oversample + oversample (the margin of
    # one frame either side is for the blur below).
    span = (len(frames) - 1) * oversample + n_lags + 2 * oversample
    grid = frames[0] / kp.fps - max_offset_s + (np.arange(span) - oversample) * step
    signal = imu_vertical_acceleration(streams, grid, up_axis)
    # The video's second difference spans three frames: blur the IMU signal the same way.
    blurred = np.full(span, np.nan)
    blurred[oversample:-oversample] = (0.25 * signal[:-2 * oversample] + 0.5 * signal[oversample:-oversample]
                                       + 0.25 * signal[2 * oversample:])
    index = np.arange(n_lags)[:, None] + (np.arange(len(frames)) * oversample + oversample)[None]
    min_overlap = max(10, int(0.6 * np.isfinite(video).sum()))
    corr = _corr_all(video, blurred[index], min_overlap)
    if (corr <= -1.0).all():
        raise InputError(f"the IMU log does not overlap the video's opening jump at any offset within "
                         f"+-{max_offset_s:g} s: give the offset as sync.offset_s in take.json or --offset SECONDS")
    best = int(np.argmax(corr))
    if best == 0 or best == n_lags - 1:
        raise InputError(f"the best match of the video's jump and the IMUs lies at the edge of the search "
                         f"window ({lags[best]:+.2f} s of +-{max_offset_s:g} s): the true offset is probably "
                         "outside it; give it as sync.offset_s in take.json or --offset SECONDS")
    if corr[best] < MIN_CORRELATION:
        raise InputError(f"no clear match of the video's jump in the IMU log at any offset within "
                         f"+-{max_offset_s:g} s (best correlation {corr[best]:.2f}, at {lags[best]:+.2f} s): the "
                         "offset may lie outside that window, or the take lacks the opening jump; give the "
                         "offset as sync.offset_s in take.json or --offset SECONDS")
    far = np.abs(lags - lags[best]) > 0.25
    margin = float(corr[best] - corr[far].max()) if far.any() else 0.0
    offset = lags[best]
    c0, c1, c2 = corr[best - 1], corr[best], corr[best + 1]      # parabolic refinement of the peak
    den = c0 - 2 * c1 + c2
    if den < 0:
        offset += 0.5 * step * (c0 - c2) / den
    return SyncEstimate(float(offset), float(corr[best]), margin)
