"""Speed of the capture stages after detection: network and refiner, streaming and offline.

    .venv/bin/python benchmarks/bench_pipeline.py [--frames 300] [--offline-frames 3600] [--weights NET.npz] [--fps 60]

Builds a synthetic sequence (a dancing template in front of a camera, with
4 IMUs), runs the shipped network and the refiner through core.capture's
stages (run_network, solve_pelvis, run_refiner), and prints ms/frame for
each stage in streaming mode on one CPU thread, and seconds for an offline
capture. Detection (MediaPipe) is timed by bench_detector.py. Streaming solves the frames of
1/15 s side by side (core.refiner), so the per-frame cost depends on the frame rate: --fps 30
(a 30 fps video's keypoints) gives batches of 2 instead of 4.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

import numpy as np

from core.acceleration import span_frames
from core.calibration import Calibration
from core.camera import Intrinsics
from core.capture import TakeInputs, network_accelerations, run_network, run_refiner, solve_pelvis
from core.imu_resample import FrameImu
from core.imu_sites import SITE_NAMES, subset
from core.keypoints import Keypoints
from core.kinematics import forward_kinematics
from core.network import NETWORK_PATH, HybridCapNetwork
from core.refiner import RefinerConfig
from core.rotations import axis_angle_to_matrix, matrix_to_quat
from core.template import load_template


def sequence(frames: int, template, fps: float = 60.0):
    t = np.arange(frames) / fps
    aa = np.zeros((frames, 24, 3))
    aa[:, 16, 2] = -0.6 + 0.6 * np.sin(3 * t)
    aa[:, 19, 1] = 0.8 + 0.5 * np.sin(2 * t)
    aa[:, 4, 0] = 0.5 + 0.4 * np.sin(4 * t)
    aa[:, 0] = [np.pi, 0.0, 0.0]
    local = axis_angle_to_matrix(aa)
    root = np.stack([0.2 * np.sin(t), 0.1 * np.cos(t), 4.0 + 0.0 * t], 1)
    rest = template.rest_joints
    G, J = forward_kinematics(local, rest - rest[0])
    return local, root, G, J + root[:, None]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--offline-frames", type=int, default=3600)
    ap.add_argument("--solver", choices=("lm", "scipy"), default="lm")
    ap.add_argument("--workers", type=int, default=2, help="offline: processes (windows of the sequence)")
    ap.add_argument("--weights", type=Path, default=NETWORK_PATH, help="the network (default: the shipped one)")
    ap.add_argument("--fps", type=float, default=60.0, help="frame rate of the keypoints and IMU frames")
    args = ap.parse_args(argv)
    template = load_template()
    net = HybridCapNetwork(args.weights)
    obs_sites, all_sites = template.imu_sites(subset(4)), template.imu_sites(SITE_NAMES)
    fps = args.fps
    config = RefinerConfig(fps=fps, solver=args.solver, workers=args.workers)

    def inputs_for(frames: int) -> TakeInputs:
        """The sequence as capture's first stage would hand it on: keypoints on the Z=1 plane
        (unit intrinsics), IMUs calibrated to the camera frame (identity calibration)."""
        _, _, G, J = sequence(frames, template, fps)
        P = template.marker_set("blazepose33").positions(G, J)
        kp = Keypoints("blazepose33", P[..., :2] / P[..., 2:], np.ones(P.shape[:2]), 2, 2, fps, "synthetic")
        acc = network_accelerations(G, J, all_sites, fps, span_frames(fps))[:, [SITE_NAMES.index(s) for s in obs_sites.names]]
        imu = FrameImu(obs_sites.names, matrix_to_quat(G[:, obs_sites.bones]), acc, np.ones((frames, 4), bool))
        calib = Calibration(np.eye(3), {s: np.eye(3) for s in obs_sites.names})
        return TakeInputs(kp, Intrinsics(1.0, 1.0, 0.0, 0.0, 2, 2), calib, imu, template)

    def run(frames, streaming):
        inputs = inputs_for(frames)
        mode = "streaming" if streaming else "offline"
        t0 = time.perf_counter()
        out = run_network(net, inputs, mode)
        t_net = time.perf_counter() - t0
        t1 = time.perf_counter()
        run_refiner(out, solve_pelvis(out, inputs, mode), inputs, config, mode)
        return t_net, time.perf_counter() - t1

    t_net, t_ref = run(args.frames, True)
    print(f"solver {args.solver}; {fps:g} fps; streaming, {args.frames} frames, 1 thread: network {1000 * t_net / args.frames:.2f} ms/frame, "
          f"refiner {1000 * t_ref / args.frames:.2f} ms/frame, total {1000 * (t_net + t_ref) / args.frames:.2f} ms/frame "
          f"({args.frames / (t_net + t_ref):.0f} fps)")
    if args.offline_frames:
        t_net, t_ref = run(args.offline_frames, False)
        print(f"offline, {args.offline_frames} frames, {args.workers} worker(s): network {t_net:.1f} s, refiner {t_ref:.1f} s, "
              f"total {t_net + t_ref:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
