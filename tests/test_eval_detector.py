"""training.eval_detector's ideal keypoints, and the heading error training.eval_calibration reports."""
from pathlib import Path

import numpy as np
import pytest

from core.keypoints import load_keypoints
from core.limb_planes import i2c_from_tilt
from core.take import load_take
from core.take_calibration import take_keypoints
from training.eval_calibration import UP_INERTIAL, heading_error_deg
from training.eval_detector import IDEAL_SOURCE, ideal_keypoints, markdown, with_ideal_keypoints

DEMO = Path(__file__).resolve().parents[1] / "samples" / "demo_take"


def _demo_with_detections(folder: Path, noise_px: float = 3.0) -> Path:
    """The demo take copied with a stand-in for a detector's keypoints file (the real one is a
    git-ignored cache): the truth's markers projected, 3 px of noise, confidences that vary."""
    import shutil
    from core.camera import project
    from core.keypoints import Keypoints
    from core.motion import load_motion
    from training.dataset import ScaledBody
    shutil.copytree(DEMO, folder, ignore=shutil.ignore_patterns("calibration.json", "*.keypoints.npz",
                                                                "hybridcap_motion.npz"))
    truth = load_motion(folder / "gt.npz")
    G, J = truth.forward()
    take = load_take(folder)
    pixels, _ = project(ScaledBody(truth.rest_joints).marker_set("blazepose33").positions(G, J),
                        take.intrinsics(640, 480))
    rng = np.random.default_rng(3)
    pixels = pixels + rng.normal(0.0, noise_px, pixels.shape)
    confidence = rng.uniform(0.3, 1.0, pixels.shape[:2])
    Keypoints("blazepose33", pixels, confidence, 640, 480, truth.fps, "a detector").save(take.keypoints)
    return folder


def test_ideal_keypoints_are_the_truth_where_the_detector_sees_it(tmp_path):
    take = _demo_with_detections(tmp_path / "demo")
    detected, _ = load_keypoints(load_take(take).keypoints)
    ideal = ideal_keypoints(take)
    assert ideal.source == IDEAL_SOURCE and ideal.marker_set == detected.marker_set
    assert len(ideal) == len(detected) and (ideal.width, ideal.height, ideal.fps) == \
        (detected.width, detected.height, detected.fps)
    np.testing.assert_allclose(ideal.confidence, detected.confidence, atol=1e-6)
    # The same camera, frame and layout as the detections: these lie their noise off them
    # (3 px per axis), not tens of pixels (a wrong frame, intrinsics or keypoint order would).
    gap = np.linalg.norm(ideal.pixels - detected.pixels, axis=-1)
    assert 3.0 < np.median(gap) < 4.5
    noisy = ideal_keypoints(take, noise_px=2.0)
    spread = (noisy.pixels - ideal.pixels).std()
    assert abs(spread - 2.0) < 0.05


def test_the_copy_reads_the_ideal_keypoints_and_the_take_is_left_alone(tmp_path):
    take = _demo_with_detections(tmp_path / "demo")
    path = load_take(take).keypoints
    before = path.read_bytes()
    copy = with_ideal_keypoints(take, tmp_path / "ideal")
    assert not (copy / "calibration.json").exists()
    kp, line = take_keypoints(load_take(copy))
    assert kp.source == IDEAL_SOURCE and "keypoints from" in line       # used as given, not detected again
    np.testing.assert_allclose(kp.pixels, ideal_keypoints(take).pixels, atol=1e-3)
    assert path.read_bytes() == before


def test_a_truth_not_in_the_camera_frame_is_refused(tmp_path):
    from core.motion import load_motion
    take = _demo_with_detections(tmp_path / "demo")
    truth = load_motion(take / "gt.npz")
    truth.frame = "world"
    truth.save(take / "gt.npz")
    with pytest.raises(ValueError, match="gt.npz: the truth is in the world frame"):
        ideal_keypoints(take)


def test_the_heading_error_is_the_turn_about_gravity_alone():
    truth = i2c_from_tilt(np.radians(3.0), 0.0, 0.4, UP_INERTIAL)
    turned = i2c_from_tilt(np.radians(5.0), np.radians(1.0), 0.4 + np.radians(2.5), UP_INERTIAL)
    assert abs(abs(heading_error_deg(turned, truth)) - 2.5) < 1e-6
    assert heading_error_deg(turned, truth) == pytest.approx(-heading_error_deg(truth, turned))
    tilted = i2c_from_tilt(np.radians(-7.0), np.radians(2.0), 0.4, UP_INERTIAL)
    assert abs(heading_error_deg(tilted, truth)) < 1e-6
    wrapped = i2c_from_tilt(0.0, 0.0, np.pi - 0.01, UP_INERTIAL)
    assert abs(heading_error_deg(wrapped, i2c_from_tilt(0.0, 0.0, -np.pi + 0.01, UP_INERTIAL))) < 1.2


def test_the_table_has_a_row_per_take_and_a_mean_of_the_heading_s_size():
    def row(i2c, heading, mpjpe):
        return {"i2c_deg": i2c, "heading_err_deg": heading, "s2b_deg": {"a": 3.0, "b": 7.0},
                "own": {"mpjpe_mm": mpjpe, "pa_mpjpe_mm": mpjpe / 2, "lean_mm": -10.0},
                "exact": {"mpjpe_mm": mpjpe - 1}}
    rows = [{"take": "t1", "detector": row(2.0, -2.0, 60.0), "ideal": row(0.5, 0.5, 50.0)},
            {"take": "t2", "detector": row(1.0, 1.0, 40.0), "ideal": row(0.3, -0.3, 30.0)}]
    lines = markdown(rows, 0.0)
    assert len(lines) == 2 + 2 + 1
    assert lines[2].startswith("| t1 | 2.0 / 0.5 | -2.0 / +0.5 | 7.0 / 7.0 | 60.0 / 30.0 | 50.0 / 25.0 | 59.0 / 49.0 |")
    assert lines[-1] == ("| mean of 2 (heading: its size) | 1.5 / 0.4 | 1.5 / 0.4 | 7.0 / 7.0 | 50.0 / 25.0 | "
                         "40.0 / 20.0 | 49.0 / 39.0 | -10.0 / -10.0 |")
    assert "ideal + 3 px noise" in markdown(rows, 3.0)[0]


def test_the_torso_lean_is_the_neck_s_depth_error_relative_to_the_pelvis():
    from core.metrics import torso_lean_mm
    from core.skeleton import JOINT_INDEX
    truth = np.random.default_rng(1).normal(size=(6, 24, 3))
    moved = truth + [0.3, -0.2, 0.5]                        # the whole body elsewhere: no lean
    assert abs(torso_lean_mm(moved, truth)) < 1e-9
    leant = truth.copy()
    leant[:, JOINT_INDEX["neck"]] += [0.05, 0.0, -0.03]     # towards the camera; sideways does not count
    assert torso_lean_mm(leant, truth) == pytest.approx(-30.0)


def test_a_torso_only_larger_leans_only_when_the_lean_is_not_scale_free():
    """Before a camera pitched 12 degrees an upright torso 0.5 m long reaches 104 mm along the
    camera axis; 3 % larger it reads -3.1 mm of lean, scale-free 0; a real tilt stays."""
    from core.metrics import torso_lean_mm
    from core.skeleton import JOINT_INDEX
    pitch = np.radians(12.0)
    up = np.array([0.0, -np.cos(pitch), -np.sin(pitch)])
    truth = np.zeros((4, 24, 3))
    truth[:, :, 2] = 4.0
    truth[:, JOINT_INDEX["neck"]] += 0.5 * up
    larger = truth.copy()
    larger[:, JOINT_INDEX["neck"]] = truth[:, 0] + 1.03 * 0.5 * up
    assert torso_lean_mm(larger, truth) == pytest.approx(-1000 * 0.03 * 0.5 * np.sin(pitch))
    assert abs(torso_lean_mm(larger, truth, scale_free=True)) < 1e-9
    tilted = truth.copy()
    c, s = np.cos(-0.1), np.sin(-0.1)                       # 5.7 degrees towards the camera
    tilted[:, JOINT_INDEX["neck"]] = truth[:, 0] + 0.5 * np.array([up[0], c * up[1] + s * up[2], -s * up[1] + c * up[2]])
    assert torso_lean_mm(tilted, truth, scale_free=True) == pytest.approx(torso_lean_mm(tilted, truth), abs=1e-9)
    assert torso_lean_mm(tilted, truth, scale_free=True) < -40.0
