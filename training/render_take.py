"""Render a complete synthetic take with Blender: video, IMU logs, camera, calibration
frames and ground truth, from a motion capture clip played by the template body.

    python -m training.render_take --clip 05_16 --out takes/05_16 [--seconds 8] [--fps 30]
        [--size 640 480] [--imu-offset 0.25] [--seed 0]

The take starts with the calibration routine of the README: the performer faces
the camera in an A-pose, jumps (for the automatic IMU sync), holds the A-pose,
raises the arms to a T-pose, holds it, then blends into the clip. The folder:

    video.mp4            rendered with Workbench (dressed template body)
    imu.csv              generic CSV, 60 Hz, 4 sensors (IMU time = video time + offset)
    movella_dot/*.csv    the same sensors as Movella DOT exports
    take.json            format, sync ("auto"), calibration frames, camera intrinsics
    gt.npz               ground-truth Motion in the camera frame (frame='camera')
    gt.json              true IMU offset, R_I2C, R_S2B
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from core import camera as cam
from core import video
from core.frames import ZUP_TO_YUP
from core.imu_log import ImuRecording, SensorStream, write_generic_csv, write_movella_dot_csv
from core.imu_sites import subset
from core.motion import Motion
from core.poses import canonical_pose
from core.rotations import axis_angle_to_matrix, axis_rotation, matrix_to_quat, quat_slerp, quat_to_matrix
from core.template import load_template

from .imu_synth import ImuNoise, synthesize_imus

MOTION_FPS = 60.0
# Prelude (seconds at 60 fps): stand, jump, hold A, raise arms, hold T, blend into the clip.
PRELUDE = (("stand", 0.4), ("jump", 0.6), ("apose", 0.6), ("raise", 0.6), ("tpose", 0.6), ("blend", 0.6))


def _facing_yaw(R_root: np.ndarray) -> float:
    forward = R_root @ np.array([0.0, 0.0, 1.0])
    return float(np.arctan2(forward[0], forward[2]))


def with_prelude(clip: Motion) -> tuple[Motion, dict]:
    """The calibration routine followed by the clip (turned to face +Z at its start)."""
    rest = clip.rest_joints
    yaw = _facing_yaw(clip.local_rots[0, 0])
    turn = axis_rotation(1, -yaw)
    local = clip.local_rots.copy()
    local[:, 0] = turn @ local[:, 0]
    root = (clip.trans + rest[0]) @ turn.T
    start = root[0] * [1.0, 0.0, 1.0]
    root -= start                                         # the clip starts where the prelude stands
    stand_height = 0.0 - (-0.8) + 0.05                    # template feet at -0.8: stand on y = 0
    frames, tags = [], {}
    apose, tpose = canonical_pose("apose"), canonical_pose("tpose")
    stand_root = np.array([0.0, rest[0, 1] + stand_height, 0.0])
    for name, seconds in PRELUDE:
        n = int(round(seconds * MOTION_FPS))
        u = (np.arange(n) + 0.5) / n
        tags[name] = (len(frames), len(frames) + n)
        for k in range(n):
            if name in ("stand", "apose"):
                frames.append((apose, stand_root))
            elif name == "jump":
                hop = 0.25 * np.sin(np.pi * u[k]) ** 2 - 0.06 * np.sin(2 * np.pi * u[k]) ** 2
                frames.append((apose, stand_root + [0.0, hop, 0.0]))
            elif name == "raise":
                s = u[k] * u[k] * (3 - 2 * u[k])
                frames.append((canonical_pose("apose", 45.0 * (1 - s)), stand_root))
            elif name == "tpose":
                frames.append((tpose, stand_root))
            else:
                s = u[k] * u[k] * (3 - 2 * u[k])
                q = quat_slerp(matrix_to_quat(tpose), matrix_to_quat(local[0]), np.full(24, s))
                frames.append((quat_to_matrix(q), (1 - s) * stand_root + s * root[0]))
    pre_rots = np.stack([f[0] for f in frames])
    pre_root = np.stack([f[1] for f in frames])
    all_rots = np.concatenate([pre_rots, local])
    all_root = np.concatenate([pre_root, root])
    motion = Motion(all_rots, all_root - rest[0], MOTION_FPS, rest, "world", dict(clip.meta))
    return motion, tags


def render_take(clip: Motion, out: Path, seconds: float = 8.0, fps: float = 30.0, size=(640, 480),
                imu_offset: float = 0.25, seed: int = 0, progress=None) -> dict:
    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy
    render = addon_module("render")

    rng = np.random.default_rng(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    template = load_template()
    clip60 = clip.resampled(MOTION_FPS) if clip.fps != MOTION_FPS else clip
    motion, tags = with_prelude(clip60)
    motion = motion.slice(0, int(round((sum(s for _, s in PRELUDE) + seconds) * MOTION_FPS)))
    shown = motion.resampled(fps)
    G, J = shown.forward()
    intr = cam.Intrinsics.from_fov(size[0], size[1], 60.0)
    eye = np.array([0.0, 1.0, 4.5])
    ext = cam.look_at(eye, eye - [0.0, 0.0, 1.0])         # level camera, facing the performer
    bpy.ops.wm.read_homefile(use_empty=True)
    rig, _, _ = render.build_scene(bpy.context, template, intr, ext)
    with tempfile.TemporaryDirectory() as tmp:
        frames = (rgb[:, :, ::-1] for rgb in render.render_sequence(bpy.context.scene, rig, shown.local_rots,
                                                                   shown.trans, tmp, progress))
        video.write_video(out / "video.mp4", frames, fps)

    # IMUs at 60 Hz from the 60 fps motion, in a Z-up inertial frame turned by a random heading.
    sites = template.imu_sites(subset("4"))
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
    (out / "take.json").write_text(json.dumps({
        "video": "video.mp4",
        "imu": {"format": "generic_csv", "files": ["imu.csv"]},
        "imu_set": "4",
        "sync": {"offset_s": "auto"},
        "calibration": {"apose_frame": apose_frame, "tpose_frame": tpose_frame, "yaw_deg": 0, "pitch_deg": 0,
                        "window": 3},
        "camera": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
    }, indent=2))
    # Ground truth in the camera frame.
    cam_rots = shown.local_rots.copy()
    cam_rots[:, 0] = ext.R @ cam_rots[:, 0]
    cam_trans = ext.to_camera(J[:, 0]) - shown.rest_joints[0]
    Motion(cam_rots, cam_trans, fps, shown.rest_joints, "camera",
           {"source": str(clip.meta.get("source", "")), "first_clip_frame": frame_of(sum(s for _, s in PRELUDE))}
           ).save(out / "gt.npz")
    truth = {"imu_offset_s": imu_offset, "R_i2c": (ext.R @ R_wi).tolist(),
             "R_s2b": {n: R.tolist() for n, R in zip(sites.names, R_s2b)},
             "apose_frame": apose_frame, "tpose_frame": tpose_frame, "fps": fps,
             "camera_R": ext.R.tolist(), "camera_t": ext.t.tolist()}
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
    args = ap.parse_args(argv)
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
        render_take(load_clip(clip), args.out, args.seconds, args.fps, tuple(args.size), args.imu_offset,
                    args.seed, progress)
    print(f"wrote take {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
