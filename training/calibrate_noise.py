"""Fit the detector marker model (core/data/detector_markers.json) and the keypoint
noise model (training.keypoint_noise) to MediaPipe on renders.

    python -m training.calibrate_noise [--clips 5] [--views 8] [--frames 50]
        [--samples runs/detector_samples.npz] [--refit] [--no-write] [--check samples/demo_take]

Renders validation clips (never test clips: the demo and the evaluation takes are
test clips) played by the template body, reshaped to 0.92-1.08 of its height, in
the clothing palettes of hybridcap_addon.render, half of them before a textured
backdrop, from the cameras users set up (training.cameras.capture_cameras: 0.8-2.0
m high, pitched -15..+10 degrees, 2.5-7 m away, 40-75 degree lenses, all around
the performer), runs the detector over each short sequence (video mode) and
compares with the projected landmarks of core.markers, split by the occlusion
model (training.occlusion) into visible and hidden keypoints.

1. The marker model: MediaPipe does not place its keypoints on the template's
   landmarks (joint centres, surface points); its torso is shorter and narrower.
   Per BlazePose keypoint a constant offset delta in its joint's frame,
   detected pixel ~ project(J_j + G_j (offset_j + delta_j)), fitted by
   Gauss-Newton with a soft-l1 loss on the pixel residuals in units of the
   person's image height (visible keypoints inside the image, confidence > 0.5,
   frames without a left/right swap) and a small ridge towards zero (RIDGE).
   Left and right keypoints share one mirrored delta, the nose's is on the midline.
   The shoulders' and hips' deltas turn with the collar and the pelvis
   (PARENT_FRAMES: MediaPipe's are torso landmarks; the fit prints both choices).
2. The noise model: the residuals' spread, confidence, swaps, misses and
   correlation, measured around the corrected markers (the bias removed).

The renders' detections are kept in --samples (refit with --refit, no rendering);
--check TAKE measures a rendered take (its gt.npz and detected keypoints) before
and after the marker model.
"""
from __future__ import annotations

import argparse
import datetime
import json
import re
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.markers import DETECTOR_MODEL_PATH, MarkerSet

from .cameras import capture_cameras
from .keypoint_noise import NOISE_MODEL, KeypointNoise
from .occlusion import occluded

MIN_MISS_FRACTION = 0.01
MIN_CONFIDENCE = 0.5           # detections the marker fit uses
LOSS_SCALE = 0.02              # soft-l1 scale of the residual (person heights; about the noise's std)
RIDGE = 0.01                   # pull towards zero: RIDGE x the data's weight per unit of image offset
BODY_HEIGHTS = (0.92, 1.08)    # rendered performers: the template's height times this range
BACKDROP_FRACTION = 0.5
# Keypoints whose delta turns with the torso (their joint's parent), not with the upper arm or
# thigh: MediaPipe's shoulders and hips are torso landmarks. Measured on this fit's renders (2,846
# frames): median error after the fit, own frame -> parent frame, shoulders 0.0239 -> 0.0150,
# hips 0.0166 -> 0.0153 person heights; knees 0.0143 -> 0.0136 (kept: the knee is the far end
# of the upper-leg segment core.take_calibration measures), elbows and wrists no better.
PARENT_FRAMES = {"left_shoulder": "left_collar", "right_shoulder": "right_collar",
                 "left_hip": "pelvis", "right_hip": "pelvis"}
MIRROR = np.diag([-1.0, 1.0, 1.0])   # left <-> right in a joint's rest frame (the rest body is symmetric)
SAMPLES = Path("runs") / "detector_samples.npz"


# --- rendering and detection ---------------------------------------------------------------

def render_samples(clips, views: int, frames: int, seed: int = 0, progress=None, checkpoint=None) -> dict:
    """Render `views` short sequences of each clip and detect them; the arrays the fits need.

    Per frame: world G, J of the rendered body, detected pixels and confidence, the
    occlusion mask, and its view; per view: camera, image size, the body's raw
    (landmark) marker offsets and what it varied."""
    from core.detector import PoseDetector
    from core.template import load_template
    from hybridcap_addon.headless import addon_module, enable_extension

    from .body_shape import reshaped_body
    from .render_take import on_body
    enable_extension()
    import bpy
    render = addon_module("render")
    palettes = sorted(render.PALETTES)
    rng = np.random.default_rng(seed)
    template = load_template()
    out = {k: [] for k in ("G", "J", "px", "conf", "hidden", "view")}
    per_view = {k: [] for k in ("R", "t", "K", "size", "joints", "offsets", "rest_joints", "conditions")}
    done, t0 = 0, time.perf_counter()
    for motion in clips:
        for k in range(views):
            scale = float(rng.uniform(*BODY_HEIGHTS))
            body = reshaped_body(template, scale, {})
            m = on_body(motion, body.rest_joints)
            G, J = m.forward()
            start = int(rng.integers(0, max(1, len(m) - frames * 2)))
            idx = np.arange(start, min(start + frames * 2, len(m)), 2)       # 30 fps from 60
            centre = J[idx, 0].mean(0) * [1, 0, 1] + [0, 1.0, 0]
            view = capture_cameras(rng, centre, n=views)[k]
            palette = palettes[int(rng.integers(len(palettes)))]
            backdrop = int(rng.integers(1 << 16)) if rng.random() < BACKDROP_FRACTION else None
            ms = body.marker_set("blazepose33", detector_model=False)
            bpy.ops.wm.read_homefile(use_empty=True)
            rig, _, _ = render.build_scene(bpy.context, body, view.intr, view.ext, palette=palette,
                                           backdrop_seed=backdrop)
            hidden = occluded(G[idx], J[idx], ms, body.rest_joints, view.ext.center)
            with tempfile.TemporaryDirectory() as tmp, PoseDetector(video_mode=True) as det:
                detected = [det.process(rgb) for rgb in
                            render.render_sequence(bpy.context.scene, rig, m.local_rots[idx], m.trans[idx], tmp)]
            v = len(per_view["R"])
            out["G"].append(G[idx])
            out["J"].append(J[idx])
            out["px"].append(np.stack([d[0] for d in detected]))
            out["conf"].append(np.stack([d[1] for d in detected]))
            out["hidden"].append(hidden)
            out["view"].append(np.full(len(idx), v))
            per_view["R"].append(view.ext.R)
            per_view["t"].append(view.ext.t)
            per_view["K"].append([view.intr.fx, view.intr.fy, view.intr.cx, view.intr.cy])
            per_view["size"].append([view.intr.width, view.intr.height])
            per_view["joints"].append(ms.joints)
            per_view["offsets"].append(ms.offsets)
            per_view["rest_joints"].append(body.rest_joints)
            c = view.ext.center
            per_view["conditions"].append(json.dumps({
                "clip": Path(str(motion.meta.get("source", ""))).stem, "start": start,
                "body_height": scale, "palette": palette, "backdrop_seed": backdrop,
                "camera_height_m": float(c[1]), "distance_m": float(np.linalg.norm((c - centre)[[0, 2]])),
                "hfov_deg": float(np.degrees(2 * np.arctan(0.5 * view.intr.width / view.intr.fx)))}))
            done += 1
            if progress:
                progress(done, len(clips) * views)
            if checkpoint:               # what is done so far, should a long run stop
                checkpoint(_collect(out, per_view, t0))
    return _collect(out, per_view, t0)


def _collect(out: dict, per_view: dict, t0: float) -> dict:
    samples = {k: np.concatenate(v) for k, v in out.items()}
    samples.update({k: np.array(v) for k, v in per_view.items()})
    samples["seconds"] = np.array(time.perf_counter() - t0)
    return samples


def save_samples(path: Path, samples: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(f, **samples)


def load_samples(*paths: Path) -> dict:
    """One or more --samples files as one set (the views of each after the last's)."""
    parts = []
    for path in paths:
        with np.load(path, allow_pickle=False) as d:
            parts.append({k: d[k] for k in d.files})
    out = parts[0]
    for more in parts[1:]:
        offset = len(out["R"])
        out = {k: (out[k] + more[k] if k == "seconds" else
                   np.concatenate([out[k], more[k] + offset if k == "view" else more[k]]))
               for k in out}
    return out


# --- geometry shared by the fit, the noise measurement and the check --------------------------

def marker_offsets(ms: MarkerSet) -> np.ndarray:
    return np.asarray(ms.offsets, dtype=np.float64)


def projected(samples: dict, deltas: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (F, M, 2) and camera-frame points (F, M, 3) of every frame's markers
    (raw landmark offsets plus `deltas` (M, 3) in the joint frames)."""
    v = samples["view"]
    joints, offsets = samples["joints"][v], samples["offsets"][v]                 # (F, M), (F, M, 3)
    if deltas is not None:
        offsets = offsets + deltas
    F = len(v)
    Gm = samples["G"][np.arange(F)[:, None], joints]                               # (F, M, 3, 3)
    Jm = samples["J"][np.arange(F)[:, None], joints]
    world = Jm + np.einsum("fmab,fmb->fma", Gm, offsets)
    R, t = samples["R"][v], samples["t"][v]
    cam = np.einsum("fab,fmb->fma", R, world) + t[:, None]
    K = samples["K"][v]
    z = np.where(cam[..., 2] > 1e-6, cam[..., 2], np.nan)
    px = np.stack([K[:, None, 0] * cam[..., 0] / z + K[:, None, 2], K[:, None, 1] * cam[..., 1] / z + K[:, None, 3]], -1)
    return px, cam


def reattached(samples: dict, ms: MarkerSet, frames: dict) -> dict:
    """The samples with the keypoints of `frames` attached to their joint's parent (the same
    positions: the parent joint plus the landmark joint's rest offset from it)."""
    from core.skeleton import JOINT_INDEX, PARENTS
    out = dict(samples)
    joints, offsets = samples["joints"].copy(), samples["offsets"].copy()
    rest = samples["rest_joints"]
    for name, frame in frames.items():
        m, parent = ms.index(name), JOINT_INDEX[frame]
        j = ms.joints[m]
        assert PARENTS[j] == parent, (name, frame)
        joints[:, m] = parent
        offsets[:, m] = samples["offsets"][:, m] + rest[:, j] - rest[:, parent]
    out["joints"], out["offsets"] = joints, offsets
    return out


def person_height(truth: np.ndarray) -> np.ndarray:
    """(F,) the person's height in the image: the markers' vertical extent."""
    return np.ptp(np.where(np.isfinite(truth[..., 1]), truth[..., 1], np.nanmean(truth[..., 1], axis=1, keepdims=True)),
                  axis=1)


def swapped_frames(px: np.ndarray, truth: np.ndarray, found: np.ndarray, perm: np.ndarray, limbs) -> np.ndarray:
    """(F,) frames whose wrists and ankles sit on the mirror side (a left/right swap)."""
    height = person_height(truth)[:, None]
    err = np.linalg.norm(px - truth, axis=-1) / height
    err_swapped = np.linalg.norm(px[:, perm] - truth, axis=-1) / height
    return found & (err_swapped[:, limbs].mean(1) < 0.5 * err[:, limbs].mean(1))


def usable(samples: dict, truth: np.ndarray, swapped: np.ndarray) -> np.ndarray:
    """(F, M) keypoints the marker fit uses: detected with confidence > MIN_CONFIDENCE, visible,
    projected in front of the camera and inside the image, in frames without a swap."""
    size = samples["size"][samples["view"]]
    inside = ((truth[..., 0] >= 0) & (truth[..., 0] < size[:, None, 0]) &
              (truth[..., 1] >= 0) & (truth[..., 1] < size[:, None, 1]))
    return (samples["conf"] > MIN_CONFIDENCE) & ~samples["hidden"] & inside & ~swapped[:, None]


def _mean(x: np.ndarray) -> float | None:
    """Mean of the finite values (None without any: the inward part of a midline keypoint)."""
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else None


def offset_components(px: np.ndarray, truth: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """(F, M, 2) detected minus projected in person heights as (inward, down): inward
    towards the midline (the side the keypoint's mirror partner lies on), down the image."""
    d = (px - truth) / person_height(truth)[:, None, None]
    side = np.sign(truth[..., 0] - truth[:, perm, 0])                  # +1: the keypoint is right of its partner
    inward = np.where(side != 0, -d[..., 0] * side, np.nan)
    return np.stack([inward, d[..., 1]], -1)


# --- the marker model fit ------------------------------------------------------------------

def mirror_groups(ms: MarkerSet) -> list[tuple[int, ...]]:
    """Keypoints that share one delta: (left, right) pairs, and midline keypoints alone."""
    perm = ms.mirror_permutation()
    groups, seen = [], set()
    for m in range(len(ms)):
        if m in seen:
            continue
        pair = (m,) if perm[m] == m else tuple(sorted((m, int(perm[m])), key=lambda i: not ms.keypoints[i].startswith("left")))
        seen.update(pair)
        groups.append(pair)
    return groups


def _basis(ms: MarkerSet, m: int, group: tuple[int, ...]) -> np.ndarray:
    """(3, p): a keypoint's delta from the group's p parameters (the left keypoint's delta;
    mirrored for the right one; y and z only on the midline)."""
    if len(group) == 1:
        return np.eye(3)[:, 1:] if ms.mirror_permutation()[m] == m else np.eye(3)
    return np.eye(3) if m == group[0] else MIRROR


def fit_markers(samples: dict, ms: MarkerSet, body_height: float, frames: dict = PARENT_FRAMES,
                iterations: int = 30, symmetric: bool = True) -> dict:
    """Per keypoint delta (M, 3) in metres (in the frame of its joint, or of the parent joint for
    the keypoints of `frames`), with per keypoint statistics before and after; 'samples' the
    samples with those keypoints re-attached (their deltas apply there)."""
    samples = reattached(samples, ms, frames)
    perm = ms.mirror_permutation()
    limbs = [ms.index(n) for n in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
    truth, cam = projected(samples)
    found = samples["conf"].max(1) > 0
    swapped = swapped_frames(samples["px"], truth, found, perm, limbs)
    use = usable(samples, truth, swapped) & np.isfinite(truth).all(-1)
    height = person_height(truth)
    v = samples["view"]
    F = len(v)
    joints = samples["joints"][v]
    Gm = samples["G"][np.arange(F)[:, None], joints]
    A = np.einsum("fab,fmbc->fmac", samples["R"][v], Gm)                  # d cam / d delta, (F, M, 3, 3)
    K = samples["K"][v]
    deltas = np.zeros((len(ms), 3))
    groups = mirror_groups(ms) if symmetric else [(m,) for m in range(len(ms))]
    for group in groups:
        rows = [(m, np.flatnonzero(use[:, m])) for m in group]
        c = np.concatenate([cam[f, m] for m, f in rows])
        B = np.concatenate([A[f, m] @ _basis(ms, m, group) for m, f in rows])
        obs = np.concatenate([samples["px"][f, m] for m, f in rows])
        h = np.concatenate([height[f] for _, f in rows])
        k = np.concatenate([K[f] for _, f in rows])
        n, p = len(c), B.shape[-1]
        if n < 20:
            continue
        lam = RIDGE * n / body_height ** 2
        x = np.zeros(p)
        for _ in range(iterations):
            X = c + B @ x
            z = X[:, 2]
            r = np.stack([k[:, 0] * X[:, 0] / z + k[:, 2] - obs[:, 0], k[:, 1] * X[:, 1] / z + k[:, 3] - obs[:, 1]], -1)
            r /= h[:, None]
            dproj = np.zeros((n, 2, 3))
            dproj[:, 0, 0] = k[:, 0] / z
            dproj[:, 0, 2] = -k[:, 0] * X[:, 0] / z ** 2
            dproj[:, 1, 1] = k[:, 1] / z
            dproj[:, 1, 2] = -k[:, 1] * X[:, 1] / z ** 2
            Jr = np.einsum("nab,nbp->nap", dproj, B) / h[:, None, None]
            w = 1.0 / np.sqrt(1.0 + (np.linalg.norm(r, axis=-1) / LOSS_SCALE) ** 2)   # soft-l1 (IRLS)
            H = np.einsum("n,nap,naq->pq", w, Jr, Jr) + lam * np.eye(p)
            g = np.einsum("n,nap,na->p", w, Jr, r) + lam * x
            step = -np.linalg.solve(H, g)
            x += step
            if np.abs(step).max() < 1e-6:
                break
        for m, _ in rows:
            deltas[m] = _basis(ms, m, group) @ x
    after, _ = projected(samples, deltas)
    stats = {}
    comp_before, comp_after = offset_components(samples["px"], truth, perm), offset_components(samples["px"], after, perm)
    for m, name in enumerate(ms.keypoints):
        sel = use[:, m]
        e0 = np.linalg.norm(samples["px"][sel, m] - truth[sel, m], axis=-1) / height[sel]
        e1 = np.linalg.norm(samples["px"][sel, m] - after[sel, m], axis=-1) / height[sel]
        stats[name] = {"observations": int(sel.sum()),
                       "median_before": float(np.median(e0)) if sel.any() else None,
                       "median_after": float(np.median(e1)) if sel.any() else None,
                       "mean_inward_down_before": [_mean(comp_before[sel, m, i]) for i in (0, 1)],
                       "mean_inward_down_after": [_mean(comp_after[sel, m, i]) for i in (0, 1)]}
    return {"deltas": deltas, "stats": stats, "swapped": swapped, "use": use, "frames_found": int(found.sum()),
            "samples": samples, "frames": dict(frames)}


# --- the noise model -------------------------------------------------------------------------

def noise_statistics(samples: dict, ms: MarkerSet, deltas: np.ndarray) -> dict:
    """What training.keypoint_noise models, measured around the corrected markers."""
    perm = ms.mirror_permutation()
    limbs = [ms.index(n) for n in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
    truth, _ = projected(samples, deltas)
    px, conf, hidden = samples["px"], samples["conf"], samples["hidden"]
    found = conf.max(1) > 0
    swapped = swapped_frames(px, truth, found, perm, limbs)
    height = person_height(truth)[:, None, None]
    ok = found[:, None] & np.isfinite(truth).all(-1)
    err = (px - truth) / height
    lag1 = []
    for v in np.unique(samples["view"]):
        sel = (samples["view"] == v) & found
        e = err[sel, :, 0]
        if len(e) > 2:
            lag1.append(np.nanmean([np.corrcoef(e[:-1, m], e[1:, m])[0, 1] for m in range(e.shape[1])
                                    if np.std(e[:, m]) > 0]))
    def robust(x):
        return float(np.median(np.abs(x)) / 0.6745) if len(x) else float("nan")
    vis, hid = ok & ~hidden, ok & hidden
    # A view the detector never finds the person in (a small figure: MediaPipe needs about
    # 140 px of height at 640 x 480) is not a burst of misses: counted apart.
    v = samples["view"]
    seen = np.array([found[v == k].any() for k in range(len(samples["R"]))])
    in_seen = seen[v]
    size = person_height(truth)
    return {
        "frames": len(found), "views": len(samples["R"]),
        "std_visible": robust(err[vis].ravel()), "std_hidden": robust(err[hid].ravel()),
        "conf_visible": float(np.mean(conf[vis])), "conf_hidden": float(np.mean(conf[hid]) if hid.any() else np.nan),
        "hidden_fraction": float(hid.sum() / max(hid.sum() + vis.sum(), 1)),
        "swap_fraction": float(np.mean(swapped[in_seen])), "miss_fraction": float(np.mean(~found[in_seen])),
        "views_never_detected": int((~seen).sum()), "frames_in_views_never_detected": int((~in_seen).sum()),
        "person_height_px_never_detected_max": float(np.nanmax(size[~in_seen])) if (~in_seen).any() else None,
        "person_height_px_detected_min": float(np.nanmin(size[found])) if found.any() else None,
        "correlation": float(np.nanmean(lag1)),
    }


def fitted(measured: dict, base: KeypointNoise = KeypointNoise()) -> KeypointNoise:
    """Noise parameters from measurements (bursts: rate = fraction / burst length)."""
    def keep(value, default):
        return default if not np.isfinite(value) else value
    return replace(base,
                   std_visible=keep(measured["std_visible"], base.std_visible),
                   std_hidden=keep(measured["std_hidden"], base.std_hidden),
                   conf_visible=keep(measured["conf_visible"], base.conf_visible),
                   conf_hidden=keep(measured["conf_hidden"], base.conf_hidden),
                   correlation=float(np.clip(keep(measured["correlation"], base.correlation), 0.0, 0.95)),
                   swap_rate=measured["swap_fraction"] / base.swap_frames,
                   # Clean renders rarely lose the body; real video does (motion blur, clutter),
                   # so keep some misses for the network to ride through.
                   miss_rate=max(measured["miss_fraction"], MIN_MISS_FRACTION) / base.miss_frames)


# --- a rendered take: the marker model measured on it -----------------------------------------

def take_offsets(take_dir, deltas: np.ndarray | None = None, keypoints=None, frames: dict = PARENT_FRAMES) -> dict:
    """Mean (inward, down) offset per keypoint of a rendered take's detections from its true
    markers (gt.npz, camera frame) with the template's raw landmarks and with `deltas`
    (default: the shipped marker model; given deltas turn with `frames` as fit_markers's do);
    the keypoints default to the take's detector cache."""
    from core.detector import detect_cached
    from core.markers import detector_deltas, load_detector_model
    from core.motion import load_motion
    from core.take import load_take
    from core.template import load_template
    take_dir = Path(take_dir)
    take = load_take(take_dir)
    if keypoints is None:
        keypoints, _ = detect_cached(take.video)
    gt = load_motion(take_dir / "gt.npz")
    intr = take.intrinsics(keypoints.width, keypoints.height)
    ms = load_template().marker_set("blazepose33", detector_model=False)
    if deltas is None:
        deltas = detector_deltas("blazepose33", ms.keypoints)
        frames = (load_detector_model("blazepose33") or {}).get("frames", {})
    G, J = gt.forward()
    n = min(len(gt), len(keypoints))
    samples = {"G": G[:n], "J": J[:n], "px": keypoints.pixels[:n], "conf": keypoints.confidence[:n],
               "hidden": occluded(G[:n], J[:n], ms, gt.rest_joints, np.zeros(3)), "view": np.zeros(n, int),
               "R": np.eye(3)[None], "t": np.zeros((1, 3)), "K": np.array([[intr.fx, intr.fy, intr.cx, intr.cy]]),
               "size": np.array([[intr.width, intr.height]]), "joints": ms.joints[None], "offsets": ms.offsets[None],
               "rest_joints": gt.rest_joints[None]}
    perm = ms.mirror_permutation()
    limbs = [ms.index(k) for k in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
    before, _ = projected(samples)
    after, _ = projected(reattached(samples, ms, frames), deltas)
    found = samples["conf"].max(1) > 0
    use = usable(samples, before, swapped_frames(samples["px"], before, found, perm, limbs)) & np.isfinite(before).all(-1)
    out = {"frames": int(found.sum()), "keypoints": list(ms.keypoints)}
    for label, truth in (("before", before), ("after", after)):
        comp = offset_components(samples["px"], truth, perm)
        err = np.linalg.norm(samples["px"] - truth, axis=-1) / person_height(truth)[:, None]
        out[label] = np.array([[_mean(comp[use[:, m], m, i]) for i in (0, 1)] for m in range(len(ms))], dtype=float)
        out[f"{label}_error"] = np.array([_mean(err[use[:, m], m]) for m in range(len(ms))], dtype=float)
    return out


def print_offsets(title: str, keypoints, before, after, err_before=None, err_after=None) -> None:
    print(title)
    print(f"  {'keypoint':18s} {'inward':>8s} {'down':>8s}  ->  {'inward':>8s} {'down':>8s}"
          + ("   |err| before -> after" if err_before is not None else ""))
    def f(x):
        return "       -" if x is None or not np.isfinite(x) else f"{x:+8.4f}"
    for m, name in enumerate(keypoints):
        line = f"  {name:18s} {f(before[m][0])} {f(before[m][1])}  ->  {f(after[m][0])} {f(after[m][1])}"
        if err_before is not None:
            line += f"   {err_before[m]:.4f} -> {err_after[m]:.4f}"
        print(line)


# --- the command -------------------------------------------------------------------------------

def write_marker_model(path: Path, ms: MarkerSet, fit: dict, provenance: dict) -> None:
    model = {
        "marker_set": "blazepose33",
        "detector": "MediaPipe Pose 0.10.21 (BlazePose, model_complexity=1, video mode)",
        "description": "Where the detector places each keypoint on the template body: delta (m) added to "
                       "the landmark's offset in its joint's rest frame (x left, y up, z forward); the "
                       "keypoints in 'frames' are attached to that joint (their joint's parent) and their "
                       "delta turns with it. Fitted by training/calibrate_noise.py on renders of validation "
                       "clips; left and right share one mirrored delta.",
        "provenance": provenance,
        "deltas": {name: [round(float(x), 5) for x in fit["deltas"][m]] for m, name in enumerate(ms.keypoints)},
        "frames": dict(fit["frames"]),
        "residuals": {name: {k: _rounded(v) for k, v in s.items()} for name, s in fit["stats"].items()},
    }
    text = json.dumps(model, indent=2)
    # One line per keypoint's numbers.
    text = re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text)
    text = re.sub(r"\{\s+(\"observations[^{}]*?)\s+\}", lambda m: "{" + re.sub(r"\s+", " ", m.group(1)) + "}", text)
    path.write_text(text + "\n")


def _rounded(v):
    if isinstance(v, float):
        return round(v, 5)
    if isinstance(v, list):
        return [_rounded(x) for x in v]
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=5)
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--samples", type=Path, nargs="+", default=[SAMPLES],
                    help="the renders' detections: written (the first), or read and merged with --refit")
    ap.add_argument("--refit", action="store_true", help="fit from --samples without rendering")
    ap.add_argument("--out", type=Path, default=NOISE_MODEL)
    ap.add_argument("--markers-out", type=Path, default=DETECTOR_MODEL_PATH)
    ap.add_argument("--no-write", action="store_true", help="print the fits, write neither model")
    ap.add_argument("--note", default="", help="a line for the marker model's provenance (how the samples were made)")
    ap.add_argument("--check", type=Path, action="append", default=[], metavar="TAKE",
                    help="a rendered take to measure the shipped marker model on (gt.npz + detected keypoints)")
    args = ap.parse_args(argv)
    from core.template import load_template
    template = load_template()
    ms = template.marker_set("blazepose33", detector_model=False)
    if args.refit:
        samples = load_samples(*args.samples)
    elif args.check and args.no_write:
        samples = None
    else:
        from tqdm import tqdm

        from .sources import catalogue, load_clip
        names = [c.name for c in catalogue() if c.split == "val"][: args.clips]
        clips = [load_clip(c) for c in catalogue() if c.name in names]
        with tqdm(total=len(clips) * args.views, desc="render+detect", unit="view") as bar:
            samples = render_samples(clips, args.views, args.frames, args.seed, lambda d, t: bar.update(d - bar.n),
                                     lambda partial: save_samples(args.samples[0], {**partial, "clips": np.array(names)}))
        samples["clips"] = np.array(names)
        save_samples(args.samples[0], samples)
        print(f"wrote {args.samples[0]} ({len(samples['view'])} frames, {float(samples['seconds']):.0f} s)")
    if samples is not None:
        fit = fit_markers(samples, ms, template.height)
        print_offsets(f"fit data ({fit['frames_found']} frames with a detection, {len(samples['R'])} views): "
                      "mean offset detected - projected (person heights)", ms.keypoints,
                      [fit["stats"][k]["mean_inward_down_before"] for k in ms.keypoints],
                      [fit["stats"][k]["mean_inward_down_after"] for k in ms.keypoints],
                      [fit["stats"][k]["median_before"] or np.nan for k in ms.keypoints],
                      [fit["stats"][k]["median_after"] or np.nan for k in ms.keypoints])
        print("deltas (mm, joint frame x left, y up, z forward):")
        for m, name in enumerate(ms.keypoints):
            print(f"  {name:18s} " + " ".join(f"{1000 * x:+6.1f}" for x in fit["deltas"][m]))
        own = fit_markers(samples, ms, template.height, frames={})
        comparison = {k: {"own_frame": own["stats"][k]["median_after"], f"{f}_frame": fit["stats"][k]["median_after"]}
                      for k, f in PARENT_FRAMES.items()}
        print("median error after the fit, delta turning with the keypoint's joint / its parent:")
        for k, c in comparison.items():
            print(f"  {k:18s} " + "  ".join(f"{f} {v:.4f}" for f, v in c.items()))
        measured = noise_statistics(fit["samples"], ms, fit["deltas"])
        raw = noise_statistics(samples, ms, np.zeros_like(fit["deltas"]))
        print(f"std_visible around the raw landmarks {raw['std_visible']:.4f}, around the fitted markers "
              f"{measured['std_visible']:.4f}")
        for k, v in measured.items():
            print(f"{k:16s} {v:.4f}" if isinstance(v, float) else f"{k:16s} {v}")
        if not args.no_write:
            conditions = [json.loads(c) for c in samples["conditions"]]
            provenance = {
                "date": datetime.date.today().isoformat(),
                "command": "python -m training.calibrate_noise " + " ".join(
                    a for a in (argv if argv is not None else sys.argv[1:]) if a not in (args.note, "--note")),
                "frames": len(samples["view"]), "frames_detected": fit["frames_found"],
                "views": len(samples["R"]),
                "clips": sorted({str(c) for c in samples["clips"]}),
                "split": "val",
                "cameras": "training.cameras.capture_cameras (0.8-2.0 m high, pitch -15..+10 deg, 2.5-7 m, "
                           "40-75 deg fov, all around)",
                "bodies": f"template height x{BODY_HEIGHTS[0]}-{BODY_HEIGHTS[1]} (training.body_shape)",
                "dressing": "hybridcap_addon.render.PALETTES, a textured backdrop in "
                            f"{int(100 * BACKDROP_FRACTION)} % of the views",
                "loss": f"soft-l1, scale {LOSS_SCALE} person heights; ridge {RIDGE}; confidence > {MIN_CONFIDENCE}, "
                        "visible (training.occlusion), inside the image, no left/right swap",
                "render_and_detect_seconds_summed_over_runs": round(float(samples["seconds"]), 1),
                "bodies_rendered": {"palettes": sorted({c["palette"] for c in conditions}),
                                    "backdrop_views": sum(c["backdrop_seed"] is not None for c in conditions)},
            }
            if args.note:
                provenance["note"] = args.note
            provenance["frame_choice"] = {"median_error_after": comparison,
                                          "rule": "shoulders and hips turn with the torso (PARENT_FRAMES)"}
            write_marker_model(args.markers_out, ms, fit, provenance)
            print(f"wrote {args.markers_out}")
            model = fitted(measured)
            model.save(args.out, **measured, marker_model=str(Path(args.markers_out).name),
                       std_visible_raw_landmarks=raw["std_visible"], std_hidden_raw_landmarks=raw["std_hidden"])
            print(f"wrote {args.out}")
    for take in args.check:
        r = take_offsets(take)
        print_offsets(f"{take} ({r['frames']} frames): mean offset detected - projected (person heights), "
                      "raw landmarks -> marker model", r["keypoints"], r["before"], r["after"],
                      r["before_error"], r["after_error"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
