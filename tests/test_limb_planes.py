"""The limb-plane fit (core.limb_planes) on limbs that hang and swing a little, as a dance's
forearms and shins mostly do: there the camera's tilt and each limb's direction in its sensor
nearly trade against each other, so a detector's slowly drifting errors go into both unless
the limb directions are held near an estimate that does not depend on the tilt."""
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from core.calibration import camera_from_world_tilt
from core.limb_planes import fit_limb_planes, i2c_from_tilt
from core.rotations import axis_angle_to_matrix

PITCH, HEADING = 10.0, 0.7
UP_INERTIAL = np.array([0.0, 0.0, 1.0])


def hanging_limbs(seed: int, drift: float, frames: int = 300, fps: float = 30.0):
    """Four limbs (two 0.25 m forearms, two 0.4 m shins) hanging from points 4 m in front of a
    camera pitched PITCH degrees down, swinging up to about 35 degrees, their sensors mounted
    at random. Keypoints (Z=1 plane) with 0.002 of noise and, per keypoint coordinate, a slow
    drift of standard deviation `drift` (MediaPipe's errors follow the pose, not the frame).
    Returns the fit's inputs and the truth: keypoints, confidence, segments, sensor rotations,
    the true R_I2C and each limb's true direction in its sensor."""
    rng = np.random.default_rng(seed)
    n = 4
    R_i2c = i2c_from_tilt(np.radians(PITCH), 0.0, HEADING, UP_INERTIAL)
    tilt = camera_from_world_tilt(PITCH, 0.0)
    mount = axis_angle_to_matrix(rng.normal(0.0, 0.3, (n, 3)))           # sensor frame in the bone frame
    limb_in_sensor = np.einsum("nji,j->ni", mount, [0.0, 1.0, 0.0])       # the bone's axis: its y, down at rest
    t = np.arange(frames) / fps
    freq, phase = rng.uniform(0.2, 0.9, (n, 3)), rng.uniform(0, 2 * np.pi, (n, 3))
    swing = 0.6 * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None]) * [1.0, 0.3, 1.0]
    bones = axis_angle_to_matrix(swing)                                   # (F, n, 3, 3) in the level camera
    sensors = np.einsum("ij,fnjk,nlk->fnil", R_i2c.T @ tilt, bones, mount)  # sensor -> inertial
    direction = np.einsum("ij,fnjk,nk->fni", R_i2c, sensors, limb_in_sensor)
    near = np.array([[-0.3, 0.1, 4.0], [0.3, 0.1, 4.0], [-0.1, 0.5, 4.0], [0.1, 0.5, 4.0]])
    near = near + np.stack([0.3 * np.sin(0.4 * t), 0 * t, 0.5 * np.sin(0.3 * t)], 1)[:, None]
    far = near + np.array([0.25, 0.25, 0.4, 0.4])[None, :, None] * direction
    kp = np.empty((frames, 2 * n, 2))
    kp[:, 0::2], kp[:, 1::2] = near[..., :2] / near[..., 2:], far[..., :2] / far[..., 2:]
    kp += rng.normal(0.0, 0.002, kp.shape)
    if drift:
        slow = gaussian_filter1d(rng.normal(0.0, 1.0, kp.shape), 30, axis=0)
        kp += drift * slow / slow.std()
    segments = [(2 * k, 2 * k + 1) for k in range(n)]
    return kp, np.ones((frames, 2 * n)), segments, sensors, R_i2c, limb_in_sensor


def fit(seed, drift, prior):
    kp, conf, segments, sensors, R_i2c, limb_in_sensor = hanging_limbs(seed, drift)
    rng = np.random.default_rng(100 + seed)
    start = limb_in_sensor + rng.normal(0.0, 0.01, limb_in_sensor.shape)   # the held frames' estimate, ~0.6 deg off
    result = fit_limb_planes(kp, conf, segments, sensors, np.ones(sensors.shape[:2], bool), UP_INERTIAL,
                             i2c_from_tilt(0.0, 0.0, HEADING + 0.05, UP_INERTIAL), start,
                             limb_prior_deg=None if prior is None else np.full(len(segments), prior))
    tilt_error = abs(result.pitch_deg - PITCH) + abs(result.roll_deg)
    limb_error = [np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))) for a, b in zip(result.limb_in_sensor, limb_in_sensor)]
    return tilt_error, max(limb_error)


def test_without_drift_the_prior_changes_little():
    for prior in (None, 0.3):
        tilt_error, limb_error = fit(0, 0.0, prior)
        assert tilt_error < 1.0 and limb_error < 1.5, prior


def test_held_limb_directions_keep_a_drifting_detector_from_turning_them():
    """Keypoints drifting by 0.006 (about 3 px at 640 px wide): free, the limb directions
    wandered 9.9-16.9 degrees from the truth over four takes and the tilt (pitch error plus
    roll) 2.5-7.8; held to their start (0.3 deg per keypoint noise), 2.7-9.6 and 2.8-5.7."""
    free = np.array([fit(seed, 0.006, None) for seed in range(4)])
    held = np.array([fit(seed, 0.006, 0.3) for seed in range(4)])
    assert held[:, 1].mean() < 0.6 * free[:, 1].mean()
    assert held[:, 0].mean() < free[:, 0].mean()


def test_an_infinite_prior_is_the_free_fit():
    kp, conf, segments, sensors, R_i2c, limb_in_sensor = hanging_limbs(1, 0.006)
    args = (kp, conf, segments, sensors, np.ones(sensors.shape[:2], bool), UP_INERTIAL,
            i2c_from_tilt(0.0, 0.0, HEADING, UP_INERTIAL), limb_in_sensor)
    a = fit_limb_planes(*args)
    b = fit_limb_planes(*args, limb_prior_deg=np.full(4, np.inf))
    assert a.pitch_deg == pytest.approx(b.pitch_deg, abs=1e-9) and np.allclose(a.limb_in_sensor, b.limb_in_sensor)


def test_the_bias_sigma_is_how_far_a_constant_keypoint_bias_moves_the_fit():
    """White noise averages out over a take's frames, a keypoint bias constant over the take
    does not: fit_limb_planes reports how far such a bias (keypoint_bias, each limb end moved
    in x and y) moves each angle, from its Jacobian. Moving the limb ends by random constant
    offsets of that size and refitting moves the pitch and roll by about that much
    (measured over six draws: pitch 2.15 and roll 1.72 degrees, for a predicted 1.97 each)."""
    kp, conf, segments, sensors, _, limb_in_sensor = hanging_limbs(2, 0.0)
    args = (conf, segments, sensors, np.ones(sensors.shape[:2], bool), UP_INERTIAL,
            i2c_from_tilt(0.0, 0.0, HEADING + 0.05, UP_INERTIAL), limb_in_sensor)
    bias = 0.003
    base = fit_limb_planes(kp, *args, keypoint_bias=bias)
    assert fit_limb_planes(kp, *args).bias_sigma_deg == (0.0, 0.0, 0.0)     # no bias, none reported
    rng = np.random.default_rng(0)
    moved = []
    for _ in range(6):
        f = fit_limb_planes(kp + rng.normal(0.0, bias, (1,) + kp.shape[1:]), *args)
        moved.append([f.pitch_deg - base.pitch_deg, f.roll_deg - base.roll_deg])
    rms = np.sqrt(np.mean(np.square(moved), axis=0))
    assert 0.6 < rms[0] / base.bias_sigma_deg[0] < 1.6 and 0.6 < rms[1] / base.bias_sigma_deg[1] < 1.6
    assert base.bias_sigma_deg[0] > 3 * base.sigma_deg[0]       # here the bias, not the noise, sets the pitch


def test_verticals_and_a_given_tilt_in_the_bias_sigma():
    """A standing performer's vertical pins the roll against the limbs' bias, but its own two
    ends can be biased too, so the roll's bias sigma drops and stays above zero; with the tilt
    given only the heading is solved, and only its bias sigma is reported (measured: the roll's
    1.97 degrees without the vertical, 0.68 with it)."""
    kp, conf, segments, sensors, R_i2c, limb_in_sensor = hanging_limbs(2, 0.0)
    args = (conf, segments, sensors, np.ones(sensors.shape[:2], bool), UP_INERTIAL,
            i2c_from_tilt(0.0, 0.0, HEADING + 0.05, UP_INERTIAL), limb_in_sensor)
    up = R_i2c @ UP_INERTIAL                                      # the world's up, camera frame
    feet = np.array([0.0, 0.9, 4.0])
    ends = np.stack([feet, feet + 1.4 * up])
    vertical = (ends[:, :2] / ends[:, 2:])[None]                  # (1, 2, 2), lower end first
    free = fit_limb_planes(kp, *args, keypoint_bias=0.003)
    pinned = fit_limb_planes(kp, *args, verticals=vertical, keypoint_bias=0.003)
    assert 0.0 < pinned.bias_sigma_deg[1] < 0.7 * free.bias_sigma_deg[1]
    given = fit_limb_planes(kp, *args[:6], limb_in_sensor, (PITCH, 0.0), keypoint_bias=0.003)
    assert given.bias_sigma_deg[:2] == (0.0, 0.0) and given.bias_sigma_deg[2] > 0.0
