"""Keypoint marker sets defined on the skeleton: OpenPose BODY_25, COCO-18, BlazePose-33.

Each keypoint is a named body landmark rigidly attached to one joint. Landmark
rest positions (T-pose) come from the template body (core.template): joints
where a keypoint is a joint, mesh points where it is on the surface (face,
heels, toes, knuckles). A landmark's offset from its joint, in the joint's
rest frame, moves with that joint's global rotation.

A detector does not put its keypoints exactly on those landmarks: MediaPipe's
BlazePose torso is shorter and narrower (shoulders and hips about 1 % of the
person's height inwards, hips up, shoulders down), its knees and nose higher. Its
*detector marker model* (core/data/detector_markers.json, fitted on renders by
training/calibrate_noise.py) adds to each BlazePose keypoint's offset a constant
delta in its joint's frame, so that the markers are where the detector sees the
landmarks. The shoulders' and hips' deltas turn with the torso (the collar, the
pelvis) rather than with the upper arm or thigh: those keypoints are attached to
that parent joint, at the landmark joint's rest offset plus the delta (exact: the
child joint is where its parent's rotation puts that offset). build_marker_set
applies the model by default, so everything that takes its markers from
Template.marker_set (the refiner, the root solve, calibration, the training data)
uses it; detector_model=False gives the landmarks themselves. The OpenPose sets
have no model.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .kinematics import attached_points
from .skeleton import JOINT_INDEX, PARENTS

# landmark -> the joint it moves with. Joint names are landmarks too (offset 0).
LANDMARK_JOINT = {
    "nose": "head", "left_eye": "head", "right_eye": "head",
    "left_eye_inner": "head", "right_eye_inner": "head",
    "left_eye_outer": "head", "right_eye_outer": "head",
    "left_ear": "head", "right_ear": "head",
    "mouth_left": "head", "mouth_right": "head",
    "neck_base": "spine3",       # OpenPose "Neck": between the shoulders
    "mid_hip": "pelvis",         # OpenPose "MidHip": between the hip joints
    "left_heel": "left_ankle", "right_heel": "right_ankle",
    "left_big_toe": "left_foot", "right_big_toe": "right_foot",
    "left_small_toe": "left_foot", "right_small_toe": "right_foot",
    "left_foot_index": "left_foot", "right_foot_index": "right_foot",
    "left_pinky": "left_hand", "right_pinky": "right_hand",
    "left_index": "left_hand", "right_index": "right_hand",
    "left_thumb": "left_hand", "right_thumb": "right_hand",
}
SURFACE_LANDMARKS = tuple(LANDMARK_JOINT)

# (keypoint name as the detector calls it, landmark on our body)
BODY_25 = (
    ("Nose", "nose"), ("Neck", "neck_base"), ("RShoulder", "right_shoulder"),
    ("RElbow", "right_elbow"), ("RWrist", "right_wrist"), ("LShoulder", "left_shoulder"),
    ("LElbow", "left_elbow"), ("LWrist", "left_wrist"), ("MidHip", "mid_hip"),
    ("RHip", "right_hip"), ("RKnee", "right_knee"), ("RAnkle", "right_ankle"),
    ("LHip", "left_hip"), ("LKnee", "left_knee"), ("LAnkle", "left_ankle"),
    ("REye", "right_eye"), ("LEye", "left_eye"), ("REar", "right_ear"), ("LEar", "left_ear"),
    ("LBigToe", "left_big_toe"), ("LSmallToe", "left_small_toe"), ("LHeel", "left_heel"),
    ("RBigToe", "right_big_toe"), ("RSmallToe", "right_small_toe"), ("RHeel", "right_heel"),
)
COCO_18 = BODY_25[:8] + BODY_25[9:19]   # BODY_25 without MidHip and the feet

BLAZEPOSE_33 = (
    ("nose", "nose"), ("left_eye_inner", "left_eye_inner"), ("left_eye", "left_eye"),
    ("left_eye_outer", "left_eye_outer"), ("right_eye_inner", "right_eye_inner"),
    ("right_eye", "right_eye"), ("right_eye_outer", "right_eye_outer"),
    ("left_ear", "left_ear"), ("right_ear", "right_ear"),
    ("mouth_left", "mouth_left"), ("mouth_right", "mouth_right"),
    ("left_shoulder", "left_shoulder"), ("right_shoulder", "right_shoulder"),
    ("left_elbow", "left_elbow"), ("right_elbow", "right_elbow"),
    ("left_wrist", "left_wrist"), ("right_wrist", "right_wrist"),
    ("left_pinky", "left_pinky"), ("right_pinky", "right_pinky"),
    ("left_index", "left_index"), ("right_index", "right_index"),
    ("left_thumb", "left_thumb"), ("right_thumb", "right_thumb"),
    ("left_hip", "left_hip"), ("right_hip", "right_hip"),
    ("left_knee", "left_knee"), ("right_knee", "right_knee"),
    ("left_ankle", "left_ankle"), ("right_ankle", "right_ankle"),
    ("left_heel", "left_heel"), ("right_heel", "right_heel"),
    ("left_foot_index", "left_foot_index"), ("right_foot_index", "right_foot_index"),
)

MARKER_SETS = {"body25": BODY_25, "coco18": COCO_18, "blazepose33": BLAZEPOSE_33}

# Marker set -> its detector marker model (deltas per keypoint, metres, joint rest frame).
DETECTOR_MODEL_PATH = Path(__file__).resolve().parent / "data" / "detector_markers.json"
DETECTOR_MODELS = {"blazepose33": DETECTOR_MODEL_PATH}


@lru_cache(maxsize=4)
def _read_model(path: str) -> dict:
    return json.loads(Path(path).read_text())


def load_detector_model(name: str) -> dict | None:
    """Marker set `name`'s detector marker model ({'deltas': {keypoint: [x, y, z]}, 'frames':
    {keypoint: joint}, ...}), None for a set without one."""
    path = DETECTOR_MODELS.get(name)
    if path is None:
        return None
    model = _read_model(str(path))
    if model.get("marker_set") != name:
        raise ValueError(f"{path}: a detector marker model of {model.get('marker_set')!r}, not {name!r}")
    return model


def detector_deltas(name: str, keypoints: tuple[str, ...]) -> np.ndarray:
    """(M, 3) the detector marker model's deltas of marker set `name` (zeros without a model)."""
    model = load_detector_model(name)
    deltas = model["deltas"] if model else {}
    return np.array([deltas.get(k, (0.0, 0.0, 0.0)) for k in keypoints], dtype=np.float64)


def landmark_joint(landmark: str) -> int:
    return JOINT_INDEX[LANDMARK_JOINT.get(landmark, landmark)]


@dataclass(frozen=True)
class MarkerSet:
    name: str
    keypoints: tuple[str, ...]    # detector's names, in the detector's order
    landmarks: tuple[str, ...]    # our landmark for each keypoint
    joints: np.ndarray            # (M,) joint each keypoint moves with
    offsets: np.ndarray           # (M, 3) rest-frame offset from that joint

    def __len__(self) -> int:
        return len(self.keypoints)

    def index(self, keypoint: str) -> int:
        return self.keypoints.index(keypoint)

    def positions(self, global_rots: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Marker positions (..., M, 3) from forward kinematics output."""
        return attached_points(global_rots, joints, self.joints, self.offsets)

    def mirror_permutation(self) -> np.ndarray:
        """Index of each keypoint's left/right counterpart (for flip augmentation)."""
        def swap(name: str) -> str:
            for a, b in (("left", "right"), ("right", "left"), ("L", "R"), ("R", "L")):
                if name.startswith(a):
                    return b + name[len(a):]
            return name.replace("_left", "\0").replace("_right", "_left").replace("\0", "_right")
        return np.array([self.keypoints.index(swap(k)) for k in self.keypoints])


def build_marker_set(name: str, rest_joints: np.ndarray, landmark_positions: dict[str, np.ndarray],
                     detector_model: bool = True) -> MarkerSet:
    """Marker set `name` ('body25', 'coco18', 'blazepose33') on a rest skeleton.

    landmark_positions maps surface landmark -> rest position (T-pose); joint
    landmarks take the joint's own position. detector_model: add the detector
    marker model's deltas (where the detector sees each landmark; DETECTOR_MODELS; the
    same in metres on every body), re-attaching the keypoints its 'frames' name to
    their joint's parent."""
    try:
        table = MARKER_SETS[name]
    except KeyError:
        raise KeyError(f"unknown marker set {name!r}; choose from {', '.join(MARKER_SETS)}") from None
    joints, offsets = [], []
    for _, landmark in table:
        j = landmark_joint(landmark)
        pos = landmark_positions[landmark] if landmark in LANDMARK_JOINT else rest_joints[j]
        joints.append(j)
        offsets.append(np.asarray(pos, dtype=np.float64) - rest_joints[j])
    keypoints = tuple(k for k, _ in table)
    joints, offsets = np.array(joints), np.array(offsets)
    model = load_detector_model(name) if detector_model else None
    if model:
        offsets = offsets + detector_deltas(name, keypoints)
        for keypoint, frame in model.get("frames", {}).items():
            m, parent = keypoints.index(keypoint), JOINT_INDEX[frame]
            if PARENTS[joints[m]] != parent:
                raise ValueError(f"detector marker model: {keypoint} can only turn with its joint's parent, "
                                 f"not {frame}")
            offsets[m] += rest_joints[joints[m]] - rest_joints[parent]
            joints[m] = parent
    return MarkerSet(name, keypoints, tuple(l for _, l in table), joints, offsets)
