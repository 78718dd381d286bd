"""core.smoothing: the offline capture's centred Gaussian over time."""
import numpy as np

from core.rotations import angle_between, axis_angle_to_matrix, matrix_to_quat, quat_to_matrix
from core.smoothing import one_signed, smooth_motion


def _turning(frames=120, fps=30.0):
    """A joint turning slowly about z (0.5 rad/s) and a pelvis moving at 1 m/s along x."""
    t = np.arange(frames) / fps
    aa = np.zeros((frames, 2, 3))
    aa[:, 1, 2] = 0.5 * t
    root = np.stack([t, np.zeros_like(t), 4.0 + 0 * t], 1)
    return axis_angle_to_matrix(aa), root


def test_a_smooth_motion_is_left_as_it_is_and_sigma_zero_changes_nothing():
    local, root = _turning()
    out_local, out_root = smooth_motion(local, root, 30.0, 0.05)
    inner = slice(10, -10)                       # the ends are extended by their nearest frame
    assert np.degrees(angle_between(out_local[inner], local[inner])).max() < 0.01
    np.testing.assert_allclose(out_root[inner], root[inner], atol=1e-9)
    same_local, same_root = smooth_motion(local, root, 30.0, 0.0)
    assert same_local is local and same_root is root


def test_frame_to_frame_shake_is_taken_out():
    rng = np.random.default_rng(3)
    local, root = _turning()
    shake = axis_angle_to_matrix(rng.normal(scale=np.radians(2.0), size=local.shape[:2] + (3,)))
    noisy_local, noisy_root = local @ shake, root + rng.normal(scale=0.01, size=root.shape)
    out_local, out_root = smooth_motion(noisy_local, noisy_root, 30.0, 0.05)
    inner = slice(10, -10)
    before = np.degrees(angle_between(noisy_local[inner], local[inner])).mean()
    after = np.degrees(angle_between(out_local[inner], local[inner])).mean()
    assert after < 0.6 * before, (before, after)
    assert np.abs(out_root - root)[inner].mean() < 0.6 * np.abs(noisy_root - root)[inner].mean()
    # Still rotations.
    np.testing.assert_allclose(out_local @ out_local.transpose(0, 1, 3, 2), np.broadcast_to(np.eye(3), out_local.shape),
                               atol=1e-9)


def test_quaternion_signs_do_not_matter():
    """q and -q are the same turn: frames whose quaternion comes out negated smooth as if they had not."""
    local, root = _turning()
    q = matrix_to_quat(local)
    flipped = q * np.where(np.arange(len(q)) % 3 == 1, -1.0, 1.0)[:, None, None]
    np.testing.assert_allclose(one_signed(flipped), one_signed(q), atol=1e-12)
    a, _ = smooth_motion(quat_to_matrix(flipped), root, 30.0, 0.05)
    b, _ = smooth_motion(local, root, 30.0, 0.05)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_the_offline_refined_motion_is_smoothed_and_the_streaming_one_is_not(template, monkeypatch):
    """core.capture.refine_motion smooths what the offline refiner returns (config.smooth_s) and
    hands the streaming refiner's result on as it is."""
    from core import capture
    from core.kinematics import forward_kinematics
    from core.network import NetworkOutput
    from core.refiner import Refiner, RefinerConfig
    rng = np.random.default_rng(5)
    F, rest = 40, template.rest_joints
    local = axis_angle_to_matrix(rng.normal(scale=0.2, size=(F, 24, 3)))
    root = np.tile([0.0, 0.0, 4.0], (F, 1)) + rng.normal(scale=0.01, size=(F, 3))
    G, J = forward_kinematics(local, rest - rest[0])
    out = NetworkOutput(J, local, G, J, root)
    monkeypatch.setattr(Refiner, "run_offline", lambda self, l, r, obs, progress=None: (l, r))
    monkeypatch.setattr(Refiner, "run_streaming", lambda self, l, r, obs, progress=None: (l, r))
    sites = ("left_lower_arm", "right_lower_arm", "left_lower_leg", "right_lower_leg")
    args = (np.zeros((F, 33, 2)), np.ones((F, 33)), np.tile(np.eye(3), (F, 4, 1, 1)), np.zeros((F, 4, 3)),
            np.ones((F, 4), bool), sites, template)
    cfg = RefinerConfig(fps=30.0)
    smoothed = smooth_motion(local, root, 30.0, cfg.smooth_s)
    off_local, off_root = capture.refine_motion(out, root, *args, cfg, "offline")
    np.testing.assert_allclose(off_local, smoothed[0], atol=1e-12)
    np.testing.assert_allclose(off_root, smoothed[1], atol=1e-12)
    on_local, on_root = capture.refine_motion(out, root, *args, cfg, "streaming")
    np.testing.assert_array_equal(on_local, local)
    np.testing.assert_array_equal(on_root, root)
