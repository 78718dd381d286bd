"""Accuracy metrics of the paper (and the usual ones beside them).

All take joint sequences (F, J, 3) in metres and return millimetres, metres
per second squared, or fractions, averaged over frames and joints.
"""
from __future__ import annotations

import numpy as np

from .acceleration import second_difference
from .grounding import FOOT_JOINTS, sole_heights
from .rotations import angle_between
from .skeleton import JOINT_INDEX

TORSO = (JOINT_INDEX["left_shoulder"], JOINT_INDEX["right_hip"])   # torso size: shoulder to opposite hip


def root_aligned(joints: np.ndarray) -> np.ndarray:
    return joints - joints[:, :1]


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean per-joint position error after aligning the roots (pelvis), mm."""
    return float(np.linalg.norm(root_aligned(pred) - root_aligned(gt), axis=-1).mean() * 1000)


def procrustes_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per frame: the similarity transform (scale, rotation, translation) of pred best fitting gt."""
    mu_p, mu_g = pred.mean(1, keepdims=True), gt.mean(1, keepdims=True)
    p, g = pred - mu_p, gt - mu_g
    H = np.swapaxes(p, 1, 2) @ g
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones_like(S)
    D[:, -1] = d
    R = (U * D[:, None, :]) @ Vt
    scale = (S * D).sum(1) / np.maximum((p ** 2).sum((1, 2)), 1e-12)
    return scale[:, None, None] * p @ R + mu_g


def pa_mpjpe(pred: np.ndarray, gt: np.ndarray) -> float:
    return float(np.linalg.norm(procrustes_align(pred, gt) - gt, axis=-1).mean() * 1000)


def pck(pred: np.ndarray, gt: np.ndarray, fraction: float = 0.2) -> float:
    """Share of joints within `fraction` of the torso size (root aligned), in percent."""
    torso = np.linalg.norm(gt[:, TORSO[0]] - gt[:, TORSO[1]], axis=-1)[:, None]
    err = np.linalg.norm(root_aligned(pred) - root_aligned(gt), axis=-1)
    return float((err < fraction * torso).mean() * 100)


def acceleration(joints: np.ndarray, fps: float) -> np.ndarray:
    """One-frame second differences: the acceleration error as the literature reports it
    (HybridCap, TransPose), not the IMU terms' +-1/15 s span."""
    return second_difference(joints, fps, 1)


def accel_error(pred: np.ndarray, gt: np.ndarray, fps: float) -> float:
    """Mean difference of joint accelerations (root aligned), m/s^2."""
    return float(np.linalg.norm(acceleration(root_aligned(pred), fps) - acceleration(root_aligned(gt), fps),
                                axis=-1).mean())


def jitter(joints: np.ndarray, fps: float) -> float:
    """Mean jerk magnitude (root aligned), in 100 m/s^3 (as TransPose reports it)."""
    j = root_aligned(joints)
    jerk = (j[3:] - 3 * j[2:-1] + 3 * j[1:-2] - j[:-3]) * fps ** 3
    return float(np.linalg.norm(jerk, axis=-1).mean() / 100)


def rotation_errors_deg(pred_local: np.ndarray, gt_local: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) local rotations of the same skeleton -> (F, J) geodesic angles between them,
    in degrees: what MPJPE does not see of the joints whose turn moves no joint (head, hands, feet)."""
    return np.degrees(angle_between(pred_local, gt_local))


def torso_lean_mm(pred: np.ndarray, gt: np.ndarray, scale_free: bool = False) -> float:
    """The torso's mean signed lean error along the camera axis, mm: the neck relative to the
    pelvis, (F, 24, 3) camera-frame joints against the truth's (negative: towards the camera).
    scale_free: the captured torso taken at the truth's length, so only its direction counts.
    Before a pitched camera an upright torso reaches along the camera axis (sin(pitch) of its
    length), and a performer sized a few per cent large reads as that many per cent of it of
    "lean" without leaning at all."""
    neck, pelvis = JOINT_INDEX["neck"], JOINT_INDEX["pelvis"]
    p, q = pred[:, neck] - pred[:, pelvis], gt[:, neck] - gt[:, pelvis]
    if scale_free:
        p = p * (np.linalg.norm(q, axis=-1) / np.linalg.norm(p, axis=-1))[:, None]
    return float((p - q)[:, 2].mean() * 1000)


def summary(pred: np.ndarray, gt: np.ndarray, fps: float) -> dict:
    return {"mpjpe_mm": mpjpe(pred, gt), "pa_mpjpe_mm": pa_mpjpe(pred, gt), "pck_0.2": pck(pred, gt),
            "accel_err": accel_error(pred, gt, fps), "jitter": jitter(pred, fps)}


# --- grounding: the feet against the floor (core.grounding) ---------------------------------

def foot_skating(joints_world: np.ndarray, contacts: np.ndarray) -> float:
    """mm of horizontal motion per contact frame: each foot's ankle-and-ball midpoint,
    frame to frame, over the frames `contacts` (F, 2) marks planted (Y-up world)."""
    p = joints_world[:, np.array(FOOT_JOINTS)].mean(2)[..., [0, 2]]         # (F, 2, 2) across the floor
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1)                      # (F-1, 2)
    both = contacts[1:] & contacts[:-1]
    return float(step[both].mean() * 1000) if both.any() else float("nan")


def floor_penetration(joints_world: np.ndarray, clearance: np.ndarray) -> float:
    """Mean depth (mm) of the soles below the floor y = 0 over all frames and feet (0 above it)."""
    h = sole_heights(joints_world, np.array([0.0, 1.0, 0.0]), clearance)
    return float(np.maximum(-h, 0.0).mean() * 1000)


def contact_scores(pred: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Precision and recall (%) of predicted contacts (F, 2) against the truth's."""
    tp = (pred & truth).sum()
    return (float(100 * tp / pred.sum()) if pred.sum() else float("nan"),
            float(100 * tp / truth.sum()) if truth.sum() else float("nan"))
