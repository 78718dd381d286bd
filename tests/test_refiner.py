"""The refiner on synthetic sequences: it must improve on a noisy network estimate."""
import numpy as np
import pytest

from core.acceleration import span_frames
from core.capture import network_accelerations
from core.imu_sites import SITE_NAMES, subset
from core.joint_limits import LIMITS_RAD, limits_deg
from core.kinematics import forward_kinematics, global_to_local
from core.markers import MARKER_SETS
from core.metrics import mpjpe, torso_lean_mm
from core.refiner import FrameObservations, Refiner, RefinerConfig
from core.rotations import angle_between, axis_angle_to_matrix, matrix_to_euler_per_joint
from core.skeleton import EULER_ORDER, JOINT_INDEX, JOINT_NAMES
from training.imu_synth import synthesize_acceleration


def _scene(template, frames=14, seed=0, noise_deg=12.0):
    """A smooth dance-like motion in front of a camera, its observations, and a
    'network' estimate: the truth with every joint turned by up to noise_deg."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    aa = np.zeros((frames, 24, 3))
    aa[:, JOINT_INDEX["left_shoulder"], 2] = -0.6 + 0.5 * np.sin(3 * t)
    aa[:, JOINT_INDEX["right_elbow"], 1] = 0.8 + 0.4 * np.sin(2 * t)
    aa[:, JOINT_INDEX["left_knee"], 0] = 0.6 + 0.3 * np.sin(4 * t)
    aa[:, JOINT_INDEX["spine2"], 0] = 0.2
    aa[:, 0] = [np.pi, 0.3 * np.sin(t)[0], 0.0]              # facing the camera (OpenCV: y down)
    local = axis_angle_to_matrix(aa)
    root = np.stack([0.2 * np.sin(t), 0.1 * np.cos(t), 4.0 + 0.2 * t], 1)
    rest = template.rest_joints
    G, J = forward_kinematics(local, rest - rest[0])
    J = J + root[:, None]
    ms = template.marker_set("blazepose33")
    P = ms.positions(G, J)
    kp = P[..., :2] / P[..., 2:] + rng.normal(scale=0.002, size=P[..., :2].shape)
    obs_sites, all_sites = template.imu_sites(subset(4)), template.imu_sites(SITE_NAMES)
    ori = obs_sites.orientations(G)
    acc = synthesize_acceleration(all_sites.positions(G, J), 60.0)      # +-1/15 s, as the refiner compares
    # A network's error drifts slowly rather than jumping from frame to frame.
    axis = rng.normal(size=(1, 24, 3)) + 0.3 * np.sin(5 * t)[:, None, None] * rng.normal(size=(1, 24, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    noisy = local @ axis_angle_to_matrix(axis * np.radians(rng.uniform(0.5, 1.0, (1, 24, 1)) * noise_deg))
    Gn, Jn = forward_kinematics(noisy, rest - rest[0])
    root_n = root + rng.normal(scale=0.03, size=3)
    Jn = Jn + root_n[:, None]
    net_acc = network_accelerations(Gn, Jn, all_sites, 60.0, span_frames(60.0))
    obs_idx = [SITE_NAMES.index(s) for s in obs_sites.names]
    observations = []
    for f in range(frames):
        site_acc, trust = net_acc[f].copy(), np.full(17, 0.1)
        site_acc[obs_idx], trust[obs_idx] = acc[f, obs_idx], 1.0
        observations.append(FrameObservations(Jn[f], kp[f], np.ones(33), ori[f], np.ones(4, bool), site_acc, trust))
    refiner = Refiner(rest, ms, obs_sites, all_sites, RefinerConfig(fps=60.0))
    return {"refiner": refiner, "obs": observations, "noisy": noisy, "root_n": root_n, "J": J, "Jn": Jn,
            "G": G, "kp": kp, "ms": ms, "obs_sites": obs_sites, "rest": rest}


def _evaluate(s, local, root):
    G, J = forward_kinematics(local, s["rest"] - s["rest"][0])
    J = J + root[:, None]
    P = s["ms"].positions(G, J)
    reproj = np.linalg.norm(P[..., :2] / P[..., 2:] - s["kp"], axis=-1).mean()
    ori_err = np.degrees(angle_between(G[:, s["obs_sites"].bones], s["obs_sites"].orientations(s["G"])))
    return mpjpe(J, s["J"]), reproj, ori_err


@pytest.mark.parametrize("mode", ["streaming", "offline"])
def test_refinement_beats_the_network(template, mode):
    s = _scene(template)
    run = s["refiner"].run_streaming if mode == "streaming" else s["refiner"].run_offline
    local, root = run(s["noisy"], s["root_n"], s["obs"])
    before = _evaluate(s, s["noisy"], s["root_n"])
    after = _evaluate(s, local, root)
    assert after[0] < 0.8 * before[0], (before[0], after[0])         # MPJPE (root aligned)
    assert after[1] < 0.7 * before[1], (before[1], after[1])         # reprojection on the Z=1 plane
    assert after[2].max() < 3.0, after[2].max()                      # observed bones follow their IMUs
    # Joint limits hold on every frame.
    angles = matrix_to_euler_per_joint(local[:, 1:], EULER_ORDER[1:])
    assert np.all(angles >= LIMITS_RAD[..., 0] - 1e-6) and np.all(angles <= LIMITS_RAD[..., 1] + 1e-6)


@pytest.mark.parametrize("mode", ["streaming", "offline"])
def test_the_prior_keeps_the_chain_ends_near_the_network_where_their_keypoints_are_noisy(template, mode):
    """E_prior: with the keypoints on the hands and feet noisy (about 6 px at f = 600 px), the
    refiner without E_prior turns the ends (wrists, hands, ankles, feet) to fit them, well past
    the network's error (66 degrees off the truth, the network 9); with it they stay near the
    network's (12), and the joints about as accurate. The joints' cost of E_prior (no prior /
    with it, mm; the start 104.5 mm off): damping 1.0 streaming 61.3 / 60.6, offline 62.7 / 65.1;
    with the shipped damping 0.3 64.3 / 65.5 and 66.3 / 69.7. This scene's start is random noise on
    every joint, and the ends' keypoints 6 px off: a step nearer Gauss-Newton's fits them more with
    or without the prior, where on the renders and the synthetic split it is the better solve
    (docs/evaluation_varied.md, seventeenth session)."""
    from dataclasses import replace
    from core.refiner import PRIOR_JOINTS
    s = _scene(template, frames=40, seed=4)
    rng = np.random.default_rng(11)
    names = [k for k, _ in MARKER_SETS["blazepose33"]]
    ends = [names.index(f"{side}_{k}") for side in ("left", "right")
            for k in ("heel", "foot_index", "pinky", "index", "thumb")]
    for o in s["obs"]:
        o.keypoints[ends] += rng.normal(scale=0.01, size=(len(ends), 2))
    joints = [JOINT_INDEX[n] for n in PRIOR_JOINTS if n != "head"]

    def end_error(local):
        local_true = global_to_local(s["G"])
        return np.degrees(angle_between(local[:, joints], local_true[:, joints])).mean()

    errors, mpjpes = {}, {}
    for w in (0.0, 1.0):
        refiner = Refiner(s["rest"], s["ms"], s["obs_sites"], s["refiner"].all_sites,
                          replace(s["refiner"].cfg, w_prior=w))
        run = refiner.run_streaming if mode == "streaming" else refiner.run_offline
        local, root = run(s["noisy"], s["root_n"], s["obs"])
        errors[w], mpjpes[w] = end_error(local), _evaluate(s, local, root)[0]
    network = end_error(s["noisy"])
    assert errors[0.0] > 1.3 * network, (errors, network)              # without: past the network's error
    assert errors[1.0] < 0.75 * errors[0.0], (errors, network)
    assert mpjpes[1.0] < mpjpes[0.0] + 4.5, mpjpes         # the joints within 4.5 mm (offline 66 and 70 here)


def test_streaming_and_offline_agree(template):
    s = _scene(template, seed=1)
    a = s["refiner"].run_streaming(s["noisy"], s["root_n"], s["obs"])
    b = s["refiner"].run_offline(s["noisy"], s["root_n"], s["obs"])
    ea, eb = _evaluate(s, *a)[0], _evaluate(s, *b)[0]
    assert abs(ea - eb) < 0.2 * max(ea, eb), (ea, eb)


def test_limits_table_is_complete_and_mirrored():
    lim = limits_deg()
    assert lim.shape == (23, 3, 2) and np.all(lim[..., 0] < lim[..., 1])
    i, j = JOINT_INDEX["left_hip"] - 1, JOINT_INDEX["right_hip"] - 1
    np.testing.assert_array_equal(lim[j, 1], -lim[i, 1, ::-1])
    # The Euler order's middle angle stays away from gimbal lock.
    for k, order in enumerate(EULER_ORDER[1:]):
        middle = "XYZ".index(order[1])
        assert np.all(np.abs(lim[k, middle]) <= 85.0), (k, order)


def test_outside_limits_measures_the_angle_past_the_nearest_limit():
    """The rest pose lies inside; a left elbow turned 25 degrees about Y, 20 past its +5 limit,
    reads 20 degrees there and 0 elsewhere; the same turn the other way, inside, reads 0."""
    from core.joint_limits import outside_limits_deg
    from core.rotations import axis_rotation
    local = np.tile(np.eye(3), (3, 24, 1, 1))
    elbow = JOINT_INDEX["left_elbow"]
    local[1, elbow] = axis_rotation(1, np.radians(25.0))
    local[2, elbow] = axis_rotation(1, np.radians(-25.0))
    out = outside_limits_deg(local)
    assert out.shape == (3, 23)
    np.testing.assert_allclose(out[1, elbow - 1], 20.0, atol=1e-3)
    np.testing.assert_allclose(np.delete(out, elbow - 1, axis=1), 0.0, atol=1e-3)
    np.testing.assert_allclose(out[[0, 2]], 0.0, atol=1e-3)


def test_pose_matches_generic_kinematics_and_its_jacobians_match_finite_differences(template):
    """A batch of three different poses: each frame's kinematics and Jacobians are its own."""
    from core.refiner import NP, Pose
    from core.rotations import axis_angle_to_matrix as aa2m
    rng = np.random.default_rng(4)
    s = _scene(template, frames=3)
    refiner = s["refiner"]
    params = np.concatenate([rng.uniform(-0.4, 0.4, (3, NP - 3)), [[0.1, -0.2, 4.0]] * 3], axis=1)
    root_init = aa2m(np.array([[np.pi, 0.2, 0.1], [np.pi, -0.3, 0.0], [2.5, 0.1, -0.2]]))
    pose = Pose(params, s["rest"], root_init)
    for b in range(3):
        local = refiner.local_rotations(params[b], root_init[b])
        G, J = forward_kinematics(local, s["rest"] - s["rest"][0], params[b, -3:])
        np.testing.assert_allclose(pose.G[b], G, atol=1e-12)
        np.testing.assert_allclose(pose.J[b], J, atol=1e-12)
    bones = np.arange(24)
    offsets = rng.normal(scale=0.1, size=(24, 3))
    points = pose.attached(bones, offsets)
    dP, dR = pose.point_jacobian(points, bones), pose.rotation_jacobian(bones)
    assert dP.shape == (3, 24, 3, NP) and dR.shape == (3, 24, 3, 3, NP)
    h = 1e-6
    for k in rng.choice(NP, 12, replace=False):
        e = np.zeros(NP)
        e[k] = h
        plus, minus = Pose(params + e, s["rest"], root_init), Pose(params - e, s["rest"], root_init)
        fd_p = (plus.attached(bones, offsets) - minus.attached(bones, offsets)) / (2 * h)
        fd_r = (plus.G - minus.G) / (2 * h)
        np.testing.assert_allclose(dP[..., k], fd_p, atol=1e-6)
        np.testing.assert_allclose(dR[..., k], fd_r, atol=1e-6)
    sub = pose.take(np.array([2, 0]))
    np.testing.assert_allclose(sub.point_jacobian(sub.attached(bones, offsets), bones), dP[[2, 0]], atol=1e-12)


def test_the_network_pose_term_holds_the_pelvis_with_the_body_s_weight_and_the_rest_relative_to_it(template):
    """E_3D: a network pose shifted as a whole leaves only the pelvis row, with sqrt(24) times a
    joint's weight (so the root is held as firmly as all 24 joints held it), and a network pose
    whose pelvis alone moved is matched by every other joint relative to it. The rows' Jacobian
    matches finite differences of the rows."""
    from types import SimpleNamespace
    from core.refiner import NP, JointsTerm, Pose
    from core.rotations import axis_angle_to_matrix as aa2m
    rng = np.random.default_rng(7)
    rest = template.rest_joints
    cfg = RefinerConfig()
    term = JointsTerm(cfg, slice(0, 24))
    scale = np.sqrt(cfg.w_3d) / cfg.sigma_3d
    params = np.concatenate([rng.uniform(-0.3, 0.3, (2, NP - 3)), [[0.1, -0.2, 4.0]] * 2], axis=1)
    root_init = aa2m(np.array([[np.pi, 0.2, 0.1], [np.pi, -0.3, 0.0]]))
    pose = Pose(params, rest, root_init)
    joints = pose.attached(np.arange(24), np.zeros((24, 3)))
    dpts = pose.point_jacobian(joints, np.arange(24))
    shift = np.array([0.03, -0.02, 0.05])
    res, _ = term(pose, joints, dpts, SimpleNamespace(joints=joints - shift), False)
    res = res.reshape(2, 24, 3)
    np.testing.assert_allclose(res[:, 0], np.broadcast_to(shift * scale * np.sqrt(24), (2, 3)), atol=1e-9)
    np.testing.assert_allclose(res[:, 1:], 0.0, atol=1e-9)
    moved = joints.copy()
    moved[:, 0] += shift                              # the network's pelvis alone elsewhere
    res, J = term(pose, joints, dpts, SimpleNamespace(joints=moved), True)
    res = res.reshape(2, 24, 3)
    np.testing.assert_allclose(res[:, 1:], np.broadcast_to(shift * scale, (2, 23, 3)), atol=1e-9)
    h, net = 1e-6, SimpleNamespace(joints=joints + rng.normal(scale=0.05, size=joints.shape))
    for k in rng.choice(NP, 10, replace=False):
        e = np.zeros(NP)
        e[k] = h
        rows = []
        for sign in (1, -1):
            p = Pose(params + sign * e, rest, root_init)
            pts = p.attached(np.arange(24), np.zeros((24, 3)))
            rows.append(term(p, pts, None, net, False)[0])
        np.testing.assert_allclose(J[..., k], (rows[0] - rows[1]) / (2 * h), atol=1e-5)


def test_bounded_lm_solves_a_bounded_problem_and_respects_the_box():
    from core.refiner import bounded_lm
    target = np.array([0.5, 2.0, -3.0])
    lower, upper = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])

    def fun(x):                                        # a mildly nonlinear fit
        return np.concatenate([x - target, 0.1 * np.sin(x)])

    def jac(x):
        return np.vstack([np.eye(3), 0.1 * np.diag(np.cos(x))])

    def normal(x, r):
        J = jac(x)
        return J.T @ J, J.T @ r

    x = bounded_lm(fun, normal, np.zeros(3), lower, upper, iterations=20)
    assert np.all(x >= lower) and np.all(x <= upper)
    np.testing.assert_allclose(x[1:], [1.0, -1.0], atol=1e-9)          # pinned at the bounds
    assert abs(x[0] + 0.1 * np.sin(x[0]) * 0.1 * np.cos(x[0]) - 0.5) < 1e-3   # stationary in the free one


def test_solve_spd_solves_each_problem_and_refuses_one_that_is_not_positive_definite():
    from core.refiner import _solve_spd
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 10, 6))
    M = A.transpose(0, 2, 1) @ A + 0.1 * np.eye(6)
    M[1] = -M[1]                                       # negative definite: Cholesky fails
    b = rng.normal(size=(3, 6))
    step, ok = _solve_spd(M.copy(), b.copy())
    assert ok.tolist() == [True, False, True]
    for i in (0, 2):
        np.testing.assert_allclose(M[i] @ step[i], b[i], atol=1e-10)
    assert not step[1].any()


def test_offline_windows_in_worker_processes_are_as_accurate_as_one_serial_solve(template):
    s = _scene(template, frames=250, seed=2)
    local0, root0 = s["noisy"], s["root_n"]
    serial = s["refiner"].run_offline(local0, root0, s["obs"])
    windowed = Refiner(s["rest"], s["ms"], s["obs_sites"], s["refiner"].all_sites,
                       RefinerConfig(fps=60.0, workers=2, window_overlap=30))
    windows = windowed.run_offline(local0, root0, s["obs"])
    assert windowed.windows_solved == 2 and s["refiner"].windows_solved == 1   # the workers really ran
    J1 = forward_kinematics(serial[0], s["rest"] - s["rest"][0], serial[1])[1]
    J2 = forward_kinematics(windows[0], s["rest"] - s["rest"][0], windows[1])[1]
    # Same shape, same accuracy (the windows drift differently, so not the same numbers).
    assert J1.shape == J2.shape
    assert abs(mpjpe(J2, s["J"]) - mpjpe(J1, s["J"])) < 3.0      # mm
    assert mpjpe(J2, s["J"]) < mpjpe(s["Jn"], s["J"])


def test_the_demo_truth_lies_inside_the_joint_limits():
    """The limits hold the template's own angles for a performer (the retarget's spine and
    collar offsets included): clamping the truth bends the nearest free joint instead, which
    leaned every captured torso towards the camera (issue 13)."""
    from pathlib import Path

    from core.joint_limits import clip_to_limits
    from core.motion import load_motion
    gt = load_motion(Path(__file__).resolve().parents[1] / "samples" / "demo_take" / "gt.npz")
    angles = np.stack([matrix_to_euler_per_joint(L[1:], EULER_ORDER[1:]) for L in gt.local_rots])
    moved = np.degrees(np.abs(clip_to_limits(angles) - angles))
    body = [j - 1 for j in range(1, 24) if not JOINT_NAMES[j].endswith(("_wrist", "_hand"))]
    assert (moved[:, body] > 1.0).mean() < 0.002, (moved[:, body] > 1.0).mean(0)


@pytest.mark.parametrize("pitch_deg", [0.0, 12.0, -10.0])
def test_a_refiner_started_at_the_truth_stays_there(template, tmp_path, pitch_deg):
    """Exact keypoints, IMU orientations and calibration, the network's output replaced by the
    truth: the refiner moves the joints by millimetres and leaves the torso upright, also where
    the camera is pitched and the stages work in the levelled view (measured 2026-12-22: lean
    +0.3, +0.2, +0.4 mm; 1.6, 1.7, 1.7 mm MPJPE)."""
    from core.capture import load_inputs, run_refiner
    from core.network import NetworkOutput
    from core.take import load_take
    from helpers import upright_take
    motion, first = upright_take(tmp_path / "take", template, return_motion=True, pitch_deg=pitch_deg,
                                 height_m=template.height)       # the body the truth was made with
    inputs = load_inputs(load_take(tmp_path / "take"))
    G, J = motion.forward()
    V = np.asarray(inputs.view)                          # camera = V @ levelled
    local0 = motion.local_rots.copy()
    local0[:, 0] = V.T @ local0[:, 0]
    Jl, Gl = J @ V, np.einsum("ji,fkjl->fkil", V, G)
    net = NetworkOutput(Jl - Jl[:, :1], local0, Gl, Jl - Jl[:, :1], Jl[:, 0])
    local, root = run_refiner(net, Jl[:, 0].copy(), inputs, RefinerConfig(fps=inputs.fps), "streaming")
    G2, J2 = forward_kinematics(local, template.rest_joints, root - template.rest_joints[0])
    J2 = J2 @ V.T
    lean_mm = torso_lean_mm(J2[first:], J[first:])
    assert abs(lean_mm) < 3.0, lean_mm
    assert mpjpe(J2[first:], J[first:]) < 5.0           # mm, root-aligned


def test_frames_solved_side_by_side_get_each_their_own_solution(template):
    """The batched solver is the one-frame solver run B times: a batch of frames gives the
    same parameters as each frame alone, and the compacted acceleration rows the same normal
    equations as the full ones."""
    from core.refiner import Observations
    s = _scene(template, frames=24, seed=3)
    refiner = s["refiner"]
    obs = Observations.stack(s["obs"])
    obs.network_params = refiner.initial_params(s["noisy"], s["root_n"])       # E_prior's target
    n = refiner.span
    sites = refiner._site_positions(_pose_of(refiner, s["noisy"], s["root_n"]))
    frames = np.array([2 * n + 1, 3 * n, 5 * n + 2])
    params0 = refiner.initial_params(s["noisy"][frames], s["root_n"][frames])
    acc = refiner._acc_windows(frames, sites, obs, (-n, 0, n))
    together, _ = refiner._solve(params0, s["noisy"][frames, 0], obs.take(frames), acc)
    for i, f in enumerate(frames):
        alone, _ = refiner._solve(params0[i:i + 1], s["noisy"][[f], 0], obs.take([f]),
                                  refiner._acc_windows(np.array([f]), sites, obs, (-n, 0, n)))
        np.testing.assert_allclose(together[i], alone[0], atol=1e-9)
    assert np.abs(together - params0).max() > 1e-3                    # it did move


def test_compacted_acceleration_rows_give_the_full_normal_equations(template):
    from core.refiner import NP, Observations
    rng = np.random.default_rng(5)
    s = _scene(template, frames=24, seed=3)
    refiner = s["refiner"]
    obs = Observations.stack(s["obs"])
    n = refiner.span
    sites = rng.normal(size=(24, len(refiner.all_sites), 3))
    frames = np.array([0, n, 2 * n + 1, 23])                           # windows past both ends included
    acc = refiner._acc_windows(frames, sites, obs, (-n, 0, n))
    dS = rng.normal(size=(len(frames), len(refiner.all_sites), 3, NP))
    res = acc.residuals(sites[frames] + 0.01)
    J = acc.jacobians(dS)
    Jc, rc = acc.compact(dS, res)
    assert Jc.shape[1] == J.shape[1] // 3
    Jt, Jct = J.transpose(0, 2, 1), Jc.transpose(0, 2, 1)
    np.testing.assert_allclose(Jct @ Jc, Jt @ J, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose((Jct @ rc[..., None]), (Jt @ res[..., None]), rtol=1e-10, atol=1e-8)


def _pose_of(refiner, local, root):
    from core.refiner import Pose
    return Pose(refiner.initial_params(local, root), refiner.rest, local[:, 0])


def test_an_offline_start_streamed_in_segments_is_as_accurate_as_one_stream(template, monkeypatch):
    """Offline, the streaming pass runs in pieces side by side, each from its own start; the
    sweeps join them, so the result is as accurate as from one stream over the sequence."""
    import core.refiner as refiner_module
    s = _scene(template, frames=250, seed=2)
    one = s["refiner"].run_offline(s["noisy"], s["root_n"], s["obs"])
    monkeypatch.setattr(refiner_module, "OFFLINE_SEGMENT_FRAMES", 60)          # 4 pieces
    pieces = s["refiner"].run_offline(s["noisy"], s["root_n"], s["obs"])
    e_one, e_pieces = _evaluate(s, *one)[0], _evaluate(s, *pieces)[0]
    assert np.abs(pieces[1] - one[1]).max() > 1e-6                            # the pieces really ran
    assert abs(e_pieces - e_one) < 1.0, (e_one, e_pieces)                     # mm
    assert e_pieces < 0.8 * _evaluate(s, s["noisy"], s["root_n"])[0]


@pytest.mark.parametrize("frames", [0, 1, 2])
def test_sequences_too_short_for_an_acceleration_window_are_refined(template, frames):
    s = _scene(template, frames=3)
    for run in (s["refiner"].run_streaming, s["refiner"].run_offline):
        local, root = run(s["noisy"][:frames], s["root_n"][:frames], s["obs"][:frames])
        assert local.shape == (frames, 24, 3, 3) and root.shape == (frames, 3)
        assert np.isfinite(local).all() and np.isfinite(root).all()


def test_an_acceleration_nobody_trusts_changes_nothing_even_when_it_is_not_a_number(template):
    """A window that does not exist, or a site with trust 0, reads nothing: a NaN there leaves
    the solution as a zero would."""
    from dataclasses import replace
    s = _scene(template, frames=20, seed=4)
    for run in (s["refiner"].run_streaming, s["refiner"].run_offline):
        zero, nan = list(s["obs"]), list(s["obs"])
        trust = np.zeros_like(s["obs"][0].site_trust)
        zero[0] = replace(s["obs"][0], site_acc=np.zeros_like(s["obs"][0].site_acc), site_trust=trust)
        nan[0] = replace(s["obs"][0], site_acc=np.full_like(s["obs"][0].site_acc, np.nan), site_trust=trust)
        a, b = run(s["noisy"], s["root_n"], zero), run(s["noisy"], s["root_n"], nan)
        np.testing.assert_allclose(b[0], a[0], atol=1e-12)
        np.testing.assert_allclose(b[1], a[1], atol=1e-12)
