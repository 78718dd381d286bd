"""Render a complete synthetic take with Blender: video, IMU logs, camera, calibration
frames and ground truth, from a motion capture clip played by the template body.

    python -m training.render_take --clip 05_16 --out takes/05_16 [--seconds 8] [--fps 30]
        [--size 640 480] [--imu-offset 0.25] [--seed 0]
        [--camera-height M --pitch D --roll D --distance M --fov D --body-height F
         --clothing PALETTE --backdrop SEED --held-poses --edit NAME --blind-calibration]

Without the condition options the take is the shipped kind (level camera 1 m
high and 4.5 m away, 60 degree field of view, the template body in its
default clothes, a plain grey world, canonical A/T poses). TakeConditions
varies each of these on its own axis; training.varied_set renders a set of them.

The take starts with the calibration routine of the README: the performer faces
the camera in an A-pose, jumps (for the automatic IMU sync), holds the A-pose,
raises the arms to a T-pose, holds it, then blends into the clip. The folder:

    video.mp4            rendered with Workbench (dressed template body)
    imu.csv              generic CSV, 60 Hz, 4 sensors (IMU time = video time + offset)
    movella_dot/*.csv    the same sensors as Movella DOT exports
    take.json            format, sync ("auto"), calibration frames, camera intrinsics
    gt.npz               ground-truth Motion in the camera frame (frame='camera')
    gt.json              true IMU offset, R_I2C, R_S2B, camera (pitch, roll, height, distance,
                         field of view), the A/T-pose frames' true local and camera-frame
                         bone rotations, the performer's height and rest joints, conditions
"""
from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from core import camera as cam
from core import video
from core.errors import InputError
from core.frames import ZUP_TO_YUP
from core.imu_log import ImuRecording, SensorStream, write_generic_csv, write_movella_dot_csv
from core.imu_sites import subset
from core.kinematics import forward_kinematics
from core.motion import Motion
from core.poses import canonical_pose
from core.rotations import axis_angle_to_matrix, axis_rotation, matrix_to_quat, quat_slerp, quat_to_matrix
from core.skeleton import JOINT_INDEX, JOINT_NAMES
from core.template import Template, load_template

from .body_shape import reshaped_body
from .held_poses import held_pose, limb_deviation_deg
from .imu_synth import ImuNoise, synthesize_imus
from .motion_edits import EDITS, apply_edit

MOTION_FPS = 60.0
# Prelude (seconds at 60 fps): stand, jump, hold A, raise arms, hold T, blend into the clip.
PRELUDE = (("stand", 0.4), ("jump", 0.6), ("apose", 0.6), ("raise", 0.6), ("tpose", 0.6), ("blend", 0.6))
FEET = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]


@dataclass(frozen=True)
class TakeConditions:
    """What a rendered take varies. The defaults are the shipped takes' set-up.

    Camera: at (0, camera_height, distance) of the Y-up world looking along -Z at the
    performer (who starts at the origin facing +Z), world -> camera rotation
    R = Rz(roll) Rx(pitch) diag(1, -1, -1) in OpenCV camera axes: pitch_deg > 0 tilts it
    down (core.calibration.body_to_camera's convention), roll_deg turns it about its
    optical axis (> 0: the world's up leans towards the image's +x)."""
    camera_height: float = 1.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    distance: float = 4.5
    hfov_deg: float = 60.0
    body_height: float = 1.0                 # the template's height times this ...
    limb_scales: tuple = ()                  # ... and key bone groups ((name, factor), ...) on top
    clothing: str = "default"                # a palette of hybridcap_addon.render.PALETTES
    backdrop_seed: int | None = None         # a textured floor and wall (None: plain grey world)
    held_poses: bool = False                 # A/T poses as a person holds them (training.held_poses)
    motion_edit: str = ""                    # one of training.motion_edits.EDITS, or ""
    blind_calibration: bool = False          # take.json: sync offset given, no yaw/pitch (estimate them)

    def __post_init__(self):
        if self.motion_edit and self.motion_edit not in EDITS:
            raise InputError(f"unknown motion edit {self.motion_edit!r}; choose from {', '.join(EDITS)}")
        if not (self.distance > 0 and 0 < self.hfov_deg < 180 and self.body_height > 0):
            raise InputError(f"the camera distance ({self.distance}) and body height ({self.body_height}) must "
                             f"be positive and the field of view ({self.hfov_deg}) between 0 and 180 degrees")

    def extrinsics(self) -> cam.Extrinsics:
        R = (axis_rotation(2, np.radians(self.roll_deg)) @ axis_rotation(0, np.radians(self.pitch_deg))
             @ np.diag([1.0, -1.0, -1.0]))
        eye = np.array([0.0, self.camera_height, self.distance])
        return cam.Extrinsics(R, -R @ eye)

    def body(self, template: Template) -> Template:
        """The performer: the template, or the template reshaped (training.body_shape)."""
        if self.body_height == 1.0 and not self.limb_scales:
            return template
        return reshaped_body(template, self.body_height, dict(self.limb_scales))

    def intrinsics(self, size) -> cam.Intrinsics:
        return cam.Intrinsics.from_fov(size[0], size[1], self.hfov_deg)

    def varied_axes(self) -> list[str]:
        """The axes that differ from the shipped set-up."""
        base = TakeConditions()
        axes = {"camera_height": "camera_height", "pitch_deg": "pitch", "roll_deg": "roll",
                "distance": "distance", "hfov_deg": "fov", "body_height": "body", "limb_scales": "body",
                "clothing": "clothing", "backdrop_seed": "backdrop", "held_poses": "held_poses"}
        out = []
        for f, axis in axes.items():
            if getattr(self, f) != getattr(base, f) and axis not in out:
                out.append(axis)
        if self.motion_edit in ("turn_away", "arm_behind_back"):
            out.append(f"occlusion:{self.motion_edit}")
        elif self.motion_edit:
            out.append(f"motion:{self.motion_edit}")
        return out


def _facing_yaw(R_root: np.ndarray) -> float:
    forward = R_root @ np.array([0.0, 0.0, 1.0])
    return float(np.arctan2(forward[0], forward[2]))


def _feet_lift(pose: np.ndarray, rest: np.ndarray) -> float:
    """How far a pose's lowest foot joint sits above the T-pose's (negative: below)."""
    J = forward_kinematics(np.stack([pose, canonical_pose("tpose")]), rest)[1]
    return float(J[0, FEET, 1].min() - J[1, FEET, 1].min())


def with_prelude(clip: Motion, apose: np.ndarray | None = None,
                 tpose: np.ndarray | None = None) -> tuple[Motion, dict]:
    """The calibration routine followed by the clip (turned to face +Z at its start).

    apose/tpose: the held poses (default the canonical ones); the body is raised or
    lowered so its feet stay on the floor in them."""
    rest = clip.rest_joints
    yaw = _facing_yaw(clip.local_rots[0, 0])
    turn = axis_rotation(1, -yaw)
    local = clip.local_rots.copy()
    local[:, 0] = turn @ local[:, 0]
    root = (clip.trans + rest[0]) @ turn.T
    start = root[0] * [1.0, 0.0, 1.0]
    root -= start                                         # the clip starts where the prelude stands
    stand_height = 0.0 - (-0.8) + 0.05                    # template feet at -0.8: stand on y = 0
    # (training.body_shape's bodies keep the template's floor)
    frames, tags = [], {}
    held = apose is not None or tpose is not None
    apose = canonical_pose("apose") if apose is None else apose
    tpose = canonical_pose("tpose") if tpose is None else tpose
    lift_a, lift_t = (-_feet_lift(apose, rest), -_feet_lift(tpose, rest)) if held else (0.0, 0.0)
    stand_root = np.array([0.0, rest[0, 1] + stand_height, 0.0])
    up = np.array([0.0, 1.0, 0.0])
    qa, qt = matrix_to_quat(apose), matrix_to_quat(tpose)
    for name, seconds in PRELUDE:
        n = int(round(seconds * MOTION_FPS))
        u = (np.arange(n) + 0.5) / n
        tags[name] = (len(frames), len(frames) + n)
        for k in range(n):
            if name in ("stand", "apose"):
                frames.append((apose, stand_root + lift_a * up))
            elif name == "jump":
                hop = 0.25 * np.sin(np.pi * u[k]) ** 2 - 0.06 * np.sin(2 * np.pi * u[k]) ** 2
                frames.append((apose, stand_root + (hop + lift_a) * up))
            elif name == "raise":
                s = u[k] * u[k] * (3 - 2 * u[k])
                if held:
                    frames.append((quat_to_matrix(quat_slerp(qa, qt, np.full(24, s))),
                                   stand_root + ((1 - s) * lift_a + s * lift_t) * up))
                else:
                    frames.append((canonical_pose("apose", 45.0 * (1 - s)), stand_root))
            elif name == "tpose":
                frames.append((tpose, stand_root + lift_t * up))
            else:
                s = u[k] * u[k] * (3 - 2 * u[k])
                q = quat_slerp(qt, matrix_to_quat(local[0]), np.full(24, s))
                frames.append((quat_to_matrix(q), (1 - s) * (stand_root + lift_t * up) + s * root[0]))
    pre_rots = np.stack([f[0] for f in frames])
    pre_root = np.stack([f[1] for f in frames])
    all_rots = np.concatenate([pre_rots, local])
    all_root = np.concatenate([pre_root, root])
    motion = Motion(all_rots, all_root - rest[0], MOTION_FPS, rest, "world", dict(clip.meta))
    return motion, tags


def on_body(clip: Motion, rest_joints: np.ndarray) -> Motion:
    """The clip played by a body with other proportions: the root path scaled by the
    leg length ratio, the lowest foot joint of the clip kept at its height."""
    J0 = clip.joints
    ratio = (np.linalg.norm(rest_joints[4] - rest_joints[1]) + np.linalg.norm(rest_joints[7] - rest_joints[4])) / \
            (np.linalg.norm(clip.rest_joints[4] - clip.rest_joints[1]) +
             np.linalg.norm(clip.rest_joints[7] - clip.rest_joints[4]))
    root = (clip.trans + clip.rest_joints[0]) * ratio
    m = Motion(clip.local_rots, root - rest_joints[0], clip.fps, rest_joints, clip.frame, dict(clip.meta))
    m.trans[:, 1] += J0[:, FEET, 1].min() - m.joints[:, FEET, 1].min()
    return m


def in_frame_fraction(joints_cam: np.ndarray, intr: cam.Intrinsics) -> np.ndarray:
    """(F,) fraction of the joints that project inside the image, per frame."""
    px, z = cam.project(joints_cam, intr)
    inside = (z > 0) & (px[..., 0] >= 0) & (px[..., 0] < intr.width) & (px[..., 1] >= 0) & \
             (px[..., 1] < intr.height)
    return inside.mean(-1)


def _held_frames(tag: tuple[int, int], fps: float) -> list[int]:
    """[first, last] video frame inside a prelude phase (60 fps motion frames [start, stop))."""
    return [int(np.ceil(tag[0] / MOTION_FPS * fps - 1e-9)), int(np.floor((tag[1] - 1) / MOTION_FPS * fps + 1e-9))]


def _pose_truth(G_cam: np.ndarray, local: np.ndarray, frame: int, name: str) -> dict:
    return {"frame": frame, "local_rots": local[frame].tolist(), "global_rots_camera": G_cam[frame].tolist(),
            "limb_deviation_deg": limb_deviation_deg(local[frame], canonical_pose(name))}


def take_motion(clip: Motion, c: TakeConditions, seed: int, rest_joints: np.ndarray | None = None,
                seconds: float = 8.0) -> tuple[Motion, dict]:
    """The take's world motion at 60 fps (prelude, then `seconds` of the edited clip) and
    the prelude's phases; rest_joints: another body's skeleton (None: the clip's)."""
    clip60 = clip.resampled(MOTION_FPS) if clip.fps != MOTION_FPS else clip
    if rest_joints is not None:
        clip60 = on_body(clip60, rest_joints)
    if c.motion_edit:
        clip60 = apply_edit(clip60, c.motion_edit)
    apose = tpose = None
    if c.held_poses:
        pose_rng = np.random.default_rng([seed, 1])
        apose, tpose = held_pose("apose", pose_rng), held_pose("tpose", pose_rng)
    motion, tags = with_prelude(clip60, apose, tpose)
    return motion.slice(0, int(round((sum(s for _, s in PRELUDE) + seconds) * MOTION_FPS))), tags


def render_take(clip: Motion, out: Path, seconds: float = 8.0, fps: float = 30.0, size=(640, 480),
                imu_offset: float = 0.25, seed: int = 0, progress=None,
                conditions: TakeConditions | None = None) -> dict:
    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy
    render = addon_module("render")

    c = TakeConditions() if conditions is None else conditions
    if c.clothing not in render.PALETTES:
        raise InputError(f"unknown clothing {c.clothing!r}; choose from {', '.join(render.PALETTES)}")
    rng = np.random.default_rng(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    template = load_template()
    intr, ext = c.intrinsics(size), c.extrinsics()
    bpy.ops.wm.read_homefile(use_empty=True)
    body = c.body(template)
    rig, _, _ = render.build_scene(bpy.context, body, intr, ext, palette=c.clothing, backdrop_seed=c.backdrop_seed)
    motion, tags = take_motion(clip, c, seed, None if body is template else body.rest_joints, seconds=seconds)
    shown = motion.resampled(fps)
    G, J = shown.forward()
    with tempfile.TemporaryDirectory() as tmp:
        frames = (rgb[:, :, ::-1] for rgb in render.render_sequence(bpy.context.scene, rig, shown.local_rots,
                                                                   shown.trans, tmp, progress))
        video.write_video(out / "video.mp4", frames, fps)

    # IMUs at 60 Hz from the 60 fps motion, in a Z-up inertial frame turned by a random heading.
    sites = body.imu_sites(subset("4"))
    G60, J60 = motion.forward()
    ori, acc = synthesize_imus(G60, J60, sites, MOTION_FPS, rng, ImuNoise(mount_deg=1.0, ori_deg=0.5))
    R_wi = axis_rotation(1, rng.uniform(-np.pi, np.pi)) @ ZUP_TO_YUP        # inertial -> world
    R_s2b = axis_angle_to_matrix(rng.normal(size=(len(sites), 3)))
    times = np.arange(len(motion)) / MOTION_FPS + imu_offset
    streams = {}
    for n, name in enumerate(sites.names):
        R_n = R_wi.T @ ori[:, n] @ R_s2b[n]
        streams[name] = SensorStream(name, times, matrix_to_quat(R_n), acc[:, n] @ R_wi)
    write_generic_csv(ImuRecording(streams, "z"), out / "imu.csv")
    (out / "movella_dot").mkdir(exist_ok=True)
    for n, (name, s) in enumerate(streams.items()):
        write_movella_dot_csv(s, out / "movella_dot" / f"{name}.csv", f"D4{n:010X}")

    frame_of = lambda t: int(round(t * fps))  # noqa: E731
    apose_frame = frame_of(np.mean(tags["apose"]) / MOTION_FPS)
    tpose_frame = frame_of(np.mean(tags["tpose"]) / MOTION_FPS)
    calibration = {"apose_frame": apose_frame, "tpose_frame": tpose_frame, "yaw_deg": 0, "pitch_deg": 0,
                   "window": 3}
    if c.blind_calibration:          # the performer faces the camera, but the camera's tilt is for it to find
        del calibration["yaw_deg"], calibration["pitch_deg"]
    (out / "take.json").write_text(json.dumps({
        "video": "video.mp4",
        "imu": {"format": "generic_csv", "files": ["imu.csv"], "acceleration": "second_difference"},
        "imu_set": "4",
        "sync": {"offset_s": imu_offset if c.blind_calibration else "auto"},
        "calibration": calibration,
        "camera": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
    }, indent=2))
    # Ground truth in the camera frame.
    cam_rots = shown.local_rots.copy()
    cam_rots[:, 0] = ext.R @ cam_rots[:, 0]
    cam_trans = ext.to_camera(J[:, 0]) - shown.rest_joints[0]
    gt = Motion(cam_rots, cam_trans, fps, shown.rest_joints, "camera",
                {"source": str(clip.meta.get("source", "")), "first_clip_frame": frame_of(sum(s for _, s in PRELUDE))})
    gt.save(out / "gt.npz")
    G_cam, J_cam = gt.forward()
    seen = in_frame_fraction(J_cam, intr)
    truth = {"imu_offset_s": imu_offset, "R_i2c": (ext.R @ R_wi).tolist(),
             "R_s2b": {n: R.tolist() for n, R in zip(sites.names, R_s2b)},
             "imu_bones": {n: JOINT_NAMES[b] for n, b in zip(sites.names, sites.bones)},
             "apose_frame": apose_frame, "tpose_frame": tpose_frame, "fps": fps,
             "pose_holds": {k: _held_frames(tags[k], fps) for k in ("apose", "tpose")},
             "first_clip_frame": gt.meta["first_clip_frame"], "frames": len(gt),
             "camera_R": ext.R.tolist(), "camera_t": ext.t.tolist(),
             "camera": {"height_m": c.camera_height, "distance_m": c.distance, "pitch_deg": c.pitch_deg,
                        "roll_deg": c.roll_deg, "hfov_deg": c.hfov_deg,
                        "up_in_camera": (ext.R @ [0.0, 1.0, 0.0]).tolist(),
                        "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                        "width": intr.width, "height": intr.height,
                        "convention": "world->camera x_c = R x_w + t, OpenCV axes; R = Rz(roll) Rx(pitch) "
                                      "diag(1,-1,-1); pitch > 0 tilts the camera down"},
             "pose_frames": {"apose": _pose_truth(G_cam, gt.local_rots, apose_frame, "apose"),
                             "tpose": _pose_truth(G_cam, gt.local_rots, tpose_frame, "tpose")},
             "performer": {"height_m": body.height, "rest_joints": body.rest_joints.tolist(),
                           "key_bone_lengths": body.key_bone_lengths.tolist(), "body": body.source},
             "in_frame": {"mean_joint_fraction": float(seen.mean()), "all_joints_frames": float((seen == 1).mean()),
                          "calibration_frames": bool(seen[apose_frame] == 1 and seen[tpose_frame] == 1)},
             "conditions": {"axes": c.varied_axes(), **asdict(c), "limb_scales": dict(c.limb_scales),
                            "seconds": seconds, "size": list(size), "seed": seed}}
    (out / "gt.json").write_text(json.dumps(truth, indent=2))
    return truth


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip", required=True, help="clip name from training.sources (e.g. 05_16)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seconds", type=float, default=8.0, help="seconds of the clip after the prelude")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--size", type=int, nargs=2, default=(640, 480))
    ap.add_argument("--imu-offset", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=0)
    base = TakeConditions()
    ap.add_argument("--camera-height", type=float, default=base.camera_height, help="metres")
    ap.add_argument("--pitch", type=float, default=base.pitch_deg, help="degrees, > 0 tilts the camera down")
    ap.add_argument("--roll", type=float, default=base.roll_deg, help="degrees about the optical axis")
    ap.add_argument("--distance", type=float, default=base.distance, help="metres from the performer's start")
    ap.add_argument("--fov", type=float, default=base.hfov_deg, help="horizontal field of view, degrees")
    ap.add_argument("--body-height", type=float, default=base.body_height, help="the template's height times F")
    ap.add_argument("--clothing", default=base.clothing, help="palette of hybridcap_addon.render.PALETTES")
    ap.add_argument("--backdrop", type=int, default=None, metavar="SEED", help="textured floor and wall")
    ap.add_argument("--held-poses", action="store_true", help="A/T poses as a person holds them")
    ap.add_argument("--edit", default="", help="motion edit: squat, kneel, turn_away, arm_behind_back")
    ap.add_argument("--blind-calibration", action="store_true",
                    help="take.json gives the sync offset but not the camera's yaw/pitch")
    args = ap.parse_args(argv)
    try:
        conditions = TakeConditions(args.camera_height, args.pitch, args.roll, args.distance, args.fov,
                                    args.body_height, (), args.clothing, args.backdrop, args.held_poses,
                                    args.edit, args.blind_calibration)
    except InputError as e:
        print(f"render_take: {e}")
        return 2
    from tqdm import tqdm

    from .sources import catalogue, load_clip
    clip = next((c for c in catalogue() if c.name == args.clip), None)
    if clip is None:
        print(f"no clip {args.clip!r}")
        return 1
    with tqdm(desc="render", unit="frame") as bar:
        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)
        try:
            render_take(load_clip(clip), args.out, args.seconds, args.fps, tuple(args.size), args.imu_offset,
                        args.seed, progress, conditions)
        except InputError as e:
            print(f"render_take: {e}")
            return 2
    print(f"wrote take {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
