"""Augmentations of retargeted motions: mirroring, time scaling, heading, body proportions;
and motion the dance clips lack: two clips' upper and lower bodies combined, joints perturbed
inside their limits, torso leans and turns (squats: training.motion_edits.squat)."""
from __future__ import annotations

from itertools import pairwise

import numpy as np

from core.joint_limits import LIMITS_RAD
from core.motion import Motion
from core.rotations import axis_angle_to_matrix, axis_rotation, euler_to_matrix_per_joint, matrix_to_euler_per_joint
from core.skeleton import ANCESTORS, EULER_ORDER, JOINT_INDEX, KEY_BONES, MIRROR, PARENTS

from . import motion_edits

_FLIP = np.diag([-1.0, 1.0, 1.0])


def mirror(m: Motion) -> Motion:
    """Left-right mirror image (about the YZ plane). Needs a symmetric rest skeleton."""
    local = _FLIP @ m.local_rots[:, MIRROR] @ _FLIP
    root = (m.trans + m.rest_joints[0]) @ _FLIP - m.rest_joints[0]
    rest = m.rest_joints[MIRROR] @ _FLIP
    return Motion(local, root, m.fps, rest, m.frame, {**m.meta, "mirrored": True})


def time_scale(m: Motion, speed: float) -> Motion:
    """Play `speed` times faster (or slower), same frame rate."""
    fast = Motion(m.local_rots, m.trans, m.fps * speed, m.rest_joints, m.frame, dict(m.meta))
    out = fast.resampled(m.fps)
    out.meta["speed"] = speed
    return out


def rotate_heading(m: Motion, angle: float) -> Motion:
    """Turn the whole performance about the vertical axis through the world origin."""
    R = axis_rotation(1, angle)
    local = m.local_rots.copy()
    local[:, 0] = R @ local[:, 0]
    trans = (m.trans + m.rest_joints[0]) @ R.T - m.rest_joints[0]
    return Motion(local, trans, m.fps, m.rest_joints, m.frame, dict(m.meta))


# Which key bone scales each joint's offset from its parent.
_OFFSET_GROUP = {}
for _name, _segments in KEY_BONES:
    for _a, _b in _segments:
        _OFFSET_GROUP[JOINT_INDEX[_b]] = _name


def scale_body(rest_joints: np.ndarray, height: float, bones: dict[str, float]) -> np.ndarray:
    """A rest skeleton scaled by `height` overall and by bones[key bone] per segment group."""
    rest = np.asarray(rest_joints, dtype=np.float64)
    out = np.empty_like(rest)
    out[0] = rest[0] * height
    for j in range(1, len(rest)):
        f = height * bones.get(_OFFSET_GROUP.get(j, ""), 1.0)
        out[j] = out[PARENTS[j]] + f * (rest[j] - rest[PARENTS[j]])
    return out


def random_body(rng: np.random.Generator, rest_joints: np.ndarray) -> np.ndarray:
    """Human-range proportions: height +-12 %, each key bone group +-8 % on top (both sides alike)."""
    return scale_body(rest_joints, rng.uniform(0.88, 1.12), {name: rng.uniform(0.92, 1.08) for name, _ in KEY_BONES})


# ---- wider motion: what the dance clips lack (GenerationConfig's combine, perturb, lean, squat, turn) ----

# The upper body: spine1 and everything above it; the rest (pelvis, legs) is the lower body.
UPPER_BODY = np.flatnonzero(ANCESTORS[:, JOINT_INDEX["spine1"]])
LOWER_BODY = np.setdiff1d(np.arange(len(PARENTS)), UPPER_BODY)
_FEET = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
_SPINE = [JOINT_INDEX[n] for n in ("spine1", "spine2", "spine3")]


def combine_bodies(upper: Motion, lower: Motion, upper_start: int = 0) -> Motion:
    """The upper body (spine1 and above, local rotations) of `upper` from frame `upper_start` on,
    on the lower body of `lower`: its pelvis rotation, root path and legs, and its skeleton.

    The upper body's local rotations keep their relation to the pelvis, so it turns with the
    lower clip's hips. Both clips must share a frame rate; the result is as long as the shorter."""
    if abs(upper.fps - lower.fps) > 1e-9:
        raise ValueError(f"combine_bodies needs one frame rate, not {upper.fps} and {lower.fps}")
    n = min(len(lower), len(upper) - upper_start)
    if n <= 0:
        raise ValueError(f"upper_start {upper_start} leaves no frames of a {len(upper)}-frame clip")
    local = lower.local_rots[:n].copy()
    local[:, UPPER_BODY] = upper.local_rots[upper_start:upper_start + n][:, UPPER_BODY]
    meta = {**lower.meta, "upper_body_from": str(upper.meta.get("source", "another clip"))}
    return Motion(local, lower.trans[:n].copy(), lower.fps, lower.rest_joints, lower.frame, meta)


def _smooth_noise(rng: np.random.Generator, n: int, shape: tuple, frames: float) -> np.ndarray:
    """(n, *shape) noise of unit standard deviation that varies over about `frames` frames."""
    from scipy.ndimage import gaussian_filter1d
    white = rng.normal(size=(n + int(6 * frames),) + shape)
    smooth = gaussian_filter1d(white, max(frames, 1e-3), axis=0, mode="wrap")[:n]
    return smooth / np.sqrt(np.mean(smooth ** 2, axis=0, keepdims=True) + 1e-12)


def perturb_joints(m: Motion, rng: np.random.Generator, sigma_deg: float = 8.0, smooth_s: float = 1.0,
                   joints=None) -> Motion:
    """Each joint's Euler angles (core.skeleton.EULER_ORDER, as the refiner's) moved by smooth
    random offsets (standard deviation `sigma_deg`, varying over about `smooth_s`), kept inside
    core.joint_limits: an angle inside its range stays inside, one the clip already has outside
    it goes no further out. The root is raised or lowered frame by frame so the lowest foot
    point keeps its height above the floor (feet on the floor stay there)."""
    joints = np.arange(1, len(PARENTS)) if joints is None else np.asarray(joints)
    if np.any(joints == 0):
        raise ValueError("perturb_joints moves joints 1-23; the root is not a joint with limits")
    n = len(m)
    angles = matrix_to_euler_per_joint(m.local_rots[:, joints], [EULER_ORDER[j] for j in joints])
    lo, hi = LIMITS_RAD[joints - 1, :, 0], LIMITS_RAD[joints - 1, :, 1]
    delta = np.radians(sigma_deg) * _smooth_noise(rng, n, (len(joints), 3), smooth_s * m.fps)
    moved = np.clip(angles + delta, np.minimum(lo, angles), np.maximum(hi, angles))
    local = m.local_rots.copy()
    local[:, joints] = euler_to_matrix_per_joint(moved, [EULER_ORDER[j] for j in joints])
    out = Motion(local, m.trans.copy(), m.fps, m.rest_joints, m.frame, {**m.meta, "perturbed_deg": sigma_deg})
    out.trans[:, 1] += m.joints[:, _FEET, 1].min(1) - out.joints[:, _FEET, 1].min(1)
    return out


def _spine_turned(local: np.ndarray, axis: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Local rotations with spine1-3 turned by alpha / 3 each (F,) about `axis` (F, 3), given in
    the pelvis's frame: spine3 and everything above it turns by alpha relative to the pelvis."""
    step = axis_angle_to_matrix((alpha / len(_SPINE))[:, None] * axis)
    out = local.copy()
    rel = np.broadcast_to(np.eye(3), (len(local), 3, 3))       # the parent relative to the pelvis
    for j in _SPINE:
        out[:, j] = np.swapaxes(rel, -1, -2) @ step @ rel @ local[:, j]   # the turn in the parent's frame
        rel = rel @ out[:, j]
    return out


def _neck_in_pelvis(local: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(F, 3) the neck joint minus the pelvis, in the pelvis's frame (only the spine moves it)."""
    chain = [0] + _SPINE + [JOINT_INDEX["neck"]]
    p = np.zeros((len(local), 3))
    R = np.broadcast_to(np.eye(3), (len(local), 3, 3))
    for parent, child in pairwise(chain):
        p = p + R @ (rest[child] - rest[parent])
        if child != chain[-1]:
            R = R @ local[:, child]
    return p


def _turned_angle(v0: np.ndarray, v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle (F,) from v0 to v about `axis` ((3,) or (F, 3)), both seen along it."""
    axis = np.broadcast_to(axis, v0.shape)
    a0 = v0 - np.sum(v0 * axis, 1, keepdims=True) * axis
    a = v - np.sum(v * axis, 1, keepdims=True) * axis
    return np.arctan2(np.sum(np.cross(a0, a) * axis, 1), np.sum(a0 * a, 1))


def lean_axis(m: Motion, forward_deg: float, side_deg: float) -> np.ndarray:
    """(F, 3) world axis of a lean: about the performer's horizontal left-right line (the
    pelvis's X, levelled) for forward, about their horizontal facing direction for the side."""
    X = m.local_rots[:, 0] @ np.array([1.0, 0.0, 0.0])
    left = X * [1.0, 0.0, 1.0]
    left /= np.maximum(np.linalg.norm(left, axis=1, keepdims=True), 1e-9)
    facing = np.cross(left, [0.0, 1.0, 0.0])
    vec = np.radians(forward_deg) * left - np.radians(side_deg) * facing
    return vec / max(np.hypot(np.radians(forward_deg), np.radians(side_deg)), 1e-12)


def lean(m: Motion, forward_deg: float, side_deg: float = 0.0, start_s: float = 0.0,
         length_s: float | None = None, ramp_s: float = 0.5) -> Motion:
    """The torso leant from the pelvis: `forward_deg` forward (positive: the way the performer
    faces) and `side_deg` sideways (positive: to their left), together one lean of
    hypot(forward, side) degrees about one horizontal axis (lean_axis: levelled from the
    pelvis, as the retargeted pelvis is pitched). The bend is spread evenly over spine1, spine2
    and spine3, sized frame by frame so that the neck-pelvis line, seen along that axis, turns
    by exactly the lean. Inside a window from `start_s` (to the clip's end when `length_s` is
    None) with smooth ramps of `ramp_s`; the pelvis, legs and root stay."""
    length_s = len(m) / m.fps - start_s if length_s is None else length_s
    w = motion_edits.window_weight(len(m), m.fps, start_s, length_s, ramp_s)
    theta = float(np.radians(np.hypot(forward_deg, side_deg)))
    meta = {**m.meta, "lean_deg": (forward_deg, side_deg)}
    if theta == 0.0:
        return Motion(m.local_rots.copy(), m.trans.copy(), m.fps, m.rest_joints, m.frame, meta)
    axis = np.einsum("fba,fb->fa", m.local_rots[:, 0], lean_axis(m, forward_deg, side_deg))   # pelvis frame
    target = theta * w
    v0 = _neck_in_pelvis(m.local_rots, m.rest_joints)

    def miss(alpha):
        return _turned_angle(v0, _neck_in_pelvis(_spine_turned(m.local_rots, axis, alpha), m.rest_joints), axis) - target

    # Secant steps per frame: the neck-pelvis line turns by about 0.6 of the spine's turn.
    a_prev, a = target, target / 0.6
    f_prev, f = miss(a_prev), miss(a)
    for _ in range(8):
        slope = f - f_prev
        ok = np.abs(slope) > 1e-12
        a_next = np.where(ok, a - f * (a - a_prev) / np.where(ok, slope, 1.0), a)
        a_prev, f_prev, a = a, f, a_next
        f = miss(a)
    local = _spine_turned(m.local_rots, axis, a)
    return Motion(local, m.trans.copy(), m.fps, m.rest_joints, m.frame, meta)


def turn(m: Motion, degrees: float, start_s: float = 1.0, duration_s: float = 1.5) -> Motion:
    """The performer turns by `degrees` about the vertical (positive: to their left, seen from
    above counter-clockwise) over `duration_s` from `start_s` and stays turned: a root yaw ramp,
    about the vertical through the pelvis where the turn begins, so the rest of the path turns
    with them. Towards or away from a camera depends on where it stands (training.cameras)."""
    n = len(m)
    u = np.clip((np.arange(n) / m.fps - start_s) / max(duration_s, 1e-9), 0.0, 1.0)
    R = axis_rotation(1, np.radians(degrees) * u * u * (3 - 2 * u))
    local = m.local_rots.copy()
    local[:, 0] = R @ local[:, 0]
    root = m.trans + m.rest_joints[0]
    i0 = min(max(round(start_s * m.fps), 0), n - 1)
    centre = root[i0] * [1.0, 0.0, 1.0]
    root = centre + np.einsum("fij,fj->fi", R, root - centre)
    return Motion(local, root - m.rest_joints[0], m.fps, m.rest_joints, m.frame, {**m.meta, "turn_deg": degrees})
