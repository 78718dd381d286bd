"""The paper's two-frame IMU calibration: solve R_I2C and every R_S2B,n from an
A-pose frame and a T-pose frame, where for each sensor n and pose f

    R_I2C @ R_n(f) = R_bn(f) @ R_S2B,n

R_n is the sensor's orientation (sensor -> inertial) and R_bn the orientation
of its bone in the camera frame in the pose the performer actually held
(core.held_pose estimates it from the video; without an estimate, the
canonical pose of core.poses, performer upright and facing the camera).

R_I2C in two parts:
- Tilt, exactly: gravity. The inertial frame's up axis (every supported log
  gives it) maps onto the world's up seen from the camera, which is fixed by
  the camera's pitch and roll (given, estimated by core.limb_planes, or level).
- Heading, one angle in closed form: eliminating R_S2B,n, R_I2C conjugates each
  sensor's A-to-T turn dI = R_n(A) R_n(T)^T into its bone's dC = R_bn(A) R_bn(T)^T,
  so the vector part of dI's quaternion maps onto dC's. After the tilt, only a
  rotation about the up axis is left: the weighted 2D Procrustes angle of those
  vector pairs projected onto the horizontal plane.
Each R_S2B,n is then the chordal mean (SVD projection) of its two per-frame solutions.
core.take_calibration runs it against the canonical poses, and for limbs held
off them takes the bones (and R_I2C) from the whole take (core.limb_planes).

Limits of two static poses: a sensor on the wrong kind of limb (an arm
sensor on a leg) leaves large residuals and is flagged, but exchanging the
left and right arms' sensors is indistinguishable from an inertial frame
turned by 180 degrees about the vertical; it fits with zero residual.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write_text
from .errors import HybridCapError, InputError
from .imu_sites import ImuSites
from .kinematics import forward_kinematics
from .poses import canonical_pose
from .rotations import (
    angle_between,
    axis_angle_to_matrix,
    axis_rotation,
    matrix_to_quat,
    nearest_rotation,
    quat_to_matrix,
    rotation_between_vectors,
)

WARN_RESIDUAL_DEG = 10.0      # a sensor whose two frames disagree by more is on the wrong limb or moved
POSES = ("apose", "tpose")


def camera_from_world_tilt(pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """Rotation from a level camera's axes to the tilted camera's (both OpenCV axes):
    pitch tilts the camera down by that angle, roll turns it about its optical axis
    (positive: the world's up leans towards the image's right)."""
    return axis_rotation(2, np.radians(roll_deg)) @ axis_rotation(0, np.radians(pitch_deg))


def camera_up(pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """The world's up direction in camera axes (image y points down)."""
    return camera_from_world_tilt(pitch_deg, roll_deg) @ np.array([0.0, -1.0, 0.0])


def tilt_from_up(up_c: np.ndarray) -> tuple[float, float]:
    """Inverse of camera_up: (pitch_deg, roll_deg) of a camera that sees the world's up as up_c."""
    x, y, z = np.asarray(up_c, dtype=np.float64) / np.linalg.norm(up_c)
    pitch = np.degrees(np.arcsin(np.clip(-z, -1.0, 1.0)))
    roll = np.degrees(np.arctan2(x, -y))
    return float(pitch), float(roll)


def body_to_camera(yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """Rotation from the body frame (Y up, Z forward) to OpenCV camera axes for a
    performer facing the camera. yaw turns the performer about the vertical
    (positive: towards their left); pitch and roll tilt the camera (camera_up)."""
    facing = np.diag([1.0, -1.0, -1.0])      # forward -> towards the camera, up -> image up
    return camera_from_world_tilt(pitch_deg, roll_deg) @ facing @ axis_rotation(1, np.radians(yaw_deg))


@dataclass
class Calibration:
    R_i2c: np.ndarray                         # (3, 3) inertial -> camera
    R_s2b: dict[str, np.ndarray]              # site -> (3, 3) sensor -> bone
    residual_deg: dict[str, tuple[float, float]] = field(default_factory=dict)   # site -> (A, T)
    warnings: list[str] = field(default_factory=list)
    apose_frame: int | None = None
    tpose_frame: int | None = None
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    offset_s: float = 0.0                     # IMU time minus video time used (and found) for the take
    roll_deg: float = 0.0
    tilt_source: str = "level"                # "given", "scene", "estimated", "floor" or "level"
    tilt_sigma_deg: tuple[float, float] | None = None     # (pitch, roll) 1-sigma when estimated
    held_deviation_deg: dict[str, tuple[float, float]] = field(default_factory=dict)  # site -> (A, T) from canonical
    held_canonically: tuple[str, ...] | None = None  # sites whose two frames agree with the canonical poses

    def bone_orientations(self, sites, quats: np.ndarray) -> np.ndarray:
        """Sensor quaternions (F, N, 4) -> bone orientations in the camera frame (F, N, 3, 3):
        R_b = R_I2C R_n R_S2B^T."""
        R_s2b = np.stack([self.R_s2b[s] for s in sites])
        return self.R_i2c @ quat_to_matrix(quats) @ np.swapaxes(R_s2b, -1, -2)

    def accelerations(self, acc: np.ndarray) -> np.ndarray:
        """Inertial-frame accelerations (..., 3) -> camera frame."""
        return np.asarray(acc) @ self.R_i2c.T

    def report(self) -> list[str]:
        """Lines for a person: the camera tilt used, then per sensor how far the held
        pose was from the canonical one and how well the two frames agree."""
        tilt = f"camera pitch {self.pitch_deg:+.1f} deg, roll {self.roll_deg:+.1f} deg ({self.tilt_source}"
        if self.tilt_sigma_deg is not None:
            tilt += f", +-{self.tilt_sigma_deg[0]:.1f} / {self.tilt_sigma_deg[1]:.1f} deg"
        lines = [tilt + ")"]
        for site, (ra, rt) in self.residual_deg.items():
            line = f"{site}: residual A {ra:.1f} deg, T {rt:.1f} deg"
            if site in self.held_deviation_deg:
                da, dt = self.held_deviation_deg[site]
                line += f"; held {da:.0f} deg from the canonical A-pose, {dt:.0f} deg from the T-pose"
            lines.append(line)
        return lines

    def to_json(self) -> dict:
        return {
            "R_i2c": self.R_i2c.tolist(),
            "R_s2b": {s: R.tolist() for s, R in self.R_s2b.items()},
            "residual_deg": {s: list(r) for s, r in self.residual_deg.items()},
            "warnings": self.warnings, "apose_frame": self.apose_frame, "tpose_frame": self.tpose_frame,
            "yaw_deg": self.yaw_deg, "pitch_deg": self.pitch_deg, "roll_deg": self.roll_deg,
            "tilt_source": self.tilt_source,
            "tilt_sigma_deg": None if self.tilt_sigma_deg is None else list(self.tilt_sigma_deg),
            "held_deviation_deg": {s: list(d) for s, d in self.held_deviation_deg.items()},
            "held_canonically": None if self.held_canonically is None else list(self.held_canonically),
            "offset_s": self.offset_s,
        }

    def save(self, path) -> None:
        atomic_write_text(path, json.dumps(self.to_json(), indent=2))


def load_calibration(path) -> Calibration:
    try:
        d = json.loads(Path(path).read_text())
        sigma = d.get("tilt_sigma_deg")
        return Calibration(np.array(d["R_i2c"], dtype=np.float64),
                           {s: np.array(R, dtype=np.float64) for s, R in d["R_s2b"].items()},
                           {s: tuple(r) for s, r in d.get("residual_deg", {}).items()},
                           list(d.get("warnings", [])), d.get("apose_frame"), d.get("tpose_frame"),
                           float(d.get("yaw_deg", 0.0)), float(d.get("pitch_deg", 0.0)),
                           float(d.get("offset_s", 0.0)), float(d.get("roll_deg", 0.0)),
                           str(d.get("tilt_source", "level")), None if sigma is None else tuple(sigma),
                           {s: tuple(v) for s, v in d.get("held_deviation_deg", {}).items()},
                           None if d.get("held_canonically") is None else tuple(d["held_canonically"]))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"not a HybridCap calibration file ({exc})", path=str(path)) from None


def canonical_bone_orientations(rest_joints: np.ndarray, sites: ImuSites, R_bc: np.ndarray) -> dict[str, np.ndarray]:
    """Camera-frame orientations (N, 3, 3) of the sensors' bones in each canonical pose."""
    out = {}
    for pose in POSES:
        G, _ = forward_kinematics(canonical_pose(pose), rest_joints)
        out[pose] = R_bc @ G[sites.bones]
    return out


def mean_rotation(R: np.ndarray, axis: int = 0) -> np.ndarray:
    """Chordal L2 mean of rotations along `axis` (the SVD projection of their sum)."""
    return nearest_rotation(np.sum(np.asarray(R, dtype=np.float64), axis=axis))


def _quat_vector(R: np.ndarray) -> np.ndarray:
    return matrix_to_quat(R)[..., 1:]          # sin(angle / 2) * axis, w >= 0


def solve_i2c(sensor_apose: np.ndarray, sensor_tpose: np.ndarray, bones_apose: np.ndarray, bones_tpose: np.ndarray,
              up_inertial: np.ndarray, up_camera: np.ndarray, site_names=()) -> np.ndarray:
    """R_I2C with its tilt fixed by gravity (up_inertial -> up_camera exactly) and its
    heading, the one angle left, from the sensors' A-to-T turns (closed form)."""
    up_i = np.asarray(up_inertial, dtype=np.float64) / np.linalg.norm(up_inertial)
    up_c = np.asarray(up_camera, dtype=np.float64) / np.linalg.norm(up_camera)
    tilt = rotation_between_vectors(up_i, up_c)
    a = _quat_vector(sensor_apose @ np.swapaxes(sensor_tpose, -1, -2)) @ tilt.T     # (N, 3) inertial turns, tilted
    b = _quat_vector(bones_apose @ np.swapaxes(bones_tpose, -1, -2))                # (N, 3) the bones' turns
    a_h = a - np.outer(a @ up_c, up_c)
    b_h = b - np.outer(b @ up_c, up_c)
    if np.linalg.norm(b_h, axis=1).max() < 0.05:
        raise HybridCapError("calibration needs at least one sensor on an arm (its bone turns between the "
                             f"A-pose and the T-pose); sites given: {', '.join(site_names)}")
    # Each pair weighs by the product of its lengths: the angle that best turns a_h onto b_h.
    sin = np.sum(np.cross(a_h, b_h) @ up_c)
    cos = np.sum(a_h * b_h)
    heading = np.arctan2(sin, cos)
    return axis_angle_to_matrix(up_c * heading) @ tilt


def calibrate(sensor_apose: np.ndarray, sensor_tpose: np.ndarray, sites: ImuSites, rest_joints: np.ndarray,
              up_inertial: np.ndarray, yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0,
              held: dict[str, np.ndarray] | None = None, tilt_source: str = "given",
              tilt_sigma_deg: tuple[float, float] | None = None, R_i2c: np.ndarray | None = None) -> Calibration:
    """sensor_apose / sensor_tpose: (N, 3, 3) sensor -> inertial orientations at the two frames,
    in the order of `sites`. up_inertial: the inertial frame's up axis (gravity is -up).
    held: {"apose": (N, 3, 3), "tpose": (N, 3, 3)} camera-frame bone orientations of the
    pose actually held (core.held_pose); None: the canonical poses. R_i2c: use this one
    (e.g. from core.limb_planes) instead of solving the heading from the two frames."""
    RA, RT = np.asarray(sensor_apose, dtype=np.float64), np.asarray(sensor_tpose, dtype=np.float64)
    canonical = canonical_bone_orientations(rest_joints, sites, body_to_camera(yaw_deg, pitch_deg, roll_deg))
    bones = canonical if held is None else held
    BA, BT = bones["apose"], bones["tpose"]
    if R_i2c is None:
        R_i2c = solve_i2c(RA, RT, BA, BT, up_inertial, camera_up(pitch_deg, roll_deg), sites.names)
    R_s2b, residual, deviation, warnings = {}, {}, {}, []
    for n, site in enumerate(sites.names):
        per_frame = [np.swapaxes(B, -1, -2) @ R_i2c @ R for B, R in ((BA[n], RA[n]), (BT[n], RT[n]))]
        R_s2b[site] = mean_rotation(np.stack(per_frame))
        res = tuple(float(np.degrees(angle_between(R_i2c @ R, B @ R_s2b[site])))
                    for B, R in ((BA[n], RA[n]), (BT[n], RT[n])))
        residual[site] = res
        deviation[site] = tuple(float(np.degrees(angle_between(bones[p][n], canonical[p][n]))) for p in POSES)
        if max(res) > WARN_RESIDUAL_DEG:
            warnings.append(f"{site}: residual {max(res):.1f} deg (A {res[0]:.1f}, T {res[1]:.1f}); the sensor "
                            "turned differently from its limb between the two frames: check that it is on that "
                            "limb, strapped tight, and that the frames show the A- and T-pose")
    return Calibration(R_i2c, R_s2b, residual, warnings, yaw_deg=yaw_deg, pitch_deg=pitch_deg, roll_deg=roll_deg,
                       tilt_source=tilt_source, tilt_sigma_deg=tilt_sigma_deg, held_deviation_deg=deviation)
