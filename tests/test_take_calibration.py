"""Calibration when the performer's poses and the camera are not ideal: calibration poses
held as people hold them (each limb up to 25 degrees off the canonical pose), a camera
pitched -15..+10 degrees and rolled up to 5, the tilt given or not."""
import re

import numpy as np
import pytest
from helpers import deviating_take, synthetic_take, tilted_camera

from core import calibration as calib
from core.held_pose import estimate_held_pose
from core.kinematics import forward_kinematics
from core.poses import canonical_pose
from core.rotations import angle_between, axis_rotation
from core.skeleton import JOINT_INDEX
from core.take import load_take
from core.take_calibration import calibrate_take

CAMERAS = [(-15.0, 0.0), (10.0, 5.0), (0.0, 3.0), (5.0, -4.0), (-8.0, -5.0)]


@pytest.mark.parametrize("give_tilt", [True, False], ids=["tilt-given", "tilt-estimated"])
@pytest.mark.parametrize("seed,camera", list(enumerate(CAMERAS)))
def test_deviating_poses_and_tilted_camera(tmp_path, template, seed, camera, give_tilt):
    pitch, roll = camera
    truth = deviating_take(tmp_path / "take", template, pitch, roll, seed=seed, noise_px=1.0, give_tilt=give_tilt)
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < 1.0
    # Tilt and heading each: the inertial up lands on the camera's up, and the rest.
    up_true = truth["R_i2c"] @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(np.clip(c.R_i2c[:, 2] @ up_true, -1, 1))) < 1.0
    for site, R in truth["R_s2b"].items():
        assert np.degrees(angle_between(c.R_s2b[site], R)) < 5.0, site
    if give_tilt:
        assert c.tilt_source == "given" and (c.pitch_deg, c.roll_deg) == (pitch, roll)
    else:
        # take.json says tilt "estimate": the estimate is used as it is.
        assert c.tilt_source == "estimated"
        assert abs(c.pitch_deg - pitch) < 2.0 and abs(c.roll_deg - roll) < 2.0
        # The reported uncertainty: the fit's own, a constant keypoint bias's (KEYPOINT_BIAS_PX) and
        # the detector's pose-dependent bias (DETECTOR_TILT_ERROR_DEG).
        assert c.tilt_sigma_deg[0] < 5.0 and c.tilt_sigma_deg[1] < 2.0
        assert any("limb-plane fit" in n and "camera pitch" in n for n in result.notes)
    # Deviations are reported per limb, not warned about.
    assert c.warnings == []
    arm = max(c.held_deviation_deg["left_lower_arm"] + c.held_deviation_deg["right_lower_arm"])
    assert arm > 5.0
    assert any(line.startswith("left_lower_arm: residual") and "held" in line for line in c.report())


@pytest.mark.parametrize("pitch,roll,used", [(10.0, 5.0, (10.0, 5.0)), (3.0, 0.5, (0.0, 0.0)),
                                             (-4.0, 4.0, (0.0, 4.0)), (7.0, 0.0, (7.0, 0.0))])
def test_auto_tilt_uses_only_an_estimate_that_stands_out(tmp_path, template, pitch, roll, used):
    """The default ("auto"): an angle that a level camera explains better than a tilted one
    (uncertainty: the fit's, a constant keypoint bias's and the detector's pose-dependent bias,
    here about 4.2 degrees of pitch and 1.1 of roll;
    cameras tilted by 8 degrees of pitch and 3 of roll a priori) is taken as level."""
    deviating_take(tmp_path / "take", template, pitch, roll, seed=3, noise_px=1.0, tilt_mode="auto")
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert c.pitch_deg == pytest.approx(used[0], abs=1.0) and c.roll_deg == pytest.approx(used[1], abs=1.0)
    assert c.tilt_source == ("level" if used == (0.0, 0.0) else "estimated")
    assert any(n.startswith("camera tilt used") for n in result.notes)
    note = next(n for n in result.notes if n.startswith("limb-plane fit"))   # the estimate itself is reported
    estimate = [float(v) for v in re.findall(r"camera pitch ([-+]\d+\.\d).*roll ([-+]\d+\.\d)", note)[0]]
    assert np.allclose(estimate, (pitch, roll), atol=2.0)


def test_a_tilt_the_take_does_not_fix_against_a_keypoint_bias_is_taken_as_level(tmp_path, template,
                                                                                monkeypatch):
    """Where a keypoint bias constant over the take would move an angle by more than
    MAX_TILT_SIGMA_DEG (a performer in place near the image centre shows the pitch only through
    perspective: on a held-out render a 1.1 px bias moved it 6.2 degrees, and MediaPipe's
    keypoints read -15.3 for +4), the camera is taken as level about it and the notes say so
    and what to give. Here the bias assumed is raised until the take's geometry cannot fix the
    pitch against it."""
    import core.take_calibration as tc
    monkeypatch.setattr(tc, "KEYPOINT_BIAS_PX", 12.0)
    deviating_take(tmp_path / "take", template, 10.0, 0.0, seed=3, noise_px=1.0, tilt_mode="auto")
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert c.pitch_deg == 0.0 and c.tilt_source == "level"
    note = next(n for n in result.notes if n.startswith("the take does not fix the camera's pitch"))
    assert "12 px" in note and "calibration.pitch_deg" in note
    moved = float(re.findall(r"moves the estimate by (\d+\.\d) deg", note)[0])
    assert moved > tc.MAX_TILT_SIGMA_DEG
    fit_note = next(n for n in result.notes if n.startswith("limb-plane fit"))
    assert abs(float(re.findall(r"camera pitch ([-+]\d+\.\d)", fit_note)[0]) - 10.0) < 2.0   # the estimate, reported


def test_a_take_without_motion_keeps_the_two_frame_calibration(tmp_path, template):
    """Only the calibration routine: the limb-plane fit cannot fix the tilt, says so, and
    the two-frame solve (level camera, the pose held) stands, exact on exact data."""
    truth = synthetic_take(tmp_path / "take", template, offset=0.0)
    result = calibrate_take(load_take(tmp_path / "take"), offset=0.0)
    c = result.calibration
    assert c.tilt_source == "level" and (c.pitch_deg, c.roll_deg) == (0.0, 0.0)
    assert any("not used" in n for n in result.notes)
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < 0.5
    for site, R in truth["R_s2b"].items():
        assert np.degrees(angle_between(c.R_s2b[site], R)) < 0.5


def _project_pose(template, local, ext):
    G, J = forward_kinematics(local, template.rest_joints)
    ms = template.marker_set("blazepose33")
    pts = ext.to_camera(ms.positions(G, J))
    return pts[:, :2] / pts[:, 2:], ms, ext.R @ G


@pytest.mark.parametrize("pitch", [-10.0, 0.0, 8.0])
def test_held_pose_lifts_bent_elbows_and_raised_arms(template, pitch):
    """Exact keypoints: an A-pose with the arms 30 degrees below horizontal and the elbows
    bent 50 degrees forwards, and a canonical T-pose: each bone's limb direction within
    1 degree. Its twist is the canonical one swung onto that direction, which a bent elbow
    on a raised arm leaves a few degrees off (under 8 here)."""
    sites = template.imu_sites()
    ext = tilted_camera(pitch, 0.0, 4.0, template.rest_joints[0, 1])
    apose = canonical_pose("apose").copy()
    apose[JOINT_INDEX["left_shoulder"]] = axis_rotation(2, np.radians(15.0)) @ apose[JOINT_INDEX["left_shoulder"]]
    apose[JOINT_INDEX["right_shoulder"]] = axis_rotation(2, np.radians(15.0)) @ apose[JOINT_INDEX["right_shoulder"]]
    apose[JOINT_INDEX["left_elbow"]] = axis_rotation(1, np.radians(-50.0))
    apose[JOINT_INDEX["right_elbow"]] = axis_rotation(1, np.radians(50.0))
    for pose, local in (("apose", apose), ("tpose", canonical_pose("tpose"))):
        kp, ms, G_cam = _project_pose(template, local, ext)
        held = estimate_held_pose(pose, kp, np.ones(len(kp)), ms, template.rest_joints, sites.bones,
                                  calib.body_to_camera(0.0, pitch, 0.0))
        child = [JOINT_INDEX[c] for c in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
        limb_rest = template.rest_joints[child] - template.rest_joints[sites.bones]
        limb_rest /= np.linalg.norm(limb_rest, axis=1, keepdims=True)
        est = np.einsum("nij,nj->ni", held.bones, limb_rest)
        true = np.einsum("nij,nj->ni", G_cam[sites.bones], limb_rest)
        direction = np.degrees(np.arccos(np.clip(np.sum(est * true, 1), -1, 1)))
        assert direction.max() < 1.0, (pose, direction)
        assert np.degrees(angle_between(held.bones, G_cam[sites.bones])).max() < 8.0
        assert held.lifted.all()
        if pose == "apose":       # the canonical pose is far off: the lifting is what saves it
            assert np.degrees(angle_between(held.canonical, G_cam[sites.bones])).max() > 40.0


def test_level_or_tilted_threshold():
    """Where the two models' likelihoods meet, and the threshold grows with the uncertainty."""
    from core.take_calibration import level_or_tilted
    for sigma, prior in ((1.0, 3.0), (4.1, 8.0)):
        e = level_or_tilted(sigma, prior)
        level = np.exp(-e ** 2 / (2 * sigma ** 2)) / sigma
        tilted = np.exp(-e ** 2 / (2 * (sigma ** 2 + prior ** 2))) / np.sqrt(sigma ** 2 + prior ** 2)
        assert level == pytest.approx(tilted, rel=1e-9)
    assert level_or_tilted(4.1, 8.0) == pytest.approx(5.77, abs=0.01)
    assert level_or_tilted(2.0, 8.0) < level_or_tilted(4.0, 8.0) < level_or_tilted(6.0, 8.0)


def test_tilt_round_trip():
    for pitch, roll in CAMERAS:
        assert np.allclose(calib.tilt_from_up(calib.camera_up(pitch, roll)), (pitch, roll))


@pytest.mark.parametrize("pitch", [0.0, 10.0])
def test_keypoint_noise_does_not_tilt_the_pitch_estimate(tmp_path, template, pitch):
    """A dance-like take (small limb swings, a camera 6 m away) with 3 px of keypoint noise:
    weighed by the limb's angle to its keypoints' plane, noise alone pulled the limbs
    towards the viewing rays and the pitch 1.6-4.2 degrees down; weighed in the image it
    stays within a degree."""
    deviating_take(tmp_path / "take", template, pitch, 0.0, seed=3, noise_px=3.0, distance=6.0,
                   motion_scale=0.3, tilt_mode="estimate")
    c = calibrate_take(load_take(tmp_path / "take")).calibration
    assert c.pitch_deg == pytest.approx(pitch, abs=1.0)


def test_frames_with_left_and_right_swapped_are_found_and_fitted_exchanged(tmp_path, template):
    """The detector exchanges the sides now and then (5.6 % of rendered frames, more in back
    views): here 15 % of the dance frames, in runs of 5-25. Fitted as they came, one leg's
    R_S2B was 7.4 degrees off; the fit finds the swapped frames and takes them exchanged."""
    truth = deviating_take(tmp_path / "take", template, 5.0, 0.0, seed=1, noise_px=1.0, tilt_mode="estimate")
    path = tmp_path / "take" / "keypoints.npz"
    data = dict(np.load(path, allow_pickle=True))
    rng = np.random.default_rng(0)
    swapped = np.zeros(len(data["pixels"]), bool)
    while swapped[80:].mean() < 0.15:                  # after the held frames
        start = rng.integers(80, len(swapped) - 10)
        swapped[start:start + rng.integers(5, 25)] = True
    data["pixels"][swapped] = data["pixels"][swapped][:, template.marker_set("blazepose33").mirror_permutation()]
    np.savez(path, **data)
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < 1.0
    for site, R in truth["R_s2b"].items():
        assert np.degrees(angle_between(c.R_s2b[site], R)) < 2.0, site
    found = int(re.findall(r"(\d+) frames fitted with their left and right keypoints exchanged",
                           " ".join(result.notes))[0])
    assert found == pytest.approx(swapped.sum(), abs=3)


def test_without_a_canonical_hold_the_floor_under_the_steps_gives_the_pitch(tmp_path, template):
    """Every limb held off the canonical poses leaves nothing to anchor the limb-plane fit's
    pitch (on rendered takes it strayed 3-8 degrees); the performer steps about on a floor, and
    the plane under the network's feet, weighed with the fit's estimate, gives the camera's
    pitch, kept in calibration.json with its source."""
    truth = deviating_take(tmp_path / "take", template, 8.0, 0.0, seed=0, noise_px=1.0, tilt_mode="auto",
                           stepping=True, seconds=10.0, motion_scale=0.3)
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert c.held_canonically == () and c.tilt_source == "floor"
    assert c.pitch_deg == pytest.approx(8.0, abs=2.0)
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < 2.0
    note = [n for n in result.notes if "the floor under the feet the camera sees" in n]
    assert len(note) == 1 and "with the limb-plane fit's" in note[0], result.notes
    saved = calib.load_calibration(tmp_path / "take" / "calibration.json")
    assert saved.tilt_source == "floor" and saved.held_canonically == () and saved.pitch_deg == c.pitch_deg
    # weighed with the limb-plane fit's estimate: surer than the floor's 1.5 degrees of bias alone
    assert 0.5 < saved.tilt_sigma_deg[0] < 1.5
    unchecked = calibrate_take(load_take(tmp_path / "take"), floor=False).calibration
    assert unchecked.tilt_source == "estimated"


def test_a_canonical_hold_anchors_the_pitch_and_the_floor_is_not_asked(tmp_path, template):
    deviating_take(tmp_path / "take", template, 8.0, 0.0, seed=1, noise_px=1.0, tilt_mode="auto", stepping=True)
    result = calibrate_take(load_take(tmp_path / "take"))
    assert result.calibration.held_canonically == ("right_lower_leg",)
    assert result.calibration.tilt_source == "estimated"
    assert not any("floor" in n for n in result.notes)


def test_a_take_without_the_networks_imus_keeps_the_fits_pitch_and_says_why(tmp_path, template):
    import json
    deviating_take(tmp_path / "take", template, 8.0, 0.0, seed=0, noise_px=1.0, tilt_mode="auto", stepping=True)
    spec = json.loads((tmp_path / "take" / "take.json").read_text())
    (tmp_path / "take" / "take.json").write_text(json.dumps(spec | {"imu_set": "2"}))
    result = calibrate_take(load_take(tmp_path / "take"))
    assert result.calibration.tilt_source != "floor"
    assert any("the floor cannot check it (the shipped network also reads right_lower_arm, left_lower_leg)" in n
               for n in result.notes), result.notes


@pytest.mark.parametrize("give_tilt", [True, False], ids=["tilt-given", "tilt-estimated"])
@pytest.mark.parametrize("seed", [0, 1])
def test_an_arm_held_the_same_way_off_both_poses_is_found_by_the_fit(tmp_path, template, seed, give_tilt):
    """An elbow bent forwards by the same 25 degrees in the A- and the T-pose turns its bone by
    the same rotation in both frames: the sensor's two frames agree as for a canonical hold (the
    two-frame calibration alone puts its R_S2B 25 degrees off). Under keypoints as scattered as a
    detector's (3 px; the fit's rms above TRUSTED_FIT_RMS_DEG) the limb-plane fit still sees the
    forearm far off the pose, so its bone comes from the fit. Where the fit also estimates the
    tilt, that forearm anchored its pitch as a held limb does (HELD_LIMB_PRIOR_DEG): R_I2C is
    then 1.3 degrees off on one seed, so that case allows 1.5."""
    truth = deviating_take(tmp_path / "take", template, 6.0, 1.0, seed=seed, noise_px=3.0, give_tilt=give_tilt,
                           bent_elbow_deg=25.0)
    result = calibrate_take(load_take(tmp_path / "take"))
    c = result.calibration
    assert "left_lower_arm" in c.held_canonically
    assert any(n.startswith("held off the canonical poses:") and "left_lower_arm" in n for n in result.notes)
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < (1.0 if give_tilt else 1.5)
    assert np.degrees(angle_between(c.R_s2b["left_lower_arm"], truth["R_s2b"]["left_lower_arm"])) < 5.0


@pytest.mark.parametrize("give_tilt,bent,held", [(False, 25.0, True), (True, 25.0, False), (True, None, True)],
                         ids=["tilt-estimated", "tilt-given-another-limb-off", "tilt-given-every-limb-held"])
def test_the_held_limbs_anchor_the_fit_unless_the_tilt_is_known_and_another_limb_was_off(
        tmp_path, template, monkeypatch, give_tilt, bent, held):
    """The limbs whose two frames agree with the poses keep their direction in the limb-plane fit
    (a finite limb prior) where the fit estimates the tilt, and where every limb agrees; with the
    tilt known and another limb's frames disagreeing they are free (all priors infinite)."""
    import core.take_calibration as tc
    priors = []
    fit = tc.fit_limb_planes

    def spy(*args, **kwargs):
        priors.append(np.asarray(args[11]))
        return fit(*args, **kwargs)
    monkeypatch.setattr(tc, "fit_limb_planes", spy)
    deviating_take(tmp_path / "take", template, 6.0, 1.0, seed=0, noise_px=1.0, give_tilt=give_tilt,
                   bent_elbow_deg=bent, held_off=bent is not None)
    c = calibrate_take(load_take(tmp_path / "take")).calibration
    assert (len(c.held_canonically) == 4) == (bent is None)
    assert np.isfinite(priors[0]).any() == held, priors[0]
