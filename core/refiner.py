"""The paper's hybrid motion optimisation: per-frame least squares over Euler
joint angles inside physical limits, initialised from the network.

    E = w_3d E_3D + w_2d E_2D + w_acc E_acc + w_ori E_ori      (defaults 10, 1, 10, 30)

- E_3D: joints (camera frame) close to the network's;
- E_2D: markers reprojected onto the detected keypoints (Z=1 plane), weighted
  by confidence;
- E_acc: sensor-site accelerations match the measured ones for observed IMUs
  (trust gamma per frame) and the network's estimates for the other sites;
- E_ori: observed IMUs' bone orientations match;
- E_contact (offline, where core.grounding found the floor): a foot in contact stays
  at its place on the floor (no sliding, no sinking), and no foot goes through it.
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
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import lapack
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
from .skeleton import ANCESTORS, EULER_ORDER, NUM_JOINTS, PARENTS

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
    damping: float = 1.0          # lm: initial damping, relative to diag(J^T J) (see bounded_lm)
    sweeps: int = 1               # offline: centred passes after the streaming one
    workers: int = 1              # offline: processes, each solving one window of the sequence
    window_overlap: int = 30      # offline with workers: frames shared by neighbouring windows
    fps: float = 60.0
    acc_span_s: float = ACC_SPAN_S  # E_acc compares accelerations over +-span (rounded to frames, >= 1)
    w_contact: float = 10.0       # E_contact (0: off)
    sigma_contact: float = 0.02   # m: a planted foot's allowed drift, and a sole's below the floor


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


class Pose:
    """Forward kinematics of one parameter vector, with what the Jacobian needs (computed
    when first asked for: the residuals of a refused step never need it).

    Batched over joints: building a Pose is the refiner's inner loop, run once per
    residual evaluation."""

    def __init__(self, params: np.ndarray, rest: np.ndarray, root_init: np.ndarray):
        angles = np.empty((NUM_JOINTS, 3))
        angles[1:] = params[JOINT_ANGLES].reshape(NUM_JOINTS - 1, 3)
        angles[0] = params[ROOT_ANGLES]
        self.trans = params[ROOT_TRANSLATION]
        # Euler order "ABC" is R = R_C @ R_B @ R_A (A applied first), as in rotations.euler_to_matrix.
        R = axis_rotations(ORDER_AXES, angles[np.arange(NUM_JOINTS)[:, None], ORDER_AXES])   # (24, 3, 3, 3)
        self._R3, self._R32 = R[:, 2], R[:, 2] @ R[:, 1]
        local = self._R32 @ R[:, 0]
        local[0] = root_init @ local[0]
        self.local, self.root_init = local, root_init
        self.G, self.J = forward_kinematics(local, rest, self.trans - rest[0])      # the root at trans

    @cached_property
    def axes(self) -> np.ndarray:
        """World axis of every angle, (72, 3) in parameter order: angle 3 turns about base e3,
        angle 2 about base R3 e2, angle 1 about base R3 R2 e1 (base: the parent's global frame;
        the root's is root_init)."""
        n = np.arange(NUM_JOINTS)
        i1, i2, i3 = ORDER_AXES.T
        base = self.G[np.maximum(PARENTS, 0)]
        base[0] = self.root_init
        axes = np.empty((NUM_JOINTS, 3, 3))
        axes[n, i3] = base[n, :, i3]
        axes[n, i2] = (base @ self._R3)[n, :, i2]
        axes[n, i1] = (base @ self._R32)[n, :, i1]
        return np.concatenate([axes[1:].reshape(-1, 3), axes[0]])

    @cached_property
    def pivots(self) -> np.ndarray:
        """The point each angle turns about (its joint), (72, 3)."""
        return np.concatenate([np.repeat(self.J[1:], 3, 0), np.repeat(self.J[:1], 3, 0)])

    @cached_property
    def skew(self) -> np.ndarray:
        """[axis]x of every angle, (72, 3, 3): only the Jacobians need it."""
        x, y, z = self.axes.T
        skew = np.zeros((len(self.axes), 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -z, y, -x
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = z, -y, x
        return skew

    def attached(self, joints: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        return self.J[joints] + np.einsum("nab,nb->na", self.G[joints], offsets)

    def point_jacobian(self, points: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """d point / d params, (P, 3, NP): an angle turns the points below it about its axis,
        axis x (point - pivot); translation moves all."""
        mask = ANGLE_ANCESTORS[joints]                                           # (P, 72)
        by_component = self.skew.transpose(1, 0, 2)                              # (3, 72, 3)
        pivot_term = np.einsum("kab,kb->ak", self.skew, self.pivots)             # axis x pivot, (3, 72)
        d = (points @ by_component.reshape(-1, 3).T).reshape(len(points), 3, -1) - pivot_term
        jac = np.zeros((len(points), 3, NP))
        jac[:, :, :ROOT_TRANSLATION.start] = d * mask[:, None, :]
        jac[:, :, ROOT_TRANSLATION] = np.eye(3)
        return jac

    def rotation_jacobian(self, bones: np.ndarray) -> np.ndarray:
        """d G_bone / d params, (N, 3, 3, NP): [axis]x G_bone for the angles above the bone."""
        d = (self.skew @ self.G[bones][:, None]) * ANGLE_ANCESTORS[bones][..., None, None]   # (N, 72, 3, 3)
        jac = np.zeros((len(bones), 3, 3, NP))
        jac[..., :ROOT_TRANSLATION.start] = np.moveaxis(d, 1, -1)      # translation turns no bone
        return jac


# --- the energy terms: each one object with its residual, Jacobian, weight and scale ---------

class JointsTerm:
    """E_3D: the joints against the network's (weight w_3d, scale sigma_3d metres)."""

    def __init__(self, cfg: RefinerConfig, points: slice):
        self.scale, self.points = np.sqrt(cfg.w_3d) / cfg.sigma_3d, points

    def __call__(self, pose, pts, dpts, obs: FrameObservations, jac: bool):
        res = ((pts[self.points] - obs.joints) * self.scale).ravel()
        return res, (dpts[self.points].reshape(-1, NP) * self.scale if jac else None)


class KeypointsTerm:
    """E_2D: the markers projected onto the Z=1 plane against the keypoints, each weighted
    by its confidence (weight w_2d, scale sigma_2d in Z=1 units)."""

    def __init__(self, cfg: RefinerConfig, points: slice):
        self.w, self.sigma, self.points = cfg.w_2d, cfg.sigma_2d, points

    def __call__(self, pose, pts, dpts, obs: FrameObservations, jac: bool):
        P = pts[self.points]
        z = np.maximum(P[:, 2], 0.05)
        uv = P[:, :2] / z[:, None]
        w2 = np.sqrt(self.w * np.clip(obs.confidence, 0, 1))[:, None] / self.sigma
        res = ((uv - obs.keypoints) * w2).ravel()
        if not jac:
            return res, None
        dP = dpts[self.points]
        duv = (dP[:, :2] * z[:, None, None] - P[:, :2, None] * dP[:, 2:3]) / (z ** 2)[:, None, None]
        return res, (duv * w2[..., None]).reshape(-1, NP)


class OrientationTerm:
    """E_ori: the IMU bones' orientations against the calibrated IMU readings, where observed
    (weight w_ori, scale sigma_ori)."""

    def __init__(self, cfg: RefinerConfig, bones: np.ndarray):
        self.scale, self.bones = np.sqrt(cfg.w_ori) / cfg.sigma_ori, bones

    def __call__(self, pose, pts, dpts, obs: FrameObservations, jac: bool):
        so = self.scale * obs.imu_observed[:, None, None]
        res = ((pose.G[self.bones] - obs.imu_ori) * so).ravel()
        return res, ((pose.rotation_jacobian(self.bones) * so[..., None]).reshape(-1, NP) if jac else None)


class AccelerationTerm:
    """E_acc: each IMU site's second difference over +-n frames, [S(c+n) - 2 S(c) + S(c-n)] (fps/n)^2,
    against its acceleration (weight w_acc times the site's trust, scale sigma_acc). A frame
    enters the windows of core.refiner.Refiner._acc_terms with the other frames held fixed."""

    def __init__(self, cfg: RefinerConfig, span: int, windows: list):
        self.K = (cfg.fps / span) ** 2
        self.windows = windows                 # (coefficient on this frame, the rest, the centre's observations)
        self.scales = [np.sqrt(cfg.w_acc * o.site_trust)[:, None] / cfg.sigma_acc for _, _, o in windows]

    def residuals(self, S):
        return [(((coef * S + other) * self.K - o.site_acc) * sc).ravel()
                for (coef, other, o), sc in zip(self.windows, self.scales)]

    def jacobians(self, dS):
        return [(dS * coef * self.K * sc[..., None]).reshape(-1, NP) for (coef, _, _), sc in zip(self.windows, self.scales)]


class ContactTerm:
    """E_contact: planted feet's ankle and ball at their targets, and every sole above the
    floor (a one-sided residual) (weight w_contact, scale sigma_contact metres). Frames
    without a floor (obs.up None) add nothing."""

    def __init__(self, cfg: RefinerConfig, feet: np.ndarray, clearance: np.ndarray):
        self.scale = np.sqrt(cfg.w_contact) / cfg.sigma_contact
        self.feet, self.clearance = feet.ravel(), clearance.ravel()        # joints (2, 2) -> 4

    def __call__(self, pose, pts, dpts, obs: FrameObservations, jac: bool):
        if obs.up is None:
            return np.zeros(0), (np.zeros((0, NP)) if jac else None)
        P = pts[self.feet]
        target = obs.foot_targets.reshape(-1, 3) if obs.foot_targets is not None else np.full((4, 3), np.nan)
        planted = np.isfinite(target).all(1)
        hold = np.where(planted[:, None], P - np.nan_to_num(target), 0.0) * self.scale
        below = np.minimum(P @ obs.up - self.clearance - obs.floor, 0.0)
        res = np.concatenate([hold.ravel(), below * self.scale])
        if not jac:
            return res, None
        dP = dpts[self.feet]                                             # (4, 3, NP)
        d_hold = (dP * planted[:, None, None]).reshape(-1, NP) * self.scale
        d_below = np.einsum("a,pan->pn", obs.up, dP) * (below < 0)[:, None] * self.scale
        return res, np.concatenate([d_hold, d_below])


class _PoseCache:
    """The Pose of the last parameter vector: the Jacobian is asked for at the point the
    residuals were just evaluated at, so each point's kinematics runs once."""

    def __init__(self, rest, root_init):
        self.rest, self.root_init, self.key, self.pose = rest, root_init, None, None

    def __call__(self, p):
        key = p.tobytes()
        if key != self.key:
            self.key, self.pose = key, Pose(p, self.rest, self.root_init)
        return self.pose


def bounded_lm(fun, jac, x0, lower, upper, iterations, damping=1e-3):
    """Levenberg-Marquardt with each step projected into [lower, upper].

    Marquardt's scaling (damping times diag(J^T J)); a step that does not lower the
    cost is refused and the damping raised, one residual evaluation per iteration, so
    the work per frame is fixed: `iterations` Jacobians and iterations + 1 residuals
    (what scipy's max_nfev = iterations + 1 allows). Variables pinned at a bound
    whose gradient pushes outward are held for the step (a projected method)."""
    x = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    r = fun(x)
    cost = r @ r
    lam = damping
    J = None
    for _ in range(iterations):
        if J is None:
            J = jac(x)
            A, g = J.T @ J, J.T @ r
        free = ~(((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0)))
        Af = A[np.ix_(free, free)]
        step = np.zeros_like(x)
        d = np.diag(Af)
        # The damped normal matrix is symmetric positive definite: a Cholesky solve (LAPACK's
        # posv, half the time of a general solve); info > 0 where it is not (numerically).
        _, solution, info = lapack.dposv(Af + lam * np.diag(np.maximum(d, 1e-9 * max(d.max(), 1.0))), -g[free])
        if info != 0:
            lam *= 10.0
            continue
        step[free] = solution
        x_new = np.clip(x + step, lower, upper)
        r_new = fun(x_new)
        cost_new = r_new @ r_new
        if cost_new < cost:
            x, r, cost, J = x_new, r_new, cost_new, None
            lam = max(lam / 3.0, 1e-9)
        else:
            lam *= 4.0
    return x


def one_blas_thread():
    """A context with BLAS held to one thread. Each problem is one frame small, so BLAS
    threads only fight each other: on 2 cores the refiner ran 3.5x slower with two."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                     # no threadpoolctl: run as the environment says
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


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
        """Network local rotations (24, 3, 3; root in the camera frame) and pelvis position."""
        angles = clip_to_limits(matrix_to_euler_per_joint(local_rots[1:], EULER_ORDER[1:]))
        return np.concatenate([angles.ravel(), np.zeros(3), root_pos])

    def local_rotations(self, params: np.ndarray, root_init: np.ndarray) -> np.ndarray:
        local = np.empty((NUM_JOINTS, 3, 3))
        local[0] = root_init @ euler_to_matrix(params[ROOT_ANGLES], ROOT_ORDER)
        local[1:] = euler_to_matrix_per_joint(params[JOINT_ANGLES].reshape(-1, 3), EULER_ORDER[1:])
        return local

    # --- residuals ---------------------------------------------------------------------

    def _frame_terms(self, pose: Pose, obs: FrameObservations, jac: bool):
        """This frame's residuals of self.terms (and Jacobian rows), plus the IMU sites'
        positions S (and dS/dparams) for the acceleration term the caller adds. Every point
        the terms need is placed (and differentiated) in one pass."""
        pts = pose.attached(self._bones, self._offsets)
        dpts = pose.point_jacobian(pts, self._bones) if jac else None               # (points, 3, NP)
        res, rows = [], []
        for term in self.terms:
            r, J = term(pose, pts, dpts, obs, jac)
            res.append(r)
            if jac:
                rows.append(J)
        return res, rows, pts[self._sites], (dpts[self._sites] if jac else None)

    def _site_positions(self, pose: Pose):
        return pose.attached(self.all_sites.bones, self.all_sites.offsets)

    # --- streaming ---------------------------------------------------------------------

    def _window(self, c: int) -> dict[int, float]:
        """Frame -> coefficient of the acceleration at frame c (times (fps/n)^2)."""
        n = self.span
        return {c + n: 1.0, c: -2.0, c - n: 1.0}

    def _acc_terms(self, t: int, sites, observations, streaming: bool) -> list:
        """E_acc windows frame t enters, as (coefficient on S_t, the rest of the window,
        the observations of the window's centre). Streaming: only the window that ends at t."""
        n, F = self.span, len(observations)
        centres = [t - n] if streaming else [t - n, t, t + n]
        terms = []
        for c in centres:
            if c - n < 0 or c + n >= F:
                continue
            w = self._window(c)
            coef = w.get(t, 0.0)
            if coef != 0.0:
                terms.append((coef, sum(k * sites[i] for i, k in w.items() if i != t), observations[c]))
        return terms

    def _solve(self, params0: np.ndarray, root_init: np.ndarray, obs: FrameObservations, terms: list):
        """One frame's least squares -> (parameters, their Pose); terms from _acc_terms."""
        acc = AccelerationTerm(self.cfg, self.span, terms)
        pose_at = _PoseCache(self.rest, root_init)

        def fun(p):
            res, _, S, _ = self._frame_terms(pose_at(p), obs, False)
            return np.concatenate(res + acc.residuals(S))

        def jac(p):
            _, rows, _, dS = self._frame_terms(pose_at(p), obs, True)
            return np.concatenate(rows + acc.jacobians(dS))

        x = self._minimise(fun, jac, params0)
        return x, pose_at(x)

    def run_streaming(self, init_local: np.ndarray, init_root: np.ndarray, observations: list[FrameObservations],
                      progress=None):
        """(F, 24, 3, 3) network rotations, (F, 3) network pelvis positions -> refined
        local rotations (F, 24, 3, 3) and pelvis positions (F, 3)."""
        with one_blas_thread():
            return self._run_streaming(init_local, init_root, observations, progress)

    def _run_streaming(self, init_local, init_root, observations, progress=None, total=None):
        F = len(observations)
        local = np.empty((F, NUM_JOINTS, 3, 3))
        root = np.empty((F, 3))
        sites: list[np.ndarray] = []
        for t in range(F):
            p0 = self.initial_params(init_local[t], init_root[t])
            _, pose = self._solve(p0, init_local[t, 0], observations[t],
                                  self._acc_terms(t, sites, observations, streaming=True))
            local[t] = pose.local
            root[t] = pose.J[0]
            sites.append(self._site_positions(pose))
            if progress is not None:
                progress(t + 1, total or F)
        return local, root

    # --- offline -----------------------------------------------------------------------

    def run_offline(self, init_local: np.ndarray, init_root: np.ndarray, observations: list[FrameObservations],
                    progress=None):
        """A streaming pass, then sweeps over the sequence: every frame solved again with
        the others held at the current estimate (the accelerations at t-n, t and t+n it
        enters). Each problem stays one frame big, so the cost is linear in the sequence
        length."""
        import multiprocessing
        c = self.cfg
        F = len(observations)
        # Worker processes need fork (Linux, macOS); Windows runs one window.
        if c.workers > 1 and F >= 4 * c.window_overlap * c.workers and \
                "fork" in multiprocessing.get_all_start_methods():
            return self._run_offline_windows(init_local, init_root, observations, progress)
        self.windows_solved = 1
        with one_blas_thread():
            return self._run_offline(init_local, init_root, observations, progress)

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

    def _run_offline(self, init_local, init_root, observations, progress=None):
        F = len(observations)
        total = F * (1 + self.cfg.sweeps)
        # Start from the streaming solution; then sweep with both neighbours known.
        s_local, s_root = self._run_streaming(init_local, init_root, observations, progress, total)
        roots = [init_local[t, 0] for t in range(F)]
        params = [self.initial_params(s_local[t], s_root[t]) for t in range(F)]
        for t in range(F):                      # root turn relative to the network's, as in streaming
            params[t][ROOT_ANGLES] = matrix_to_euler(roots[t].T @ s_local[t, 0], ROOT_ORDER)
        poses = [Pose(params[t], self.rest, roots[t]) for t in range(F)]
        sites = [self._site_positions(pose) for pose in poses]
        for sweep in range(self.cfg.sweeps):
            for t in range(F):
                params[t], poses[t] = self._solve_centred(t, params, roots, sites, observations)
                sites[t] = self._site_positions(poses[t])
                if progress is not None:
                    progress(F * (1 + sweep) + t + 1, total)
        return np.stack([pose.local for pose in poses]), np.stack([pose.J[0] for pose in poses])

    def _solve_centred(self, t, params, roots, sites, observations):
        return self._solve(params[t], roots[t], observations[t],
                           self._acc_terms(t, sites, observations, streaming=False))

    # --- the solver --------------------------------------------------------------------

    def _minimise(self, fun, jac, x0):
        """At most `iterations` steps from x0 inside the bounds; fun/jac: residuals, Jacobian."""
        c = self.cfg
        if c.solver == "scipy":
            x0 = np.clip(x0, self.lower + 1e-9, self.upper - 1e-9)
            return least_squares(fun, x0, jac=jac, bounds=(self.lower, self.upper), method="trf",
                                 max_nfev=c.iterations + 1, x_scale="jac").x
        if c.solver != "lm":
            raise ValueError(f"unknown solver {c.solver!r} (lm or scipy)")
        return bounded_lm(fun, jac, x0, self.lower, self.upper, c.iterations, c.damping)
