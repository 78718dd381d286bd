"""The pose a performer actually held for calibration, seen by the camera.

People never hold the canonical A- and T-pose exactly: elbows bend, forearms
point forward, the arms hang anywhere from 30 to 60 degrees, the legs stand
apart. Calibrating against the canonical pose puts those deviations into
R_S2B (and, through the heading, into R_I2C). Here each limb joint is lifted
from its 2D keypoint, one segment at a time:

- the torso is the canonical one, upright and facing the camera (yaw, camera
  tilt), placed by the closed-form root solve (core.root_solve) on the torso's
  keypoints;
- elbow, wrist, knee and ankle lie on their keypoint's viewing ray at the
  bone's length from the joint above (a quadratic in depth); where the
  marker sits off its joint (the detector marker model, core.markers), the
  marker lies on the ray, its offset turned with the limb as lifted (three
  passes). Its two roots
  mirror about the ray's closest point. Elbow, wrist and knee flex in front of
  the joint above, the ankle behind it (elbows and hips flex forwards, knees
  backwards): a root leaning the other way is rejected; when both lean the
  anatomical way the one leaning less is taken (perspective puts the mirror of
  a bone held in the image plane a few degrees out of it, usually on that
  side). A ray that passes further than the bone's length gives its closest point;
- each sensor's bone is the canonical bone turned by the smallest rotation onto
  the lifted direction: a hinge (elbow, knee) or a raised or lowered limb is
  such a swing, so its twist stays the canonical one.

What 2D cannot tell: a bone leaning towards the camera by less than about
twice its ray's obliquity (a few degrees at the image centre, 10-20 at its
edges) may be taken as its mirror, and a twist about the limb (a palm turned
up) is not seen. The body's proportions (a scan or the template) set the bone
lengths; its overall size cancels (the root's depth scales with it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import forward_kinematics
from .poses import canonical_pose
from .root_solve import solve_root
from .rotations import rotation_between_vectors
from .skeleton import BONE_CHILD, JOINT_INDEX, JOINT_NAMES, PARENTS

LIFTED = ("left_elbow", "right_elbow", "left_wrist", "right_wrist",
          "left_knee", "right_knee", "left_ankle", "right_ankle")          # parents before children
FLEX_FORWARD = ("left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_knee", "right_knee")
TORSO_LANDMARKS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "nose", "left_ear", "right_ear",
                   "left_eye", "right_eye", "neck_base", "mid_hip")
MIN_CONFIDENCE = 0.5
IN_PLANE = np.sin(np.radians(2.0))     # a root leaning less than this either way is in the image plane


@dataclass
class HeldPose:
    bones: np.ndarray          # (N, 3, 3) camera-frame orientations of the sites' bones
    canonical: np.ndarray      # (N, 3, 3) the same bones in the canonical pose
    lifted: np.ndarray         # (N,) bool: the bone's direction came from the keypoints
    joints: np.ndarray         # (24, 3) camera-frame joints (lifted where seen, canonical elsewhere)


def _ray_point(ray: np.ndarray, origin: np.ndarray, length: float, side: np.ndarray) -> np.ndarray:
    """The point z * ray at `length` from origin; between the two roots by how far each
    leans to `side` (unit vector): the one leaning less when both lean that way (or lie in
    the image plane), else the one that does."""
    a = ray @ ray
    b = -2.0 * ray @ origin
    c = origin @ origin - length ** 2
    disc = b * b - 4 * a * c
    if disc <= 0:
        return (-b / (2 * a)) * ray
    roots = (np.array([-1.0, 1.0]) * np.sqrt(disc) - b) / (2 * a)
    points = roots[:, None] * ray
    lean = (points - origin) @ side / length
    return points[np.argmin(lean) if lean.min() > -IN_PLANE else np.argmax(lean)]


def estimate_held_pose(pose: str, canonical_kp: np.ndarray, confidence: np.ndarray, marker_set, rest_joints: np.ndarray,
                       site_bones: np.ndarray, R_bc: np.ndarray) -> HeldPose:
    """pose: 'apose' or 'tpose'; canonical_kp (M, 2) keypoints on the Z=1 plane (averaged over
    the held frames) with confidence (M,); marker_set: the body's markers in the keypoints'
    layout; site_bones (N,) the sensors' joints; R_bc: body -> camera (calibration.body_to_camera)."""
    G, J = forward_kinematics(canonical_pose(pose), rest_joints)
    G_cam, J_cam = R_bc @ G, J @ R_bc.T
    markers = marker_set.positions(G_cam, J_cam) - J_cam[0]
    torso = np.array([lm in TORSO_LANDMARKS for lm in marker_set.landmarks])
    conf = np.where(torso, confidence, 0.0)
    root = solve_root(markers[None], canonical_kp[None], conf[None], fallback=np.array([[0.0, 0.0, 4.0]]))[0]
    keypoint_of = {lm: i for i, lm in enumerate(marker_set.landmarks)}
    forward = R_bc @ np.array([0.0, 0.0, 1.0])
    # A keypoint sits off its joint by the marker's offset (the detector marker model, core.markers):
    # that point, not the joint, lies on the ray. The offset turns with the lifted bones, so the
    # lifting is repeated with the limbs' orientations of the pass before.
    delta = {name: marker_set.offsets[k] - (rest_joints[JOINT_INDEX[name]] - rest_joints[marker_set.joints[k]])
             for name, k in keypoint_of.items() if name in LIFTED}
    rots = G_cam.copy()
    for _ in range(3 if any(np.any(d) for d in delta.values()) else 1):
        joints = J_cam - J_cam[0] + root
        seen = np.zeros(len(JOINT_NAMES), dtype=bool)
        for name in LIFTED:
            j, p = JOINT_INDEX[name], PARENTS[JOINT_INDEX[name]]
            k = keypoint_of.get(name)
            if k is None or confidence[k] < MIN_CONFIDENCE:
                joints[j] = joints[p] + (J_cam[j] - J_cam[p])     # unseen: the canonical bone from its lifted parent
                continue
            length = float(np.linalg.norm(J_cam[j] - J_cam[p]))
            side = forward if name in FLEX_FORWARD else -forward
            o = rots[marker_set.joints[k]] @ delta[name]
            joints[j] = _ray_point(np.append(canonical_kp[k], 1.0), joints[p] + o, length, side) - o
            seen[j] = True
        for name in ("left_elbow", "right_elbow", "left_knee", "right_knee"):
            j = JOINT_INDEX[name]
            c = JOINT_INDEX[BONE_CHILD[name]]
            turn = rotation_between_vectors(J_cam[c] - J_cam[j], joints[c] - joints[j])
            rots[j], rots[c] = turn @ G_cam[j], turn @ G_cam[c]      # the hand and foot go with their limb
    bones, lifted = [], []
    for b in site_bones:
        child = BONE_CHILD.get(JOINT_NAMES[b])
        c = JOINT_INDEX[child] if child is not None else None
        if c is None or not (seen[c] or seen[b]):
            bones.append(G_cam[b])
            lifted.append(False)
        else:
            turn = rotation_between_vectors(J_cam[c] - J_cam[b], joints[c] - joints[b])
            bones.append(turn @ G_cam[b])
            lifted.append(True)
    return HeldPose(np.stack(bones), G_cam[site_bones], np.array(lifted), joints)
