"""core/data/detector_markers.json: where MediaPipe puts its keypoints on the template body
(fitted on renders of validation clips by training/calibrate_noise.py), applied by
core.markers.build_marker_set to the BlazePose-33 markers only."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from core import markers

DEMO = Path(__file__).resolve().parents[1] / "samples" / "demo_take"


def test_the_detector_model_loads_is_small_and_says_where_it_came_from(template):
    model = json.loads(markers.DETECTOR_MODEL_PATH.read_text())
    assert model["marker_set"] == "blazepose33"
    assert set(model["deltas"]) == {k for k, _ in markers.BLAZEPOSE_33}
    keypoints = template.marker_set("blazepose33").keypoints
    size = dict(zip(keypoints, np.linalg.norm(markers.detector_deltas("blazepose33", keypoints), axis=-1)))
    # The template's thumb landmarks are the thumb tips and its ears the outer ears; MediaPipe's
    # thumbs sit near the knuckles and its ears in front of and inside the head's outline
    # (2026-12-17: 82 and 65 mm). Everything else moves less than 6 cm.
    far = {"left_thumb", "right_thumb", "left_ear", "right_ear"}
    assert all(size[k] < (0.09 if k in far else 0.06) for k in keypoints), {k: round(v, 3) for k, v in size.items()}
    assert max(size.values()) > 0.003                            # it does move the markers
    assert model["frames"] == {"left_shoulder": "left_collar", "right_shoulder": "right_collar",
                               "left_hip": "pelvis", "right_hip": "pelvis"}
    p = model["provenance"]
    assert p["frames_detected"] >= 2000 and p["views"] >= 20 and p["split"] == "val"
    assert set(p) >= {"date", "clips", "cameras", "loss"}
    for name, r in model["residuals"].items():                  # the fit only ever lowered the median error
        if r["observations"] >= 200:
            assert r["median_after"] <= r["median_before"] + 1e-4, name


def test_blazepose_markers_carry_the_deltas_and_openpose_ones_do_not(template):
    from helpers import random_local_rotations

    from core.kinematics import forward_kinematics
    from core.skeleton import JOINT_INDEX, PARENTS
    raw = template.marker_set("blazepose33", detector_model=False)
    fitted = template.marker_set("blazepose33")
    deltas = markers.detector_deltas("blazepose33", raw.keypoints)
    assert fitted.keypoints == raw.keypoints and fitted.landmarks == raw.landmarks
    # At rest every frame is the identity: the markers move by the deltas.
    ident = np.tile(np.eye(3), (24, 1, 1))
    d = fitted.positions(ident, template.rest_joints) - raw.positions(ident, template.rest_joints)
    np.testing.assert_allclose(d, deltas, atol=1e-12)
    # Posed: each delta turns with its keypoint's joint, the shoulders' and hips' with the parent's.
    G, J = forward_kinematics(random_local_rotations(np.random.default_rng(0), 3), template.rest_joints)
    moved = fitted.positions(G, J) - raw.positions(G, J)
    for m, k in enumerate(raw.keypoints):
        frame = PARENTS[raw.joints[m]] if k in ("left_shoulder", "right_shoulder", "left_hip", "right_hip") \
            else raw.joints[m]
        assert fitted.joints[m] == frame
        np.testing.assert_allclose(moved[:, m], G[:, frame] @ deltas[m], atol=1e-9)
    assert fitted.joints[fitted.index("left_hip")] == JOINT_INDEX["pelvis"]
    # The model is left/right symmetric, as the body is (mirror augmentation stays exact).
    perm = fitted.mirror_permutation()
    np.testing.assert_allclose(d[perm] * [-1, 1, 1], d, atol=1e-9)
    for name in ("body25", "coco18"):
        np.testing.assert_array_equal(template.marker_set(name).offsets,
                                      template.marker_set(name, detector_model=False).offsets)
        assert not np.any(markers.detector_deltas(name, template.marker_set(name).keypoints))


def test_the_model_brings_the_demo_markers_to_the_detections(tmp_path):
    """The demo take (a test clip, not in the fit): MediaPipe's keypoints against its true
    markers. Its torso was 3.6 % of the body's height shorter and narrower than the raw
    landmarks (2026-12-17); the model removes most of that. Uses the take's detector cache
    when it matches the video (else detects into a copy: about 20 s)."""
    pytest.importorskip("mediapipe")
    from training.calibrate_noise import take_offsets
    take = tmp_path / "demo_take"
    shutil.copytree(DEMO, take, ignore=shutil.ignore_patterns("calibration.json", "hybridcap_motion.npz"))
    r = take_offsets(take)
    assert r["frames"] > 300
    names = r["keypoints"]
    torso = [names.index(n) for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip",
                                      "left_knee", "right_knee", "nose")]
    size = {k: np.linalg.norm(np.nan_to_num(r[k]), axis=-1) for k in ("before", "after")}   # the nose: down only
    # 2026-12-17: 0.0160 -> 0.0074 person heights (the shoulders overshoot: 1 % outwards, 0.7 % up).
    assert size["after"][torso].mean() < 0.6 * size["before"][torso].mean(), (size["before"][torso].round(4),
                                                                               size["after"][torso].round(4))
    assert r["after_error"][torso].mean() < r["before_error"][torso].mean()
    assert size["after"].mean() < size["before"].mean()                     # all 33 keypoints
    assert r["after_error"].mean() < r["before_error"].mean()
