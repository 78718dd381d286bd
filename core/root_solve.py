"""Closed-form root position from 2D keypoints and root-relative 3D markers.

For markers X_i (root-relative, camera axes) seen at canonical keypoints
(u_i, v_i) with confidence c_i, a pelvis at t satisfies
    u_i (Z_i + t_z) = X_i + t_x,   v_i (Z_i + t_z) = Y_i + t_y,
which is linear in t: weighted least squares per frame, as normal equations
H t = g (root_normal_equations). solve_root solves each frame on its own;
core.root_track fuses the frames over time. The capture pipeline starts the
refiner from the fused root (the shipped network's root tracker is weak; see
docs/model_card.md).
"""
from __future__ import annotations

import numpy as np

MIN_CONFIDENCE = 0.09          # keypoints below this confidence do not place the root


def root_normal_equations(markers_rel: np.ndarray, keypoints: np.ndarray, confidence: np.ndarray,
                          min_points: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """markers_rel (F, M, 3), keypoints (F, M, 2) on the Z=1 plane, confidence (F, M) ->
    H (F, 3, 3) and g (F, 3) of the weighted least squares (each row weighted by its
    confidence); zero at frames with fewer than `min_points` confident keypoints."""
    c = np.where(np.clip(confidence, 0.0, 1.0) > MIN_CONFIDENCE, np.clip(confidence, 0.0, 1.0), 0.0)
    X, Y, Z = np.moveaxis(markers_rel, -1, 0)
    u, v = np.moveaxis(keypoints, -1, 0)
    # Rows [1, 0, -u] t = u Z - X and [0, 1, -v] t = v Z - Y, summed over markers.
    H = np.zeros(markers_rel.shape[:1] + (3, 3))
    H[:, 0, 0] = H[:, 1, 1] = c.sum(1)
    H[:, 0, 2] = H[:, 2, 0] = -(c * u).sum(1)
    H[:, 1, 2] = H[:, 2, 1] = -(c * v).sum(1)
    H[:, 2, 2] = (c * (u * u + v * v)).sum(1)
    bu, bv = u * Z - X, v * Z - Y
    g = np.stack([(c * bu).sum(1), (c * bv).sum(1), -(c * (u * bu + v * bv)).sum(1)], 1)
    few = (c > 0).sum(1) < min_points
    H[few], g[few] = 0.0, 0.0
    return H, g


def solve_root(markers_rel: np.ndarray, keypoints: np.ndarray, confidence: np.ndarray,
               fallback: np.ndarray | None = None, min_points: int = 4) -> np.ndarray:
    """markers_rel (F, M, 3), keypoints (F, M, 2) on the Z=1 plane, confidence (F, M) -> (F, 3),
    each frame on its own. Frames with fewer than `min_points` confident keypoints take
    `fallback` (or the nearest solved frame)."""
    F = len(markers_rel)
    H, g = root_normal_equations(markers_rel, keypoints, confidence, min_points)
    seen = np.any(H.reshape(F, -1) != 0, axis=1)
    out = np.full((F, 3), np.nan)
    if seen.any():
        out[seen] = np.linalg.solve(H[seen], g[seen][..., None])[..., 0]
    if not seen.any():
        return np.asarray(fallback, dtype=np.float64) if fallback is not None else np.tile([0.0, 0.0, 4.0], (F, 1))
    if not seen.all():
        good = np.flatnonzero(seen)
        for f in np.flatnonzero(~seen):
            out[f] = fallback[f] if fallback is not None else out[good[np.argmin(np.abs(good - f))]]
    return out
