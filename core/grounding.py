"""The floor under a capture, the feet's contacts with it, and the world frame they give.

The camera sees the world's up as core.calibration.camera_up(pitch, roll): the IMUs'
gravity through the calibration (the pitch and roll given, estimated, or level). Along
that axis each foot's sole sits at the lowest of its ankle and toe points less their
heights above the floor in the template's rest pose. A dancer has a foot on the floor in
most frames, so the floor is a low percentile of the lower sole over the take, not its
single lowest point (one noisy frame would float every other). A foot is in contact where
its sole is near the floor, it hardly moves across it and, where a lower-leg IMU is worn,
the ankle is nearly still. The ankle's acceleration comes from the IMU alone
(ankle_acceleration: the sensor's acceleration plus the turn of its bone about it), so a
shin that pivots about a planted ankle, which accelerates the sensor, does not veto the
contact. On the demo and three rendered takes it found 65-75 % of the truth's contacts at
96-100 % precision, where the sensor's own acceleration (under 2.5 m/s^2) found 53-65 % at
92-98 %. Taken as an alternative to the foot's speed instead, recall rose to 69 % but the
false contacts pinned moving feet and cost 5 mm of MPJPE.

The world frame: Y up (= -gravity), the floor at y = 0, the camera above the origin at
the floor's distance, tilted by the calibration's pitch and roll (core.motion's world,
as the Blender shot uses it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .acceleration import padded_second_difference, span_frames
from .calibration import camera_from_world_tilt, camera_up
from .camera import Extrinsics
from .skeleton import JOINT_INDEX

# Each foot's points: the ankle and the ball of the foot (the template's "foot" joint).
FOOT_JOINTS = ((JOINT_INDEX["left_ankle"], JOINT_INDEX["left_foot"]),
               (JOINT_INDEX["right_ankle"], JOINT_INDEX["right_foot"]))
FLOOR_PERCENTILE = 20.0        # of the lower sole's height over the take
CONTACT_HEIGHT = 0.08          # m: a sole this near the floor may be standing on it
CONTACT_SPEED = 0.5            # m/s across the floor: faster is a foot sliding or stepping
ANKLE_STILL_ACC = 3.5          # m/s^2: an ankle this still (from its lower-leg IMU) is on a planted foot
MIN_CONTACT_FRAMES = 3


@dataclass(frozen=True)
class Ground:
    """The floor and contacts of one take, in the camera frame."""
    up: np.ndarray                 # (3,) world up in camera axes
    camera_height: float           # m: the camera's height above the floor
    contacts: np.ndarray           # (F, 2) bool: left and right foot on the floor
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    def extrinsics(self) -> Extrinsics:
        return world_extrinsics(self.pitch_deg, self.roll_deg, self.camera_height)

    def meta(self) -> dict:
        """What a Motion file keeps of it (core.motion.standing_camera reads it back)."""
        return {"ground_pitch_deg": float(self.pitch_deg), "ground_roll_deg": float(self.roll_deg),
                "ground_camera_height_m": float(self.camera_height)}

    def describe(self) -> str:
        share = 100.0 * self.contacts.any(1).mean() if len(self.contacts) else 0.0
        return (f"floor {self.camera_height:.2f} m below the camera (pitch {self.pitch_deg:+.1f}, roll "
                f"{self.roll_deg:+.1f} deg); a foot on it in {share:.0f} % of frames")


def world_extrinsics(pitch_deg: float, roll_deg: float, camera_height: float) -> Extrinsics:
    """World (Y up, floor y = 0, camera above the origin) -> camera, for a camera tilted by
    pitch and roll (core.calibration.camera_from_world_tilt) at that height."""
    R = camera_from_world_tilt(pitch_deg, roll_deg) @ np.diag([1.0, -1.0, -1.0])
    return Extrinsics(R, -R @ np.array([0.0, camera_height, 0.0]))


def sole_clearance(rest_joints: np.ndarray, vertices: np.ndarray | None = None) -> np.ndarray:
    """(2, 2) height above the floor of each foot's points (ankle, ball) in the rest pose:
    above the mesh's lowest vertex, or for a skeleton alone the ball's height as 2 cm."""
    idx = np.array(FOOT_JOINTS)
    y = rest_joints[idx, 1]
    floor = vertices[:, 1].min() if vertices is not None else y.min() - 0.02
    return y - floor


def sole_heights(joints: np.ndarray, up: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """(F, 2) each sole's height along `up` from the camera centre (negative below it)."""
    h = joints[:, np.array(FOOT_JOINTS)] @ up - clearance[None]
    return h.min(-1)


def foot_speed(joints: np.ndarray, up: np.ndarray, fps: float) -> np.ndarray:
    """(F, 2) each foot's speed across the floor (its ball and ankle's mean), m/s."""
    p = joints[:, np.array(FOOT_JOINTS)].mean(2)                      # (F, 2, 3)
    flat = p - (p @ up)[..., None] * up
    if len(p) < 2:
        return np.zeros(p.shape[:2])
    v = np.gradient(flat, 1.0 / fps, axis=0)
    return np.linalg.norm(v, axis=-1)


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a (F,) bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def ankle_acceleration(site_acc: np.ndarray, bone_ori: np.ndarray, site_to_ankle: np.ndarray,
                       fps: float) -> np.ndarray:
    """(F, 3) a lower-leg IMU's acceleration and (F, 3, 3) its bone's orientation (one frame,
    gravity removed), site_to_ankle (3,) the ankle from the sensor in the bone's rest frame ->
    (F, 3) the ankle's acceleration: the sensor's plus the second difference of
    R site_to_ankle, over the same +-1/15 s as the accelerations the refiner compares."""
    return site_acc + padded_second_difference(bone_ori @ site_to_ankle, fps, span_frames(fps))


def detect_contacts(heights_above_floor: np.ndarray, speed: np.ndarray,
                    ankle_acc: np.ndarray | None = None) -> np.ndarray:
    """(F, 2) heights above the floor, speeds and (optional) the ankles' acceleration
    magnitudes from their lower-leg IMUs (NaN where unobserved) -> (F, 2) contacts, runs
    shorter than MIN_CONTACT_FRAMES dropped."""
    still = speed < CONTACT_SPEED
    if ankle_acc is not None:              # an unobserved ankle does not veto
        still &= np.nan_to_num(ankle_acc, nan=0.0) < ANKLE_STILL_ACC
    c = (heights_above_floor < CONTACT_HEIGHT) & still
    for k in range(c.shape[1]):
        for a, b in runs(c[:, k]):
            if b - a < MIN_CONTACT_FRAMES:
                c[a:b, k] = False
    return c


def find_ground(joints: np.ndarray, fps: float, rest_joints: np.ndarray, vertices=None,
                pitch_deg: float = 0.0, roll_deg: float = 0.0, ankle_acc: np.ndarray | None = None) -> Ground:
    """Camera-frame joints (F, 24, 3) -> the floor below them and the feet's contacts.
    ankle_acc (F, 2): the left and right ankles' acceleration magnitudes from lower-leg IMUs,
    if worn (NaN where unobserved)."""
    up = camera_up(pitch_deg, roll_deg)
    clearance = sole_clearance(rest_joints, vertices)
    h = sole_heights(joints, up, clearance)
    speed = foot_speed(joints, up, fps)
    floor = float(np.percentile(h.min(1), FLOOR_PERCENTILE)) if len(h) else -1.5
    contacts = detect_contacts(h - floor, speed, ankle_acc)
    if contacts.any():                       # the floor where the feet stand, not where they pass
        floor = float(np.median(h[contacts]))
        contacts = detect_contacts(h - floor, speed, ankle_acc)
    return Ground(up, -floor, contacts, pitch_deg, roll_deg)


def contact_targets(joints: np.ndarray, ground: Ground, clearance: np.ndarray) -> np.ndarray:
    """(F, 2, 2, 3) where each foot's ankle and ball should be while it is in contact (NaN
    elsewhere): over each run of contact frames, its mean place across the floor, at its
    rest height above the floor, so a planted foot neither slides nor sinks."""
    up = ground.up
    floor = -ground.camera_height
    F = len(joints)
    out = np.full((F, 2, 2, 3), np.nan)
    idx = np.array(FOOT_JOINTS)
    for k in range(2):
        for a, b in runs(ground.contacts[:, k]):
            p = joints[a:b, idx[k]].mean(0)                                 # (2, 3) mean ankle, ball
            flat = p - (p @ up)[:, None] * up
            out[a:b, k] = flat + (floor + clearance[k])[:, None] * up
    return out


# The soles the floor's plane is fitted to (soles_on_floor): looser than a contact, since a foot
# that slides or pivots on the floor is still on it, but only where the camera sees the foot (a
# foot out of the picture is the network's guess).
FLOOR_FIT_SPEED = 1.0          # m/s across the floor
SEEN_CONFIDENCE = 0.5


def soles_on_floor(joints: np.ndarray, fps: float, up: np.ndarray, clearance: np.ndarray,
                   seen: np.ndarray) -> np.ndarray:
    """(F, 2) where each foot is on the floor for fitting its plane: seen (F, 2), its sole within
    CONTACT_HEIGHT of the floor (FLOOR_PERCENTILE of the lower sole along `up`) and slower than
    FLOOR_FIT_SPEED, in runs of at least MIN_CONTACT_FRAMES."""
    h = sole_heights(joints, up, clearance)
    floor = np.percentile(h.min(1), FLOOR_PERCENTILE)
    on = seen & (h - floor < CONTACT_HEIGHT) & (foot_speed(joints, up, fps) < FLOOR_FIT_SPEED)
    for k in range(2):
        for a, b in runs(on[:, k]):
            if b - a < MIN_CONTACT_FRAMES:
                on[a:b, k] = False
    return on


def feet_seen(confidence: np.ndarray, marker_joints: np.ndarray) -> np.ndarray:
    """(F, M) keypoint confidences and (M,) the joint each keypoint moves with -> (F, 2) whether
    every keypoint on each foot (its ankle and ball) is seen with SEEN_CONFIDENCE."""
    out = np.zeros((len(confidence), 2), bool)
    for k, joints in enumerate(FOOT_JOINTS):
        on_foot = np.isin(marker_joints, joints)
        out[:, k] = on_foot.any() and (confidence[:, on_foot] >= SEEN_CONFIDENCE).all(1)
    return out


# The floor's pitch (floor_pitch): a block bootstrap over the contact runs (a run's frames
# share their depth error, so frames are not independent draws), with a fixed seed so a take
# always gives the same answer.
FLOOR_BOOTSTRAP_DRAWS = 40
FLOOR_RESIDUAL_SCALE = 0.03    # m: soft-L1 scale of a contact point's height off the floor


@dataclass(frozen=True)
class FloorPitch:
    """The camera's pitch as the floor under the feet's contacts shows it."""
    pitch_deg: float
    sigma_deg: float               # the bootstrap's spread over contact runs
    camera_height: float           # m
    runs: int                      # contact runs it rests on
    depth_spread: float            # m: the contact points' 10th-90th percentile depth range


def floor_pitch(joints: np.ndarray, contacts: np.ndarray, clearance: np.ndarray, pitch_deg: float,
                roll_deg: float) -> FloorPitch | None:
    """Camera-frame joints (F, 24, 3) and their contacts (F, 2) -> the pitch of the plane the
    planted soles lie on (roll held at roll_deg, the search from pitch_deg), or None without
    two contact runs. The tilt of that plane does not depend on the pitch the pose was solved
    with: the soles' places come from their rays and the root's depth, and a scale error in the
    depth scales the plane without turning it. What turns it is depth error that grows or shrinks
    with distance, which the bootstrap's spread only partly shows."""
    idx = np.array(FOOT_JOINTS)
    blocks = [(joints[a:b, idx[k]].reshape(-1, 3), np.tile(clearance[k], b - a))
              for k in range(2) for a, b in runs(contacts[:, k])]
    if len(blocks) < 2:
        return None

    def fit(picked):
        P = np.concatenate([blocks[i][0] for i in picked])
        c = np.concatenate([blocks[i][1] for i in picked])
        return least_squares(lambda x: P @ camera_up(x[0], roll_deg) + x[1] - c, [pitch_deg, P[:, 1].mean() + c.mean()],
                             loss="soft_l1", f_scale=FLOOR_RESIDUAL_SCALE).x

    every = np.arange(len(blocks))
    pitch, height = fit(every)
    rng = np.random.default_rng(0)
    draws = [fit(rng.integers(0, len(blocks), len(blocks)))[0] for _ in range(FLOOR_BOOTSTRAP_DRAWS)]
    depth = np.concatenate([b[0][:, 2] for b in blocks])
    return FloorPitch(float(pitch), float(np.std(draws)), float(height), len(blocks),
                      float(np.percentile(depth, 90) - np.percentile(depth, 10)))
