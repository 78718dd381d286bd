"""Rotation representations and conversions, batched over leading axes.

Conventions used across the project (and nowhere else re-implemented):
- matrices act on column vectors: v' = R @ v;
- quaternions are (w, x, y, z), unit norm; conversions to quaternions return w >= 0;
- axis-angle is a 3-vector whose norm is the angle in radians;
- 6D is Zhou et al.'s continuous representation: the first two columns of R,
  laid out as (R[:, 0], R[:, 1]) -> shape (..., 6);
- Euler angles follow Blender's mathutils.Euler: the 3-vector is always the
  angles about (X, Y, Z), and the order names the sequence: "XYZ" rotates about
  X first, then Y, then Z, all about the fixed (parent) axes, so R = Rz @ Ry @ Rx.
"""
from __future__ import annotations

import numpy as np

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_EPS = 1e-12


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1),
                     np.stack([z, o, -x], -1),
                     np.stack([-y, x, o], -1)], -2)


# --- axis-angle ---------------------------------------------------------------

def axis_angle_to_matrix(aa: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, (..., 3) -> (..., 3, 3); exact near zero angle."""
    aa = np.asarray(aa, dtype=np.float64)
    theta = np.linalg.norm(aa, axis=-1)[..., None, None]
    k = _skew(aa)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    # Taylor terms near zero keep the result smooth and exact to float precision.
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a * k + b * (k @ k)


def matrix_to_axis_angle(R: np.ndarray) -> np.ndarray:
    return quat_to_axis_angle(matrix_to_quat(R))


# --- quaternions -------------------------------------------------------------

def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) (w, x, y, z) -> (..., 3, 3); the input is normalised first."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) with w >= 0 (Shepperd's method, branch per element)."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # Four candidate solutions; pick the numerically largest denominator.
    cand = np.stack([
        np.stack([1 + trace, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
        np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
        np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
        np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
    ], -2)
    diag = np.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return np.where(q[..., :1] < 0, -q, q)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (rotation b first, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], -1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def axis_angle_to_quat(aa: np.ndarray) -> np.ndarray:
    aa = np.asarray(aa, dtype=np.float64)
    theta = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < 1e-6
    # sin(theta/2)/theta, with its Taylor series near zero.
    k = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    return np.concatenate([np.cos(half), aa * k], -1)


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """(..., 4) -> (..., 3) with angle in [0, pi]."""
    q = quat_normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-8
    k = np.where(small, 2.0 / np.maximum(q[..., :1], _EPS), angle / np.where(small, 1.0, s))
    return q[..., 1:] * k


def quat_align_signs(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip quaternions along `axis` (time) so neighbours lie in one hemisphere.

    Needed before interpolating or baking keys: q and -q are one rotation but
    interpolate through a full turn."""
    q = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    # Flipping q_t by c_t = s_1 ... s_t, with s_k the sign of q_k . q_(k-1), makes every
    # neighbouring dot product |q_k . q_(k-1)|: one cumulative product, no loop.
    s = np.where(np.sum(q[1:] * q[:-1], axis=-1, keepdims=True) < 0, -1.0, 1.0)
    c = np.concatenate([np.ones_like(q[:1, ..., :1]), np.cumprod(s, axis=0)])
    return np.moveaxis(q * c, 0, axis)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation along the shorter arc; t broadcasts to (...,)."""
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    omega = np.arccos(dot)
    near = omega < 1e-6
    so = np.where(near, 1.0, np.sin(omega))
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * omega) / so)
    w1 = np.where(near, t, np.sin(t * omega) / so)
    return quat_normalize(w0 * q0 + w1 * q1)


# --- 6D (Zhou et al. 2019) ----------------------------------------------------

def matrix_to_rot6d(R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=np.float64)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], -1)


def rot6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt on the two 3-vectors; always returns a proper rotation."""
    d6 = np.asarray(d6, dtype=np.float64)
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), _EPS)
    a2 = a2 - np.sum(b1 * a2, -1, keepdims=True) * b1
    b2 = a2 / np.maximum(np.linalg.norm(a2, axis=-1, keepdims=True), _EPS)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], -1)


# --- Euler ----------------------------------------------------------------------

def _check_order(order: str) -> tuple[int, int, int]:
    if order not in EULER_ORDERS:
        raise ValueError(f"Euler order {order!r} is not one of {EULER_ORDERS}")
    return _AXIS[order[0]], _AXIS[order[1]], _AXIS[order[2]]


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation by `angle` (radians, shape (...,)) about coordinate axis 0, 1 or 2."""
    angle = np.asarray(angle, dtype=np.float64)
    return axis_rotations(np.full(angle.shape, axis), angle)


def axis_rotations(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis each, (...,) axes in {0, 1, 2} and angles -> (..., 3, 3)."""
    axes = np.asarray(axes, dtype=np.int64)
    angles = np.asarray(angles, dtype=np.float64)
    c, s = np.cos(angles), np.sin(angles)
    R = np.zeros(angles.shape + (3, 3))
    flat, a = R.reshape(-1, 3, 3), axes.ravel()
    i, j, n = (a + 1) % 3, (a + 2) % 3, np.arange(a.size)
    flat[n, a, a] = 1.0
    flat[n, i, i] = c.ravel()
    flat[n, j, j] = c.ravel()
    flat[n, j, i] = s.ravel()
    flat[n, i, j] = -s.ravel()
    return R


def euler_to_matrix(angles: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """(..., 3) angles about (X, Y, Z) applied in `order` -> (..., 3, 3)."""
    return _euler_to_matrix(angles, *_check_order(order))


def matrix_to_euler(R: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """Inverse of euler_to_matrix: angles about (X, Y, Z); the angle about the
    order's middle axis lies in [-pi/2, pi/2].

    At gimbal lock (middle angle +-90 degrees) the last angle is set to zero and
    the first absorbs the remaining freedom, so the matrix round trip holds."""
    return _matrix_to_euler(R, *_check_order(order))


def euler_to_matrix_per_joint(angles: np.ndarray, orders: list[str] | tuple[str, ...]) -> np.ndarray:
    """(..., J, 3) angles with one Euler order per joint -> (..., J, 3, 3)."""
    return _euler_to_matrix(angles, *_order_axes(orders))


def matrix_to_euler_per_joint(R: np.ndarray, orders: list[str] | tuple[str, ...]) -> np.ndarray:
    """(..., J, 3, 3) -> (..., J, 3) angles, one Euler order per joint (as matrix_to_euler)."""
    return _matrix_to_euler(R, *_order_axes(orders))


def _order_axes(orders) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint, the axes of its order's first, second and third rotation, (J,) each."""
    return tuple(np.array(a) for a in zip(*(_check_order(o) for o in orders)))


def _entry(M: np.ndarray, row, col) -> np.ndarray:
    """M[..., row, col]; row, col ints, or int arrays with one entry per joint (the last
    leading axis)."""
    if np.ndim(row) == 0 and np.ndim(col) == 0:
        return M[..., row, col]
    return M[..., np.arange(len(row)), row, col]


def _component(v: np.ndarray, axis) -> np.ndarray:
    """v[..., axis]; axis an int, or an int array with one entry per joint."""
    return v[..., axis] if np.ndim(axis) == 0 else v[..., np.arange(len(axis)), axis]


def _euler_to_matrix(angles, i, j, k):
    """Euler angles about axes (i, j, k) applied in that order (ints, or int arrays per joint)."""
    angles = np.asarray(angles, dtype=np.float64)

    def about(axis):
        return axis_rotations(np.broadcast_to(axis, angles.shape[:-1]), _component(angles, axis))
    return about(k) @ about(j) @ about(i)


def _matrix_to_euler(R, i, j, k):
    """Inverse of _euler_to_matrix (see matrix_to_euler); i, j, k ints or int arrays per joint."""
    R = np.asarray(R, dtype=np.float64)
    # +1 for cyclic orders (XYZ, YZX, ZXY), -1 for the others.
    s = np.where((np.asarray(j) - i) % 3 == 1, 1.0, -1.0)
    cos_b = np.hypot(_entry(R, i, i), _entry(R, j, i))
    b = np.arctan2(-s * _entry(R, k, i), cos_b)          # well conditioned even near +-90 degrees
    locked = cos_b < 1e-9
    # Gimbal lock: R = Rk(c) Rj(+-90) Ri(a) depends on a -/+ c only; aim for c = 0.
    a = np.where(locked, np.arctan2(-s * _entry(R, j, k), _entry(R, j, j)),
                 np.arctan2(s * _entry(R, k, j), _entry(R, k, k)))
    # The last angle from what remains, so euler_to_matrix(result) == R to rounding.
    shape = R.shape[:-2]
    rest = R @ np.swapaxes(axis_rotations(np.broadcast_to(i, shape), a), -1, -2) \
        @ np.swapaxes(axis_rotations(np.broadcast_to(j, shape), b), -1, -2)
    k1, k2 = (np.asarray(k) + 1) % 3, (np.asarray(k) + 2) % 3
    c = np.arctan2(_entry(rest, k2, k1), _entry(rest, k1, k1))
    out = np.empty(shape + (3,))
    if np.ndim(i) == 0:
        out[..., i], out[..., j], out[..., k] = a, b, c
    else:
        joint = np.arange(len(i))
        out[..., joint, i], out[..., joint, j], out[..., joint, k] = a, b, c
    return out


# --- helpers -------------------------------------------------------------------

def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) of rotation matrices, (..., 3, 3) -> (...)."""
    R = np.asarray(R, dtype=np.float64)
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    # atan2(sin, cos) stays accurate near 0 and pi, where arccos loses half the digits.
    sin = 0.5 * np.linalg.norm(np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                                         R[..., 1, 0] - R[..., 0, 1]], -1), axis=-1)
    return np.arctan2(sin, cos)


def angle_between(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """Geodesic distance (radians) between two batches of rotation matrices."""
    return rotation_angle(np.swapaxes(R1, -1, -2) @ R2)


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """Project (..., 3, 3) matrices onto SO(3) (SVD, determinant fixed to +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def rotation_between_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking direction a onto direction b, (..., 3) -> (..., 3, 3)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, -1, keepdims=True)
    angle = np.arctan2(s, c)
    # Opposite vectors: any axis orthogonal to a works.
    ortho = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    axis = np.where(s < 1e-9, ortho, axis)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis_angle_to_matrix(axis * angle)
