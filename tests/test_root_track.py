"""The pelvis over a take: per-frame normal equations fused by a filter and a smoother."""
import numpy as np
import pytest

from core.root_solve import root_normal_equations, solve_root
from core.root_track import track_root


def _scene(frames=240, fps=60.0, seed=0, depth_noise=0.08):
    """A pelvis moving smoothly 4 m away; markers around it whose depth is wrong by a
    random amount each frame (the network's pose error), seen exactly in 2D."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    root = np.stack([0.5 * np.sin(1.3 * t), 0.1 * np.sin(2.1 * t), 4.0 + 0.6 * np.sin(0.9 * t)], 1)
    rel = rng.normal(scale=0.25, size=(1, 12, 3)).repeat(frames, 0)
    seen = root[:, None] + rel
    uv = seen[..., :2] / seen[..., 2:]
    # The pose the solve sees is off in depth per frame (markers pushed along their rays).
    wrong = rel + rng.normal(scale=depth_noise, size=(frames, 1, 1)) * np.array([0.0, 0.0, 1.0]) \
        + rng.normal(scale=0.01, size=rel.shape)
    return root, wrong, uv, np.ones(uv.shape[:2]), fps, rel


def _acc(x, fps):
    return (x[2:] - 2 * x[1:-1] + x[:-2]) * fps ** 2


def test_normal_equations_give_the_per_frame_least_squares():
    root, _, uv, conf, _, rel = _scene()
    np.testing.assert_allclose(solve_root(rel, uv, conf), root, atol=1e-9)      # the exact pose
    conf[5, :9] = 0.0                                  # too few keypoints: nearest solved frame
    out = solve_root(rel, uv, conf)
    np.testing.assert_allclose(out[5], out[4])
    H, g = root_normal_equations(rel, uv, conf)
    assert not H[5].any() and not g[5].any()


@pytest.mark.parametrize("mode", ["offline", "streaming"])
def test_tracking_removes_frame_to_frame_jumps_and_keeps_the_path(mode):
    root, rel, uv, conf, fps, _ = _scene()
    per_frame = solve_root(rel, uv, conf)
    H, g = root_normal_equations(rel, uv, conf)
    tracked = track_root(H, g, fps, mode, start=per_frame[0])
    acc_err = lambda r: np.percentile(np.linalg.norm(_acc(r, fps) - _acc(root, fps), axis=1), 99)  # noqa: E731
    assert acc_err(per_frame) > 500.0                       # the per-frame solve jumps
    # Offline: within a body's accelerations; streaming (past frames only) a
    # seventh of the jumps or less.
    assert acc_err(tracked) < (15.0 if mode == "offline" else 0.15 * acc_err(per_frame)), acc_err(tracked)
    err = np.linalg.norm(tracked - root, axis=1)[30:]
    assert np.median(err) < np.median(np.linalg.norm(per_frame - root, axis=1)[30:])
    assert np.median(err) < 0.05, np.median(err)


def test_frames_without_keypoints_are_bridged():
    root, rel, uv, conf, fps, _ = _scene(depth_noise=0.02)
    conf[100:130] = 0.0
    H, g = root_normal_equations(rel, uv, conf)
    tracked = track_root(H, g, fps, "offline", start=root[0])
    gap = np.linalg.norm(tracked[100:130] - root[100:130], axis=1)
    assert gap.max() < 0.25, gap.max()                     # 0.5 s bridged by the motion around it
    assert np.all(np.isfinite(tracked))
