"""core.features: the network's input vector."""
import numpy as np

from core import camera as cam
from core import features
from core.calibration import Calibration
from core.capture import TakeInputs
from core.imu_resample import FrameImu
from core.keypoints import Keypoints
from core.rotations import matrix_to_quat


def test_network_input_layout(template, rng):
    F, M, N = 5, 33, 4
    intr = cam.Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    px = rng.uniform(0, 480, size=(F, M, 2))
    conf = rng.uniform(0, 1, size=(F, M))
    conf[2] = 0.0                                      # nobody in frame 2
    kp = Keypoints("blazepose33", px, conf, 640, 480, 30.0)
    quats = matrix_to_quat(np.broadcast_to(np.eye(3), (F, N, 3, 3)))
    acc = rng.normal(size=(F, N, 3))
    observed = np.ones((F, N), bool)
    observed[3, 1] = False                              # one IMU dropped out in frame 3
    imu = FrameImu(template.imu_sites().names, quats, acc, observed)
    R_i2c = cam.look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]).R
    calib = Calibration(R_i2c, {s: np.eye(3) for s in imu.sites})
    x = TakeInputs(kp, intr, calib, imu, template).features()
    assert x.shape == (F, features.input_size(M, N)) == (F, 3 * 33 + 12 * 4 + 7) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, :2], (px[0, 0] - [320, 240]) / 500.0, rtol=1e-6)
    np.testing.assert_allclose(x[0, 2 * M:3 * M], conf[0], rtol=1e-6)
    assert not x[2, :3 * M].any()                       # undetected frame: zeros
    ori = x[:, 3 * M:3 * M + 9 * N].reshape(F, N, 3, 3)
    np.testing.assert_allclose(ori[0, 0], R_i2c, atol=1e-6)
    A = x[:, 3 * M + 9 * N:3 * M + 12 * N].reshape(F, N, 3)
    np.testing.assert_allclose(A[0], acc[0] @ R_i2c.T, atol=1e-5)
    assert not A[3, 1].any() and not ori[3, 1].any() and A[3, 0].any()
    np.testing.assert_allclose(x[:, -7:], np.broadcast_to(template.key_bone_lengths, (F, 7)), rtol=1e-6)


def test_centred_keypoints_ignore_where_the_performer_stands(rng):
    M, N = 33, 4
    layout = features.InputLayout(M, N)
    torso = features.torso_keypoints("blazepose33")
    assert torso == [11, 12, 23, 24]
    kp = rng.uniform(-0.2, 0.2, size=(3, M, 2))
    conf = rng.uniform(0.5, 1.0, size=(3, M))
    conf[1, torso] = 0.0                               # frame 1: no torso keypoint seen
    conf[2] = 0.0                                      # frame 2: nobody
    conf[0, 5] = 0.0                                   # an unseen keypoint stays zero
    x = features.assemble(kp, conf, np.zeros((3, N, 3, 3)), np.zeros((3, N, 3)), np.ones(7))
    moved = features.assemble(kp + [0.3, -0.1], conf, np.zeros((3, N, 3, 3)), np.zeros((3, N, 3)), np.ones(7))
    a = features.centre_keypoints(x, layout, torso)
    np.testing.assert_allclose(a, features.centre_keypoints(moved, layout, torso), atol=1e-6)
    centred = a[:, layout.keypoints].reshape(3, M, 2)
    w = conf[0, torso]
    expected = (kp[0] - (w[:, None] * kp[0, torso]).sum(0) / w.sum()) * features.CENTRED_KEYPOINT_SCALE
    expected[5] = 0.0
    np.testing.assert_allclose(centred[0], expected, atol=1e-6)
    seen = conf[1] > 0                                 # frame 1 falls back on all the seen keypoints
    np.testing.assert_allclose((conf[1][:, None] * centred[1]).sum(0), 0.0, atol=1e-5)
    assert np.all(centred[1, ~seen] == 0) and np.all(centred[2] == 0)
    np.testing.assert_array_equal(a[:, layout.confidence], x[:, layout.confidence])   # the rest unchanged
    np.testing.assert_array_equal(x[:, layout.keypoints], features.assemble(
        kp, conf, np.zeros((3, N, 3, 3)), np.zeros((3, N, 3)), np.ones(7))[:, layout.keypoints])  # no side effect


def test_the_stages_see_the_camera_levelled_and_nothing_outside_the_image(template, rng):
    """With the calibration's pitch and roll, the stages' inputs are a level camera's at the same
    centre (keypoint rays, orientations and accelerations turned by view^T); keypoints outside
    the image count as unseen (confidence 0, as in the training keypoints)."""
    from core.calibration import camera_from_world_tilt
    F, M, N = 4, 33, 4
    intr = cam.Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    px = rng.uniform(10, 470, size=(F, M, 2))
    px[1, 5] = [-3.0, 200.0]                            # left of the image
    px[2, 7] = [300.0, 480.0]                           # on the bottom edge: outside
    kp = Keypoints("blazepose33", px, np.full((F, M), 0.9), 640, 480, 30.0)
    quats = matrix_to_quat(np.broadcast_to(np.eye(3), (F, N, 3, 3)))
    imu = FrameImu(template.imu_sites().names, quats, rng.normal(size=(F, N, 3)), np.ones((F, N), bool))
    R_i2c = cam.look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]).R
    calib = Calibration(R_i2c, {s: np.eye(3) for s in imu.sites}, pitch_deg=10.0, roll_deg=-3.0)
    tilted = TakeInputs(kp, intr, calib, imu, template, level=False)
    level = TakeInputs(kp, intr, calib, imu, template)
    Q = camera_from_world_tilt(10.0, -3.0)
    np.testing.assert_allclose(level.view, Q, atol=1e-15)
    np.testing.assert_array_equal(tilted.view, np.eye(3))
    np.testing.assert_allclose(level.orientations, Q.T @ tilted.orientations, atol=1e-12)
    np.testing.assert_allclose(level.accelerations, tilted.accelerations @ Q, atol=1e-12)
    np.testing.assert_allclose(level.canonical, cam.turned_view(tilted.canonical, Q), atol=1e-12)
    np.testing.assert_allclose(level.stage_tilt, (0.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(tilted.stage_tilt, (10.0, -3.0), atol=1e-9)
    assert level.confidence[1, 5] == 0.0 and level.confidence[2, 7] == 0.0
    assert (level.confidence > 0).sum() == F * M - 2
    # The motion turned back: a pelvis and root rotation in the stages' frame -> the camera's.
    local = np.tile(np.eye(3), (F, 24, 1, 1))
    cam_local, cam_root = level.camera_motion(local, np.tile([0.0, 0.0, 4.0], (F, 1)))
    np.testing.assert_allclose(cam_root, np.tile(Q @ [0.0, 0.0, 4.0], (F, 1)), atol=1e-12)
    np.testing.assert_allclose(cam_local[:, 0], np.broadcast_to(Q, (F, 3, 3)), atol=1e-12)
    np.testing.assert_array_equal(cam_local[:, 1:], local[:, 1:])
