"""Motion on the 24-joint skeleton, and its file (an AMASS-compatible npz).

File keys: `poses` (F, 24, 3) local axis-angle in SMPL joint order,
`trans` (F, 3) metres, `joints` (F, 24, 3) joint positions, `fps` (and
AMASS's `mocap_framerate`), `joint_names`, and `rest_joints` (24, 3), the
skeleton the poses were solved on. Frames are those of core (Y-up world) or,
for captures, the camera (OpenCV axes); `frame` says which.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .errors import InputError
from .kinematics import forward_kinematics
from .rotations import axis_angle_to_matrix, matrix_to_axis_angle, quat_slerp, matrix_to_quat, quat_to_matrix
from .skeleton import JOINT_NAMES, NUM_JOINTS


@dataclass
class Motion:
    local_rots: np.ndarray          # (F, 24, 3, 3)
    trans: np.ndarray               # (F, 3)
    fps: float
    rest_joints: np.ndarray         # (24, 3)
    frame: str = "world"            # 'world' (core, Y-up) or 'camera' (OpenCV)
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.trans)

    @property
    def poses(self) -> np.ndarray:
        return matrix_to_axis_angle(self.local_rots)

    def forward(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations (F, 24, 3, 3) and joints (F, 24, 3)."""
        return forward_kinematics(self.local_rots, self.rest_joints, self.trans)

    @property
    def joints(self) -> np.ndarray:
        return self.forward()[1]

    def slice(self, start: int, stop: int) -> "Motion":
        return Motion(self.local_rots[start:stop], self.trans[start:stop], self.fps, self.rest_joints,
                      self.frame, dict(self.meta))

    def resampled(self, fps: float) -> "Motion":
        """Same motion at another frame rate: slerp for rotations, linear for translation."""
        n = len(self)
        duration = (n - 1) / self.fps
        m = int(np.floor(duration * fps + 1e-9)) + 1
        t = np.arange(m) * self.fps / fps             # positions in source frames
        i0 = np.clip(np.floor(t).astype(int), 0, n - 1)
        i1 = np.clip(i0 + 1, 0, n - 1)
        u = t - i0
        q = matrix_to_quat(self.local_rots)
        rots = quat_to_matrix(quat_slerp(q[i0], q[i1], np.broadcast_to(u[:, None], (m, NUM_JOINTS))))
        trans = self.trans[i0] + u[:, None] * (self.trans[i1] - self.trans[i0])
        return Motion(rots, trans, fps, self.rest_joints, self.frame, dict(self.meta))

    def save(self, path) -> Path:
        """Write the file atomically (core.atomic) under exactly the name given; returns it."""
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:          # a file object: numpy adds no ".npz" of its own
                np.savez(f, poses=self.poses.astype(np.float32), trans=self.trans.astype(np.float32),
                         joints=self.joints.astype(np.float32), fps=np.float64(self.fps),
                         mocap_framerate=np.float64(self.fps), joint_names=np.array(JOINT_NAMES),
                         rest_joints=self.rest_joints, frame=np.array(self.frame),
                         **{f"meta_{k}": np.asarray(v) for k, v in self.meta.items()})
        return atomic_write(path, write)


def motion_meta(path) -> dict | None:
    """The meta_* entries of a motion file without reading its arrays; None if the file
    is not a readable .npz (used to tell HybridCap's own outputs from the user's files)."""
    try:
        with np.load(path, allow_pickle=False) as d:
            return {k[5:]: str(d[k]) for k in d.files if k.startswith("meta_") and d[k].ndim == 0}
    except Exception:
        return None


def load_motion(path) -> Motion:
    try:
        with np.load(path, allow_pickle=False) as d:
            poses = np.asarray(d["poses"], dtype=np.float64)
            if poses.ndim == 2:                        # AMASS stores (F, 3J)
                poses = poses.reshape(len(poses), -1, 3)
            if poses.shape[1] < NUM_JOINTS:
                raise InputError(f"poses has {poses.shape[1]} joints, expected {NUM_JOINTS}", path=str(path))
            fps = float(d["fps"]) if "fps" in d.files else float(d["mocap_framerate"])
            rest = np.asarray(d["rest_joints"], dtype=np.float64) if "rest_joints" in d.files else None
            frame = str(d["frame"]) if "frame" in d.files else "world"
            meta = {k[5:]: d[k].item() if d[k].ndim == 0 else d[k] for k in d.files if k.startswith("meta_")}
            trans = np.asarray(d["trans"], dtype=np.float64)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"not a motion file ({type(exc).__name__}: {str(exc)[:80]})", path=str(path)) from None
    if rest is None:
        from .template import load_template
        rest = load_template().rest_joints
    return Motion(axis_angle_to_matrix(poses[:, :NUM_JOINTS]), trans, fps, rest, frame, meta)


def in_world(motion: Motion, ext) -> Motion:
    """A camera-frame Motion in the world of extrinsics `ext` (world -> camera)."""
    if motion.frame != "camera":
        raise ValueError("in_world takes a camera-frame motion")
    rots = motion.local_rots.copy()
    rots[:, 0] = ext.R.T @ rots[:, 0]
    trans = ext.to_world(motion.trans + motion.rest_joints[0]) - motion.rest_joints[0]
    return Motion(rots, trans, motion.fps, motion.rest_joints, "world", dict(motion.meta))


def standing_camera(motion: Motion, frame: str = "world"):
    """Extrinsics (world -> camera) that place a camera-frame Motion in a Y-up world.

    frame 'world': where the capture found the floor (meta ground_*: core.grounding; the
    camera tilted by the calibration's pitch and roll, the floor at y = 0); for motions
    without it, a level camera lifted so the take's lowest foot point is at y = 0.
    frame 'camera': the camera at the origin, level, the motion as it saw it (no floor)."""
    from .camera import level_camera
    if frame == "camera":
        return level_camera(0.0)
    if frame != "world":
        raise ValueError("frame must be 'world' or 'camera'")
    if "ground_camera_height_m" in motion.meta:
        from .grounding import world_extrinsics
        m = motion.meta
        return world_extrinsics(float(m["ground_pitch_deg"]), float(m["ground_roll_deg"]),
                                float(m["ground_camera_height_m"]))
    feet = [JOINT_NAMES.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    lowest = float(np.min(level_camera(0.0).to_world(motion.joints[:, feet])[..., 1]))   # camera at y = 0
    return level_camera(-lowest)
