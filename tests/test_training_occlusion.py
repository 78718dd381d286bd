import numpy as np

from core.kinematics import forward_kinematics
from core.poses import canonical_pose
from core.rotations import axis_rotation
from core.skeleton import JOINT_INDEX
from training.occlusion import occluded


def _arm_behind_back():
    local = canonical_pose("tpose").copy()
    local[JOINT_INDEX["left_shoulder"]] = axis_rotation(1, np.pi / 2)      # upper arm straight back
    local[JOINT_INDEX["left_elbow"]] = axis_rotation(1, np.pi / 2)         # forearm across behind the back
    return local


def test_arm_behind_torso_hides_exactly_that_arm(template):
    ms = template.marker_set("blazepose33", detector_model=False)     # the body's landmarks
    G, J = forward_kinematics(_arm_behind_back()[None], template.rest_joints)
    front = np.array([0.0, 0.6, 5.0])
    hidden = occluded(G, J, ms, template.rest_joints, front)[0]
    # The elbow is straight behind the shoulder, the forearm and hand behind the back.
    assert sorted(np.array(ms.keypoints)[hidden]) == ["left_elbow", "left_index", "left_pinky", "left_thumb",
                                                      "left_wrist"]
    # From behind, the same arm is in plain view and the face is what is hidden.
    back = np.array([0.0, 0.6, -5.0])
    hidden = occluded(G, J, ms, template.rest_joints, back)[0]
    names = set(np.array(ms.keypoints)[hidden])
    assert {"nose", "mouth_left", "mouth_right", "left_eye", "right_eye"} <= names
    assert not names & {"left_wrist", "left_elbow", "left_thumb", "left_index"}


def test_t_pose_from_the_front_hides_nothing(template):
    for name in ("blazepose33", "body25"):
        ms = template.marker_set(name, detector_model=False)
        G, J = forward_kinematics(canonical_pose("tpose")[None], template.rest_joints)
        assert not occluded(G, J, ms, template.rest_joints, np.array([0.0, 1.0, 4.0])).any()
        # Seen from 32 degrees to the left, the far ear slips behind the head, and only it.
        hidden = occluded(G, J, ms, template.rest_joints, np.array([2.5, 1.0, 4.0]))[0]
        assert set(np.array(ms.keypoints)[hidden]) == {"right_ear" if name == "blazepose33" else "REar"}
