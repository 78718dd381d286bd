"""The paper's hybrid motion optimisation: per-frame least squares over Euler
joint angles inside physical limits, initialised from the network.

    E = w_3d E_3D + w_2d E_2D + w_acc E_acc + w_ori E_ori      (defaults 10, 1, 10, 30)
        + w_contact E_contact + w_prior E_prior                  (10, 1)

- E_3D: the network's pose, as its pelvis (camera frame, with the weight of all 24
  joints) and every other joint relative to the pelvis;
- E_2D: markers reprojected onto the detected keypoints (Z=1 plane), weighted
  by confidence;
- E_acc: sensor-site accelerations match the measured ones for observed IMUs
  (trust gamma per frame) and the network's estimates for the other sites;
- E_ori: observed IMUs' bone orientations match;
- E_contact (offline, where core.grounding found the floor): a foot in contact stays
  at its place on the floor (no sliding, no sinking), and no foot goes through it;
- E_prior (not in the paper): the chains' ends (head, wrists, hands, ankles, feet; PRIOR_JOINTS)
  near the network's angles, which the other terms hardly constrain.
Each term is normalised by a typical error (sigma_*, listed in RefinerConfig)
before the paper's weights apply, so the weights mean the same whatever the
units. Parameters per frame: 23 x 3 Euler angles (core.skeleton.EULER_ORDER)
bounded by core.joint_limits, a root rotation (3 Euler angles relative to the
network's root rotation) and the root position. Jacobians are analytic: a
change of one angle turns everything below that joint about the angle's axis.

Accelerations are second differences over +-n frames (n = acc_span_s x fps,
1/15 s by default; see Refiner.span). Streaming: frame t is solved with t-n
and t-2n fixed (a backward difference for the acceleration at t-n). Offline:
sweeps over the sequence, each frame solved with the others held (the three
accelerations it enters), so every problem stays one frame big and the cost
linear in the sequence length.

Frames whose problems share nothing are solved side by side, one numpy call for
the batch (Pose, the terms and bounded_lm all carry a leading frame axis): the n
consecutive frames of streaming, and in an offline sweep up to SWEEP_BATCH of the
frames t with the same (t // n) mod 3. Each frame's solution is the one it would get
alone (tests/test_refiner.py); batching only cuts the per-call overhead, which was
most of a one-frame solve's cost.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise

import numpy as np
from scipy.linalg.lapack import dposv
from scipy.optimize import least_squares

from .acceleration import ACC_SPAN_S, span_frames
from .grounding import FOOT_JOINTS, sole_clearance
from .imu_sites import ImuSites
from .joint_limits import LIMITS_RAD, clip_to_limits
from .kinematics import forward_kinematics
from .markers import MarkerSet
from .rotations import (
    axis_rotations,
    euler_to_matrix,
    euler_to_matrix_per_joint,
    matrix_to_euler,
    matrix_to_euler_per_joint,
)
from .skeleton import ANCESTORS, EULER_ORDER, JOINT_INDEX, NUM_JOINTS, PARENTS
from .smoothing import DEFAULT_SIGMA_S

_AXIS = {"X": 0, "Y": 1, "Z": 2}
ROOT_ORDER = "XYZ"
NP = 3 * (NUM_JOINTS - 1) + 6                     # parameters per frame, in this order:
JOINT_ANGLES = slice(0, 3 * (NUM_JOINTS - 1))      # each non-root joint's three Euler angles
ROOT_ANGLES = slice(NP - 6, NP - 3)                 # the root's turn from the network's root rotation
ROOT_TRANSLATION = slice(NP - 3, NP)                # the pelvis in the camera frame


@dataclass
class RefinerConfig:
    w_3d: float = 10.0
    w_2d: float = 1.0
    w_acc: float = 10.0
    w_ori: float = 30.0
    sigma_3d: float = 0.10        # m: the network's joints are good to about this
    sigma_2d: float = 0.005       # Z=1 plane units (~3 px at f = 600 px)
    sigma_acc: float = 30.0       # m/s^2 (TransPose's acceleration scale)
    sigma_ori: float = 0.05       # Frobenius norm (~3 degrees)
    gamma_observed: float = 1.0   # trust in measured accelerations
    gamma_network: float = 0.1    # trust in the network's accelerations of unobserved sites
    iterations: int = 4           # the paper's 4 LM iterations
    solver: str = "lm"            # "lm": bounded Levenberg-Marquardt below; "scipy": least_squares (trf)
    damping: float = 0.3          # lm: initial damping, relative to diag(J^T J) (see bounded_lm). 1.0 held
                                  # the 4 iterations short of the optimum: the forearms' E_ori turned the
                                  # spine on the way (upright take, camera pitched 12 down: -15.1 mm of
                                  # lean; 0.3: -11.5); synthetic test split 59.6 -> 58.9 mm
                                  # (docs/evaluation_varied.md, seventeenth session)
    sweeps: int = 1               # offline: centred passes after the streaming one
    workers: int = 1              # offline: processes, each solving one window of the sequence
    window_overlap: int = 30      # offline with workers: frames shared by neighbouring windows
    fps: float = 60.0
    acc_span_s: float = ACC_SPAN_S  # E_acc compares accelerations over +-span (rounded to frames, >= 1)
    w_contact: float = 10.0       # E_contact (0: off)
    sigma_contact: float = 0.02   # m: a planted foot's allowed drift, and a sole's below the floor
    w_prior: float = 1.0          # E_prior (0: off): E_2D's weight, so a hand's or foot's keypoints
    sigma_prior: float = 0.17     # rad (10 degrees, about the network's error on the feet) move the
                                  # ends only where several of them agree
    smooth_s: float = DEFAULT_SIGMA_S  # offline: the solved motion smoothed by a centred Gaussian of
                                       # this sigma (seconds; core.smoothing; 0: off). Streaming never is


@dataclass
class FrameObservations:
    """What the refiner matches at one frame (all in the camera frame)."""
    joints: np.ndarray            # (24, 3) network joints
    keypoints: np.ndarray         # (M, 2) canonical
    confidence: np.ndarray        # (M,)
    imu_ori: np.ndarray           # (N, 3, 3) observed bone orientations
    imu_observed: np.ndarray      # (N,) bool
    site_acc: np.ndarray          # (S, 3) target acceleration of every site in `all_sites`
    site_trust: np.ndarray        # (S,) gamma per site (0 = no acceleration term)
    foot_targets: np.ndarray | None = None   # (2, 2, 3) planted feet's ankle and ball (NaN: not in contact)
    up: np.ndarray | None = None             # (3,) the world's up; with floor, E_contact applies
    floor: float = 0.0                       # the floor's height along up (from the camera centre)


OWNER = np.concatenate([np.repeat(np.arange(1, NUM_JOINTS), 3), np.zeros(3, int)])   # joint of each angle
ANGLE_ANCESTORS = ANCESTORS[:, OWNER]              # (24, 72): the angles that move each joint


# Axis index (0 x, 1 y, 2 z) of each joint's first, second and third Euler rotation.
ORDER_AXES = np.array([[_AXIS[c] for c in (ROOT_ORDER if j == 0 else EULER_ORDER[j])] for j in range(NUM_JOINTS)])
_UNIT = np.eye(3)
# The parameter of each joint's first, second and third Euler rotation, (24, 3): a joint's
# three angles are stored about X, Y and Z.
SLOT_PARAMS = np.array([[(ROOT_ANGLES.start if j == 0 else 3 * (j - 1)) + a for a in ORDER_AXES[j]]
                        for j in range(NUM_JOINTS)])


class Pose:
    """Forward kinematics of a batch of parameter vectors (B, NP), one pose per frame, with
    what the Jacobian needs (computed when first asked for: the residuals of a refused step
    never need it).

    Batched over frames and joints: building a Pose is the refiner's inner loop, run once per
    residual evaluation, and every frame of a batch shares its numpy calls."""

    def __init__(self, params: np.ndarray, rest: np.ndarray, root_init: np.ndarray):
        B = len(params)
        self.params, self.trans = params, params[:, ROOT_TRANSLATION]
        # Euler order "ABC" is R = R_C @ R_B @ R_A (A applied first), as in rotations.euler_to_matrix.
        R = axis_rotations(np.broadcast_to(ORDER_AXES, (B,) + ORDER_AXES.shape), params[:, SLOT_PARAMS])  # (B, 24, 3, 3, 3)
        self._R3, self._R32 = R[:, :, 2], R[:, :, 2] @ R[:, :, 1]
        local = self._R32 @ R[:, :, 0]
        local[:, 0] = root_init @ local[:, 0]
        self.local, self.root_init, self.rest = local, root_init, rest
        self.G, self.J = forward_kinematics(local, rest, self.trans - rest[0])      # the root at trans

    def take(self, rows: np.ndarray) -> Pose:
        """The same poses for a subset of the batch (no kinematics recomputed)."""
        pose = object.__new__(Pose)
        for name in ("params", "trans", "_R3", "_R32", "local", "root_init", "G", "J"):
            setattr(pose, name, getattr(self, name)[rows])
        pose.rest = self.rest
        return pose

    @cached_property
    def axes(self) -> np.ndarray:
        """World axis of every angle, (B, 72, 3) in parameter order: angle 3 turns about base e3,
        angle 2 about base R3 e2, angle 1 about base R3 R2 e1 (base: the parent's global frame;
        the root's is root_init)."""
        base = self.G[:, np.maximum(PARENTS, 0)]
        base[:, 0] = self.root_init
        e1, e2, e3 = (_UNIT[ORDER_AXES[:, k]][..., None] for k in range(3))     # (24, 3, 1)
        axes = np.empty(base.shape)                                              # (B, 24, axis, 3)
        n = np.arange(NUM_JOINTS)
        axes[:, n, ORDER_AXES[:, 2]] = (base @ e3)[..., 0]
        axes[:, n, ORDER_AXES[:, 1]] = (base @ (self._R3 @ e2))[..., 0]
        axes[:, n, ORDER_AXES[:, 0]] = (base @ (self._R32 @ e1))[..., 0]
        return np.concatenate([axes[:, 1:].reshape(len(base), -1, 3), axes[:, 0]], axis=1)

    @cached_property
    def pivots(self) -> np.ndarray:
        """The point each angle turns about (its joint), (B, 72, 3)."""
        return np.concatenate([np.repeat(self.J[:, 1:], 3, 1), np.repeat(self.J[:, :1], 3, 1)], axis=1)

    def attached(self, joints: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Points on bones `joints` (P,) at rest-frame `offsets` (P, 3) -> (B, P, 3)."""
        return self.J[:, joints] + (self.G[:, joints] @ offsets[..., None])[..., 0]

    def point_jacobian(self, points: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """d point / d params, (B, P, 3, NP): an angle turns the points below it about its axis,
        axis x (point - pivot); translation moves all."""
        B, P = points.shape[:2]
        mask = ANGLE_ANCESTORS[joints]                                           # (P, 72)
        # The angles' cross-product matrices, row i of every angle's [axis]x side by side:
        # skew[b, i, k] @ v = (axis_k x v)_i, so one product gives every point's axis x point.
        x, y, z = np.moveaxis(self.axes, -1, 0)
        skew = np.zeros((B, 3) + self.axes.shape[1:])                            # (B, 3, 72, 3)
        skew[:, 0, :, 1], skew[:, 0, :, 2], skew[:, 1, :, 0] = -z, y, z
        skew[:, 1, :, 2], skew[:, 2, :, 0], skew[:, 2, :, 1] = -x, -y, x
        px, py, pz = np.moveaxis(self.pivots, -1, 0)
        pivot_term = np.stack([y * pz - z * py, z * px - x * pz, x * py - y * px], 1)    # axis x pivot, (B, 3, 72)
        d = (points @ skew.reshape(B, -1, 3).transpose(0, 2, 1)).reshape(B, P, 3, -1)
        d -= pivot_term[:, None]
        jac = np.empty((B, P, 3, NP))
        np.multiply(d, mask[:, None, :], out=jac[..., :ROOT_TRANSLATION.start])
        jac[..., ROOT_TRANSLATION] = np.eye(3)
        return jac

    def rotation_jacobian(self, bones: np.ndarray) -> np.ndarray:
        """d G_bone / d params, (B, N, 3, 3, NP): [axis]x G_bone for the angles above the bone,
        row by row of the cross product (a x g)_i, for all of G's columns g at once."""
        ax, ay, az = (self.axes[:, None, None, :, i] for i in range(3))       # (B, 1, 1, 72)
        G = self.G[:, bones]                                                   # (B, N, 3, 3)
        g0, g1, g2 = (G[:, :, i, :, None] for i in range(3))                  # rows of G, (B, N, 3, 1)
        mask = ANGLE_ANCESTORS[bones][:, None, :]                             # (N, 1, 72)
        jac = np.zeros(G.shape + (NP,))                                        # translation turns no bone
        angles = slice(0, ROOT_TRANSLATION.start)
        jac[:, :, 0, :, angles] = (ay * g2 - az * g1) * mask
        jac[:, :, 1, :, angles] = (az * g0 - ax * g2) * mask
        jac[:, :, 2, :, angles] = (ax * g1 - ay * g0) * mask
        return jac


@dataclass
class Observations:
    """FrameObservations of a whole sequence stacked frame by frame (the refiner's working form:
    a batch of frames takes its rows). Frames without a floor have has_floor False."""
    joints: np.ndarray            # (F, 24, 3)
    keypoints: np.ndarray         # (F, M, 2)
    confidence: np.ndarray        # (F, M)
    imu_ori: np.ndarray           # (F, N, 3, 3)
    imu_observed: np.ndarray      # (F, N)
    site_acc: np.ndarray          # (F, S, 3)
    site_trust: np.ndarray        # (F, S)
    foot_targets: np.ndarray      # (F, 4, 3), NaN where a foot point is not planted
    up: np.ndarray                # (F, 3), zeros where there is no floor
    floor: np.ndarray             # (F,)
    has_floor: np.ndarray         # (F,) bool
    contact_rows: bool            # whether E_contact has rows: some frame of the whole sequence has a floor
    network_params: np.ndarray | None = None   # (F, NP) the network's pose as parameters (E_prior's target)

    @classmethod
    def stack(cls, frames: list[FrameObservations]) -> Observations:
        F = len(frames)
        targets = np.full((F, 4, 3), np.nan)
        up, floor, has_floor = np.zeros((F, 3)), np.zeros(F), np.zeros(F, bool)
        for t, o in enumerate(frames):
            if o.up is not None:
                up[t], floor[t], has_floor[t] = o.up, o.floor, True
                if o.foot_targets is not None:
                    targets[t] = np.reshape(o.foot_targets, (4, 3))

        def field(name, dtype=np.float64):
            return np.stack([np.asarray(getattr(o, name), dtype=dtype) for o in frames])
        return cls(field("joints"), field("keypoints"), field("confidence"), field("imu_ori"),
                   field("imu_observed", bool), field("site_acc"), field("site_trust"), targets, up, floor, has_floor,
                   bool(has_floor.any()))

    @cached_property
    def keypoint_weight(self) -> np.ndarray:
        """(F, M, 1): the square root of each keypoint's confidence (in [0, 1]), E_2D's row weight
        before its scale; computed once for all the solver's residual evaluations."""
        return np.sqrt(np.clip(self.confidence, 0, 1))[..., None]

    def take(self, rows: np.ndarray) -> Observations:
        """The frames `rows`, with what was computed of them (keypoint_weight) taken along."""
        taken = object.__new__(Observations)
        taken.__dict__.update({k: v[rows] if isinstance(v, np.ndarray) else v for k, v in self.__dict__.items()})
        return taken


# --- the energy terms: each one object with its residual, Jacobian, weight and scale ---------
# Every term works on a batch of frames: residuals (B, rows), Jacobians (B, rows, NP).

class JointsTerm:
    """E_3D: the network's pose (weight w_3d, scale sigma_3d metres): its pelvis in the camera
    frame, weighed as all NUM_JOINTS joints together, and every other joint relative to the pelvis.

    Why not each joint in the camera frame: that holds the body's centroid where the network
    put it, so where the keypoints and IMUs move the legs (say the network's knees sit too far
    back) the pelvis is dragged with them under a held upper body, and the torso leans: on an
    upright synthetic take the refined neck led the pelvis towards the camera by 15-18 mm (the
    network's own lean 1-4) and by 9-13 mm with this term (docs/evaluation_varied.md). The pelvis
    keeps the whole body's weight, so the root stays as steady as the tracked one it starts from."""

    def __init__(self, cfg: RefinerConfig, points: slice):
        self.points = points
        n = points.stop - points.start
        self.scale = np.full((n, 1), np.sqrt(cfg.w_3d) / cfg.sigma_3d)
        self.scale[0] *= np.sqrt(n)

    def __call__(self, pose, pts, dpts, obs: Observations, jac: bool):
        B = len(pts)
        res = pts[:, self.points] - obs.joints
        res[:, 1:] -= res[:, :1]                       # the pelvis, then each joint relative to it
        res = (res * self.scale).reshape(B, -1)
        if not jac:
            return res, None
        D = dpts[:, self.points]
        J = D * self.scale[..., None]
        J[:, 1:] -= D[:, :1] * self.scale[1]           # every joint's scale but the pelvis's is the same
        return res, J.reshape(B, -1, NP)


class KeypointsTerm:
    """E_2D: the markers projected onto the Z=1 plane against the keypoints, each weighted
    by its confidence (weight w_2d, scale sigma_2d in Z=1 units)."""

    def __init__(self, cfg: RefinerConfig, points: slice):
        self.scale, self.points = np.sqrt(cfg.w_2d) / cfg.sigma_2d, points

    def __call__(self, pose, pts, dpts, obs: Observations, jac: bool):
        B = len(pts)
        P = pts[:, self.points]
        z = np.maximum(P[..., 2:], 0.05)
        uv = P[..., :2] / z
        w2 = obs.keypoint_weight * self.scale
        res = ((uv - obs.keypoints) * w2).reshape(B, -1)
        if not jac:
            return res, None
        # d(xy / z) = (dxy - uv dz) / z
        dP = dpts[:, self.points]
        duv = dP[..., :2, :] - uv[..., None] * dP[..., 2:3, :]
        duv *= (w2 / z)[..., None]
        return res, duv.reshape(B, -1, NP)


class OrientationTerm:
    """E_ori: the IMU bones' orientations against the calibrated IMU readings, where observed
    (weight w_ori, scale sigma_ori)."""

    def __init__(self, cfg: RefinerConfig, bones: np.ndarray):
        self.scale, self.bones = np.sqrt(cfg.w_ori) / cfg.sigma_ori, bones

    def __call__(self, pose, pts, dpts, obs: Observations, jac: bool):
        B = len(pts)
        so = self.scale * obs.imu_observed[..., None, None]
        res = ((pose.G[:, self.bones] - obs.imu_ori) * so).reshape(B, -1)
        return res, ((pose.rotation_jacobian(self.bones) * so[..., None]).reshape(B, -1, NP) if jac else None)


class AccelerationTerm:
    """E_acc: each IMU site's second difference over +-n frames, [S(c+n) - 2 S(c) + S(c-n)] (fps/n)^2,
    against its acceleration (weight w_acc times the site's trust, scale sigma_acc). Each frame of a
    batch enters W windows (Refiner._acc_windows) with the other frames held fixed: coef (B, W) its
    coefficient, other (B, W, S, 3) the rest of the window, target and trust the centre's
    acceleration and trust (a window that does not exist has trust 0)."""

    def __init__(self, cfg: RefinerConfig, span: int, coef, other, target, trust):
        self.K = (cfg.fps / span) ** 2
        self.coef, self.other, self.target = coef[..., None, None], other, target
        self.scale = np.sqrt(cfg.w_acc * trust)[..., None] / cfg.sigma_acc       # (B, W, S, 1)

    def take(self, rows):
        term = object.__new__(AccelerationTerm)
        term.K, term.coef, term.other, term.target, term.scale = \
            self.K, self.coef[rows], self.other[rows], self.target[rows], self.scale[rows]
        return term

    def residuals(self, S):
        """S (B, S, 3) -> (B, W x S x 3)."""
        res = ((self.coef * S[:, None] + self.other) * self.K - self.target) * self.scale
        return res.reshape(len(S), -1)

    def jacobians(self, dS):
        """dS (B, S, 3, NP) -> (B, W x S x 3, NP)."""
        d = dS[:, None] * (self.coef * self.K * self.scale)[..., None]
        return d.reshape(len(dS), -1, NP)

    def compact(self, dS, res):
        """Rows with this term's normal equations, one per site coordinate instead of one per
        window and site coordinate: the W windows' rows a_w dS (a_w = coef K scale) give
        J^T J = dS^T (sum a_w^2) dS and J^T r = dS^T sum a_w r_w, so the rows sqrt(sum a_w^2) dS
        with residuals sum a_w r_w / sqrt(sum a_w^2) give the same (B, S x 3, NP), (B, S x 3);
        a third of the rows offline."""
        B = len(dS)
        a = self.coef * self.K * self.scale                                      # (B, W, S, 1)
        u = np.sqrt((a ** 2).sum(1))                                             # (B, S, 1)
        v = (a * res.reshape(self.other.shape)).sum(1)                           # (B, S, 3)
        r_eq = np.divide(v, u, out=np.zeros_like(v), where=u > 0)
        return (dS * u[..., None]).reshape(B, -1, NP), r_eq.reshape(B, -1)


# The chains' ends: joints whose turn moves no other joint (head, hands, feet) or only such a one
# (wrists, ankles), so E_3D hardly sees it and E_2D only through the few keypoints on a hand or
# foot. Without E_prior the refiner turned them to fit those keypoints' noise, to the joint
# limits on half the frames: on the demo take the feet 48 degrees off the truth (the network 10),
# the wrists and hands 48 (27 and 23), the ankles 18 (12), the head 8 (4). Not the neck, though it
# moves only the head: the face's and shoulders' keypoints see it, and held near the network's it
# was worse on three of six takes (reference_55_25's neck and head 18.1 -> 25.7 degrees off).
PRIOR_JOINTS = ("head", "left_wrist", "right_wrist", "left_hand", "right_hand",
                "left_ankle", "right_ankle", "left_foot", "right_foot")


class PriorTerm:
    """E_prior: the Euler angles of `joints` near the network's (weight w_prior, scale sigma_prior
    radians): keypoints move them only where several agree."""

    def __init__(self, cfg: RefinerConfig, joints):
        self.angles = np.flatnonzero(np.isin(OWNER, joints))          # the parameters of those joints' angles
        self.scale = np.sqrt(cfg.w_prior) / cfg.sigma_prior
        self.rows = np.zeros((len(self.angles), NP))
        self.rows[np.arange(len(self.angles)), self.angles] = self.scale

    def __call__(self, pose, pts, dpts, obs: Observations, jac: bool):
        res = (pose.params[:, self.angles] - obs.network_params[:, self.angles]) * self.scale
        return res, (np.broadcast_to(self.rows, (len(pts),) + self.rows.shape) if jac else None)


class ContactTerm:
    """E_contact: planted feet's ankle and ball at their targets, and every sole above the
    floor (a one-sided residual) (weight w_contact, scale sigma_contact metres). Frames
    without a floor have zero residuals; a sequence without one (streaming), no rows."""

    def __init__(self, cfg: RefinerConfig, feet: np.ndarray, clearance: np.ndarray):
        self.scale = np.sqrt(cfg.w_contact) / cfg.sigma_contact
        self.feet, self.clearance = feet.ravel(), clearance.ravel()        # joints (2, 2) -> 4

    def __call__(self, pose, pts, dpts, obs: Observations, jac: bool):
        B = len(pts)
        if not obs.contact_rows:                                                   # streaming: no rows at all
            return np.zeros((B, 0)), (np.zeros((B, 0, NP)) if jac else None)
        P = pts[:, self.feet]                                                      # (B, 4, 3)
        planted = np.isfinite(obs.foot_targets).all(-1) & obs.has_floor[:, None]   # (B, 4)
        hold = np.where(planted[..., None], P - np.nan_to_num(obs.foot_targets), 0.0) * self.scale
        height = np.einsum("bpa,ba->bp", P, obs.up) - self.clearance - obs.floor[:, None]
        below = np.where(obs.has_floor[:, None], np.minimum(height, 0.0), 0.0)
        res = np.concatenate([hold.reshape(B, -1), below * self.scale], axis=1)
        if not jac:
            return res, None
        dP = dpts[:, self.feet]                                                    # (B, 4, 3, NP)
        d_hold = (dP * planted[..., None, None]).reshape(B, -1, NP) * self.scale
        d_below = np.einsum("ba,bpan->bpn", obs.up, dP) * (below < 0)[..., None] * self.scale
        return res, np.concatenate([d_hold, d_below], axis=1)


def bounded_lm(fun, normal, x0, lower, upper, iterations, damping=1e-3):
    """Levenberg-Marquardt with each step projected into [lower, upper], for a batch of
    independent problems solved side by side.

    fun(x) -> residuals r (B, m) for x (B, n); normal(x_rows, rows, r_rows) -> the normal
    equations J^T J (len(rows), n, n) and J^T r (len(rows), n) of problems `rows` at their
    parameters x_rows and residuals r_rows. A single problem (x0 of shape (n,)) is a batch
    of one: fun(x) -> (m,), normal(x, r) -> ((n, n), (n,)).

    Marquardt's scaling (damping times diag(J^T J)); a step that does not lower a problem's
    cost is refused and its damping raised, one residual evaluation per iteration, so the
    work is fixed: `iterations` Jacobians and iterations + 1 residuals per problem (what
    scipy's max_nfev = iterations + 1 allows). Variables pinned at a bound whose gradient
    pushes outward are held for the step (a projected method): their rows and columns of
    the damped normal matrix become the identity's, with a zero right-hand side."""
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.ndim == 1:
        def normal_one(x, rows, r):
            A, g = normal(x[0], r[0])
            return A[None], g[None]
        return bounded_lm(lambda x: fun(x[0])[None], normal_one, x0[None], lower, upper, iterations, damping)[0]
    x = np.clip(x0, lower, upper)
    B, n = x.shape
    r = fun(x)
    cost = np.einsum("bm,bm->b", r, r)
    lam = np.full(B, float(damping))
    A, g = np.empty((B, n, n)), np.empty((B, n))
    stale = np.ones(B, bool)                 # problems whose Jacobian is not at their x
    for _ in range(iterations):
        if stale.any():
            rows = np.flatnonzero(stale)
            A[rows], g[rows] = normal(x[rows], rows, r[rows])
            stale[:] = False
        free = ~(((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0)))
        d = np.diagonal(A, axis1=1, axis2=2)
        d_max = np.where(free, d, 0.0).max(1)
        damp = lam[:, None] * np.maximum(d, 1e-9 * np.maximum(d_max, 1.0)[:, None])
        M = A * free[:, :, None]
        M *= free[:, None, :]
        M.reshape(B, -1)[:, ::n + 1] += np.where(free, damp, 1.0)           # the diagonals
        step, ok = _solve_spd(M, np.where(free, -g, 0.0))
        x_new = np.clip(x + step, lower, upper)
        r_new = fun(x_new)
        cost_new = np.einsum("bm,bm->b", r_new, r_new)
        better = ok & (cost_new < cost)
        x[better], r[better], cost[better] = x_new[better], r_new[better], cost_new[better]
        stale = better
        lam = np.where(better, np.maximum(lam / 3.0, 1e-9), lam * np.where(ok, 4.0, 10.0))
    return x


def _solve_spd(M: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve of the damped normal equations, symmetric positive definite, by Cholesky (LAPACK's
    dposv, one problem at a time: 0.7x numpy's batched LU for a streaming batch of 4, and about
    the same for an offline one of 128). M and b are overwritten. A problem whose matrix is not
    positive definite (numerically) gets a zero step and ok False, so its damping rises."""
    step, ok = np.zeros_like(b), np.zeros(len(b), bool)
    for i in range(len(b)):
        # M[i] is symmetric: its transpose is the same matrix in the Fortran order LAPACK reads.
        _, x, info = dposv(M[i].T, b[i], overwrite_a=True, overwrite_b=True)
        if info == 0:
            step[i], ok[i] = x, True
    return step, ok


def one_blas_thread():
    """A context with BLAS held to one thread. Each problem is one frame small, so BLAS
    threads only fight each other: on 2 cores the refiner ran 3.5x slower with two."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                     # no threadpoolctl: run as the environment says
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


# Offline sweeps solve this many frames side by side at most (the Jacobians of a batch take
# about 0.4 MB a frame).
SWEEP_BATCH = 128
# Offline, the streaming pass that starts the sweeps runs in pieces of about this many frames side
# by side (each from its own start; at most SWEEP_BATCH // n pieces); the sweeps then join them.
OFFLINE_SEGMENT_FRAMES = 240


class Refiner:
    @property
    def span(self) -> int:
        """Step n of E_acc's second difference, [S(c+n) - 2 S(c) + S(c-n)] (fps/n)^2: the
        acceleration over +-acc_span_s, as TransPose (and training/imu_synth.py) define
        synthetic IMU accelerations. One-frame differences at 60 fps turn 1 mm of position
        noise into 3.6 m/s^2 and disagree with such accelerations by ~20 m/s^2 on mocap; on
        the synthetic test split they made the refiner worse than the network (170 vs 155 mm
        on 3 sequences), step 4 better (113 mm). Set acc_span_s = 1/fps for one frame."""
        return span_frames(self.cfg.fps, self.cfg.acc_span_s)

    def __init__(self, rest_joints: np.ndarray, markers: MarkerSet, observed: ImuSites, all_sites: ImuSites,
                 config: RefinerConfig = RefinerConfig(), clearance: np.ndarray | None = None):
        """clearance (2, 2): the feet's ankle and ball heights above the floor at rest
        (core.grounding.sole_clearance), for E_contact."""
        self.rest = np.asarray(rest_joints, dtype=np.float64)
        self.markers, self.observed, self.all_sites, self.cfg = markers, observed, all_sites, config
        self.windows_solved = 0          # offline: how many windows the last run solved (1: in this process)
        # Every point a frame's terms need, solved in one pass: joints, markers, IMU sites.
        self._bones = np.concatenate([np.arange(NUM_JOINTS), markers.joints, all_sites.bones])
        self._offsets = np.concatenate([np.zeros((NUM_JOINTS, 3)), markers.offsets, all_sites.offsets])
        joints, marks = slice(0, NUM_JOINTS), slice(NUM_JOINTS, NUM_JOINTS + len(markers.joints))
        self._sites = slice(marks.stop, None)
        self.terms = [JointsTerm(config, joints), KeypointsTerm(config, marks), OrientationTerm(config, observed.bones)]
        if config.w_prior > 0:
            self.terms.append(PriorTerm(config, [JOINT_INDEX[n] for n in PRIOR_JOINTS]))
        if config.w_contact > 0:
            self.clearance = sole_clearance(self.rest) if clearance is None else np.asarray(clearance)
            self.terms.append(ContactTerm(config, np.array(FOOT_JOINTS), self.clearance))
        else:
            self.clearance = clearance
        lo, hi = LIMITS_RAD[..., 0].ravel(), LIMITS_RAD[..., 1].ravel()
        self.lower = np.concatenate([lo, np.full(6, -np.inf)])
        self.upper = np.concatenate([hi, np.full(6, np.inf)])

    # --- parameters <-> poses -------------------------------------------------------

    def initial_params(self, local_rots: np.ndarray, root_pos: np.ndarray) -> np.ndarray:
        """Network local rotations (..., 24, 3, 3; root in the camera frame) and pelvis
        positions (..., 3) -> parameters (..., NP), the root's turn zero."""
        angles = clip_to_limits(matrix_to_euler_per_joint(local_rots[..., 1:, :, :], EULER_ORDER[1:]))
        lead = angles.shape[:-2]
        return np.concatenate([angles.reshape(lead + (-1,)), np.zeros(lead + (3,)), root_pos], axis=-1)

    def local_rotations(self, params: np.ndarray, root_init: np.ndarray) -> np.ndarray:
        local = np.empty((NUM_JOINTS, 3, 3))
        local[0] = root_init @ euler_to_matrix(params[ROOT_ANGLES], ROOT_ORDER)
        local[1:] = euler_to_matrix_per_joint(params[JOINT_ANGLES].reshape(-1, 3), EULER_ORDER[1:])
        return local

    # --- residuals ---------------------------------------------------------------------

    def _frame_terms(self, pose: Pose, obs: Observations, jac: bool):
        """A batch of frames' residuals of self.terms (and Jacobian rows), plus the IMU sites'
        positions S (and dS/dparams) for the acceleration term the caller adds. Every point
        the terms need is placed (and differentiated) in one pass."""
        pts = pose.attached(self._bones, self._offsets)
        dpts = pose.point_jacobian(pts, self._bones) if jac else None               # (B, points, 3, NP)
        res, rows = [], []
        for term in self.terms:
            r, J = term(pose, pts, dpts, obs, jac)
            res.append(r)
            if jac:
                rows.append(J)
        return res, rows, pts[:, self._sites], (dpts[:, self._sites] if jac else None)

    def _site_positions(self, pose: Pose):
        return pose.attached(self.all_sites.bones, self.all_sites.offsets)

    def _acc_windows(self, frames: np.ndarray, sites: np.ndarray, obs: Observations, centres,
                     first: np.ndarray | int = 0) -> AccelerationTerm:
        """E_acc of `frames` (B,): the windows centred at frame + c for c in `centres` (streaming
        (-n,): the window that ends at the frame; offline (-n, 0, n): all three it enters),
        the other frames' sites (F, S, 3) held. A window past either end of the sequence, or
        reaching before a frame's `first` (its streaming segment's start), has trust 0."""
        n, F = self.span, len(sites)
        coef, other, target, trust = [], [], [], []
        for c in centres:
            centre = frames + c
            exists = (centre - n >= first) & (centre + n < F)
            at = np.clip(centre, 0, F - 1)
            rest = sum(w * sites[np.clip(centre + d, 0, F - 1)] for d, w in ((-n, 1.0), (0, -2.0), (n, 1.0)) if d != -c)
            coef.append(np.full(len(frames), -2.0 if c == 0 else 1.0))
            # A window that does not exist reads nothing (np.where, not a product: its clipped
            # frames may hold anything, NaN included).
            other.append(np.where(exists[:, None, None], rest, 0.0))
            target.append(np.where(exists[:, None, None], obs.site_acc[at], 0.0))
            trust.append(np.where(exists[:, None], obs.site_trust[at], 0.0))
        return AccelerationTerm(self.cfg, n, np.stack(coef, 1), np.stack(other, 1), np.stack(target, 1),
                                np.stack(trust, 1))

    def _solve(self, params0: np.ndarray, root_init: np.ndarray, obs: Observations, acc: AccelerationTerm):
        """A batch of independent frames' least squares -> (parameters (B, NP), their Pose)."""
        last = {}

        def fun(x, rows=None):
            o, a, r0 = (obs, acc, root_init) if rows is None else (obs.take(rows), acc.take(rows), root_init[rows])
            pose = Pose(x, self.rest, r0)
            if rows is None:
                last.update(x=x.copy(), pose=pose)
            res, _, S, _ = self._frame_terms(pose, o, False)
            return np.concatenate(res + [a.residuals(S)], axis=1)

        def blocks(x, rows):
            """The terms' Jacobian blocks, dS and the acceleration term of problems rows at x."""
            everything = len(rows) == len(params0)
            if "x" in last and np.array_equal(last["x"][rows], x):      # the kinematics of the last residuals
                pose = last["pose"] if everything else last["pose"].take(rows)
            else:
                pose = Pose(x, self.rest, root_init[rows])
            o, a = (obs, acc) if everything else (obs.take(rows), acc.take(rows))
            _, J, _, dS = self._frame_terms(pose, o, True)
            return J, dS, a

        def jac(x, rows):
            J, dS, a = blocks(x, rows)
            return np.concatenate(J + [a.jacobians(dS)], axis=1)

        def normal(x, rows, r):
            J, dS, a = blocks(x, rows)
            m = sum(block.shape[1] for block in J)
            J_acc, r_acc = a.compact(dS, r[:, m:])
            J = np.concatenate(J + [J_acc], axis=1)
            Jt = J.transpose(0, 2, 1)
            return Jt @ J, (Jt @ np.concatenate([r[:, :m], r_acc], axis=1)[..., None])[..., 0]

        x = self._minimise(fun, jac, normal, params0)
        if "x" in last and np.array_equal(last["x"], x):      # every problem's last step was taken
            return x, last["pose"]
        return x, Pose(x, self.rest, root_init)

    # --- streaming ---------------------------------------------------------------------

    def run_streaming(self, init_local: np.ndarray, init_root: np.ndarray, observations: list[FrameObservations],
                      progress=None):
        """(F, 24, 3, 3) network rotations, (F, 3) network pelvis positions -> refined
        local rotations (F, 24, 3, 3) and pelvis positions (F, 3).

        Frame t is solved with t-n and t-2n held (a backward difference for the
        acceleration at t-n), so the n frames t..t+n-1 depend on none of each other and are
        solved side by side: the same solution as one frame at a time, which a live feed
        would have n-1 frames (50 ms at 60 fps) later."""
        if not len(observations):
            return np.empty((0, NUM_JOINTS, 3, 3)), np.empty((0, 3))
        with one_blas_thread():
            return self._run_streaming(init_local, init_root, Observations.stack(observations), progress)

    def _run_streaming(self, init_local, init_root, obs: Observations, progress=None, total=None, segments=1):
        """The streaming pass; with segments > 1, the sequence cut into that many pieces, each
        streamed from its own start (no acceleration history there) and all in lock step."""
        F, n = len(obs.joints), self.span
        local = np.empty((F, NUM_JOINTS, 3, 3))
        root = np.empty((F, 3))
        sites = np.zeros((F, len(self.all_sites), 3))
        params0 = self.initial_params(init_local, init_root)
        if obs.network_params is None:
            obs.network_params = params0
        edges = np.linspace(0, F, max(1, segments) + 1).round().astype(int)
        first = np.repeat(edges[:-1], np.diff(edges))                  # each frame's segment start
        done = 0
        for k in range(0, int(np.diff(edges).max(initial=0)), n):
            frames = np.concatenate([np.arange(a + k, min(a + k + n, b)) for a, b in pairwise(edges)])
            _, pose = self._solve(params0[frames], init_local[frames, 0], obs.take(frames),
                                  self._acc_windows(frames, sites, obs, (-n,), first[frames]))
            local[frames], root[frames], sites[frames] = pose.local, pose.J[:, 0], self._site_positions(pose)
            done += len(frames)
            if progress is not None:
                progress(done, total or F)
        return local, root

    # --- offline -----------------------------------------------------------------------

    def run_offline(self, init_local: np.ndarray, init_root: np.ndarray, observations: list[FrameObservations],
                    progress=None):
        """A streaming pass, then sweeps over the sequence: every frame solved again with
        the others held at the current estimate (the accelerations at t-n, t and t+n it
        enters). Each problem stays one frame big, so the cost is linear in the sequence
        length; frames that share no window are solved side by side (a sweep takes the
        frames t with (t // n) mod 3 = 0, then 1, then 2: no two of one such set are n or
        2n apart)."""
        import multiprocessing
        c = self.cfg
        F = len(observations)
        # Worker processes need fork (Linux, macOS); Windows runs one window.
        if c.workers > 1 and F >= 4 * c.window_overlap * c.workers and \
                "fork" in multiprocessing.get_all_start_methods():
            return self._run_offline_windows(init_local, init_root, observations, progress)
        self.windows_solved = 1
        if not F:
            return np.empty((0, NUM_JOINTS, 3, 3)), np.empty((0, 3))
        with one_blas_thread():
            return self._run_offline(init_local, init_root, Observations.stack(observations), progress)

    def _run_offline_windows(self, init_local, init_root, observations, progress=None):
        """Windows over the sequence, one per worker process, overlapping by window_overlap
        frames so each window's edge (where it starts without acceleration history) is
        dropped. Not identical to one long solve: the acceleration terms carry history
        (double integration), so a window's slow drift differs from the long solve's by up
        to centimetres; it is as accurate (tests/test_refiner.py), not the same."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        c, F = self.cfg, len(observations)
        edges = np.linspace(0, F, c.workers + 1).round().astype(int)
        spans = [(max(0, a - c.window_overlap), min(F, b + c.window_overlap), a, b) for a, b in zip(edges, edges[1:])]
        serial = Refiner(self.rest, self.markers, self.observed, self.all_sites,
                         RefinerConfig(**{**self.cfg.__dict__, "workers": 1}), self.clearance)
        ctx = multiprocessing.get_context("fork")
        local, root = np.empty((F, NUM_JOINTS, 3, 3)), np.empty((F, 3))
        with ProcessPoolExecutor(len(spans), mp_context=ctx) as pool:
            jobs = [pool.submit(serial.run_offline, init_local[s0:s1], init_root[s0:s1], observations[s0:s1])
                    for s0, s1, _, _ in spans]
            for (s0, _, a, b), job in zip(spans, jobs):
                win_local, win_root = job.result()
                local[a:b], root[a:b] = win_local[a - s0:b - s0], win_root[a - s0:b - s0]
                if progress is not None:
                    progress(b, F)
        self.windows_solved = len(spans)
        return local, root

    def _run_offline(self, init_local, init_root, obs: Observations, progress=None):
        F, n = len(obs.joints), self.span
        total = F * (1 + self.cfg.sweeps)
        # Start from the streaming solution; then sweep with both neighbours known.
        # At most SWEEP_BATCH frames side by side (memory), however long the take.
        segments = max(1, min(F // OFFLINE_SEGMENT_FRAMES, SWEEP_BATCH // n))
        s_local, s_root = self._run_streaming(init_local, init_root, obs, progress, total, segments)
        roots = init_local[:, 0]
        params = self.initial_params(s_local, s_root)
        # The root's turn relative to the network's, as in streaming.
        params[:, ROOT_ANGLES] = matrix_to_euler(roots.transpose(0, 2, 1) @ s_local[:, 0], ROOT_ORDER)
        pose = Pose(params, self.rest, roots)
        local, root, sites = pose.local.copy(), pose.J[:, 0].copy(), self._site_positions(pose)
        colour = (np.arange(F) // n) % 3
        done = F
        for _ in range(self.cfg.sweeps):
            for c in range(3):
                same = np.flatnonzero(colour == c)
                for frames in np.array_split(same, max(1, -(-len(same) // SWEEP_BATCH))):
                    if not len(frames):
                        continue
                    params[frames], pose = self._solve(params[frames], roots[frames], obs.take(frames),
                                                       self._acc_windows(frames, sites, obs, (-n, 0, n)))
                    local[frames], root[frames], sites[frames] = pose.local, pose.J[:, 0], self._site_positions(pose)
                    done += len(frames)
                    if progress is not None:
                        progress(done, total)
        return local, root

    # --- the solver --------------------------------------------------------------------

    def _minimise(self, fun, jac, normal, x0):
        """At most `iterations` steps from x0 (B, NP) inside the bounds; fun(x, rows), jac(x, rows):
        residuals and Jacobians of problems `rows` (all when None) at x; normal: bounded_lm's."""
        c = self.cfg
        if c.solver == "scipy":
            x0 = np.clip(x0, self.lower + 1e-9, self.upper - 1e-9)
            def one(i):                      # scipy solves one problem at a time
                return least_squares(lambda p: fun(p[None], [i])[0], x0[i], jac=lambda p: jac(p[None], [i])[0],
                                     bounds=(self.lower, self.upper), method="trf",
                                     max_nfev=c.iterations + 1, x_scale="jac").x
            return np.stack([one(i) for i in range(len(x0))])
        if c.solver != "lm":
            raise ValueError(f"unknown solver {c.solver!r} (lm or scipy)")
        return bounded_lm(fun, normal, x0, self.lower, self.upper, c.iterations, c.damping)
