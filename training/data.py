"""Training batches from the synthetic dataset: one camera's view of a sequence.

The network input is assembled with core.features (the product's own code),
so training and capture feed the network identically. Targets are expressed
in that camera's frame; all stored views stay available for the paper's
multi-view reprojection loss.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np
import torch

from core.calibration import camera_from_world_tilt, tilt_from_up
from core.camera import Intrinsics, canonicalize, turned_view
from core.features import assemble
from core.imu_sites import SITE_NAMES, subset
from core.kinematics import forward_kinematics
from core.rotations import axis_angle_to_matrix

from .dataset import iter_sequences


def level_turn(R: np.ndarray) -> np.ndarray:
    """Q for a camera with world -> camera rotation R (Y-up world): the level camera's axes at
    the same centre -> this camera's (core.calibration.camera_from_world_tilt of its pitch and
    roll), what core.capture.TakeInputs.view is for a take with a true calibration."""
    return camera_from_world_tilt(*tilt_from_up(R @ np.array([0.0, 1.0, 0.0])))


def view_arrays(seq: dict, view: int, num_imus: int, start: int = 0, length: int | None = None,
                level: bool = False) -> dict:
    """Numpy arrays of one view of one sequence (frames start:start+length). level: the view
    as the capture's stages see it, its camera levelled (level_turn; inputs and targets in
    the level camera's frame)."""
    sl = slice(start, None if length is None else start + length)
    R, t, K = seq["cam_R"][view].astype(np.float64), seq["cam_t"][view].astype(np.float64), seq["cam_K"][view]
    Q = level_turn(R) if level else np.eye(3)
    R, t = Q.T @ R, Q.T @ t
    w, h = seq["image_size"][view]
    intr = Intrinsics.from_matrix(K, int(w), int(h))
    local = axis_angle_to_matrix(seq["poses"][sl].astype(np.float64))
    rest = seq["rest_joints"].astype(np.float64)
    joints_w = seq["joints"][sl].astype(np.float64)
    local_cam = local.copy()
    local_cam[:, 0] = R @ local[:, 0]
    G, _ = forward_kinematics(local_cam, rest)
    joints_c = joints_w @ R.T + t
    sites = [SITE_NAMES.index(s) for s in subset(str(num_imus))] if num_imus else []
    ori_all = R @ seq["imu_ori"][sl].astype(np.float64)
    acc_all = seq["imu_acc"][sl].astype(np.float64) @ R.T
    kp = seq["kp_pixels"][view, sl].astype(np.float64)
    conf = seq["kp_conf"][view, sl].astype(np.float64)
    x = assemble(turned_view(canonicalize(kp, intr), Q), conf, ori_all[:, sites], acc_all[:, sites], seq["key_bones"])
    # Other views, expressed relative to this camera: x_u = R_u R^T (x - t) + t_u.
    R_rel = seq["cam_R"].astype(np.float64) @ R.T
    t_rel = seq["cam_t"].astype(np.float64) - np.einsum("vab,b->va", R_rel, t)
    return {
        "x": x, "rest": rest, "joints": joints_c - joints_c[:, :1], "root": joints_c[:, 0],
        "local": local_cam, "global": G, "imu_ori": ori_all, "imu_acc": acc_all,
        "views_K": seq["cam_K"].astype(np.float64), "views_R": R_rel, "views_t": t_rel,
        "views_px": seq["kp_pixels"][:, sl].astype(np.float64), "views_conf": seq["kp_conf"][:, sl].astype(np.float64),
        "views_size": seq["image_size"].astype(np.float64),
    }


def batches(data_dir, batch_size: int, length: int, num_imus: int, rng: np.random.Generator,
            rank: int = 0, world: int = 1, level: bool = False) -> Iterator[dict]:
    """Random crops of random views, batch_size at a time (one pass over the data).
    With several processes (DistributedDataParallel) each takes every world-th sequence.
    level: each view levelled (view_arrays)."""
    buf = []
    for k, seq in enumerate(iter_sequences(data_dir, rng)):
        if k % world != rank:
            continue
        T = len(seq["poses"])
        start = int(rng.integers(0, T - length + 1)) if T > length else 0
        buf.append(view_arrays(seq, int(rng.integers(len(seq["cam_R"]))), num_imus, start, length, level))
        if len(buf) == batch_size:
            yield collate(buf)
            buf = []
    if buf:
        yield collate(buf)


def collate(items: list[dict]) -> dict:
    return {k: torch.as_tensor(np.stack([it[k] for it in items]), dtype=torch.float32) for k in items[0]}
