# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch capture: a take folder -> a .blend with the rig, the baked action and
the preview (and optionally an overlay video). One `main(argv) -> int` serves

    blender -c hybridcap capture TAKE --out shot.blend          (register_cli_command)
    blender -b --python-exit-code 1 --python-expr "import bl_ext.user_default.hybridcap.hybridcap_addon.batch as b, sys; sys.exit(b.main(sys.argv[sys.argv.index('--') + 1:]))" -- capture TAKE --out shot.blend
    hybridcap bake capture TAKE --out shot.blend               (pip's bpy module)

Exit status 0 on success, 1 when the take cannot be captured (the reason is
printed and no .blend is written), 2 on bad arguments, 130 when stopped
(Ctrl-C, SIGTERM). Outputs are written to a temporary file beside them and
renamed into place; an existing file is replaced only with --force.
"""
import argparse
import sys
import time
from pathlib import Path

import bpy

from ..core.cli import add_smooth_argument
from ..core.errors import Cancelled, HybridCapError


def build_parser():
    from ..core.bone_maps import preset_list
    ap = argparse.ArgumentParser(prog="hybridcap", description="HybridCap batch capture (Blender)")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("capture", help="capture a take folder and save a .blend with the baked action")
    p.add_argument("take", help="take folder (with take.json)")
    p.add_argument("--out", required=True, help=".blend to write")
    body = p.add_mutually_exclusive_group()
    body.add_argument("--template", help="a scanned body mesh (.obj, .ply, .stl, .glb, .fbx) to rig; "
                                         "default: the shipped template body")
    body.add_argument("--character", help="a rigged character to bake onto: .fbx, .glb/.gltf (Blender's own "
                                          "importers) or .blend (its objects appended)")
    p.add_argument("--bone-map", help="with --character: a bone-map preset (" + preset_list() + ") or a saved "
                                      "map (.json); default: detected from the bone names")
    p.add_argument("--overlay", help="also render the overlay: an .mp4 file or a folder for PNG frames")
    p.add_argument("--overlay-percent", type=int, default=100, help="overlay size, percent of the video's")
    p.add_argument("--mode", choices=("offline", "streaming"), default="offline")
    add_smooth_argument(p)
    p.add_argument("--name", help="action name (default: the take folder's name)")
    p.add_argument("--frame-start", type=int, default=1)
    p.add_argument("--frame", choices=("world", "camera"), default="world",
                   help="world: the motion on the floor the capture found (up from the IMUs' gravity); "
                        "camera: as the camera saw it, the camera at the origin")
    p.add_argument("--motion", help="also write the captured Motion (.npz)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    return ap


class _Progress:
    """Progress lines every 2 s (a log, not a terminal bar: batch output is often piped)."""

    def __init__(self, stages=("detect", "refine")):
        self._last, self._total, self._stages = -1.0, None, list(stages)

    def __call__(self, done, total):
        if total != self._total:
            self._total = total
            self._stage = self._stages.pop(0) if len(self._stages) > 1 else self._stages[0]
        now = time.perf_counter()
        if done == total or now - self._last > 2.0:
            print(f"  {self._stage} {done}/{total}", file=sys.stderr, flush=True)
            self._last = now


def capture_to_blend(args) -> dict:
    from ..core.capture import capture
    from ..core.take import load_take
    from . import shot

    from ..core.atomic import check_writable

    out = Path(args.out)
    if out.suffix != ".blend":
        raise HybridCapError(f"--out must be a .blend file: {out}")
    # Every output is checked before the work: folders created, nothing replaced without --force.
    check_writable(out, args.force, ".blend file")
    if args.motion:
        check_writable(args.motion, args.force, "motion file")
    if args.overlay and Path(args.overlay).suffix.lower() == ".mp4":
        check_writable(args.overlay, args.force, "overlay video")
    take = load_take(args.take)
    t0 = time.perf_counter()
    bpy.ops.wm.read_homefile(use_empty=True)
    context = bpy.context
    rig = body = None
    if args.template:
        from . import rig_scan
        scanned = rig_scan.rig_scanned_file(context, args.template)
        rig, body = scanned.rig, scanned.body
    bone_map = None
    if args.character:                         # imported and checked before the capture: a rig the bake
        from ..core.bone_maps import bone_map_argument   # cannot take is refused (exit 1) up front
        from . import bake, character
        bone_map = bone_map_argument(args.bone_map)
        rig = character.import_character(args.character, bone_map)
        print(f"  character {rig.name!r}: {bake.check_rig(rig, bone_map).describe()}")
    elif args.bone_map:
        raise HybridCapError("--bone-map goes with --character")
    result = capture(take, args.mode, progress=_Progress(), body=body, smooth_s=args.smooth)
    for note in result.notes:
        print(f"  {note}")
    name = args.name or take.root.resolve().name
    s = shot.build_shot(context, result, name, take.video, rig, args.frame_start, bone_map=bone_map, body=body,
                        frame=args.frame)
    for line in (s.bake.messages()[1:] if args.character else ()):
        print(f"  {line}")
    if args.motion:
        result.motion.save(args.motion)
    _save_blend(out)
    print(f"wrote {out}: action {s.bake.action.name!r} on {s.rig.name!r}, frames "
          f"{s.bake.frame_start:g}-{s.bake.frame_end:g}, {result.frames} frames captured at "
          f"{result.fps_achieved:.0f} frames/s (network + refiner), {time.perf_counter() - t0:.1f} s in all")
    if result.no_person:
        print(f"  no person in {len(result.no_person)} frames (first {result.no_person[:10]})")
    if args.overlay:
        from . import overlay_render
        if s.clip is None:
            raise HybridCapError("the take has no video to put behind the overlay")
        context.scene.render.resolution_percentage = max(1, min(100, args.overlay_percent))
        # Rendered beside it and renamed into place (a video, or a PNG folder whole).
        overlay_render.render_overlay(context.scene, s.clip, args.overlay, progress=_Progress(["overlay"]),
                                      quiet=True)
        print(f"wrote overlay {args.overlay}")
    return {"shot": s, "result": result}


def _save_blend(out: Path) -> None:
    """Save the .blend to a temporary file beside `out`, then rename it into place: a kill,
    a full disk or a failed save never leaves a half-written or lost .blend."""
    from ..core.atomic import atomic_path
    from ..core.errors import InputError
    with atomic_path(out) as tmp:
        tmp.unlink()                     # Blender would keep the empty placeholder as a .blend1 backup
        try:
            bpy.ops.wm.save_as_mainfile(filepath=str(tmp.resolve()), check_existing=False, copy=True)
        except RuntimeError as exc:      # Blender reports a failed save (read-only, disk full) this way
            raise InputError(f"Blender could not save the file ({str(exc).strip().splitlines()[-1][:160]})",
                             path=str(out)) from None
        if not tmp.is_file():
            raise InputError("Blender did not write the file", path=str(out))


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:                  # argparse exits; a CLI command must return
        return int(exc.code or 0)
    try:
        capture_to_blend(args)
    except (KeyboardInterrupt, Cancelled):
        print("hybridcap: stopped", file=sys.stderr)
        return 130
    except HybridCapError as exc:
        print(f"hybridcap: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"hybridcap: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0
