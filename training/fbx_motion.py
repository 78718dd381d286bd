"""FBX mocap clips (keijiro/CMUMocap's "Neo" rig) as a SourceMotion, read through pip's bpy.

Blender's FBX importer does the reading; it runs in a child process
(`python -m training.fbx_motion CLIP.fbx --rest Base.fbx --out OUT.npz`), so an import
never touches the caller's Blender state and a crash inside the importer is one
clear error naming the file. The child samples every frame of the clip's action:
each bone's world matrix (the armature object's own 90 degree X rotation and 0.01
scale included), taken from Blender's Z-up world into core's Y-up and to metres.

Rotations are given relative to the rig's T-pose, so the rest pose is the T-pose
and a joint map can use reference='rest'. The clips' own rest (bind) pose is not a
T-pose (arms down, the pose of a frame); `Base.fbx` is the same rig alone in a T-pose.
Its bones' node frames are those of the clips' bones (their rest matrices map
each bone's child offsets onto each other to 0.03 degrees), so a bone's rotation from
the T-pose is R(t) @ R_T^T, with R_T the bone's world rotation in Base.fbx. The T-pose
joint positions are the clip's own bone offsets (its lengths) chained along Base's
rest frames. One point is added per hand, `<hand bone>_end`, a seventh of the
forearm's length beyond the wrist along the T-pose forearm (the template's hand
joint; the rig has no finger bones).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from core.errors import InputError
from core.frames import ZUP_TO_YUP
from core.motion_io.source import SourceMotion

REPO = Path(__file__).resolve().parents[1]
HAND_END = {"Neo_LeftHand": "Neo_LeftForeArm", "Neo_RightHand": "Neo_RightForeArm"}   # hand bone: its forearm
HAND_FRACTION = 1.0 / 7.0


def read_fbx_motion(path, rest_fbx, timeout: float = 600.0) -> SourceMotion:
    """The clip at `path` sampled frame by frame, with the T-pose rig `rest_fbx` as its rest pose.

    Runs Blender's importer in a child process; any failure there is an InputError naming the file."""
    path, rest_fbx = Path(path), Path(rest_fbx)
    for p in (path, rest_fbx):
        if not p.is_file():
            raise InputError("no such FBX file", path=str(p))
    with tempfile.TemporaryDirectory(prefix="hybridcap-fbx-") as tmp:
        out = Path(tmp) / "motion.npz"
        # A throw-away Blender user folder: reading a clip never touches a real configuration.
        env = {**os.environ, "BLENDER_USER_RESOURCES": str(Path(tmp) / "blender-user")}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in [env.get("PYTHONPATH")] if p])
        cmd = [sys.executable, "-m", "training.fbx_motion", str(path), "--rest", str(rest_fbx), "--out", str(out)]
        try:
            done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            raise InputError(f"Blender's FBX importer did not finish within {timeout:.0f} s", path=str(path)) from None
        if done.returncode != 0 or not out.exists():
            lines = [ln for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
            why = next((ln.split("fbx_motion: ", 1)[1] for ln in reversed(lines) if "fbx_motion: " in ln),
                       lines[-1] if lines else f"exit status {done.returncode}")
            raise InputError(f"could not read the FBX clip ({why})", path=str(path))
        with np.load(out, allow_pickle=False) as d:
            return SourceMotion([str(n) for n in d["names"]], d["parents"], d["positions"], d["rotations"],
                                float(d["fps"]), str(path), d["rest_positions"],
                                {"frames": [int(d["frame_start"]), int(d["frame_end"])]})


# ---- the child process (imports bpy) ----

class _Failure(Exception):
    pass


def _import_armature(bpy, path: Path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        result = bpy.ops.import_scene.fbx(filepath=str(path))
    except Exception as exc:        # the importer raises RuntimeError on a bad file, others on worse
        raise _Failure(f"Blender's FBX importer failed on {path}: {str(exc).strip().splitlines()[-1]}") from None
    if "FINISHED" not in result:
        raise _Failure(f"Blender's FBX importer did not finish on {path} ({', '.join(result)})")
    arms = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(arms) != 1:
        raise _Failure(f"{path} holds {len(arms)} armatures, expected one")
    return arms[0]


def _rotation_and_position(M) -> tuple[np.ndarray, np.ndarray]:
    """A Blender world matrix (with scale) -> rotation and position in core's Y-up world."""
    R = np.array(M.to_3x3().normalized(), dtype=np.float64)
    return ZUP_TO_YUP @ R, ZUP_TO_YUP @ np.array(M.translation, dtype=np.float64)


def _sample(clip: Path, rest: Path) -> dict:
    import bpy

    base = _import_armature(bpy, rest)
    R_T = {b.name: _rotation_and_position(base.matrix_world @ b.matrix_local)[0] for b in base.data.bones}

    arm = _import_armature(bpy, clip)
    scene = bpy.context.scene
    action = arm.animation_data.action if arm.animation_data else None
    if action is None:
        raise _Failure(f"{clip} has no animation on its armature {arm.name!r}")
    bones = list(arm.data.bones)
    names = [b.name for b in bones]
    missing = [n for n in names if n not in R_T]
    if missing:
        raise _Failure(f"{clip}: bones {', '.join(missing)} are not in the T-pose rig {rest}")
    index = {n: i for i, n in enumerate(names)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    if any(p >= i for i, p in enumerate(parents)):
        raise _Failure(f"{clip}: bones are not listed parents first")

    # The T-pose: the clip's own bone offsets (in each parent's frame) chained along Base's rest frames.
    rest_R, rest_P = zip(*(_rotation_and_position(arm.matrix_world @ b.matrix_local) for b in bones))
    P_T = np.zeros((len(bones), 3))
    for i, p in enumerate(parents):
        if p >= 0:
            offset = rest_R[p].T @ (rest_P[i] - rest_P[p])
            P_T[i] = P_T[p] + R_T[names[p]] @ offset
        else:
            P_T[i] = rest_P[i]
    T = np.stack([R_T[n] for n in names])

    start, end = (round(f) for f in action.frame_range)
    fps = scene.render.fps / scene.render.fps_base
    if end <= start or not fps > 0:
        raise _Failure(f"{clip}: action {action.name!r} has frames {start}-{end} at {fps} fps")
    pose_bones = [arm.pose.bones[n] for n in names]
    F, S = end - start + 1, len(bones)
    R = np.empty((F, S, 3, 3))
    P = np.empty((F, S, 3))
    W = arm.matrix_world
    for k, f in enumerate(range(start, end + 1)):
        scene.frame_set(f)
        for i, pb in enumerate(pose_bones):
            R[k, i], P[k, i] = _rotation_and_position(W @ pb.matrix)
    R = R @ np.swapaxes(T, -1, -2)[None]              # from the T-pose: identity there
    if not (np.isfinite(R).all() and np.isfinite(P).all()):
        raise _Failure(f"{clip}: the sampled motion holds NaN or infinite values")

    # Hand end points, moving with the hand bones.
    for hand, fore in HAND_END.items():
        if hand in index and fore in index:
            h, e = index[hand], index[fore]
            d = (P_T[h] - P_T[e]) * HAND_FRACTION
            names.append(hand + "_end")
            parents.append(h)
            P_T = np.vstack([P_T, P_T[h] + d])
            P = np.concatenate([P, (P[:, h] + R[:, h] @ d)[:, None]], 1)
            R = np.concatenate([R, R[:, h, None]], 1)
    return {"names": np.array(names), "parents": np.array(parents), "positions": P, "rotations": R,
            "rest_positions": P_T, "fps": np.float64(fps), "frame_start": start, "frame_end": end}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="sample an FBX clip's armature (run by read_fbx_motion)")
    ap.add_argument("clip", type=Path)
    ap.add_argument("--rest", type=Path, required=True, help="the same rig in a T-pose (Base.fbx)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        data = _sample(args.clip, args.rest)
    except _Failure as exc:
        print(f"fbx_motion: {exc}", file=sys.stderr)
        return 1
    with open(args.out, "wb") as f:
        np.savez(f, **data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
