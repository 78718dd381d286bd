"""core.markers: keypoint marker sets on the skeleton."""
import numpy as np
import pytest
from helpers import random_local_rotations

from core import markers
from core.kinematics import forward_kinematics
from core.skeleton import JOINT_INDEX

MEDIAPIPE_ORDER = [
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
    "left_foot_index", "right_foot_index",
]


OPENPOSE_BODY_25 = [
    "Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "MidHip",
    "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar",
    "LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel",
]


OPENPOSE_COCO_18 = ["Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist",
                    "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar"]


@pytest.mark.parametrize("name,order", [("blazepose33", MEDIAPIPE_ORDER), ("body25", OPENPOSE_BODY_25),
                                        ("coco18", OPENPOSE_COCO_18)])
def test_marker_sets_follow_detector_order(template, name, order):
    ms = template.marker_set(name)
    assert list(ms.keypoints) == order
    perm = ms.mirror_permutation()
    assert np.array_equal(perm[perm], np.arange(len(ms)))
    # Mirroring the rest skeleton mirrors the markers.
    rest = ms.positions(np.tile(np.eye(3), (24, 1, 1)), template.rest_joints)
    np.testing.assert_allclose(rest[perm] * [-1, 1, 1], rest, atol=0.01)


def test_markers_at_rest_and_in_motion(template, rng):
    ms = template.marker_set("blazepose33", detector_model=False)     # the landmarks themselves
    ident = np.tile(np.eye(3), (24, 1, 1))
    rest = ms.positions(ident, template.rest_joints)
    np.testing.assert_allclose(rest[ms.index("left_wrist")], template.rest_joints[JOINT_INDEX["left_wrist"]])
    np.testing.assert_allclose(rest[ms.index("nose")], template.landmarks["nose"])
    # Face landmarks sit on the head, above the neck and in front of the head joint.
    face = rest[:11]
    assert np.all(face[:, 1] > template.rest_joints[JOINT_INDEX["neck"], 1])
    assert np.all(np.linalg.norm(face - template.rest_joints[JOINT_INDEX["head"]], axis=-1) < 0.2)
    # Surface landmarks are on (or, for the eyes and knuckles, close to) the skin.
    surface = [m for m, lm in enumerate(ms.landmarks) if lm in markers.SURFACE_LANDMARKS]
    assert len(surface) == 21   # face 11, hands 6, heels 2, toe tips 2
    dist = np.min(np.linalg.norm(rest[surface, None] - template.vertices[None], axis=-1), axis=1)
    assert np.all(dist < 0.03), dict(zip(np.array(ms.keypoints)[surface], dist.round(3)))
    G, J = forward_kinematics(random_local_rotations(rng, 2), template.rest_joints)
    moved = ms.positions(G, J)
    for m, j in enumerate(ms.joints):
        np.testing.assert_allclose(np.linalg.norm(moved[:, m] - J[:, j], axis=-1), np.linalg.norm(ms.offsets[m]))


def test_unknown_marker_set(template):
    with pytest.raises(KeyError, match="unknown marker set 'halpe'"):
        template.marker_set("halpe")


def test_marker_tables_only_use_known_landmarks():
    for table in markers.MARKER_SETS.values():
        for _, landmark in table:
            assert landmark in markers.LANDMARK_JOINT or landmark in JOINT_INDEX
