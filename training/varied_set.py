# SPDX-License-Identifier: GPL-3.0-or-later
"""The varied rendered evaluation set: test-split clips under many conditions.

    python -m training.varied_set --out takes/varied [--only NAME ...] [--check] [--list]

Each take (training.render_take with a TakeConditions) varies one axis of the
shipped set-up or several at once: camera height, pitch, roll, distance and
field of view; the performer's proportions (the template mesh reshaped around
a scaled skeleton, training.body_shape); clothing colours; a textured floor and wall;
A/T poses held as a person holds them; occlusion (an arm behind the back, a
turn away from the camera); squats and kneeling (floor work), which the dance
clips lack, as motion edits. Every take gives the calibration what a user's
take.json would (intrinsics, imu_set 4, the pose frames, sync offset 0) and
keeps the truth in gt.json. index.json lists the takes and their conditions.

Resumable: a take whose gt.json exists is skipped; a take is rendered into
NAME.partial/ and renamed when complete. takes/ is kept out of git.
--check projects every take's ground-truth joints without rendering and says
how much of the body each camera sees.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .render_take import TakeConditions, in_frame_fraction, take_motion

SECONDS = 6.0          # of clip after the prelude
FPS = 30.0
SIZE = (640, 480)
LONG_LEGS = (("upper_leg", 1.06), ("lower_leg", 1.06))
LONG_ARMS_SHORT_LEGS = (("upper_arm", 1.08), ("lower_arm", 1.08), ("upper_leg", 0.95), ("lower_leg", 0.96))


@dataclass(frozen=True)
class VariedTake:
    name: str
    clip: str            # a test-split clip of training.sources
    conditions: TakeConditions
    seed: int


def _c(**kw) -> TakeConditions:
    return TakeConditions(blind_calibration=True, **kw)


TAKES = (
    VariedTake("reference_55_25", "55_25", _c(), 101),
    VariedTake("camera_low_60_14", "60_14", _c(camera_height=0.8), 102),
    VariedTake("camera_high_pitch_down_61_14", "61_14", _c(camera_height=2.0, pitch_deg=12.0, distance=5.5), 103),
    VariedTake("pitch_down_05_17", "05_17", _c(pitch_deg=8.0), 104),
    VariedTake("pitch_up_55_25", "55_25", _c(camera_height=0.8, pitch_deg=-10.0, distance=5.5), 105),
    VariedTake("roll_60_14", "60_14", _c(roll_deg=5.0), 106),
    VariedTake("near_wide_61_14", "61_14", _c(distance=2.5, hfov_deg=75.0), 107),
    VariedTake("far_narrow_05_16", "05_16", _c(distance=7.0, hfov_deg=40.0), 108),
    VariedTake("body_tall_60_14", "60_14", _c(body_height=1.06, limb_scales=LONG_LEGS), 109),
    VariedTake("body_short_61_14", "61_14", _c(body_height=0.92, limb_scales=LONG_ARMS_SHORT_LEGS), 110),
    VariedTake("dress_backdrop_61_14", "61_14", _c(clothing="red_khaki", backdrop_seed=1), 111),
    VariedTake("held_poses_60_14", "60_14", _c(held_poses=True), 112),
    VariedTake("arm_behind_back_55_25", "55_25", _c(motion_edit="arm_behind_back"), 113),
    VariedTake("turn_away_05_17", "05_17", _c(motion_edit="turn_away"), 114),
    VariedTake("squat_60_14", "60_14", _c(motion_edit="squat"), 115),
    VariedTake("kneel_61_14", "61_14", _c(motion_edit="kneel"), 116),
    VariedTake("combo_a_05_17", "05_17", _c(camera_height=1.6, pitch_deg=6.0, roll_deg=3.0, distance=5.5,
                                            hfov_deg=50.0, body_height=1.05, clothing="white_denim",
                                            backdrop_seed=2, held_poses=True), 117),
    VariedTake("combo_b_60_14", "60_14", _c(camera_height=0.9, pitch_deg=-4.0, roll_deg=-2.0, distance=3.5,
                                            hfov_deg=70.0, body_height=0.93, limb_scales=LONG_ARMS_SHORT_LEGS,
                                            clothing="green_black", backdrop_seed=3, held_poses=True,
                                            motion_edit="arm_behind_back"), 118),
    VariedTake("combo_c_61_14", "61_14", _c(camera_height=1.8, pitch_deg=15.0, roll_deg=4.0, distance=6.5,
                                            hfov_deg=45.0, body_height=0.98, limb_scales=LONG_LEGS,
                                            clothing="yellow_grey", backdrop_seed=4, held_poses=True,
                                            motion_edit="turn_away"), 119),
)


def _load(name: str):
    from .sources import catalogue, load_clip
    clip = next((c for c in catalogue() if c.name == name), None)
    if clip is None:
        raise SystemExit(f"no clip {name!r} in training.sources (is ../shared/mocap there?)")
    if clip.split != "test":
        raise SystemExit(f"clip {name} is in the {clip.split} split; the varied set uses test clips only")
    return load_clip(clip)


def check(take: VariedTake) -> dict:
    """Where the ground-truth joints fall in the image, without rendering."""
    from core.template import load_template
    c = take.conditions
    template = load_template()
    body = c.body(template)
    motion, _ = take_motion(_load(take.clip), c, take.seed, None if body is template else body.rest_joints,
                            seconds=SECONDS)
    shown = motion.resampled(FPS)
    seen = in_frame_fraction(c.extrinsics().to_camera(shown.joints), c.intrinsics(SIZE))
    return {"frames": len(shown), "mean_joint_fraction": float(seen.mean()),
            "all_joints_frames": float((seen == 1).mean())}


def render(take: VariedTake, out: Path) -> dict:
    from .render_take import render_take
    partial = out / f"{take.name}.partial"
    if partial.exists():
        shutil.rmtree(partial)
    truth = render_take(_load(take.clip), partial, SECONDS, FPS, SIZE, imu_offset=0.0, seed=take.seed,
                        conditions=take.conditions)
    os.replace(partial, out / take.name)
    return truth


LIMB_KEYPOINTS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                  "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")


def detection_report(take_dir: Path) -> dict:
    """MediaPipe on the take (the cache next to the video, made if missing) against the
    ground truth: frames found, median pixel distance of the 12 limb keypoints from the
    projected joints, and how often the left and right sides come out swapped."""
    from core.camera import Intrinsics, project
    from core.detector import detect_cached
    from core.markers import BLAZEPOSE_33
    from core.motion import load_motion
    from core.skeleton import JOINT_INDEX
    kp, _ = detect_cached(take_dir / "video.mp4")
    truth = json.loads((take_dir / "gt.json").read_text())
    c = truth["camera"]
    intr = Intrinsics(c["fx"], c["fy"], c["cx"], c["cy"], c["width"], c["height"])
    true_px, _ = project(load_motion(take_dir / "gt.npz").joints[:, [JOINT_INDEX[k] for k in LIMB_KEYPOINTS]], intr)
    names = [k for k, _ in BLAZEPOSE_33]
    found = kp.pixels[:, [names.index(k) for k in LIMB_KEYPOINTS]]
    mirrored = found[:, np.arange(len(LIMB_KEYPOINTS)) ^ 1]            # left <-> right pairs
    det = kp.detected[:len(true_px)]
    n = min(len(found), len(true_px))
    err = np.linalg.norm(found[:n] - true_px[:n], axis=-1)[det[:n]]
    err_mirrored = np.linalg.norm(mirrored[:n] - true_px[:n], axis=-1)[det[:n]]
    swapped = np.nanmean(err_mirrored, 1) < 0.7 * np.nanmean(err, 1)
    return {"frames": int(n), "detected_fraction": float(det[:n].mean()),
            "median_limb_px": float(np.nanmedian(err)) if len(err) else None,
            "swapped_fraction": float(swapped.mean()) if len(err) else None}


def detect(take: VariedTake, out: Path) -> dict:
    report_path = out / take.name / "detection.json"
    if report_path.exists() and (out / take.name / "video.keypoints.npz").exists():
        return json.loads(report_path.read_text())
    report = detection_report(out / take.name)
    tmp = report_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2))
    os.replace(tmp, report_path)
    return report


def write_index(out: Path) -> None:
    rows = []
    for take in TAKES:
        gt = out / take.name / "gt.json"
        if gt.exists():
            truth = json.loads(gt.read_text())
            rows.append({"name": take.name, "clip": take.clip, "conditions": truth["conditions"],
                         "frames": truth["frames"], "apose_frame": truth["apose_frame"],
                         "tpose_frame": truth["tpose_frame"], "first_clip_frame": truth["first_clip_frame"],
                         "in_frame": truth["in_frame"]})
            det = out / take.name / "detection.json"
            if det.exists():
                rows[-1]["detection"] = json.loads(det.read_text())
    tmp = out / "index.json.tmp"
    tmp.write_text(json.dumps({"fps": FPS, "size": list(SIZE), "seconds_after_prelude": SECONDS,
                               "takes": rows}, indent=2))
    os.replace(tmp, out / "index.json")


CARD_BEGIN, CARD_END = "<!-- varied-set: written by python -m training.varied_set --card -->", "<!-- /varied-set -->"


def _describe(c: TakeConditions) -> str:
    base, parts = TakeConditions(), []
    if (c.camera_height, c.pitch_deg, c.roll_deg, c.distance, c.hfov_deg) != \
            (base.camera_height, base.pitch_deg, base.roll_deg, base.distance, base.hfov_deg):
        parts.append(f"camera {c.camera_height:g} m high, pitch {c.pitch_deg:+g}, roll {c.roll_deg:+g}, "
                     f"{c.distance:g} m, fov {c.hfov_deg:g}")
    if c.body_height != 1.0 or c.limb_scales:
        parts.append(f"body x{c.body_height:g}" + "".join(f", {k} x{v:g}" for k, v in c.limb_scales))
    if c.clothing != "default":
        parts.append(f"clothes {c.clothing}")
    if c.backdrop_seed is not None:
        parts.append(f"textured floor/wall (seed {c.backdrop_seed})")
    if c.held_poses:
        parts.append("A/T poses held imperfectly")
    if c.motion_edit:
        parts.append(c.motion_edit.replace("_", " "))
    return "; ".join(parts) or "the shipped set-up"


def _prelude_frames() -> dict:
    """Video frames of the prelude at FPS: the held ranges, the named frames, the clip's start."""
    from .render_take import MOTION_FPS, PRELUDE, _held_frames
    tags, start = {}, 0
    for name, seconds in PRELUDE:
        n = int(round(seconds * MOTION_FPS))
        tags[name] = (start, start + n)
        start += n
    frame = {k: int(round(np.mean(tags[k]) / MOTION_FPS * FPS)) for k in ("apose", "tpose")}
    return {"holds": {k: _held_frames(tags[k], FPS) for k in ("apose", "tpose")}, "frame": frame,
            "clip": int(round(start / MOTION_FPS * FPS))}


def card_section() -> str:
    p = _prelude_frames()
    rows = "\n".join(f"| {t.name} | {t.clip} | {', '.join(t.conditions.varied_axes()) or 'reference'} | "
                      f"{_describe(t.conditions)} |" for t in TAKES)
    return f"""{CARD_BEGIN}
## Varied rendered evaluation set

`python -m training.varied_set --out takes/varied` renders {len(TAKES)} takes from the test-split
clips ({', '.join(sorted({t.clip for t in TAKES}))}) and runs MediaPipe on each (resumable; about
2-4 minutes a take on this 2-core machine; `--only NAME`, `--check` to see what each camera frames
without rendering). The takes are not in git. Each is {SIZE[0]}x{SIZE[1]} at {FPS:g} fps: the
calibration prelude (stand, jump, A-pose held over frames {p['holds']['apose'][0]}-{p['holds']['apose'][1]}, raise, T-pose held over frames
{p['holds']['tpose'][0]}-{p['holds']['tpose'][1]}; take.json names frames {p['frame']['apose']} and {p['frame']['tpose']}), then {SECONDS:g} s of the clip (from frame {p['clip']}; 05_16
has only 4.4 s). IMUs: 4 sensors at 60 Hz, random inertial heading, sync offset 0 (take.json says
so), accelerations as second differences over +-1/15 s (take.json's `imu.acceleration` says so);
take.json gives no camera pitch, roll or yaw.

| take | clip | axes | conditions |
| --- | --- | --- | --- |
{rows}

Camera pitch is positive when the camera looks down (as `hybridcap calibrate --pitch`). Squats and
kneeling (floor work) and the turn and the arm behind the back are edits of the clip
(`training/motion_edits.py`); the held poses come from `training/held_poses.py` (each arm 30-60
degrees below horizontal with bent elbows and forearms forward in the A-pose, legs about 20 degrees
further apart and arms off horizontal in the T-pose, every limb within 25 degrees of the canonical
pose). Bodies are the template mesh reshaped around a scaled skeleton (`training/body_shape.py`,
the template's weights); the scan-rigging fit (core.rig_fit) was not used because it returns the
template's proportions more than the mesh's (arms made 15 % longer come out 3.4 % longer).

gt.json holds the truth: `camera` (height, distance, pitch, roll, field of view, the world's up in
camera axes, intrinsics), `camera_R`/`camera_t` (world to camera), `R_i2c`, `R_s2b` and `imu_bones`,
`pose_frames` (for the A- and T-pose frame: local rotations, whose root entry is in camera axes,
camera-frame bone rotations `global_rots_camera`, each limb's deviation from the canonical pose
relative to the pelvis), `pose_holds` (first and last video frame of each hold), `performer`
(height, rest joints, key bone lengths), `in_frame` and `conditions`. gt.npz is the camera-frame
ground-truth motion. `index.json` lists the takes, their conditions and MediaPipe's score on each
(frames found, median distance of the 12 limb keypoints from the projected joints, left/right swaps).
{CARD_END}
"""


def write_card_section(card: Path) -> None:
    """Put card_section() into `card`, replacing an earlier one (the rest is left as it is)."""
    text = card.read_text() if card.exists() else ""
    if CARD_BEGIN in text and CARD_END in text:
        head, rest = text.split(CARD_BEGIN, 1)
        text = head + card_section().rstrip("\n") + rest.split(CARD_END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + card_section()
    tmp = card.with_name(card.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, card)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("takes/varied"))
    ap.add_argument("--only", nargs="+", metavar="NAME", help="render only these takes")
    ap.add_argument("--check", action="store_true", help="project the ground truth, render nothing")
    ap.add_argument("--list", action="store_true", help="list the takes and their varied axes")
    ap.add_argument("--no-detect", action="store_true", help="do not run MediaPipe on the rendered takes")
    ap.add_argument("--card", type=Path, help="write the set's section into this data card (docs/data_card.md)")
    args = ap.parse_args(argv)
    names = {t.name for t in TAKES}
    unknown = set(args.only or ()) - names
    if unknown:
        print(f"unknown take(s) {', '.join(sorted(unknown))}; the set has {', '.join(t.name for t in TAKES)}")
        return 1
    takes = [t for t in TAKES if not args.only or t.name in args.only]
    if args.list:
        for t in takes:
            print(f"{t.name:32s} {t.clip}  {', '.join(t.conditions.varied_axes()) or 'reference'}")
        return 0
    if args.card:
        write_card_section(args.card)
        print(f"wrote the varied set's section of {args.card}")
        return 0
    if args.check:
        for t in takes:
            r = check(t)
            print(f"{t.name:32s} {r['frames']} frames, joints in frame {100 * r['mean_joint_fraction']:.1f} %, "
                  f"whole body in {100 * r['all_joints_frames']:.1f} % of frames")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    for k, t in enumerate(takes, 1):
        if (args.out / t.name / "gt.json").exists():
            print(f"[{k}/{len(takes)}] {t.name}: already rendered, skipped")
        else:
            start = time.perf_counter()
            truth = render(t, args.out)
            seconds = time.perf_counter() - start
            print(f"[{k}/{len(takes)}] {t.name}: {truth['frames']} frames in {seconds:.0f} s "
                  f"({seconds / truth['frames']:.2f} s/frame), "
                  f"{', '.join(truth['conditions']['axes']) or 'reference'}", flush=True)
        if not args.no_detect:
            start = time.perf_counter()
            d = detect(t, args.out)
            print(f"    MediaPipe: found in {100 * d['detected_fraction']:.0f} % of frames, limb keypoints "
                  f"{d['median_limb_px']:.1f} px from the joints (median), left/right swapped in "
                  f"{100 * d['swapped_fraction']:.0f} % ({time.perf_counter() - start:.0f} s)", flush=True)
        write_index(args.out)
    write_index(args.out)
    print(f"index: {args.out / 'index.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
