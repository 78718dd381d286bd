"""R_I2C and each sensor's limb axis from the whole take: the limb-plane fit.

At every frame each sensor's limb (elbow -> wrist, knee -> ankle) lies in the
plane through the camera centre and its two keypoints, whatever its depth:

    n_t . (R_I2C R_n(t) s_n) = 0

n_t the plane's unit normal from the keypoints (Z=1 plane), R_n(t) the sensor's
orientation and s_n the limb's direction in the sensor frame. R_I2C maps the
inertial up axis onto the world's up as the camera sees it, so it has three
angles: the camera's pitch and roll (its tilt) and the inertial heading. As the
limbs sweep through many directions during a take, these and the 2N angles of
the s_n are over-determined: a robust least-squares fit (soft L1) shrugs off
swapped or lost keypoints, and its covariance gives the uncertainty reported.
Each (frame, limb) counts by the image distance of its far keypoint from the line
the limb would draw from its near one, not by the angle n_t . d: keypoint noise
moves the former by its own size whatever the pose, while the angle's noise grows
as a limb's image shortens, so a fit on angles is pulled towards limbs that point
at the camera, which tilts the pitch (1.6-4.2 degrees down at 3 px on a dance-like
take; tests/test_take_calibration.py).

Why the whole take: a static performer facing the camera shows the camera's
pitch only through faint perspective, and a limb's depth only through its
foreshortening (a square-root-sensitive cue: 1 px of noise on an 80 px
forearm held in the image plane is 9 degrees of lean). The planes need no depth.
A take with too little motion gives large sigmas; the caller then keeps the
two-frame calibration.

Two uncertainties are reported. sigma_deg is white noise's, which averages out
over the frames. bias_sigma_deg is a detector bias's that is constant over the
take (each limb end moved by keypoint_bias in x and y), which does not: it
says how faintly the take's geometry shows each angle. A performer in place
near the image centre shows the pitch only through perspective, so a pixel of
bias moves it many degrees (6.2 for 1.1 px on a held-out render whose pitch
MediaPipe's keypoints put 19 degrees off), while one who moves about the
picture pins it (0.6-3.0 degrees on 27 other renders).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .calibration import camera_from_world_tilt, tilt_from_up
from .rotations import axis_angle_to_matrix, rotation_between_vectors

MIN_CONFIDENCE = 0.5
IMAGE_DIRECTION_FLOOR = 0.05  # a limb pointing at the camera still gets a (weak) image direction
MAX_FRAMES = 1500
MAX_SIGMA_DEG = 3.0          # above this an angle is not fixed by the take
SOFT_L1_SCALE = 0.01         # residual scale (Z=1 units: about twice MediaPipe's keypoint scatter)
VERTICAL_WEIGHT = 100        # frames of limbs that one vertical line of the held frames weighs
RESIDUAL_FLOOR = 0.003       # what keypoint noise alone leaves (Z=1 units, ~2 px at 640 px)
SWAP_ROUNDS = 4             # fits, each after finding the swapped frames anew
SWAP_GAIN = 2.0              # how much better a frame must fit exchanged to count as swapped
LEVEL_UP = np.array([0.0, -1.0, 0.0])


@dataclass
class LimbPlaneFit:
    pitch_deg: float
    roll_deg: float
    R_i2c: np.ndarray                    # (3, 3)
    limb_in_sensor: np.ndarray           # (N, 3) unit limb direction in each sensor frame
    sigma_deg: tuple[float, float, float]   # 1-sigma of (pitch, roll, heading); 0 for a given tilt
    bias_sigma_deg: tuple[float, float, float]  # the same from a constant keypoint bias (keypoint_bias)
    frames: int                          # frames that entered the fit
    rms_deg: float                       # typical angle between a limb and its keypoints' plane
    usable: bool                         # every solved angle within MAX_SIGMA_DEG
    note: str


def i2c_from_tilt(pitch: float, roll: float, heading: float, up_inertial: np.ndarray) -> np.ndarray:
    """R_I2C for a camera tilted by pitch/roll (radians) and an inertial heading about the up axis."""
    level = axis_angle_to_matrix(LEVEL_UP * heading) @ rotation_between_vectors(up_inertial, LEVEL_UP)
    return camera_from_world_tilt(np.degrees(pitch), np.degrees(roll)) @ level


def heading_of(R_i2c: np.ndarray, up_inertial: np.ndarray) -> float:
    """The heading of R_I2C in i2c_from_tilt's parametrisation (its tilt taken out)."""
    pitch, roll = tilt_from_up(R_i2c @ (np.asarray(up_inertial, dtype=np.float64) / np.linalg.norm(up_inertial)))
    level = camera_from_world_tilt(pitch, roll).T @ R_i2c
    turn = level @ rotation_between_vectors(up_inertial, LEVEL_UP).T       # a turn about -Y by the heading
    return float(np.arctan2(turn[2, 0] - turn[0, 2], turn[0, 0] + turn[2, 2]))


def tangent_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to the unit vector s and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(s[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(s, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(s, e1)


def _plane_rows(canonical_kp, confidence, segments, observed):
    """Per (frame, sensor) with both ends seen: frame, sensor, the limb's two keypoints
    (Z=1 plane), the unit normal of their plane through the camera, and a weight."""
    rows_t, rows_n, starts, ends, normals, weights = [], [], [], [], [], []
    for n, (a, b) in enumerate(segments):
        t = np.flatnonzero((confidence[:, a] >= MIN_CONFIDENCE) & (confidence[:, b] >= MIN_CONFIDENCE)
                           & observed[:, n])
        pa = np.concatenate([canonical_kp[t, a], np.ones((len(t), 1))], 1)
        pb = np.concatenate([canonical_kp[t, b], np.ones((len(t), 1))], 1)
        normal = np.cross(pa, pb)
        size = np.linalg.norm(normal, axis=1)
        keep = size > 1e-9
        rows_t.append(t[keep])
        rows_n.append(np.full(keep.sum(), n))
        starts.append(pa[keep, :2])
        ends.append(pb[keep, :2])
        normals.append(normal[keep] / size[keep, None])
        weights.append(np.minimum(confidence[t[keep], a], confidence[t[keep], b]))
    return (np.concatenate(rows_t), np.concatenate(rows_n), np.concatenate(starts), np.concatenate(ends),
            np.concatenate(normals), np.concatenate(weights))


def _pick_rows(rows, rows_mirrored, swapped):
    """The rows of unswapped frames and the mirrored rows of swapped ones."""
    if rows_mirrored is None or not swapped.any():
        return rows
    a, b = ~swapped[rows[0]], swapped[rows_mirrored[0]]
    return tuple(np.concatenate([r[a], m[b]]) for r, m in zip(rows, rows_mirrored))


def _subsample(rows, most: int):
    if len(rows[0]) <= most:
        return rows
    pick = np.linspace(0, len(rows[0]) - 1, most).round().astype(int)
    return tuple(r[pick] for r in rows)


def _swapped_frames(limbs: np.ndarray, rows, rows_mirrored, frames: int) -> np.ndarray:
    """(F,) frames whose keypoints fit the sensors' limbs (F, N, 3: each sensor's limb direction
    in the camera frame) at least SWAP_GAIN times better with left and right exchanged (rows,
    rows_mirrored: _plane_rows of the keypoints as given and mirrored), seen on two limbs or
    more; each limb's image_line_residual capped, so one wild keypoint does not decide."""
    cap = 3 * SOFT_L1_SCALE

    def cost(rows_):
        t, n, start, end, _, w = rows_
        r = w * image_line_residual(limbs[t, n], start, end)
        return np.bincount(t, np.minimum(r ** 2, cap ** 2), minlength=frames), np.bincount(t, minlength=frames)
    (c, count), (c_m, count_m) = cost(rows), cost(rows_mirrored)
    return (count >= 2) & (count == count_m) & (SWAP_GAIN * c_m < c)


def fit_sigmas(jac: np.ndarray, residuals: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A least-squares fit's parameter sigmas (P,) from its Jacobian's SVD, and the SVD's Vt and
    1/sv^2 (for propagating other errors). A direction the data do not fix (a singular value near
    0) gets an infinite sigma rather than numerical noise; the residuals' variance is floored at
    `floor` (the measurements' own scatter), or exact synthetic data would look certain."""
    _, sv, Vt = np.linalg.svd(jac, full_matrices=False)
    variance = max(np.sum(residuals ** 2) / max(1, len(residuals) - jac.shape[1]), floor ** 2)
    with np.errstate(divide="ignore"):
        inv_sv2 = np.where(sv > 1e-9 * sv[0], 1.0 / sv ** 2, np.inf)
    return np.sqrt(variance * np.sum(Vt ** 2 * inv_sv2[:, None], axis=0)), Vt, inv_sv2


def image_line_residual(direction: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """How far (Z=1 units) each observed end point lies off the image line that a limb of
    camera-frame `direction` (K, 3) draws from its observed start point (K, 2). Keypoint
    noise moves this by its own size whatever the limb's pose, so a least-squares fit on it
    is not drawn towards limbs that point at the camera (the plane angle is: its noise grows
    as the limb's image shortens, and noise alone is cheapest along the viewing ray)."""
    image_dir = direction[:, :2] - direction[:, 2:] * start       # d/ds of the projection of start + s d
    length = np.sqrt(np.sum(image_dir ** 2, axis=1) + IMAGE_DIRECTION_FLOOR ** 2)
    gap = end - start
    return (image_dir[:, 0] * gap[:, 1] - image_dir[:, 1] * gap[:, 0]) / length


def fit_limb_planes(canonical_kp: np.ndarray, confidence: np.ndarray, segments: list[tuple[int, int]],
                    sensor_rots: np.ndarray, observed: np.ndarray, up_inertial: np.ndarray, R_i2c_start: np.ndarray,
                    limb_in_sensor_start: np.ndarray, tilt_deg: tuple[float, float] | None = None,
                    verticals: np.ndarray | None = None, mirror: np.ndarray | None = None,
                    limb_prior_deg: np.ndarray | None = None, keypoint_bias: float = 0.0) -> LimbPlaneFit:
    """canonical_kp (F, M, 2), confidence (F, M); segments: per sensor the keypoint indices
    of its limb's two ends; sensor_rots (F, N, 3, 3) sensor -> inertial, observed (F, N);
    R_i2c_start, limb_in_sensor_start (N, 3): a first calibration to start from.
    tilt_deg: the camera's (pitch, roll) when known; None solves them too. verticals (K, 2, 2):
    the two ends (Z=1 plane, lower end first) of vertical lines of the world (the standing
    performer's ankles-to-shoulders line in the held frames): each weighs as much as
    VERTICAL_WEIGHT frames of limbs and pins the roll where the limbs' keypoints are biased.
    Each limb counts by how far its far keypoint lies off the image line the limb would draw
    from its near one (image_line_residual); the plane angle only reports the fit (rms_deg).
    mirror (M,): each keypoint's left/right counterpart. Given, frames whose keypoints fit the
    sensors much better with the sides exchanged (a detector's swap, common in back views)
    are fitted exchanged, found anew after each fit (SWAP_ROUNDS). limb_prior_deg (N,): how far
    each limb's direction in its sensor may move from limb_in_sensor_start at the cost of one
    keypoint's noise (RESIDUAL_FLOOR); inf (the default) leaves it free. Free, the limb
    directions and the camera's pitch nearly trade against each other (a limb that hangs
    turns with the camera's tilt or with its own axis alike), so the keypoints' bias goes
    into both; a start that does not depend on the tilt (the canonical held frames) pins them.
    keypoint_bias (Z=1 units): the constant keypoint bias behind bias_sigma_deg (_bias_sigma);
    0 reports none."""
    up_i = np.asarray(up_inertial, dtype=np.float64) / np.linalg.norm(up_inertial)
    N = len(segments)
    rows = _plane_rows(canonical_kp, confidence, segments, observed)
    rows_mirrored = None if mirror is None else \
        _plane_rows(canonical_kp[:, mirror], confidence[:, mirror], segments, observed)
    frames = len(np.unique(rows[0]))
    s0 = np.asarray(limb_in_sensor_start, dtype=np.float64)
    s0 = s0 / np.linalg.norm(s0, axis=1, keepdims=True)
    if len(rows[0]) < 10 * N:
        return LimbPlaneFit(0.0, 0.0, R_i2c_start, s0, (np.inf,) * 3, (np.inf,) * 3, frames, np.nan, False,
                            f"too few frames with the limbs and sensors seen ({frames}) for the limb-plane fit")
    basis = [tangent_basis(s) for s in s0]
    E1, E2 = np.stack([e[0] for e in basis]), np.stack([e[1] for e in basis])
    solve_tilt = tilt_deg is None
    fixed = np.radians(tilt_deg) if not solve_tilt else None

    def unpack(x):
        pitch, roll, rest = (x[0], x[1], x[2:]) if solve_tilt else (fixed[0], fixed[1], x)
        d = rest[1:].reshape(N, 2)
        s = s0 + d[:, :1] * E1 + d[:, 1:] * E2
        return i2c_from_tilt(pitch, roll, rest[0], up_i), s / np.linalg.norm(s, axis=1, keepdims=True), pitch, roll

    vert = np.zeros((0, 2, 2)) if verticals is None or not solve_tilt else np.asarray(verticals, dtype=np.float64)

    def limbs_of(x, t_idx, n_idx):
        R, s, _, _ = unpack(x)
        return np.einsum("ij,kjl,kl->ki", R, sensor_rots[t_idx, n_idx], s[n_idx])

    def row_residuals(x, rows_):
        t_idx, n_idx, start, end, _, w = rows_
        return w * image_line_residual(limbs_of(x, t_idx, n_idx), start, end)

    # Each limb's direction in its sensor held near its start (the two held frames' estimate) by
    # limb_prior_deg (one sigma; inf: free), in the rows' units (RESIDUAL_FLOOR per sigma).
    # Only held limbs get rows, so a fit without any is the free fit exactly.
    prior = np.full(N, np.inf) if limb_prior_deg is None else np.asarray(limb_prior_deg, dtype=np.float64)
    held_offsets = np.repeat(np.isfinite(prior), 2)
    prior_scale = RESIDUAL_FLOOR / np.radians(np.repeat(prior, 2)[held_offsets])

    def residuals(x, rows_, vert_):
        ups = np.broadcast_to(unpack(x)[0] @ up_i, (len(vert_), 3))
        return np.concatenate([row_residuals(x, rows_),
                               np.sqrt(VERTICAL_WEIGHT * N) * image_line_residual(ups, vert_[:, 0], vert_[:, 1]),
                               prior_scale * x[-2 * N:][held_offsets]])

    def solve(rows_, x0):
        return least_squares(lambda x: residuals(x, rows_, vert), x0, loss="soft_l1", f_scale=SOFT_L1_SCALE,
                             x_scale=0.1)

    p0, r0 = tilt_from_up(R_i2c_start @ up_i)
    head0 = [heading_of(R_i2c_start, up_i)]
    x0 = np.concatenate([[np.radians(p0), np.radians(r0)] if solve_tilt else [], head0, np.zeros(2 * N)])
    swapped = np.zeros(len(canonical_kp), bool)
    for _ in range(SWAP_ROUNDS if mirror is not None else 1):
        fitted = _subsample(_pick_rows(rows, rows_mirrored, swapped), MAX_FRAMES * N)
        fit = solve(fitted, x0)
        if mirror is None:
            break
        R, s, _, _ = unpack(fit.x)
        found = _swapped_frames(np.einsum("ij,tnjk,nk->tni", R, sensor_rots, s), rows, rows_mirrored,
                                len(canonical_kp))
        if np.array_equal(found, swapped):
            break
        swapped, x0 = found, fit.x
    normal, w = fitted[4], fitted[5]
    # The residuals' variance floored at the keypoints' own scatter (fit_sigmas).
    sigmas, Vt, inv_sv2 = fit_sigmas(fit.jac, fit.fun, RESIDUAL_FLOOR)
    sig = [float(np.degrees(sigmas[i])) for i in range(3 if solve_tilt else 1)]
    sigma = tuple(sig) if solve_tilt else (0.0, 0.0, sig[0])
    bias = _bias_sigma(fit, lambda rows_, vert_: residuals(fit.x, rows_, vert_), fitted, vert, Vt, inv_sv2,
                       keypoint_bias)
    bias_sigma = tuple(bias[:3]) if solve_tilt else (0.0, 0.0, bias[0])
    R, s, pitch, roll = unpack(fit.x)
    pitch, roll = float(np.degrees(pitch)), float(np.degrees(roll))
    plane_sin = np.sum(normal * limbs_of(fit.x, *fitted[:2]), axis=1)
    rms = float(np.degrees(np.arcsin(min(1.0, np.sqrt(np.average(plane_sin ** 2, weights=np.maximum(w, 1e-9)))))))
    usable = max(sigma) <= MAX_SIGMA_DEG and abs(pitch) < 45.0 and abs(roll) < 30.0

    def show(value):
        return f"{value:.1f}" if value < 90 else "undetermined"
    note = f"limb-plane fit over {frames} frames (limbs {rms:.1f} deg from their keypoints' planes): "
    if solve_tilt:
        note += f"camera pitch {pitch:+.1f} +- {show(sigma[0])} deg, roll {roll:+.1f} +- {show(sigma[1])} deg, "
    note += f"heading +- {show(sigma[2])} deg"
    if np.isfinite(prior).any():
        note += (f"; {int(np.isfinite(prior).sum())} of {N} limbs held near their direction in the "
                 "calibration frames")
    if swapped.any():
        note += f"; {swapped.sum()} frames fitted with their left and right keypoints exchanged (the detector's swaps)"
    if not usable:
        note += (f"; not used, the take's motion does not fix it within {MAX_SIGMA_DEG:.0f} deg"
                 + (" (the camera is taken as level: give calibration.pitch_deg / roll_deg in take.json if it "
                    "is not)" if solve_tilt else ""))
    return LimbPlaneFit(pitch, roll, R, s, sigma, bias_sigma, frames, rms, usable, note)


def _bias_sigma(fit, residuals, rows, vert: np.ndarray, Vt: np.ndarray, inv_sv2: np.ndarray,
                bias: float) -> np.ndarray:
    """1-sigma (degrees) of each solved parameter from a keypoint bias that is constant
    over the take: each limb end, and each end of the verticals, moved by `bias` (Z=1 units) in x
    and in y independently. White noise averages out over the frames; a constant bias does not,
    and where the take's geometry shows an angle only faintly (a performer in place near the
    image centre shows the pitch only through perspective) a pixel's bias moves it far.
    residuals(rows, verticals): the fit's residuals at its solution; the response to each move
    is linear, through the Jacobian's pseudo-inverse (Vt, inv_sv2 from its SVD), with the
    soft-L1 loss's weight on each residual."""
    if bias <= 0:
        return np.zeros(len(fit.x))
    base = residuals(rows, vert)
    weight = (1.0 + (base / SOFT_L1_SCALE) ** 2) ** -0.75     # d(loss gradient) / d(residual), soft L1
    solve = np.where(np.isfinite(inv_sv2), inv_sv2, 0.0)
    step = 1e-4

    def response(moved_rows, moved_vert):
        change = weight * (residuals(moved_rows, moved_vert) - base) / step
        return -(Vt.T @ (solve * (Vt @ (fit.jac.T @ change))))    # -(J^T J)^+ J^T dr
    n_idx = rows[1]
    moves = []
    for n in np.unique(n_idx):
        for end in (2, 3):                        # the limb's start or end keypoint
            for axis in (0, 1):
                moved = list(rows)
                moved[end] = rows[end].copy()
                moved[end][n_idx == n, axis] += step
                moves.append(response(tuple(moved), vert))
    for end in range(vert.shape[1] if len(vert) else 0):
        for axis in (0, 1):
            moved_vert = vert.copy()
            moved_vert[:, end, axis] += step
            moves.append(response(rows, moved_vert))
    return np.degrees(bias * np.sqrt(np.sum(np.square(moves), axis=0)))
