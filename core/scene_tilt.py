"""The camera's pitch and roll from the room's straight lines (vanishing points).

A room seen by a still camera is full of straight lines: the edges of walls, doors,
tiles and floorboards. Lines that are parallel in the world meet in the image at one
vanishing point, the image of their direction. The vertical ones meet at the image
of the world's up; every horizontal family (the floorboards running away from the
camera, the rows of a wall) meets on the horizon, the directions perpendicular to up.
So the lines give the camera's pitch and roll without the performer: the same cue
fSpy's users place by hand to match a Blender camera to a photo.

Each detected segment (OpenCV's LSD, the performer's box masked out) defines the plane
through the camera centre that contains it; its direction in the world lies in that
plane. estimate_scene_tilt finds up to two horizontal families and then the vertical one
by RANSAC, and fits up (pitch, roll) and each horizontal family's direction on the
horizon to all their segments at once. A family running away from the camera pins the
pitch, verticals spread across the image pin it through their convergence, and a
family across the image pins the roll; where the segments do not (a plain wall, a
curtain, a performer in front of a backdrop), the estimate says so and is not used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .calibration import camera_up, tilt_from_up
from .camera import Intrinsics

SAMPLED_FRAMES = 16            # spread over the video; the performer hides different lines in each
WORK_WIDTH = 640               # px: frames are scaled to this width (the thresholds below are at it)
MIN_SEGMENT_PX = 20            # shorter segments' directions are too unsure (1 px over 20 is 3 degrees)
PERFORMER_MARGIN = 0.15        # the performer's box grown by this share of its height on each side
VERTICAL_IMAGE_DEG = 20        # a segment this near the image's vertical may be a vertical line
PRIOR_TILT_DEG = 30            # up is searched within this of a level camera's
INLIER_PX = 1.5                # a segment whose ends lie this near the line to a vanishing point belongs to it
MIN_FAMILY_SEGMENTS = 8
MIN_FAMILY_FRAMES = 0.5        # share of the sampled frames a family's segments must come from
SECOND_FAMILY_DEG = 30         # a second horizontal family runs at least this far from the first
RANSAC_DRAWS = 1500
RESIDUAL_SCALE_PX = 1.0        # soft-L1 scale of a segment's end off its vanishing line
# Beyond the fit's own sigma (its frames counted once: they see the same lines): lines that are not
# quite vertical or horizontal, and lens distortion, which the pinhole model does not undo. A guess,
# not a measurement: on the rendered takes the pitch accepted was 0.0-1.0 deg off (five takes) and the
# nearest rejected one 6.1 deg off at a sigma of 1.5 (docs/calibration_evaluation.md).
SCENE_TILT_ERROR_DEG = 0.5
MAX_SIGMA_DEG = 1.0            # an angle less sure than this is not taken from the scene (2 sigma: the 2-degree target)


@dataclass(frozen=True)
class SceneTilt:
    """The camera's tilt as the room's lines show it."""
    pitch_deg: float
    roll_deg: float
    sigma_deg: tuple[float, float]     # pitch, roll (1-sigma, with SCENE_TILT_ERROR_DEG)
    families: tuple[int, ...]          # segments in each family: vertical first (0: none found), then horizontal
    frames: int

    @property
    def fixes_tilt(self) -> bool:
        """Whether the lines fix both angles within MAX_SIGMA_DEG."""
        return max(self.sigma_deg) <= MAX_SIGMA_DEG

    def describe(self) -> str:
        counts = f"{self.families[0]} vertical segments, " + \
            " and ".join(f"{n}" for n in self.families[1:]) + " in horizontal families"
        return (f"the room's lines ({counts}, over {self.frames} frames) show the camera at pitch "
                f"{self.pitch_deg:+.1f} +- {self.sigma_deg[0]:.1f} deg, roll {self.roll_deg:+.1f} +- "
                f"{self.sigma_deg[1]:.1f} deg")


def performer_box(pixels: np.ndarray, confidence: np.ndarray, min_confidence: float = 0.3):
    """(x0, y0, x1, y1) around a frame's confident keypoints, grown by PERFORMER_MARGIN of its
    height (hair, hands and feet reach past the keypoints); None where none is confident."""
    seen = confidence >= min_confidence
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


def segment_planes(segments: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Each segment's plane through the camera centre: (N, 3) unit normals (camera axes), and
    (N,) its length in px (its direction is surer the longer it is)."""
    K_inv = np.linalg.inv(intr.K)
    a = np.c_[segments[:, :2], np.ones(len(segments))] @ K_inv.T
    b = np.c_[segments[:, 2:], np.ones(len(segments))] @ K_inv.T
    n = np.cross(a, b)
    return n / np.linalg.norm(n, axis=1, keepdims=True), np.linalg.norm(segments[:, 2:] - segments[:, :2], axis=1)


def _ransac_family(normals: np.ndarray, lengths: np.ndarray, frame_of: np.ndarray, candidates: np.ndarray,
                   accept, rng) -> np.ndarray:
    """Indices of the largest family (by length) among `candidates` sharing a vanishing direction
    that accept(direction) allows; empty where none has MIN_FAMILY_SEGMENTS segments seen in at
    least MIN_FAMILY_FRAMES of the frames (frame_of: each segment's frame). The room's lines are
    there in every frame; a performer's edge that escaped the mask moves."""
    frames_needed = MIN_FAMILY_FRAMES * len(np.unique(frame_of))
    best, best_score = np.zeros(0, int), 0.0
    if len(candidates) < 2:
        return best
    for _ in range(RANSAC_DRAWS):
        i, j = rng.choice(candidates, 2, replace=False)
        d = np.cross(normals[i], normals[j])
        if np.linalg.norm(d) < 1e-9:
            continue
        d /= np.linalg.norm(d)
        if not accept(d):
            continue
        off_px = np.arcsin(np.minimum(np.abs(normals[candidates] @ d), 1.0)) * lengths[candidates]
        inliers = candidates[off_px < INLIER_PX]
        score = lengths[inliers].sum()
        if score > best_score and len(inliers) >= MIN_FAMILY_SEGMENTS and \
                len(np.unique(frame_of[inliers])) >= frames_needed:
            best, best_score = inliers, score
    return best


def _horizon_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the directions perpendicular to `up`."""
    e1 = np.cross(up, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


def fit_tilt(normals: np.ndarray, lengths: np.ndarray, vertical: np.ndarray, horizontal: list[np.ndarray],
             start: tuple[float, float] = (0.0, 0.0), repeats: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and roll (degrees) with their covariance (2, 2): up and each horizontal family's
    direction on the horizon fitted to the families' segments (index arrays). A segment's
    residual is its plane's angle to its family's direction times its length (px). repeats: how
    many frames of a still camera the segments come from; each sees the same lines again, so
    the covariance counts them once (times repeats)."""
    h0 = []
    e1, e2 = _horizon_basis(camera_up(*start))
    for fam in horizontal:                      # each family's start: its SVD direction on the horizon
        d = np.linalg.svd(normals[fam], full_matrices=False)[2][-1]
        h0.append(np.arctan2(d @ e2, d @ e1))

    def residuals(x):
        up = camera_up(x[0], x[1])
        b1, b2 = _horizon_basis(up)
        out = [np.arcsin(np.clip(normals[vertical] @ up, -1, 1)) * lengths[vertical]]
        for fam, phi in zip(horizontal, x[2:]):
            d = np.cos(phi) * b1 + np.sin(phi) * b2
            out.append(np.arcsin(np.clip(normals[fam] @ d, -1, 1)) * lengths[fam])
        return np.concatenate(out)

    bound = [PRIOR_TILT_DEG, PRIOR_TILT_DEG] + [np.inf] * len(h0)
    x0 = np.clip([start[0], start[1], *h0], np.negative(bound) + 1e-6, np.array(bound) - 1e-6)
    fit = least_squares(residuals, x0, bounds=(np.negative(bound), bound), loss="soft_l1", f_scale=RESIDUAL_SCALE_PX)
    r = fit.fun
    dof = max(len(r) - len(fit.x), 1)
    scale = float(np.sum(np.minimum(np.abs(r), 3.0 * RESIDUAL_SCALE_PX) ** 2) / dof)
    J = fit.jac
    try:
        cov = np.linalg.inv(J.T @ J)[:2, :2] * scale * repeats
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    return fit.x[:2], cov


def estimate_scene_tilt(video, pixels: np.ndarray, confidence: np.ndarray, intr: Intrinsics,
                        frames: int = SAMPLED_FRAMES, seed: int = 0) -> SceneTilt | str:
    """The camera's tilt from the video's lines (module docstring), or a sentence saying why the
    lines do not give it. pixels (F, M, 2) and confidence (F, M): the performer's keypoints on the
    video's frames, to mask them out."""
    import cv2
    from .video import iter_frames, probe
    info = probe(video)
    scale = min(1.0, WORK_WIDTH / info.width)
    work = intr.scaled(scale)
    picked = sorted(set(np.linspace(0, info.frame_count - 1, min(frames, info.frame_count)).round().astype(int)))
    segs = []
    for frame in picked:
        for i, image in iter_frames(video, int(frame), int(frame) + 1):
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            if scale < 1.0:
                gray = cv2.resize(gray, (work.width, work.height), interpolation=cv2.INTER_AREA)
            box = performer_box(pixels[i] * scale, confidence[i]) if i < len(pixels) else None
            segs.append(line_segments(gray, box))
    if not segs or not sum(len(s) for s in segs):
        return f"no straight lines found beside the performer in {len(segs)} frames of the video"
    normals, lengths = segment_planes(np.concatenate(segs), work)
    frame_of = np.concatenate([np.full(len(s), k) for k, s in enumerate(segs)])
    rng = np.random.default_rng(seed)
    level_up = camera_up(0.0, 0.0)
    cos_prior, sin_prior = np.cos(np.radians(PRIOR_TILT_DEG)), np.sin(np.radians(PRIOR_TILT_DEG))
    image_angle = np.degrees(np.arctan2(np.abs(normals[:, 1]), np.abs(normals[:, 0])))   # 0: a vertical segment
    rest = np.arange(len(normals))
    horizontal, directions = [], []
    for _ in range(2):
        # a second family near the first would be the same world direction split in two, and the
        # pair would not say where the horizon is
        fam = _ransac_family(normals, lengths, frame_of, rest, lambda d: abs(d @ level_up) < sin_prior and
                             all(abs(d @ e) < np.cos(np.radians(SECOND_FAMILY_DEG)) for e in directions), rng)
        if not len(fam):
            break
        horizontal.append(fam)
        directions.append(np.linalg.svd(normals[fam], full_matrices=False)[2][-1])
        rest = np.setdiff1d(rest, fam)
    # The verticals last: a floorboard running away from the camera through the image's middle
    # looks vertical too, and belongs to its horizontal family.
    upright = rest[image_angle[rest] < VERTICAL_IMAGE_DEG]
    vertical = _ransac_family(normals, lengths, frame_of, upright, lambda d: abs(d @ level_up) > cos_prior, rng)
    counts = (len(vertical),) + tuple(len(f) for f in horizontal)
    if len(vertical) + sum(len(f) for f in horizontal) == 0 or (not len(vertical) and len(horizontal) < 2):
        return (f"the video's lines ({len(normals)} segments over {len(segs)} frames) hold no vertical family and "
                f"{len(horizontal)} horizontal: too few to fix the camera's tilt")
    start = (0.0, 0.0)
    if len(vertical):                  # the verticals' own vanishing direction, pointing up
        d = np.linalg.svd(normals[vertical], full_matrices=False)[2][-1]
        start = tilt_from_up(d if d @ level_up > 0 else -d)
    tilt, cov = fit_tilt(normals, lengths, vertical, horizontal, start, repeats=len(segs))
    sigma = tuple(float(np.hypot(np.sqrt(max(c, 0.0)), SCENE_TILT_ERROR_DEG))
                  if np.isfinite(c) else float("inf") for c in np.diag(cov))
    return SceneTilt(float(tilt[0]), float(tilt[1]), sigma, counts, len(segs))
