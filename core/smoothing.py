"""Offline smoothing of a refined motion: a zero-phase Gaussian over time.

The refiner solves each frame's least squares with its neighbours held (core.refiner),
so keypoint noise reaches the pose frame by frame: on rendered takes the refined joints
shake by more than the truth moves (root-aligned acceleration error 16 m/s^2 on
reference_55_25, feet sliding 15 mm a contact frame). An offline capture has the whole
take, so a Gaussian of a few hundredths of a second, centred (no lag), takes the shake
out (docs/evaluation_grounding.md). Streaming has no future frames and is not smoothed.

Rotations are smoothed as unit quaternions, each joint's made one-signed along time
first (q and -q are the same turn), then renormalised: for the small spread of a few
frames this is the rotation average and stays inside the joint's motion.
"""
from __future__ import annotations

import numpy as np

from .rotations import matrix_to_quat, quat_to_matrix

# The offline capture's sigma (RefinerConfig.smooth_s, the --smooth options' and the Capture
# panel's default): measured on docs/evaluation_varied.md's rendered takes.
DEFAULT_SIGMA_S = 0.05


def one_signed(q: np.ndarray) -> np.ndarray:
    """(F, ..., 4) quaternions with each one's sign chosen to agree with its predecessor's."""
    q = np.array(q, dtype=np.float64)
    flips = np.einsum("t...k,t...k->t...", q[1:], q[:-1]) < 0
    sign = np.concatenate([np.ones((1,) + flips.shape[1:]), np.cumprod(np.where(flips, -1.0, 1.0), axis=0)])
    return q * sign[..., None]


def smooth_motion(local: np.ndarray, root: np.ndarray, fps: float, sigma_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (F, J, 3, 3) and pelvis positions (F, 3) -> the same smoothed over time
    by a Gaussian of sigma_s seconds (0 or a take shorter than 2 frames: unchanged). The
    ends are extended by their nearest frame."""
    sigma = float(sigma_s) * float(fps)
    if sigma <= 0 or len(root) < 2:
        return local, root
    # scipy on first use: the command line and the add-on's settings read DEFAULT_SIGMA_S at start-up.
    from scipy.ndimage import gaussian_filter1d
    q = gaussian_filter1d(one_signed(matrix_to_quat(local)), sigma, axis=0, mode="nearest")
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return quat_to_matrix(q), gaussian_filter1d(np.asarray(root, dtype=np.float64), sigma, axis=0, mode="nearest")
