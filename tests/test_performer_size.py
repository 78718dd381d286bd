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


def jump_rise(t, hop):
    """A jump's rise (m) and acceleration (m/s^2) at times t: a dip, a push-off of 0.15 s, a
    ballistic flight of `hop` m, a landing that gives for 0.15 s, then standing up again; it
    starts at t = 0.5 s."""
    g = 9.81
    flight = 2.0 * np.sqrt(2.0 * hop / g)
    fine = np.arange(0.0, 3.0, 1.0 / 2400.0)
    pulse = lambda start, length, area: np.where((fine >= start) & (fine < start + length),  # noqa: E731
                                                 area / length * (1 - np.cos(2 * np.pi * (fine - start) / length)), 0.0)
    take_off = 0.8
    speed = g * flight / 2.0                                  # upward speed leaving the floor
    acc = (pulse(0.5, 0.3, -0.6 * speed) + pulse(take_off - 0.15, 0.15, 1.6 * speed)   # dip, then push
           - g * ((fine >= take_off) & (fine < take_off + flight)) + pulse(take_off + flight, 0.15, speed))
    low = np.sum(np.cumsum(acc)) / 2400.0 ** 2                 # where the landing leaves the body
    acc += pulse(1.9, 0.3, -low / 0.3) - pulse(2.2, 0.3, -low / 0.3)   # standing up from it
    x = np.cumsum(np.cumsum(acc)) / 2400.0 ** 2
    return np.interp(t, fine, x), np.interp(t, fine, acc)


def jumping_take(template, scale, depth=4.0, hop=0.2, fps=30.0, noise_px=0.5, seed=0, acceleration="second_difference"):
    """A body `scale` times the template's size standing still in its rest pose `depth` m before
    a level camera, jumping `hop` m once in the first two seconds (jump_rise), then standing:
    projected BlazePose keypoints, and 4 IMUs at 60 Hz with noise and a bias whose free
    acceleration is the jump's as `acceleration` says: "second_difference" as the product
    models IMU readings (second differences over +-1/15 s), "measured" at its instant."""
    rng = np.random.default_rng(seed)
    body = template.scaled(scale)
    t_video = np.arange(int(3.0 * fps)) / fps
    floor_to_camera = np.array([0.0, 1.0, depth]) - FACING @ [0.0, body.rest_joints[0, 1], 0.0]
    G = np.broadcast_to(FACING, (len(t_video), 24, 3, 3))
    J = (body.rest_joints[None] + jump_rise(t_video, hop)[0][:, None, None] * [0.0, 1.0, 0.0]) @ FACING.T \
        + floor_to_camera
    intr = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    markers = body.marker_set("blazepose33")
    px, _ = project(markers.positions(G, J), intr)
    px = px + rng.normal(scale=noise_px, size=px.shape)
    kp = Keypoints("blazepose33", px, np.ones(px.shape[:2]), 640, 480, fps, "projected")
    t_imu = np.arange(int(3.0 * 60)) / 60.0
    rise, acc_up = jump_rise(t_imu, hop)
    if acceleration == "second_difference":     # core.acceleration: +-1/15 s second differences
        acc_up = padded_second_difference(rise, 60.0, span_frames(60.0))
    sites = template.imu_sites()
    streams = [SensorStream(name, t_imu, np.tile([1.0, 0.0, 0.0, 0.0], (len(t_imu), 1)),
                            np.stack([np.zeros_like(acc_up), np.zeros_like(acc_up), acc_up], 1)
                            + rng.normal(scale=0.05, size=(len(t_imu), 3)) + 0.1)
               for name in sites.names]
    truth_depth = J[:, [16, 17, 1, 2], 2].mean()
    return kp, intr, streams, sites, truth_depth


@pytest.mark.parametrize("acceleration", ["second_difference", "measured"])
@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_the_opening_jump_gives_the_depth_and_the_held_pose_the_height(template, scale, acceleration):
    kp, intr, streams, sites, truth_depth = jumping_take(template, scale, acceleration=acceleration)
    hold = np.arange(80, 90)                                      # standing, after the jump
    size = performer_size(kp, intr, streams, sites, np.array([0.0, 0.0, 1.0]), R_I2C, 0.0, hold, template, 1.1,
                          acceleration)
    assert not isinstance(size, str), size
    assert size.depth.depth_m == pytest.approx(truth_depth, rel=0.015)
    assert size.height_m == pytest.approx(scale * template.height, rel=0.015)
    assert size.scale == pytest.approx(scale, rel=0.015)
    assert 0.0 < size.sigma_m < 0.05 * size.height_m
    assert "estimated from the opening jump" in size.describe(template.height)


def test_the_depth_needs_to_know_what_the_logs_accelerations_are(template):
    """The jump's push-off and landing are sharp: a second-difference log read as a sensor's
    instant reading puts the body about 3 % too near, a sensor's read as second differences
    about 4 % too far (measured -3.0 / +3.6 %; each read as what it is: -0.1 / +0.7 %)."""
    errors = {}
    for kind in ("second_difference", "measured"):
        kp, intr, streams, sites, truth_depth = jumping_take(template, 1.0, acceleration=kind)
        for told in ("second_difference", "measured"):
            depth = jump_depth(kp, intr, streams, sites, template.marker_set("blazepose33"), template.rest_joints,
                               np.array([0.0, 0.0, 1.0]), R_I2C @ [0.0, 0.0, 1.0], 0.0, told)
            errors[kind, told] = depth.depth_m / truth_depth - 1.0
    assert abs(errors["second_difference", "second_difference"]) < 0.01, errors
    assert abs(errors["measured", "measured"]) < 0.01, errors
    assert errors["second_difference", "measured"] < -0.02, errors
    assert errors["measured", "second_difference"] > 0.02, errors
    with pytest.raises(ValueError, match="unknown acceleration kind 'raw'"):
        jump_depth(kp, intr, streams, sites, template.marker_set("blazepose33"), template.rest_joints,
                   np.array([0.0, 0.0, 1.0]), R_I2C @ [0.0, 0.0, 1.0], 0.0, "raw")


def test_an_imu_log_out_of_step_with_the_video_gives_no_depth(template):
    kp, intr, streams, sites, _ = jumping_take(template, 1.0)
    late = [SensorStream(s.name, s.times, s.quats, np.roll(s.acc, 24, axis=0)) for s in streams]  # 0.4 s later
    depth = jump_depth(kp, intr, late, sites, template.marker_set("blazepose33"), template.rest_joints,
                       np.array([0.0, 0.0, 1.0]), R_I2C @ [0.0, 0.0, 1.0], 0.0, "second_difference")
    assert isinstance(depth, str) and "disagree" in depth, depth


def test_without_a_jump_there_is_no_estimate_and_the_reason_is_given(template):
    kp, intr, streams, sites, _ = jumping_take(template, 1.0, hop=0.005)
    size = performer_size(kp, intr, streams, sites, np.array([0.0, 0.0, 1.0]), R_I2C, 0.0, np.arange(80, 90),
                          template, 1.1, "second_difference")
    assert isinstance(size, str) and "no jump in the IMUs" in size, size
