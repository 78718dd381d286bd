"""Bake speed: a 3,600-frame Motion onto the 24-bone template rig as a new action
(the retarget math in core plus writing 24 x 4 + 3 curves with foreach_set).

    .venv/bin/python benchmarks/bench_bake.py [--frames 3600] [--repeats 5]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3600)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    import numpy as np

    from hybridcap_addon.headless import addon_module, enable_extension
    enable_extension()
    import bpy

    from core.motion import Motion
    from core.template import load_template
    from helpers import random_local_rotations
    bake, template_rig = addon_module("bake"), addon_module("template_rig")
    template = load_template()
    rng = np.random.default_rng(0)
    motion = Motion(random_local_rotations(rng, args.frames, 1.0), rng.normal(size=(args.frames, 3)) * 0.1,
                    60.0, template.rest_joints)
    bpy.ops.wm.read_homefile(use_empty=True)
    rig = template_rig.create_armature(bpy.context, template)
    times = []
    for i in range(args.repeats):
        t = time.perf_counter()
        res = bake.bake_motion(rig, motion, f"bench_{i}")
        times.append(time.perf_counter() - t)
    keys = sum(len(fc.keyframe_points) for fc in res.action.layers[0].strips[0].channelbag(res.action.slots[0]).fcurves)
    print(f"bake {args.frames} frames x 24 bones ({keys} keys): median {np.median(times):.3f} s, "
          f"best {min(times):.3f} s over {args.repeats} runs (target < 0.5 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
