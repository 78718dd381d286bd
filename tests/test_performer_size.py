"""The performer's height from the opening jump and the held pose (core.performer_size)."""
import numpy as np
import pytest

from core.acceleration import padded_second_difference, span_frames
from core.camera import Intrinsics, project
from core.frames import ZUP_TO_YUP
from core.imu_log import SensorStream
from core.keypoints import Keypoints
from core.performer_size import jump_depth, performer_size

FACING = np.diag([1.0, -1.0, -1.0])          # an upright body facing a level camera (camera axes)
R_I2C = FACING @ ZUP_TO_YUP                  # the inertial frame (Z up) into the camera's


def jumping_take(template, scale, depth=4.0, hop=0.2, fps=30.0, noise_px=0.5, seed=0):
    """A body `scale` times the template's size standing still in its rest pose `depth` m before
    a level camera, hopping `hop` m once in the first two seconds, then standing: projected
    BlazePose keypoints, and 4 IMUs at 60 Hz whose free acceleration is the hop's as the product
    models IMU readings (second differences over +-1/15 s), with noise and a bias."""
    rng = np.random.default_rng(seed)
    body = template.scaled(scale)

    def rise(t):                              # a hop with a dip before take-off, 0.6 s from t = 0.5 s
        u = np.clip((t - 0.5) / 0.6, 0.0, 1.0)
        return hop * (np.sin(np.pi * u) ** 2 - 0.25 * np.sin(2 * np.pi * u) ** 2)

    t_video = np.arange(int(3.0 * fps)) / fps
    floor_to_camera = np.array([0.0, 1.0, depth]) - FACING @ [0.0, body.rest_joints[0, 1], 0.0]
    G = np.broadcast_to(FACING, (len(t_video), 24, 3, 3))
    J = (body.rest_joints[None] + rise(t_video)[:, None, None] * [0.0, 1.0, 0.0]) @ FACING.T + floor_to_camera
    intr = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    markers = body.marker_set("blazepose33")
    px, _ = project(markers.positions(G, J), intr)
    px = px + rng.normal(scale=noise_px, size=px.shape)
    kp = Keypoints("blazepose33", px, np.ones(px.shape[:2]), 640, 480, fps, "projected")
    t_imu = np.arange(int(3.0 * 60)) / 60.0
    # read as the product reads IMU accelerations (core.acceleration: +-1/15 s second differences)
    acc_up = padded_second_difference(rise(t_imu), 60.0, span_frames(60.0))
    sites = template.imu_sites()
    streams = [SensorStream(name, t_imu, np.tile([1.0, 0.0, 0.0, 0.0], (len(t_imu), 1)),
                            np.stack([np.zeros_like(acc_up), np.zeros_like(acc_up), acc_up], 1)
                            + rng.normal(scale=0.05, size=(len(t_imu), 3)) + 0.1)
               for name in sites.names]
    truth_depth = J[:, [16, 17, 1, 2], 2].mean()
    return kp, intr, streams, sites, truth_depth


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_the_opening_jump_gives_the_depth_and_the_held_pose_the_height(template, scale):
    kp, intr, streams, sites, truth_depth = jumping_take(template, scale)
    hold = np.arange(60, 80)                                      # standing, after the hop
    size = performer_size(kp, intr, streams, sites, np.array([0.0, 0.0, 1.0]), R_I2C, 0.0, hold, template, 1.1)
    assert not isinstance(size, str), size
    assert size.depth.depth_m == pytest.approx(truth_depth, rel=0.015)
    assert size.height_m == pytest.approx(scale * template.height, rel=0.015)
    assert size.scale == pytest.approx(scale, rel=0.015)
    assert 0.0 < size.sigma_m < 0.05 * size.height_m
    assert "estimated from the opening jump" in size.describe(template.height)


def test_an_imu_log_out_of_step_with_the_video_gives_no_depth(template):
    kp, intr, streams, sites, _ = jumping_take(template, 1.0)
    late = [SensorStream(s.name, s.times, s.quats, np.roll(s.acc, 24, axis=0)) for s in streams]  # 0.4 s later
    depth = jump_depth(kp, intr, late, sites, template.marker_set("blazepose33"), template.rest_joints,
                       np.array([0.0, 0.0, 1.0]), R_I2C @ [0.0, 0.0, 1.0], 0.0)
    assert isinstance(depth, str) and "disagree" in depth, depth


def test_without_a_jump_there_is_no_estimate_and_the_reason_is_given(template):
    kp, intr, streams, sites, _ = jumping_take(template, 1.0, hop=0.005)
    size = performer_size(kp, intr, streams, sites, np.array([0.0, 0.0, 1.0]), R_I2C, 0.0, np.arange(60, 80),
                          template, 1.1)
    assert isinstance(size, str) and "no jump in the IMUs" in size, size
