"""The camera's pitch and roll from the room's straight lines (vanishing points).

A room seen by a still camera is full of straight lines: the edges of walls, doors,
tiles and floorboards. Lines that are parallel in the world meet in the image at one
vanishing point, the image of their direction. The vertical ones meet at the image
of the world's up; every horizontal family (the floorboards running away from the
camera, the rows of a wall) meets on the horizon, the directions perpendicular to up.
So the lines give the camera's pitch and roll without the performer: the same cue
fSpy's users place by hand to match a Blender camera to a photo.

OpenCV's LSD finds the segments of each sampled frame, the performer's box masked out.
A still camera sees the same line in every frame, so segments on one image line are
merged into one line, and only lines seen in at least half the frames are kept (an
edge of the performer that escaped the mask moves). estimate_scene_tilt finds up to
two horizontal families and then a vertical one among those lines by RANSAC, and fits
up (pitch, roll) and each horizontal family's direction on the horizon to all their
lines at once, each line by how far its far end lies off the image line its family's
vanishing direction draws from its near end (core.limb_planes.image_line_residual).
A family running away from the camera pins the pitch, verticals spread across the
image pin it through their convergence, and a family across the image pins the roll;
where the lines do not (a plain wall, a curtain, a few edges close together), the
estimate's sigma says so and it is not used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .calibration import camera_up, tilt_from_up
from .camera import Intrinsics, canonicalize
from .errors import InputError
from .limb_planes import fit_sigmas, image_line_residual, tangent_basis

SAMPLED_FRAMES = 16            # spread over the video; the performer hides different lines in each
WORK_WIDTH = 640               # px: frames are scaled to this width (the thresholds below are at it)
MIN_SEGMENT_PX = 20            # shorter segments' directions are too unsure (1 px over 20 is 3 degrees)
PERFORMER_MARGIN = 0.15        # the performer's box grown by this share of its larger side, all round
SAME_LINE_DEG = 0.3            # segments whose planes through the camera are this close lie on one line
MIN_LINE_FRAMES = 0.5          # share of the sampled frames a line must be seen in
VERTICAL_IMAGE_DEG = 20        # a line this near the image's vertical may be a vertical of the room
PRIOR_TILT_DEG = 30            # up is searched within this of a level camera's
INLIER_PX = 1.5                # a line whose far end lies this near the line to a vanishing point belongs to it
MIN_FAMILY_LINES = 3
SECOND_FAMILY_DEG = 30         # a second horizontal family runs at least this far from the first
RANSAC_DRAWS = 1500
RESIDUAL_SCALE_PX = 1.0        # soft-L1 scale of a line's far end off its vanishing line
RESIDUAL_FLOOR_PX = 0.5        # the lines' variance is taken as at least this (LSD's own scatter)
# Beyond the fit's own sigma: lines that are not quite vertical or horizontal, and lens distortion,
# which the pinhole model does not undo. A guess, not a measurement (docs/calibration_evaluation.md).
SCENE_TILT_ERROR_DEG = 0.5
MAX_SIGMA_DEG = 1.0            # an angle less sure than this is not taken from the scene (2 sigma: 2 degrees)


@dataclass(frozen=True)
class SceneTilt:
    """The camera's tilt as the room's lines show it."""
    pitch_deg: float
    roll_deg: float
    sigma_deg: tuple[float, float]     # pitch, roll (1-sigma, with SCENE_TILT_ERROR_DEG in quadrature)
    families: tuple[int, ...]          # lines in each family: vertical first (0: none found), then horizontal
    frames: int

    @property
    def fixes_tilt(self) -> bool:
        """Whether the lines fix both angles within MAX_SIGMA_DEG."""
        return max(self.sigma_deg) <= MAX_SIGMA_DEG

    def describe(self) -> str:
        counts = f"{self.families[0]} vertical lines, " + \
            " and ".join(f"{n}" for n in self.families[1:]) + " in horizontal families"
        return (f"the room's lines ({counts}, over {self.frames} frames) show the camera at pitch "
                f"{self.pitch_deg:+.1f} +- {self.sigma_deg[0]:.1f} deg, roll {self.roll_deg:+.1f} +- "
                f"{self.sigma_deg[1]:.1f} deg")


def performer_box(pixels: np.ndarray, confidence: np.ndarray, min_confidence: float = 0.3):
    """(x0, y0, x1, y1) around a frame's confident keypoints, grown by PERFORMER_MARGIN of its
    larger side (hair, hands and feet reach past the keypoints); None where none is confident."""
    seen = (confidence >= min_confidence) & np.isfinite(pixels).all(-1)
    if not seen.any():
        return None
    p = pixels[seen]
    lo, hi = p.min(0), p.max(0)
    pad = PERFORMER_MARGIN * max(hi[1] - lo[1], hi[0] - lo[0], 1.0)
    return (lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)


def line_segments(gray: np.ndarray, box=None) -> np.ndarray:
    """(N, 4) x0, y0, x1, y1 of the straight segments in a grey image (OpenCV's LSD) at least
    MIN_SEGMENT_PX long, those with a point inside `box` (the performer) left out."""
    import cv2  # imported here: inside Blender, cv2 comes with the extension's wheels
    found = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD).detect(gray)[0]
    if found is None:
        return np.zeros((0, 4))
    s = found[:, 0].astype(np.float64)
    keep = np.linalg.norm(s[:, 2:] - s[:, :2], axis=1) >= MIN_SEGMENT_PX
    if box is not None:
        x0, y0, x1, y1 = box
        for end in (s[:, :2], s[:, 2:], (s[:, :2] + s[:, 2:]) / 2):
            keep &= ~((end[:, 0] > x0) & (end[:, 0] < x1) & (end[:, 1] > y0) & (end[:, 1] < y1))
    return s[keep]


@dataclass(frozen=True)
class Lines:
    """Distinct image lines, each its longest segment: ends on the Z=1 plane (N, 2) and the
    unit normal of its plane through the camera (N, 3); length in px, frames it was seen in."""
    start: np.ndarray
    end: np.ndarray
    normal: np.ndarray
    length: np.ndarray
    frames: np.ndarray


def distinct_lines(segments: np.ndarray, frame_of: np.ndarray, intr: Intrinsics) -> Lines:
    """Segments (N, 4 px) from several frames of a still camera -> one entry per image line:
    segments whose planes through the camera lie within SAME_LINE_DEG are one line (the same
    edge in another frame, or the same edge cut by the performer's mask)."""
    a, b = canonicalize(segments[:, :2], intr), canonicalize(segments[:, 2:], intr)
    n = np.cross(np.c_[a, np.ones(len(a))], np.c_[b, np.ones(len(b))])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    length = np.linalg.norm(segments[:, 2:] - segments[:, :2], axis=1)
    same = np.cos(np.radians(SAME_LINE_DEG))
    reps, members = [], []
    for i in np.argsort(-length):                   # the longest segment of each line stands for it
        if reps:
            close = np.flatnonzero(np.abs(n[reps] @ n[i]) > same)
            if len(close):
                members[close[0]].append(i)
                continue
        reps.append(i)
        members.append([i])
    reps = np.array(reps, int)
    frames = np.array([len(np.unique(frame_of[m])) for m in members])
    return Lines(a[reps], b[reps], n[reps], length[reps], frames)


def vanishing_direction(lines: Lines, family: np.ndarray) -> np.ndarray:
    """The unit direction (sign arbitrary) whose planes' normals the family's lines are nearest
    to perpendicular to: the least singular vector of their normals."""
    return np.linalg.svd(lines.normal[family], full_matrices=False)[2][-1]


def _offsets_px(lines: Lines, idx: np.ndarray, direction: np.ndarray, fx: float) -> np.ndarray:
    """How far (px) each line's far end lies off the image line `direction` draws from its near end."""
    return fx * image_line_residual(np.tile(direction, (len(idx), 1)), lines.start[idx], lines.end[idx])


def _ransac_family(lines: Lines, candidates: np.ndarray, accept, fx: float, rng) -> np.ndarray:
    """Indices of the largest family (by length) among `candidates` sharing a vanishing direction
    that accept(direction) allows; empty where none has MIN_FAMILY_LINES lines."""
    best, best_score = np.zeros(0, int), 0.0
    if len(candidates) < 2:
        return best
    for _ in range(RANSAC_DRAWS):
        i, j = rng.choice(candidates, 2, replace=False)
        d = np.cross(lines.normal[i], lines.normal[j])
        if np.linalg.norm(d) < 1e-9:
            continue
        d /= np.linalg.norm(d)
        if not accept(d):
            continue
        inliers = candidates[np.abs(_offsets_px(lines, candidates, d, fx)) < INLIER_PX]
        score = lines.length[inliers].sum()
        if score > best_score and len(inliers) >= MIN_FAMILY_LINES:
            best, best_score = inliers, score
    return best


def fit_tilt(lines: Lines, vertical: np.ndarray, horizontal: list[np.ndarray], fx: float,
             start: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and roll (degrees) and their sigmas (2,): up and each horizontal family's direction
    on the horizon fitted to the families' lines (index arrays); each line's residual is how far
    (px) its far end lies off the image line its family's direction draws from its near end.
    The sigmas are the fit's (core.limb_planes.fit_sigmas, the variance at least RESIDUAL_FLOOR_PX)."""
    phi0 = []
    e1, e2 = tangent_basis(camera_up(*start))
    for fam in horizontal:                      # each family's start: its SVD direction on the horizon
        d = vanishing_direction(lines, fam)
        phi0.append(np.arctan2(d @ e2, d @ e1))

    def residuals(x):
        up = camera_up(x[0], x[1])
        b1, b2 = tangent_basis(up)
        out = [_offsets_px(lines, vertical, up, fx)]
        for fam, phi in zip(horizontal, x[2:]):
            out.append(_offsets_px(lines, fam, np.cos(phi) * b1 + np.sin(phi) * b2, fx))
        return np.concatenate(out)

    bound = np.array([PRIOR_TILT_DEG, PRIOR_TILT_DEG] + [np.inf] * len(phi0))
    x0 = np.clip([start[0], start[1], *phi0], -bound + 1e-6, bound - 1e-6)
    fit = least_squares(residuals, x0, bounds=(-bound, bound), loss="soft_l1", f_scale=RESIDUAL_SCALE_PX)
    sigmas = fit_sigmas(fit.jac, fit.fun, RESIDUAL_FLOOR_PX)[0]
    return fit.x[:2], sigmas[:2]


def _sampled_segments(video, pixels: np.ndarray, confidence: np.ndarray, intr: Intrinsics, frames: int):
    """Segments (N, 4 px, at WORK_WIDTH), each one's frame, the frames read, and the camera at that
    width. The keypoints may be at another size than the video (they are scaled to it); frames
    where no keypoint is confident are skipped, as their performer could not be masked."""
    import cv2
    from .video import iter_frames, probe
    info = probe(video)
    to_video = info.width / intr.width
    scale = min(1.0, WORK_WIDTH / info.width)
    work = intr.scaled(to_video * scale)
    picked = np.unique(np.linspace(0, info.frame_count - 1, min(frames, info.frame_count)).round().astype(int))
    segs, frame_of, read = [], [], 0
    for frame in picked:
        if frame >= len(pixels):
            continue
        box = performer_box(pixels[frame] * to_video * scale, confidence[frame])
        if box is None:
            continue
        for _, image in iter_frames(video, int(frame), int(frame) + 1):
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            if scale < 1.0:
                gray = cv2.resize(gray, (work.width, work.height), interpolation=cv2.INTER_AREA)
            found = line_segments(gray, box)
            segs.append(found)
            frame_of.append(np.full(len(found), read))
            read += 1
    if not segs:
        return np.zeros((0, 4)), np.zeros(0, int), 0, work
    return np.concatenate(segs), np.concatenate(frame_of), read, work


def estimate_scene_tilt(video, pixels: np.ndarray, confidence: np.ndarray, intr: Intrinsics,
                        frames: int = SAMPLED_FRAMES, seed: int = 0) -> SceneTilt | str:
    """The camera's tilt from the video's lines (module docstring), or a sentence saying why the
    lines do not give it. pixels (F, M, 2) and confidence (F, M): the performer's keypoints on the
    video's frames, to mask them out; intr: the camera at the keypoints' image size."""
    try:
        segments, frame_of, read, work = _sampled_segments(video, pixels, confidence, intr, frames)
    except InputError as e:
        return f"the video cannot be read ({e})"
    if not read:
        return "no frame among those sampled has the performer's keypoints to mask them out"
    if not len(segments):
        return f"no straight lines found beside the performer in {read} frames of the video"
    lines = distinct_lines(segments, frame_of, work)
    keep = np.flatnonzero(lines.frames >= MIN_LINE_FRAMES * read)
    rng = np.random.default_rng(seed)
    level_up = camera_up(0.0, 0.0)
    cos_prior, sin_prior = np.cos(np.radians(PRIOR_TILT_DEG)), np.sin(np.radians(PRIOR_TILT_DEG))
    fx = work.fx
    rest, horizontal, directions = keep, [], []
    for _ in range(2):
        # a second family near the first would be the same world direction split in two, and the
        # pair would not say where the horizon is
        fam = _ransac_family(lines, rest, lambda d: abs(d @ level_up) < sin_prior and
                             all(abs(d @ e) < np.cos(np.radians(SECOND_FAMILY_DEG)) for e in directions), fx, rng)
        if not len(fam):
            break
        horizontal.append(fam)
        directions.append(vanishing_direction(lines, fam))
        rest = np.setdiff1d(rest, fam)
    # The verticals last: a floorboard running away from the camera through the image's middle
    # looks vertical too, and belongs to its horizontal family.
    image_angle = np.degrees(np.arctan2(np.abs(lines.normal[:, 1]), np.abs(lines.normal[:, 0])))  # 0: vertical
    upright = rest[image_angle[rest] < VERTICAL_IMAGE_DEG]
    vertical = _ransac_family(lines, upright, lambda d: abs(d @ level_up) > cos_prior, fx, rng)
    counts = (len(vertical),) + tuple(len(f) for f in horizontal)
    if not len(vertical) and len(horizontal) < 2:
        return (f"the video's lines ({len(keep)} seen in half the {read} frames or more) hold no vertical "
                f"family and {len(horizontal)} horizontal: too few to fix the camera's tilt")
    start = (0.0, 0.0)
    if len(vertical):                  # the verticals' own vanishing direction, pointing up
        d = vanishing_direction(lines, vertical)
        start = tilt_from_up(d if d @ level_up > 0 else -d)
    tilt, fit_sigma = fit_tilt(lines, vertical, horizontal, fx, start)
    sigma = tuple(float(np.hypot(s, SCENE_TILT_ERROR_DEG)) if np.isfinite(s) else float("inf") for s in fit_sigma)
    return SceneTilt(float(tilt[0]), float(tilt[1]), sigma, counts, read)
