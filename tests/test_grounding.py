"""The floor under a capture, the feet's contacts, the world frame, and E_contact."""
import numpy as np

from core.calibration import camera_up
from core.grounding import feet_seen, find_ground, floor_pitch, runs, sole_clearance, sole_heights, soles_on_floor
from core.kinematics import forward_kinematics
from core.metrics import contact_scores, floor_penetration, foot_skating
from core.rotations import axis_angle_to_matrix
from core.skeleton import JOINT_INDEX


def _walk_in_place(template, frames=180, fps=60.0):
    """Feet that alternate: each planted for half a second, then lifted 12 cm, in a Y-up
    world whose floor is y = 0; the body 3.5 m in front of a camera 1.4 m up."""
    t = np.arange(frames) / fps
    aa = np.zeros((frames, 24, 3))
    lift_l = np.clip(np.sin(2 * np.pi * t), 0, None)
    lift_r = np.clip(-np.sin(2 * np.pi * t), 0, None)
    aa[:, JOINT_INDEX["left_hip"], 0] = -0.6 * lift_l
    aa[:, JOINT_INDEX["left_knee"], 0] = 1.2 * lift_l
    aa[:, JOINT_INDEX["right_hip"], 0] = -0.6 * lift_r
    aa[:, JOINT_INDEX["right_knee"], 0] = 1.2 * lift_r
    local = axis_angle_to_matrix(aa)
    rest = template.rest_joints
    clearance = sole_clearance(rest, template.vertices)
    _, J = forward_kinematics(local, rest)
    h = sole_heights(J, np.array([0.0, 1.0, 0.0]), clearance)
    J = J - [0.0, h.min(), 0.0] + [0.0, 0.0, -3.5]            # the lower sole on the floor
    return J, fps, clearance


def _to_camera(J_world, pitch_deg, height):
    from core.calibration import camera_from_world_tilt
    R = camera_from_world_tilt(pitch_deg, 0.0) @ np.diag([1.0, -1.0, -1.0])
    return (J_world - [0.0, height, 0.0]) @ R.T


def test_the_floor_and_camera_height_are_found_under_a_tilted_camera(template):
    J, fps, clearance = _walk_in_place(template)
    cam = _to_camera(J, 8.0, 1.4)
    ground = find_ground(cam, fps, template.rest_joints, template.vertices, pitch_deg=8.0)
    assert abs(ground.camera_height - 1.4) < 0.01, ground.camera_height
    world = ground.extrinsics().to_world(cam)
    np.testing.assert_allclose(world, J - [0.0, 0.0, 0.0] + (world - J).mean((0, 1)), atol=1e-6)  # a rigid shift
    assert abs((world - J).mean((0, 1))[1]) < 0.01                           # ... across the floor only
    assert floor_penetration(world, clearance) < 1.0
    np.testing.assert_allclose(ground.up, camera_up(8.0, 0.0))


def _travelling_in_depth(template, pitch_deg=8.0, height=1.4, depth_error=0.03, seed=1):
    """The walk in place carried from 2.5 to 5 m away from a tilted camera, in the camera's
    frame, each frame's depth off by a factor shared by each quarter second (the root's depth
    errors are correlated in time); the feet's true contacts."""
    J, fps, clearance = _walk_in_place(template, frames=360)
    J = J + np.linspace(1.0, -1.5, len(J))[:, None, None] * [0.0, 0.0, 1.0]
    cam = _to_camera(J, pitch_deg, height)
    blocks = np.random.default_rng(seed).normal(1.0, depth_error, len(J) // 15 + 1)
    cam = cam * np.repeat(blocks, 15)[:len(J), None, None]         # along each point's ray
    contacts = sole_heights(J, np.array([0.0, 1.0, 0.0]), clearance) < 0.01
    return cam, contacts, clearance


def test_the_floor_gives_the_camera_pitch_whatever_pitch_the_search_starts_from(template):
    cam, contacts, clearance = _travelling_in_depth(template, pitch_deg=8.0)
    for start in (0.0, 15.0):
        found = floor_pitch(cam, contacts, clearance, start, 0.0)
        assert abs(found.pitch_deg - 8.0) < 0.5, found
        assert 0.0 < found.sigma_deg < 1.0 and found.runs == len(runs(contacts[:, 0])) + len(runs(contacts[:, 1])) > 10
        assert abs(found.camera_height - 1.4) < 0.1 and found.depth_spread > 1.5, found
    # a depth error common to the take scales the floor; it does not turn it (only the robust
    # loss's fixed scale in metres reads it differently)
    scaled = floor_pitch(cam * 1.15, contacts, clearance, 0.0, 0.0)
    assert abs(scaled.pitch_deg - found.pitch_deg) < 0.1 and abs(scaled.camera_height - 1.15 * found.camera_height) < 0.02


def test_the_floor_is_unsure_of_the_pitch_where_depth_errors_are_large(template):
    cam, contacts, clearance = _travelling_in_depth(template, depth_error=0.15)
    sure = floor_pitch(*_travelling_in_depth(template, depth_error=0.03), 0.0, 0.0)
    unsure = floor_pitch(cam, contacts, clearance, 0.0, 0.0)
    assert unsure.sigma_deg > 3 * sure.sigma_deg, (sure, unsure)
    a, b = runs(contacts[:, 0])[0]
    one_run = np.zeros_like(contacts)
    one_run[a:b, 0] = True
    assert floor_pitch(cam, one_run, clearance, 0.0, 0.0) is None


def test_contacts_are_the_planted_frames(template):
    J, fps, clearance = _walk_in_place(template)
    ground = find_ground(_to_camera(J, 0.0, 1.4), fps, template.rest_joints, template.vertices)
    h = sole_heights(J, np.array([0.0, 1.0, 0.0]), clearance)
    truth = h < 0.01                                           # the sole on the floor
    precision, recall = contact_scores(ground.contacts, truth)
    assert precision > 75 and recall > 95, (precision, recall)     # a foot just lifting counts


def test_foot_skating_counts_a_sliding_planted_foot(template):
    J, _, clearance = _walk_in_place(template)
    contacts = np.ones((len(J), 2), bool)
    assert foot_skating(J, contacts) < 30.0                    # lifting feet move, planted ones do not
    planted = sole_heights(J, np.array([0.0, 1.0, 0.0]), clearance) < 0.005
    assert foot_skating(J, planted) < 0.5
    slide = J + np.arange(len(J))[:, None, None] * [0.002, 0.0, 0.0]   # 2 mm per frame
    assert abs(foot_skating(slide, planted) - 2.0) < 0.5


def test_a_capture_keeps_its_floor_in_the_motion_file_and_the_shot_stands_on_it(template, tmp_path):
    from core.motion import Motion, load_motion, standing_camera
    J, fps, _ = _walk_in_place(template)
    cam = _to_camera(J, 6.0, 1.3)
    ground = find_ground(cam, fps, template.rest_joints, template.vertices, pitch_deg=6.0)
    local = np.tile(np.eye(3), (len(J), 24, 1, 1))
    motion = Motion(local, np.zeros((len(J), 3)), fps, template.rest_joints, "camera", ground.meta())
    motion.save(tmp_path / "m.npz")
    ext = standing_camera(load_motion(tmp_path / "m.npz"))
    np.testing.assert_allclose(ext.R, ground.extrinsics().R, atol=1e-9)
    np.testing.assert_allclose(ext.t, ground.extrinsics().t, atol=1e-6)
    assert abs(ext.to_world(np.zeros(3))[1] - 1.3) < 0.01              # the camera 1.3 m above the floor
    np.testing.assert_allclose(standing_camera(motion, "camera").R, np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(standing_camera(motion, "camera").t, 0.0)
    import pytest
    with pytest.raises(ValueError, match="world' or 'camera"):
        standing_camera(motion, "floor")


def test_a_moving_ankle_vetoes_a_contact_and_an_unobserved_one_does_not():
    from core.grounding import detect_contacts
    h = np.full((10, 2), 0.01)
    speed = np.full((10, 2), 0.1)
    ankle = np.full((10, 2), 0.8)
    ankle[:, 0] = 6.0                                 # the left ankle swings: not planted
    ankle[:, 1] = np.nan                              # the right one has no data: geometry decides
    c = detect_contacts(h, speed, ankle)
    assert not c[:, 0].any() and c[:, 1].all()
    assert detect_contacts(h, speed).all()


def test_the_ankle_acceleration_from_a_shin_imu_is_still_when_the_shin_pivots_about_it():
    """A shin turning about a planted ankle accelerates its IMU by metres per second squared;
    the ankle the IMU's bone carries stays still. A shin moved bodily carries its ankle along."""
    from core.acceleration import padded_second_difference, span_frames
    from core.grounding import ankle_acceleration
    from core.rotations import axis_angle_to_matrix
    fps, F = 30.0, 60
    t = np.arange(F) / fps
    ankle_from_site = np.array([0.0, -0.25, 0.0])                  # bone frame: the ankle below the sensor
    R = axis_angle_to_matrix(np.stack([0.5 * np.sin(2 * np.pi * 1.5 * t), 0 * t, 0 * t], 1))
    site = -(R @ ankle_from_site)                                   # the ankle held at the origin
    site_acc = padded_second_difference(site, fps, span_frames(fps))
    inner = slice(span_frames(fps), F - span_frames(fps))
    assert np.linalg.norm(site_acc[inner], axis=1).max() > 3.0
    still = ankle_acceleration(site_acc, R, ankle_from_site, fps)
    assert np.linalg.norm(still[inner], axis=1).max() < 1e-9
    shift = np.stack([0.1 * np.sin(2 * np.pi * t), 0 * t, 0 * t], 1)   # the whole shin slides
    moved = ankle_acceleration(padded_second_difference(site + shift, fps, span_frames(fps)), R, ankle_from_site, fps)
    np.testing.assert_allclose(moved[inner], padded_second_difference(shift, fps, span_frames(fps))[inner], atol=1e-9)


def test_the_ankle_cue_is_masked_exactly_where_its_difference_reads_an_unobserved_frame():
    """The mask is the set of frames whose padded second difference is finite when the
    unobserved frames are NaN: one dropout masks t-n, t and t+n, a dropout near the start also
    the first n frames (they repeat frame n's estimate)."""
    from core.acceleration import padded_second_difference
    from core.capture import _difference_seen
    rng = np.random.default_rng(0)
    for F, n in ((40, 4), (41, 2), (9, 4), (12, 1)):
        for _ in range(20):
            observed = rng.random(F) > 0.08
            x = np.where(observed, rng.normal(size=F), np.nan)
            expected = np.isfinite(padded_second_difference(x, 30.0, n)) if F > 2 * n else np.zeros(F, bool)
            np.testing.assert_array_equal(_difference_seen(observed, n), expected, err_msg=f"F={F} n={n}")


def test_the_floor_is_fitted_to_the_seen_soles_near_it_sliding_or_not(template):
    J, fps, clearance = _walk_in_place(template, frames=120)
    J = J + np.linspace(0.0, 1.2, len(J))[:, None, None] * [1.0, 0.0, 0.0]     # sliding sideways, 0.6 m/s
    cam = _to_camera(J, 5.0, 1.4)
    seen = np.ones((len(J), 2), bool)
    planted = sole_heights(J, np.array([0.0, 1.0, 0.0]), clearance) < 0.01
    on = soles_on_floor(cam, fps, camera_up(5.0, 0.0), clearance, seen)
    precision, recall = contact_scores(on, planted)
    assert recall > 90 and precision > 75, (precision, recall)
    assert not find_ground(cam, fps, template.rest_joints, template.vertices, 5.0).contacts.any()  # too fast to plant
    seen[:60, 0] = False                                       # the left foot out of the picture
    assert not soles_on_floor(cam, fps, camera_up(5.0, 0.0), clearance, seen)[:60, 0].any()


def test_a_foot_is_seen_only_where_every_keypoint_on_it_is():
    joints = np.array([JOINT_INDEX[n] for n in ("left_ankle", "left_ankle", "left_foot", "right_ankle", "right_foot",
                                                 "left_knee")])
    conf = np.array([[0.9, 0.9, 0.9, 0.9, 0.9, 0.0],
                     [0.9, 0.2, 0.9, 0.9, 0.9, 0.9],
                     [0.9, 0.9, 0.9, 0.0, 0.9, 0.9]])
    np.testing.assert_array_equal(feet_seen(conf, joints), [[True, True], [False, True], [True, False]])
