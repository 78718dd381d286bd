"""Physical joint limits for the refiner's Euler angles, in degrees.

Angles are about the joint's rest-frame axes (core.skeleton: X to the
performer's left, Y up, Z forward), in each joint's order from
core.skeleton.EULER_ORDER, so for example a positive X angle bends the spine
forward and a negative one swings the thigh forward. Ranges follow common
biomechanics tables, widened a little for dance (a dancer's hip and spine go
further than a clinic's), and then to hold what the training motions do on
this template: the retarget (core.retarget) sets a standing CMU performer's
spine3 at about -44 degrees X, spine1 at -35 and the collars at +30 X / -31 Y
(the template's rest pose is not anatomical neutral), so every range covers
the CMU ASF train split's 0.5-99.5 percentiles with 5-10 degrees to spare
(tests/test_refiner.py checks the shipped demo take's truth lies inside).
Limits the truth exceeds make the refiner bend the nearest free joint instead:
the spine3 and spine1 clamps leaned every torso towards the camera (issue 13).
Each order's middle angle stays inside +-85 degrees, away from gimbal lock. Right-side joints mirror the left (Y and Z
ranges flip sign).
"""
from __future__ import annotations

import numpy as np

from .rotations import angle_between, euler_to_matrix_per_joint, matrix_to_euler_per_joint
from .skeleton import EULER_ORDER, JOINT_NAMES

# joint: ((x_min, x_max), (y_min, y_max), (z_min, z_max)) for the left side / midline
_LEFT_AND_MIDLINE = {
    "spine1": ((-75, 60), (-35, 35), (-30, 30)),
    "spine2": ((-30, 45), (-35, 35), (-30, 30)),
    "spine3": ((-60, 45), (-35, 35), (-25, 25)),
    "neck": ((-50, 60), (-70, 70), (-45, 45)),
    "head": ((-45, 45), (-60, 60), (-35, 35)),
    "left_hip": ((-135, 35), (-50, 50), (-35, 85)),        # X: -flexion (leg forward); Z: +abduction
    "left_knee": ((-10, 155), (-25, 25), (-10, 10)),        # X: +flexion (shank back)
    "left_ankle": ((-70, 60), (-45, 55), (-30, 30)),       # X: +plantarflexion (toes down)
    "left_foot": ((-60, 60), (-25, 25), (-10, 15)),
    "left_collar": ((-20, 45), (-45, 25), (-20, 35)),      # Z: +elevation (shrug)
    "left_shoulder": ((-85, 85), (-140, 70), (-140, 125)), # X: twist; Y: -forward flexion; Z: +raise
    "left_elbow": ((-90, 90), (-155, 5), (-30, 30)),       # Y: -flexion (forearm forward)
    "left_wrist": ((-105, 70), (-85, 85), (-45, 45)),
    "left_hand": ((-45, 55), (-95, 95), (-45, 55)),
}


def _mirror(limits):
    (x, y, z) = limits
    return (x, (-y[1], -y[0]), (-z[1], -z[0]))


def limits_deg() -> np.ndarray:
    """(23, 3, 2) min/max in degrees for joints 1..23 (the root is unbounded)."""
    rows = []
    for name in JOINT_NAMES[1:]:
        if name.startswith("right_"):
            rows.append(_mirror(_LEFT_AND_MIDLINE["left_" + name[6:]]))
        else:
            rows.append(_LEFT_AND_MIDLINE[name])
    return np.array(rows, dtype=np.float64)


LIMITS_RAD = np.radians(limits_deg())


def clip_to_limits(angles: np.ndarray, limits: np.ndarray = LIMITS_RAD) -> np.ndarray:
    """(..., 23, 3) angles clipped into [min, max] (a hair inside, for strict bounds)."""
    eps = 1e-6
    return np.clip(angles, limits[..., 0] + eps, limits[..., 1] - eps)


def outside_limits_deg(local_rots: np.ndarray) -> np.ndarray:
    """(F, 24, 3, 3) local rotations -> (F, 23) degrees from each joint's rotation to the nearest
    one inside the limits (its Euler angles clipped), joints 1..23; 0 inside. How far a motion's
    truth lies outside what the refiner may reach (a twisted retarget reads 100 degrees and more)."""
    local = local_rots[:, 1:]
    order = EULER_ORDER[1:]
    inside = euler_to_matrix_per_joint(clip_to_limits(matrix_to_euler_per_joint(local, order)), order)
    return np.degrees(angle_between(local, inside))
