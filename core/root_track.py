"""The pelvis over a take: the per-frame closed-form root (core.root_solve) fused over time.

Each frame's keypoints give normal equations H t = g for the pelvis t (core.root_solve),
good across the image and weak in depth. A constant-velocity model whose acceleration is
white noise of sigma_acc m/s^2 links the frames: a Kalman filter (streaming: each frame
from the past only) and, offline, its Rauch-Tung-Striebel smoother (the whole take). So
depth no longer jumps from frame to frame by more than a body's acceleration allows, and
a frame without keypoints is bridged by the motion around it.
"""
from __future__ import annotations

import numpy as np

ROOT_ACC_SIGMA = 6.0          # m/s^2: a dancer's pelvis (jumps reach 2-3 g for a few frames)
ROOT_MEASUREMENT_SIGMA = 0.03  # m: one keypoint row's misfit (the network's pose is good to ~3 cm)


def _model(fps: float, sigma_acc: float) -> tuple[np.ndarray, np.ndarray]:
    dt = 1.0 / fps
    I3 = np.eye(3)
    A = np.block([[I3, dt * I3], [np.zeros((3, 3)), I3]])
    Q = sigma_acc ** 2 * np.block([[dt ** 4 / 4 * I3, dt ** 3 / 2 * I3], [dt ** 3 / 2 * I3, dt ** 2 * I3]])
    return A, Q


def track_root(H: np.ndarray, g: np.ndarray, fps: float, mode: str = "offline", start: np.ndarray | None = None,
               sigma_acc: float = ROOT_ACC_SIGMA, sigma_meas: float = ROOT_MEASUREMENT_SIGMA) -> np.ndarray:
    """Normal equations H (F, 3, 3), g (F, 3) of each frame's root (zero where unseen) -> (F, 3).

    mode 'streaming': the filter (frame t from frames <= t); 'offline': the smoother.
    start: where to begin before the first seen frame (default 4 m in front of the camera)."""
    if mode not in ("offline", "streaming"):
        raise ValueError("mode must be 'offline' or 'streaming'")
    F = len(H)
    A, Q = _model(fps, sigma_acc)
    x = np.zeros(6)
    x[:3] = [0.0, 0.0, 4.0] if start is None else start
    P = np.diag([1.0, 1.0, 4.0, 4.0, 4.0, 4.0])          # metres, m/s: anywhere in front of the camera
    info = np.zeros((6, 6))
    xs_pred, Ps_pred = np.empty((F, 6)), np.empty((F, 6, 6))
    xs, Ps = np.empty((F, 6)), np.empty((F, 6, 6))
    w = 1.0 / sigma_meas ** 2
    for t in range(F):
        if t > 0:
            x, P = A @ x, A @ P @ A.T + Q
        xs_pred[t], Ps_pred[t] = x, P
        if np.any(H[t]):
            info[:3, :3] = w * H[t]
            P_inv = np.linalg.inv(P)
            P = np.linalg.inv(P_inv + info)
            P = 0.5 * (P + P.T)
            x = P @ (P_inv @ x + np.concatenate([w * g[t], np.zeros(3)]))
        xs[t], Ps[t] = x, P
    if mode == "streaming" or F < 2:
        return xs[:, :3].copy()
    out = xs.copy()
    for t in range(F - 2, -1, -1):
        C = Ps[t] @ A.T @ np.linalg.inv(Ps_pred[t + 1])
        out[t] = xs[t] + C @ (out[t + 1] - xs_pred[t + 1])
    return out[:, :3]
