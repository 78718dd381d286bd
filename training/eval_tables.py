"""The structure of the paper's Tables 2-4 on our data: comparison, ablations, inputs.

    python -m training.eval_tables [--data datasets/synth/test] [--takes takes/a takes/b ...]
        [--runs runs/ablation] [--out docs] [--max-sequences N] [--mode offline|streaming]

Networks come from runs/<name>/weights.npz (trained with training/configs/ablation/<name>.json
and exported with training.export), all on one schedule so they compare fairly:
ours, rgb_only, imu_only (TransPose-style inputs), no_skip, no_bone_lengths, imu2, imu12.
A network that is missing is left out of the tables and listed as such.

(a) the held-out synthetic dance split, one camera (view 0), with the dataset's
detector-like keypoint noise; (b) rendered takes (training.render_take), where
MediaPipe runs on the pixels and the IMUs are calibrated from the A/T poses, through
core.capture's own stages. Writes <out>/evaluation.md and <out>/evaluation_*.png.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from core.camera import Intrinsics, canonicalize, level_camera, turned_view
from core.capture import ground_of, network_root, refine_motion
from core.features import assemble
from core.imu_sites import SITE_NAMES, subset
from core.kinematics import forward_kinematics
from core.markers import MARKER_SETS
from core.metrics import summary
from core.network import HybridCapNetwork, NetworkOutput
from core.refiner import RefinerConfig
from core.skeleton import JOINT_INDEX, NUM_JOINTS

from .dataset import ScaledBody, iter_sequences

LIMBS = [JOINT_INDEX[n] for n in ("left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_knee",
                                  "right_knee", "left_ankle", "right_ankle", "left_hand", "right_hand",
                                  "left_foot", "right_foot")]
TORSO = [j for j in range(NUM_JOINTS) if j not in LIMBS]
# Joints with a BlazePose keypoint of their own: "occluded" where that keypoint's confidence < 0.5.
JOINT_KEYPOINT = {JOINT_INDEX[n]: n for n in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                                              "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
                                              "right_knee", "left_ankle", "right_ankle")}


@dataclass(frozen=True)
class Row:
    table: str
    label: str
    network: str | None          # None: optimisation only (T-pose start)
    refine: str | None           # None: network only; "full" or "no_inertial"


ROWS = (
    Row("comparison", "RGB only (network)", "rgb_only", None),
    Row("comparison", "4 IMUs only, TransPose-style (network)", "imu_only", None),
    Row("comparison", "HybridCap network (4 IMUs + RGB)", "ours", None),
    Row("comparison", "HybridCap (network + optimisation)", "ours", "full"),
    Row("ablation", "w/o inference module (optimisation only)", None, "full"),
    Row("ablation", "w/o skip connections", "no_skip", "full"),
    Row("ablation", "w/o bone lengths", "no_bone_lengths", "full"),
    Row("ablation", "w/o optimisation", "ours", None),
    Row("ablation", "w/o inertial terms (E_acc, E_ori off)", "ours", "no_inertial"),
    Row("ablation", "full", "ours", "full"),
    Row("inputs", "2 IMUs", "imu2", "full"),
    Row("inputs", "4 IMUs", "ours", "full"),
    Row("inputs", "12 IMUs", "imu12", "full"),
)
METRICS = ("mpjpe_mm", "pa_mpjpe_mm", "pck_0.2", "accel_err", "jitter", "limbs_mm", "torso_mm", "occluded_mm")


def tpose_output(n_frames: int, rest: np.ndarray) -> NetworkOutput:
    """A 'network output' standing in the T-pose facing the camera (the optimisation-only start)."""
    local = np.tile(np.eye(3), (n_frames, NUM_JOINTS, 1, 1))
    local[:, 0] = level_camera(0.0).R                  # upright before a level camera, facing it
    G, J = forward_kinematics(local, rest - rest[0])
    return NetworkOutput(J, local, G, J, np.tile([0.0, 0.0, 4.0], (n_frames, 1)))


def run_row(row: Row, nets: dict, x_for, inputs: dict, mode: str) -> np.ndarray:
    """Camera-frame joints (F, 24, 3) of one row on one sequence or take (a take's stages run in
    its levelled camera, inputs["view"]: core.capture.TakeInputs.view)."""
    body, fps = inputs["body"], inputs["fps"]
    to_camera = inputs.get("view", np.eye(3)).T                 # rows: view @ p
    n_frames = len(inputs["canonical"])
    if row.network is None:
        out = tpose_output(n_frames, body.rest_joints)
    else:
        net = nets[row.network]
        out, _ = net.run(x_for(net.num_imus), body.rest_joints)
    root = network_root(out, inputs["canonical"], inputs["confidence"], body, fps, mode)
    if row.refine is None:
        return (out.fk_joints + root[:, None]) @ to_camera
    sites = subset(str(nets[row.network].num_imus)) if row.network and nets[row.network].num_imus else ()
    sites = tuple(s for s in sites if s in inputs["sites"])
    idx = [inputs["sites"].index(s) for s in sites]
    cfg = RefinerConfig(fps=fps, workers=inputs.get("workers", 1))
    if row.refine == "no_inertial":
        cfg = replace(cfg, w_acc=0.0, w_ori=0.0)
    if row.network is None:                           # no network joints, accelerations or angles to lean on
        cfg = replace(cfg, w_3d=0.0, gamma_network=0.0, w_prior=0.0)
    # As the capture refines (core.capture.run_refiner): offline, the feet held where the
    # network's motion has them planted, found with the row's own IMUs.
    # (The optimisation-only row has no network motion to find them on; the row without inertial
    # terms finds them without the shin IMUs' cue.)
    found = mode == "offline" and "ground" in inputs and row.network is not None
    cue_sites = () if row.refine == "no_inertial" else sites
    ground = inputs["ground"](out.fk_joints + root[:, None], cue_sites) if found else None
    local, root = refine_motion(out, root, inputs["canonical"], inputs["confidence"], inputs["ori"][:, idx],
                                inputs["acc"][:, idx], inputs["observed"][:, idx], sites, body, cfg, mode,
                                ground=ground)
    return forward_kinematics(local, body.rest_joints - body.rest_joints[0], root)[1] @ to_camera


def scores(pred: np.ndarray, gt: np.ndarray, confidence: np.ndarray, fps: float) -> dict:
    m = summary(pred, gt, fps)
    err = np.linalg.norm((pred - pred[:, :1]) - (gt - gt[:, :1]), axis=-1) * 1000
    names = [k for k, _ in MARKER_SETS["blazepose33"]]
    hidden = np.zeros_like(err, dtype=bool)
    for j, kname in JOINT_KEYPOINT.items():
        hidden[:, j] = confidence[:, names.index(kname)] < 0.5
    m["limbs_mm"], m["torso_mm"] = float(err[:, LIMBS].mean()), float(err[:, TORSO].mean())
    m["occluded_mm"] = float(err[hidden].mean()) if hidden.any() else float("nan")
    m["frames"] = len(pred)
    return m


def synthetic_inputs(seq: dict) -> dict:
    """One camera's view of a synthetic sequence, as capture would see it: levelled by the
    camera's true tilt (training.data.level_turn, core.capture.TakeInputs.view), the truth
    in the camera frame."""
    from .data import level_turn
    R, t, K = seq["cam_R"][0].astype(np.float64), seq["cam_t"][0].astype(np.float64), seq["cam_K"][0]
    w, h = seq["image_size"][0]
    intr = Intrinsics.from_matrix(K, int(w), int(h))
    kp, conf = seq["kp_pixels"][0].astype(np.float64), seq["kp_conf"][0].astype(np.float64)
    view = level_turn(R)
    canonical = turned_view(canonicalize(kp, intr), view)
    to_stages = view.T @ R                                  # world -> the levelled camera
    ori = to_stages @ seq["imu_ori"].astype(np.float64)
    acc = seq["imu_acc"].astype(np.float64) @ to_stages.T
    joints_c = seq["joints"].astype(np.float64) @ R.T + t
    body = ScaledBody(seq["rest_joints"].astype(np.float64))

    def x_for(n: int) -> np.ndarray:
        idx = [SITE_NAMES.index(s) for s in subset(str(n))] if n else []
        return assemble(canonical, conf, ori[:, idx], acc[:, idx], body.key_bone_lengths)

    return {"canonical": canonical, "confidence": conf, "ori": ori, "acc": acc,
            "observed": np.ones(ori.shape[:2], bool), "sites": SITE_NAMES, "body": body, "fps": 60.0,
            "gt": joints_c, "x_for": x_for, "view": view}


def freshly_calibrated(take_dir: Path):
    """The take (core.take.Take) calibrated again by the code as it is, its calibration.json
    rewritten as `hybridcap calibrate` would. core.capture.load_inputs reuses a take's
    calibration.json, so a file left by older code would score that code's calibration (on
    2026-12-22 files whose floor pitches came from the network shipped before moved the
    held-out figure by 0.5 mm)."""
    from core.take import load_take
    from core.take_calibration import calibrate_take
    calibrate_take(load_take(take_dir))
    return load_take(take_dir)


def take_inputs(take_dir: Path) -> dict:
    """A rendered take through core.capture's own first stage (load_inputs), calibrated afresh."""
    from core.capture import load_inputs
    return source_of(load_inputs(freshly_calibrated(take_dir)), take_dir)


def source_of(inputs, take_dir: Path) -> dict:
    """evaluate()'s source for a rendered take: its core.capture.TakeInputs and its truth (gt.npz)."""
    from core.motion import load_motion
    gt = load_motion(take_dir / "gt.npz")

    def x_for(n: int) -> np.ndarray:
        return inputs.features(subset(str(n)) if n else ())

    return {"canonical": inputs.canonical, "confidence": inputs.confidence, "ori": inputs.orientations,
            "acc": inputs.accelerations, "observed": inputs.imu.observed, "sites": inputs.sites, "body": inputs.body,
            "fps": inputs.fps, "gt": gt.joints, "x_for": x_for, "first": int(gt.meta.get("first_clip_frame", 0)),
            "workers": 2, "ground": lambda joints, sites: ground_of(joints, inputs, sites), "view": inputs.view}


def _weighted_mean(values, weights) -> float:
    """Frame-weighted mean over sources that have the value (NaN when none has)."""
    v, w = np.array(values, dtype=np.float64), np.array(weights, dtype=np.float64)
    ok = np.isfinite(v)
    return float((v[ok] * w[ok]).sum() / w[ok].sum()) if ok.any() else float("nan")


def evaluate(rows, nets, sources, mode: str, per_source: dict | None = None) -> dict:
    """{row label: mean metrics over sources}; rows whose network is missing are skipped.
    per_source, when given, receives {row label: [metrics of each source, in order]} (None
    where the row could not run on that source)."""
    results = {}
    per_row = {r.label: [] for r in rows}
    for inputs in sources:
        first = inputs.get("first", 0)
        done = {}                                     # rows that are the same computation run once
        for r in rows:
            if r.network is not None and r.network not in nets:
                continue
            key = (r.network, r.refine)
            if key not in done:
                try:
                    done[key] = run_row(r, nets, inputs["x_for"], inputs, mode)
                except KeyError:                      # e.g. 12 IMUs on a 4-sensor take
                    done[key] = None
            pred = done[key]
            if pred is None:
                if per_source is not None:
                    per_source.setdefault(r.label, []).append(None)
                continue
            n = min(len(pred), len(inputs["gt"]))
            per_row[r.label].append(scores(pred[first:n], inputs["gt"][first:n], inputs["confidence"][first:n],
                                           inputs["fps"]))
            if per_source is not None:
                per_source.setdefault(r.label, []).append(per_row[r.label][-1])
    for label, rows_ in per_row.items():
        if rows_:
            results[label] = {k: _weighted_mean([r[k] for r in rows_], [r["frames"] for r in rows_]) for k in METRICS}
    return results


PER_TAKE_ROWS = ("RGB only (network)", "4 IMUs only, TransPose-style (network)", "HybridCap network (4 IMUs + RGB)",
                 "HybridCap (network + optimisation)")


def take_conditions(take: Path) -> list[str]:
    """The varied axes a rendered take records in gt.json (training.varied_set); [] for others."""
    try:
        return list(json.loads((take / "gt.json").read_text()).get("conditions", {}).get("axes", []))
    except (OSError, ValueError):
        return []


def per_take_markdown(takes: list[Path], per_source: dict) -> list[str]:
    """Every take, and every condition (the mean over the takes that vary it), not only the mean."""
    labels = [r for r in PER_TAKE_ROWS if r in per_source]
    if not labels:
        return []
    conds = [take_conditions(t) for t in takes]
    head = "| take | varied | " + " | ".join(f"{r}: MPJPE / PA-MPJPE (mm)" for r in labels) + " |"
    lines = ["**every take**", "", head, "| --- | --- |" + " ---: |" * len(labels)]

    def cell(m):
        return "n/a" if m is None else f"{m['mpjpe_mm']:.1f} / {m['pa_mpjpe_mm']:.1f}"
    for k, take in enumerate(takes):
        lines.append(f"| {take.name} | {', '.join(conds[k]) or 'none'} | "
                     + " | ".join(cell(per_source[r][k]) for r in labels) + " |")
    axes = sorted({a for c in conds for a in c})
    if axes:
        lines += ["", "**every condition** (mean over the takes that vary it; a take may vary several)", "",
                  "| condition | takes | " + " | ".join(f"{r}: MPJPE (mm)" for r in labels) + " |",
                  "| --- | ---: |" + " ---: |" * len(labels)]
        for axis in ["none"] + axes:
            idx = [k for k, c in enumerate(conds) if (axis in c if axis != "none" else not c)]
            if not idx:
                continue
            vals = []
            for r in labels:
                ms = [per_source[r][k]["mpjpe_mm"] for k in idx if per_source[r][k] is not None]
                vals.append(f"{np.mean(ms):.1f}" if ms else "n/a")
            lines.append(f"| {axis} | {len(idx)} | " + " | ".join(vals) + " |")
    return lines + [""]


def markdown(results: dict, title: str) -> list[str]:
    lines = [f"### {title}", ""]
    for table in ("comparison", "ablation", "inputs"):
        lines += [f"**{table}**", "", "| method | MPJPE (mm) | PA-MPJPE (mm) | PCK@0.2 (%) | accel err (m/s^2) | "
                  "jitter (100 m/s^3) | limbs (mm) | torso (mm) | occluded joints (mm) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in ROWS:
            if r.table == table and r.label in results:
                m = results[r.label]
                lines.append(f"| {r.label} | " + " | ".join("n/a" if not np.isfinite(m[k]) else f"{m[k]:.1f}"
                                                             for k in METRICS) + " |")
        lines.append("")
    return lines


def orderings(results: dict) -> list[str]:
    """The paper's orderings, checked: each line says whether it holds here."""
    def mp(label):
        return results.get(label, {}).get("mpjpe_mm")

    checks = [("the 4-IMU hybrid beats RGB only", "HybridCap network (4 IMUs + RGB)", "RGB only (network)"),
              ("the 4-IMU hybrid beats 4 IMUs only", "HybridCap network (4 IMUs + RGB)",
               "4 IMUs only, TransPose-style (network)"),
              ("the optimisation improves on the network alone", "HybridCap (network + optimisation)",
               "HybridCap network (4 IMUs + RGB)"),
              ("12 IMUs beat 4", "12 IMUs", "4 IMUs"), ("4 IMUs beat 2", "4 IMUs", "2 IMUs")]
    out = []
    for text, better, worse in checks:
        a, b = mp(better), mp(worse)
        if a is None or b is None:
            out.append(f"- {text}: not measured here (a network, or the IMUs it needs, is missing)")
        else:
            out.append(f"- {text}: {'holds' if a < b else 'does NOT hold'} ({a:.1f} vs {b:.1f} mm MPJPE)")
    return out


def plot(results: dict, path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    # Every measured row once; the ablation's "full" repeats the comparison's last row.
    labels = list(dict.fromkeys(r.label for r in ROWS if r.label in results
                                and not (r.table == "ablation" and r.label == "full")))
    fig, ax = plt.subplots(figsize=(9, 0.4 * len(labels) + 1.2))
    vals = [results[l]["mpjpe_mm"] for l in labels]
    ax.barh(range(len(labels)), vals, color="#4477aa")
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("MPJPE (mm, root aligned)")
    ax.set_title(title, fontsize=10)
    for i, v in enumerate(vals):
        ax.text(v + 1, i, f"{v:.1f}", va="center", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("datasets/synth/test"))
    ap.add_argument("--takes", type=Path, nargs="*", default=[])
    ap.add_argument("--runs", type=Path, default=Path("runs/ablation"))
    ap.add_argument("--out", type=Path, default=Path("docs"))
    ap.add_argument("--max-sequences", type=int, default=0)
    ap.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    args = ap.parse_args(argv)
    names = sorted({r.network for r in ROWS if r.network})
    nets = {n: HybridCapNetwork(args.runs / n / "weights.npz") for n in names
            if (args.runs / n / "weights.npz").exists()}
    missing = [n for n in names if n not in nets]
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    sections = ["# Evaluation", "",
                f"Regenerated by `python -m training.eval_tables` ({args.mode} refinement). Networks: "
                f"{', '.join(nets) or 'none'} from `{args.runs}`"
                + (f"; missing (rows left out): {', '.join(missing)}" if missing else "") + ".",
                "All figures are on synthetic data or rendered takes of the CC0 template body, not the paper's "
                "real HCM captures; MPJPE is root aligned. The calibration on rendered takes, against their "
                "truth: [calibration_evaluation.md](calibration_evaluation.md); the root, the floor and the "
                "feet: [evaluation_grounding.md](evaluation_grounding.md).", ""]
    all_results = {}
    if args.data.exists():
        seqs = []
        for k, seq in enumerate(iter_sequences(args.data)):
            if args.max_sequences and k >= args.max_sequences:
                break
            seqs.append(synthetic_inputs(seq))
        res = evaluate(ROWS, nets, seqs, args.mode)
        all_results["synthetic"] = res
        sections += markdown(res, f"(a) Synthetic dance test split ({len(seqs)} sequences, "
                                  f"{sum(len(s['gt']) for s in seqs)} frames at 60 fps, one camera)")
        sections += ["Orderings of the paper, on (a):", ""] + orderings(res) + [""]
        plot(res, args.out / "evaluation_synthetic.png", "(a) synthetic dance test split")
        sections += ["![MPJPE on the synthetic split](evaluation_synthetic.png)", ""]
    if args.takes:
        takes = [take_inputs(t) for t in args.takes]
        per_take: dict = {}
        res = evaluate(ROWS, nets, takes, args.mode, per_take)
        all_results["rendered"] = res
        all_results["rendered_per_take"] = {t.name: {"conditions": take_conditions(t),
                                                     **{r: v[k] for r, v in per_take.items()}}
                                            for k, t in enumerate(args.takes)}
        sections += markdown(res, f"(b) Rendered takes, MediaPipe on pixels ({', '.join(t.name for t in args.takes)}; "
                                  "4 IMUs, so the 12-IMU row is not measured)")
        sections += ["Orderings of the paper, on (b):", ""] + orderings(res) + [""]
        sections += per_take_markdown(args.takes, per_take)
        plot(res, args.out / "evaluation_rendered.png", "(b) rendered takes, MediaPipe on pixels")
        sections += ["![MPJPE on rendered takes](evaluation_rendered.png)", ""]
    sections += ["Columns: limbs = elbows, wrists, hands, knees, ankles, feet; torso = the other 12 joints; "
                 "occluded joints = joints whose own BlazePose keypoint has confidence < 0.5 in that frame.",
                 f"Took {time.perf_counter() - start:.0f} s."]
    (args.out / "evaluation.md").write_text("\n".join(sections) + "\n")
    (args.out / "evaluation.json").write_text(json.dumps(all_results, indent=1))
    print("\n".join(sections))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
