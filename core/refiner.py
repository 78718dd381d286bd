"""The paper's hybrid motion optimisation: per-frame least squares over Euler
joint angles inside physical limits, initialised from the network.

    E = w_3d E_3D + w_2d E_2D + w_acc E_acc + w_ori E_ori      (defaults 10, 1, 10, 30)

- E_3D: joints (camera frame) close to the network's;
- E_2D: markers reprojected onto the detected keypoints (Z=1 plane), weighted
  by confidence;
- E_acc: sensor-site accelerations match the measured ones for observed IMUs
  (trust gamma per frame) and the network's estimates for the other sites;
- E_ori: observed IMUs' bone orientations match.
Each term is normalised by a typical error (sigma_*, listed in RefinerConfig)
before the paper's weights apply, so the weights mean the same whatever the
units. Parameters per frame: 23 x 3 Euler angles (core.skeleton.EULER_ORDER)
bounded by core.joint_limits, a root rotation (3 Euler angles relative to the
network's root rotation) and the root position. Jacobians are analytic: a
change of one angle turns everything below that joint about the angle's axis.

Streaming: frame t is solved with t-1 and t-2 fixed (their accelerations use
backward differences). Offline: sweeps over the sequence, each frame solved
with its neighbours held (centred differences on both sides), so every
problem stays one frame big and the cost linear in the sequence length.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .imu_sites import ImuSites
from .joint_limits import LIMITS_RAD, clip_to_limits
from .kinematics import forward_kinematics
from .markers import MarkerSet
from .rotations import (axis_rotation, euler_to_matrix, euler_to_matrix_per_joint, matrix_to_euler,
                        matrix_to_euler_per_joint)
from .skeleton import EULER_ORDER, NUM_JOINTS, PARENTS

_AXIS = {"X": 0, "Y": 1, "Z": 2}
ROOT_ORDER = "XYZ"
NP = 3 * (NUM_JOINTS - 1) + 6                     # parameters per frame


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
    sweeps: int = 1               # offline: centred passes after the streaming one
    fps: float = 60.0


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


def _ancestors() -> np.ndarray:
    """(24, 24) A[i, k] = joint k is i itself or above it."""
    A = np.eye(NUM_JOINTS, dtype=bool)
    for i in range(NUM_JOINTS):
        p = PARENTS[i]
        while p >= 0:
            A[i, p] = True
            p = PARENTS[p]
    return A


ANCESTORS = _ancestors()


class Pose:
    """Forward kinematics of one parameter vector, with what the Jacobian needs."""

    def __init__(self, params: np.ndarray, rest: np.ndarray, root_init: np.ndarray):
        angles = params[:3 * (NUM_JOINTS - 1)].reshape(NUM_JOINTS - 1, 3)
        root_euler, self.trans = params[-6:-3], params[-3:]
        local = np.empty((NUM_JOINTS, 3, 3))
        local[0] = root_init @ euler_to_matrix(root_euler, ROOT_ORDER)
        local[1:] = euler_to_matrix_per_joint(angles, EULER_ORDER[1:])
        self.G, J = forward_kinematics(local, rest - rest[0])
        self.J = J + self.trans
        # World axis of every angle, in parameter order (joint angles x, y, z; then the root's).
        axes = np.empty((NUM_JOINTS, 3, 3))
        for j in range(NUM_JOINTS):
            order = ROOT_ORDER if j == 0 else EULER_ORDER[j]
            a = root_euler if j == 0 else angles[j - 1]
            i1, i2, i3 = (_AXIS[c] for c in order)
            base = root_init if j == 0 else self.G[PARENTS[j]]
            # R = R3 R2 R1: angle 3 turns about base e3, angle 2 about base R3 e2, angle 1 about base R3 R2 e1.
            R3 = axis_rotation(i3, a[i3])
            R2 = axis_rotation(i2, a[i2])
            axes[j, i3] = base[:, i3]
            axes[j, i2] = (base @ R3)[:, i2]
            axes[j, i1] = (base @ R3 @ R2)[:, i1]
        self.axes = np.concatenate([axes[1:].reshape(-1, 3), axes[0]])          # (72, 3)
        self.pivots = np.concatenate([np.repeat(self.J[1:], 3, 0), np.repeat(self.J[:1], 3, 0)])
        self.owner = np.concatenate([np.repeat(np.arange(1, NUM_JOINTS), 3), np.zeros(3, int)])

    def attached(self, joints: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        return self.J[joints] + np.einsum("nab,nb->na", self.G[joints], offsets)

    def point_jacobian(self, points: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """d point / d params, (P, 3, NP): rotations turn points below them; translation moves all."""
        mask = ANCESTORS[joints][:, self.owner]                                  # (P, 72)
        d = np.cross(self.axes[None], points[:, None] - self.pivots[None])       # (P, 72, 3)
        jac = np.zeros((len(points), 3, NP))
        jac[:, :, :-3] = np.swapaxes(d * mask[..., None], 1, 2)
        jac[:, :, -3:] = np.eye(3)
        return jac

    def rotation_jacobian(self, bones: np.ndarray) -> np.ndarray:
        """d G_bone / d params, (N, 3, 3, NP)."""
        mask = ANCESTORS[bones][:, self.owner]                                   # (N, 72)
        skew = np.zeros((len(self.axes), 3, 3))
        x, y, z = self.axes.T
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -z, y, -x
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = z, -y, x
        d = np.einsum("kab,nbc->nkac", skew, self.G[bones]) * mask[..., None, None]
        jac = np.zeros((len(bones), 3, 3, NP))
        jac[..., :-3] = np.moveaxis(d, 1, -1)
        return jac


def one_blas_thread():
    """A context with BLAS held to one thread. Each problem is one frame small, so BLAS
    threads only fight each other: on 2 cores the refiner ran 3.5x slower with two."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                     # no threadpoolctl: run as the environment says
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


class Refiner:
    def __init__(self, rest_joints: np.ndarray, markers: MarkerSet, observed: ImuSites, all_sites: ImuSites,
                 config: RefinerConfig = RefinerConfig()):
        self.rest = np.asarray(rest_joints, dtype=np.float64)
        self.markers, self.observed, self.all_sites, self.cfg = markers, observed, all_sites, config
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
        local[0] = root_init @ euler_to_matrix(params[-6:-3], ROOT_ORDER)
        local[1:] = euler_to_matrix_per_joint(params[:-6].reshape(-1, 3), EULER_ORDER[1:])
        return local

    # --- residuals ---------------------------------------------------------------------

    def _frame_terms(self, pose: Pose, obs: FrameObservations, jac: bool):
        c = self.cfg
        res, rows = [], []
        s3 = np.sqrt(c.w_3d) / c.sigma_3d
        res.append(((pose.J - obs.joints) * s3).ravel())
        if jac:
            rows.append(pose.point_jacobian(pose.J, np.arange(NUM_JOINTS)).reshape(-1, NP) * s3)
        P = pose.attached(self.markers.joints, self.markers.offsets)
        z = np.maximum(P[:, 2], 0.05)
        uv = P[:, :2] / z[:, None]
        w2 = np.sqrt(c.w_2d * np.clip(obs.confidence, 0, 1))[:, None] / c.sigma_2d
        res.append(((uv - obs.keypoints) * w2).ravel())
        if jac:
            dP = pose.point_jacobian(P, self.markers.joints)                      # (M, 3, NP)
            duv = (dP[:, :2] * z[:, None, None] - P[:, :2, None] * dP[:, 2:3]) / (z ** 2)[:, None, None]
            rows.append((duv * w2[..., None]).reshape(-1, NP))
        so = np.sqrt(c.w_ori) / c.sigma_ori * obs.imu_observed[:, None, None]
        Rb = pose.G[self.observed.bones]
        res.append(((Rb - obs.imu_ori) * so).ravel())
        if jac:
            rows.append((pose.rotation_jacobian(self.observed.bones) * so[..., None]).reshape(-1, NP))
        return res, rows

    def _site_positions(self, pose: Pose):
        return pose.attached(self.all_sites.bones, self.all_sites.offsets)

    # --- streaming ---------------------------------------------------------------------

    def solve_frame(self, params0: np.ndarray, root_init: np.ndarray, obs: FrameObservations,
                    prev_sites: list[np.ndarray], prev_obs: FrameObservations | None = None) -> np.ndarray:
        """Solve one frame. prev_sites: site positions at t-1 and t-2 (already solved), whose
        acceleration at t-1 is matched with the observations of t-1 (backward difference)."""
        c = self.cfg
        fps2 = c.fps ** 2
        use_acc = len(prev_sites) == 2 and prev_obs is not None
        sa = (np.sqrt(c.w_acc * prev_obs.site_trust)[:, None] / c.sigma_acc) if use_acc else None

        def fun(p):
            pose = Pose(p, self.rest, root_init)
            res, _ = self._frame_terms(pose, obs, False)
            if use_acc:
                acc = (self._site_positions(pose) - 2 * prev_sites[0] + prev_sites[1]) * fps2
                res.append(((acc - prev_obs.site_acc) * sa).ravel())
            return np.concatenate(res)

        def jac(p):
            pose = Pose(p, self.rest, root_init)
            _, rows = self._frame_terms(pose, obs, True)
            if use_acc:
                S = self._site_positions(pose)
                rows.append((pose.point_jacobian(S, self.all_sites.bones) * fps2 * sa[..., None]).reshape(-1, NP))
            return np.concatenate(rows)

        x0 = np.clip(params0, self.lower + 1e-9, self.upper - 1e-9)
        sol = least_squares(fun, x0, jac=jac, bounds=(self.lower, self.upper), method="trf",
                            max_nfev=c.iterations + 1, x_scale="jac")
        return sol.x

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
            p = self.solve_frame(p0, init_local[t, 0], observations[t], sites[-2:][::-1] if len(sites) >= 2 else [],
                                 observations[t - 1] if t else None)
            pose = Pose(p, self.rest, init_local[t, 0])
            local[t] = self.local_rotations(p, init_local[t, 0])
            root[t] = pose.J[0]
            sites.append(self._site_positions(pose))
            if progress is not None:
                progress(t + 1, total or F)
        return local, root

    # --- offline -----------------------------------------------------------------------

    def run_offline(self, init_local: np.ndarray, init_root: np.ndarray, observations: list[FrameObservations],
                    progress=None):
        """A streaming pass, then sweeps over the sequence: every frame solved again with
        both neighbours held at the current estimate (centred differences for the
        accelerations at t-1, t and t+1). Each problem stays one frame big, so the cost
        is linear in the sequence length."""
        with one_blas_thread():
            return self._run_offline(init_local, init_root, observations, progress)

    def _run_offline(self, init_local, init_root, observations, progress=None):
        F = len(observations)
        total = F * (1 + self.cfg.sweeps)
        # Start from the streaming solution; then sweep with both neighbours known.
        s_local, s_root = self._run_streaming(init_local, init_root, observations, progress, total)
        roots = [init_local[t, 0] for t in range(F)]
        params = [self.initial_params(s_local[t], s_root[t]) for t in range(F)]
        for t in range(F):                      # root turn relative to the network's, as in streaming
            params[t][-6:-3] = matrix_to_euler(roots[t].T @ s_local[t, 0], ROOT_ORDER)
        sites = [self._site_positions(Pose(params[t], self.rest, roots[t])) for t in range(F)]
        for sweep in range(self.cfg.sweeps):
            for t in range(F):
                params[t] = self._solve_centred(t, params, roots, sites, observations)
                sites[t] = self._site_positions(Pose(params[t], self.rest, roots[t]))
                if progress is not None:
                    progress(F * (1 + sweep) + t + 1, total)
        local = np.stack([self.local_rotations(params[t], roots[t]) for t in range(F)])
        root = np.stack([Pose(params[t], self.rest, roots[t]).J[0] for t in range(F)])
        return local, root

    def _solve_centred(self, t, params, roots, sites, observations):
        c = self.cfg
        F, fps2 = len(observations), c.fps ** 2
        obs = observations[t]
        # Acceleration residuals this frame's sites enter, as (coefficient on P_t, the rest, frame).
        terms = []
        if 0 < t < F - 1:
            terms.append((-2.0, sites[t - 1] + sites[t + 1], t))
        if t >= 2:
            terms.append((1.0, sites[t - 2] - 2 * sites[t - 1], t - 1))
        if t + 2 < F:
            terms.append((1.0, sites[t + 2] - 2 * sites[t + 1], t + 1))
        scales = [np.sqrt(c.w_acc * observations[k].site_trust)[:, None] / c.sigma_acc for _, _, k in terms]

        def fun(p):
            pose = Pose(p, self.rest, roots[t])
            res, _ = self._frame_terms(pose, obs, False)
            S = self._site_positions(pose)
            for (coef, other, k), sc in zip(terms, scales):
                res.append((((coef * S + other) * fps2 - observations[k].site_acc) * sc).ravel())
            return np.concatenate(res)

        def jac(p):
            pose = Pose(p, self.rest, roots[t])
            _, rows = self._frame_terms(pose, obs, True)
            if terms:
                dS = pose.point_jacobian(self._site_positions(pose), self.all_sites.bones)
                for (coef, _, _), sc in zip(terms, scales):
                    rows.append((dS * coef * fps2 * sc[..., None]).reshape(-1, NP))
            return np.concatenate(rows)

        x0 = np.clip(params[t], self.lower + 1e-9, self.upper - 1e-9)
        return least_squares(fun, x0, jac=jac, bounds=(self.lower, self.upper), method="trf",
                             max_nfev=c.iterations + 1, x_scale="jac").x
