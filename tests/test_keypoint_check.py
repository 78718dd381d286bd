"""core.keypoint_check: keypoints the calibrated IMUs contradict are set aside before the capture."""
import numpy as np

from core.calibration import Calibration, load_calibration
from core.capture import load_inputs
from core.keypoint_check import _frame_ranges
from core.keypoints import load_keypoints
from core.rotations import axis_angle_to_matrix
from core.take import load_take


def _moved_across(folder, frames, near, far, shift_px):
    """The take's keypoint file with the keypoints `far` (the first its limb's far end) moved by
    shift_px across the image line from keypoint `near` to far[0], in `frames`."""
    kp, meta = load_keypoints(folder / "kp.npz")
    line = kp.pixels[frames, far[0]] - kp.pixels[frames, near]
    across = np.stack([-line[:, 1], line[:, 0]], 1) / np.linalg.norm(line, axis=1, keepdims=True)
    kp.pixels[np.ix_(frames, far)] += shift_px * across[:, None]
    kp.save(folder / "kp.npz", **meta)


def _index(inputs, *names):
    keypoints = inputs.body.marker_set(inputs.keypoints.marker_set).keypoints
    return [keypoints.index(n) for n in names]


def test_clean_keypoints_are_all_used_and_a_misplaced_limb_or_person_is_set_aside(tmp_path, template):
    from helpers import upright_take
    folder = tmp_path / "take"
    upright_take(folder, template, noise_px=1.0)
    clean = load_inputs(load_take(folder))
    assert clean.set_aside is None and not any("set aside" in n for n in clean.notes)

    elbow, hand = _index(clean, "left_elbow")[0], _index(clean, "left_wrist", "left_pinky", "left_index", "left_thumb")
    knee, foot = _index(clean, "right_knee")[0], _index(clean, "right_ankle", "right_heel", "right_foot_index")
    one, both = np.arange(100, 110), np.arange(150, 155)
    _moved_across(folder, one, elbow, hand, 25.0)          # the left hand 25 px off its forearm's line
    _moved_across(folder, both, elbow, hand, 25.0)         # and with the right foot off its shin's
    _moved_across(folder, both, knee, foot, 25.0)
    _moved_across(folder, np.arange(200, 210), elbow, hand, 4.0)   # within the detector's own scatter: kept
    inputs = load_inputs(load_take(folder))
    aside = inputs.set_aside
    assert aside is not None
    limb = _index(inputs, "left_elbow", "left_wrist", "left_pinky", "left_index", "left_thumb")
    assert aside[np.ix_(one, limb)].all()                  # the forearm's two ends and the hand
    assert not aside[one][:, [k for k in range(aside.shape[1]) if k not in limb]].any()
    assert aside[both].all()                               # two limbs off: the whole person
    others = np.setdiff1d(np.arange(len(aside)), np.concatenate([one, both]))
    assert not aside[others].any()
    assert (inputs.confidence[aside] == 0).all() and (inputs.confidence[others] > 0).any()
    note = next(n for n in inputs.notes if "set aside" in n)
    assert "one limb in 10 frames (100-109)" in note and "the whole person in 5 (150-154)" in note


def test_a_calibration_the_keypoints_disagree_with_everywhere_sets_nothing_aside(tmp_path, template):
    from helpers import upright_take
    folder = tmp_path / "take"
    upright_take(folder, template, noise_px=1.0)
    c = load_calibration(folder / "calibration.json")
    turn = axis_angle_to_matrix(np.array([0.0, 0.0, np.pi / 2]))
    Calibration(c.R_i2c, {s: R @ turn for s, R in c.R_s2b.items()}, pitch_deg=c.pitch_deg,
                tilt_source=c.tilt_source).save(folder / "calibration.json")
    inputs = load_inputs(load_take(folder))
    assert inputs.set_aside is None
    assert any("the calibration is suspect, so no keypoints were set aside" in n for n in inputs.notes)


def test_frame_ranges_read_as_runs():
    assert _frame_ranges(np.array([3, 4, 5, 9, 12, 13])) == "3-5, 9, 12-13"
    assert _frame_ranges(np.arange(0, 20, 2), most=3) == "0, 2, 4 and 7 more runs"


def test_frames_the_detector_swapped_are_read_with_left_and_right_exchanged(tmp_path, template):
    from helpers import upright_take
    folder = tmp_path / "take"
    upright_take(folder, template, noise_px=1.0)
    truth_kp, meta = load_keypoints(folder / "kp.npz")
    mirror = load_inputs(load_take(folder)).body.marker_set(truth_kp.marker_set).mirror_permutation()
    swapped = np.arange(60, 70)
    kp, _ = load_keypoints(folder / "kp.npz")
    kp.pixels[swapped] = truth_kp.pixels[swapped][:, mirror]         # the person's left taken for their right
    kp.save(folder / "kp.npz", **meta)
    inputs = load_inputs(load_take(folder))
    np.testing.assert_allclose(inputs.keypoints.pixels, truth_kp.pixels, atol=1e-3)   # read back exchanged
    assert inputs.set_aside is None or not inputs.set_aside.any()
    assert any("left and right keypoints exchanged in 10 frames where the IMUs show the detector took one for "
               "the other (60-69)" in n for n in inputs.notes)
