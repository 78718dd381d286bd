# SPDX-License-Identifier: GPL-3.0-or-later
"""Grounding on rendered takes: the root, the torso's lean and the feet against the floor.

    python -m training.eval_grounding samples/demo_take takes/varied/* [--md docs/evaluation_grounding.md] [--out FILE.json]

Each take is captured offline twice from the same network output: 'before' solves the
pelvis frame by frame and refines without the contact term, on the old world frame (a
level camera, the take's lowest foot point on the floor); 'after' is the capture as
shipped (the pelvis tracked over time, E_contact, the floor from core.grounding with the
calibration's pitch and roll). Both run the stages in the calibration's levelled camera
(core.capture.TakeInputs.view), both are smoothed over time as the offline capture is
(RefinerConfig.smooth_s, core.smoothing), and both are scored in the camera's frame. Scored against gt.npz / gt.json: MPJPE, PA-MPJPE, PCK@0.2,
root error in the camera frame and in the world frame (the truth's world made the same way
from its true joints and the render camera's true pitch and roll: the floor its feet stand
on at 0, the camera above the origin), the root's acceleration error (mean and 99th
percentile), root-aligned acceleration error, jitter, the torso's lean (neck minus pelvis
along the camera axis), foot skating on the truth's contact frames, floor penetration and
contact precision / recall.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.acceleration import second_difference
from core.calibration import tilt_from_up
from core.capture import ground_of, load_inputs, refine_motion, run_network, solve_pelvis
from core.grounding import find_ground, foot_speed, sole_clearance, sole_heights
from core.kinematics import forward_kinematics
from core.metrics import contact_scores, floor_penetration, foot_skating, summary, torso_lean_mm
from core.motion import Motion, in_world, load_motion, standing_camera
from core.network import NETWORK_PATH, HybridCapNetwork
from core.refiner import RefinerConfig
from core.root_solve import solve_root

from .eval_tables import freshly_calibrated

UP = np.array([0.0, 1.0, 0.0])


# The truth's contacts by a fixed rule (not the detector's thresholds, which may change): the
# true sole within 5 cm of the floor its feet stand on, moving under 0.35 m/s.
TRUTH_CONTACT_HEIGHT, TRUTH_CONTACT_SPEED = 0.05, 0.35


def true_ground(gt_json: dict, truth: np.ndarray, fps: float, body):
    """core.grounding on the truth, with the render camera's true pitch and roll: the floor
    the true feet stand on (the clips keep their soles a few cm above the render's y = 0)
    and the contacts by the fixed rule above."""
    pitch, roll = tilt_from_up(np.array(gt_json["camera_R"]) @ UP)
    ground = find_ground(truth, fps, body.rest_joints, body.vertices, pitch, roll)
    h = sole_heights(truth, ground.up, sole_clearance(body.rest_joints, body.vertices)) + ground.camera_height
    contacts = (h < TRUTH_CONTACT_HEIGHT) & (foot_speed(truth, ground.up, fps) < TRUTH_CONTACT_SPEED)
    return replace(ground, contacts=contacts)


def score(J: np.ndarray, world: np.ndarray, truth: np.ndarray, truth_w: np.ndarray, fps: float,
          clearance: np.ndarray, true_contacts: np.ndarray, contacts: np.ndarray) -> dict:
    m = summary(J, truth, fps)
    root_acc = np.linalg.norm(second_difference(J[:, 0], fps) - second_difference(truth[:, 0], fps), axis=-1)
    precision, recall = contact_scores(contacts, true_contacts)
    m.update({"root_cam_mm": float(np.median(np.linalg.norm(J[:, 0] - truth[:, 0], axis=-1)) * 1000),
              "root_world_mm": float(np.median(np.linalg.norm(world[:, 0] - truth_w[:, 0], axis=-1)) * 1000),
              "root_acc_err": float(root_acc.mean()), "root_acc_p99": float(np.percentile(root_acc, 99)),
              "lean_mm": torso_lean_mm(J, truth), "skating_mm": foot_skating(world, true_contacts),
              "penetration_mm": floor_penetration(world, clearance),
              "contact_precision": precision, "contact_recall": recall})
    return m


def evaluate(take_dir: Path, net: HybridCapNetwork) -> dict:
    take = freshly_calibrated(take_dir)
    gt = load_motion(take_dir / "gt.npz")
    inputs = load_inputs(take, None, None, net.marker_set)
    out = run_network(net, inputs)
    body, fps = inputs.body, inputs.fps
    gt_json = json.loads((take_dir / "gt.json").read_text())
    first = int(gt_json.get("first_clip_frame", gt.meta.get("first_clip_frame", 0)))
    n = min(len(gt), inputs.frames)
    truth = gt.joints[:n]
    truth_g = true_ground(gt_json, truth, fps, body)
    truth_w, true_contacts = truth_g.extrinsics().to_world(truth), truth_g.contacts
    clearance = sole_clearance(body.rest_joints, body.vertices)
    cfg = RefinerConfig(fps=fps, workers=2)
    args = (inputs.canonical, inputs.confidence, inputs.orientations, inputs.accelerations, inputs.imu.observed,
            inputs.sites, body)
    rows = {}
    # before: per-frame root, no contact term, the lowest foot on the floor of a level camera
    markers_rel = body.marker_set(net.marker_set).positions(out.global_rots, out.fk_joints)
    root0 = solve_root(markers_rel, inputs.canonical, inputs.confidence, fallback=out.root)
    local, root = refine_motion(out, root0, *args, replace(cfg, w_contact=0.0), "offline")
    J = forward_kinematics(local, body.rest_joints - body.rest_joints[0], root)[1]
    ground = ground_of(J, inputs)
    J = J @ inputs.view.T                               # the stages' levelled camera -> the camera
    local, root = inputs.camera_motion(local, root)
    m_cam = Motion(local, root - body.rest_joints[0], fps, body.rest_joints, "camera")
    level = standing_camera(m_cam)                      # no ground record: level, lowest foot on the floor
    world = in_world(m_cam, level).joints
    sl = slice(first, n)
    rows["before"] = score(J[sl], world[sl], truth[sl], truth_w[sl], fps, clearance, true_contacts[sl],
                           ground.contacts[sl])
    # after: as shipped
    root1 = solve_pelvis(out, inputs)
    ground0 = ground_of(out.fk_joints + root1[:, None], inputs)
    local, root = refine_motion(out, root1, *args, cfg, "offline", ground=ground0)
    J = forward_kinematics(local, body.rest_joints - body.rest_joints[0], root)[1]
    ground = inputs.camera_ground(ground_of(J, inputs))
    J = J @ inputs.view.T                               # the stages' levelled camera -> the camera
    world = ground.extrinsics().to_world(J)
    rows["after"] = score(J[sl], world[sl], truth[sl], truth_w[sl], fps, clearance, true_contacts[sl],
                          ground.contacts[sl])
    rows["camera_height"] = {"true_m": truth_g.camera_height, "estimated_m": ground.camera_height,
                             "level_lowest_foot_m": float(level.t[1])}
    return rows


METRICS = ("mpjpe_mm", "pa_mpjpe_mm", "pck_0.2", "root_cam_mm", "root_world_mm", "root_acc_err", "root_acc_p99",
           "accel_err", "jitter", "lean_mm", "skating_mm", "penetration_mm", "contact_precision", "contact_recall")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("takes", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, help="write every figure here as JSON")
    ap.add_argument("--md", type=Path, help="write the tables here as Markdown")
    ap.add_argument("--weights", type=Path, default=NETWORK_PATH, help="the network (default: the shipped one)")
    args = ap.parse_args(argv)
    net = HybridCapNetwork(args.weights)
    results = {}
    lines = []

    def emit(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    emit("| take | stage | " + " | ".join(METRICS) + " |")
    emit("|---|---|" + "---:|" * len(METRICS))
    for take_dir in args.takes:
        if not (take_dir / "gt.npz").exists():
            print(f"{take_dir}: no gt.npz, skipped", file=sys.stderr)
            continue
        rows = evaluate(take_dir, net)
        results[take_dir.name] = rows
        for stage in ("before", "after"):
            emit(f"| {take_dir.name} | {stage} | " + " | ".join(f"{rows[stage][k]:.1f}" for k in METRICS) + " |")
        ch = rows["camera_height"]
        emit(f"| {take_dir.name} | camera height m | true {ch['true_m']:.2f}, estimated {ch['estimated_m']:.2f}, "
             f"before (lowest foot, level) {ch['level_lowest_foot_m']:.2f} |")
    if results:
        for stage in ("before", "after"):
            mean = {k: float(np.nanmean([r[stage][k] for r in results.values()])) for k in METRICS}
            emit(f"| mean of {len(results)} | {stage} | " + " | ".join(f"{mean[k]:.1f}" for k in METRICS) + " |")
    from core.atomic import atomic_write_text
    if args.out:
        atomic_write_text(args.out, json.dumps(results, indent=2))
    if args.md:
        head = ["# Grounding: the root, the torso's lean and the feet", "",
                f"Written by `python -m training.eval_grounding {' '.join(str(t) for t in args.takes)} --md {args.md}`"
                + ("" if args.weights == NETWORK_PATH else f" with `--weights {args.weights}`") + ".",
                "", __doc__.split(chr(10) + chr(10), 2)[2].strip(), "",
                "Units: mm; accelerations m/s^2 (root_acc: the pelvis, camera frame; accel_err: root aligned, "
                "one-frame differences); jitter 100 m/s^3; contact precision / recall %. Scored from the "
                "take's first dance frame (after the calibration poses).", ""]
        atomic_write_text(args.md, chr(10).join(head + lines) + chr(10))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
