import tracemalloc

import numpy as np
import pytest
from helpers import random_clips, random_local_rotations

from core.imu_sites import SITE_NAMES
from core.kinematics import forward_kinematics
from core.motion import Motion
from core.poses import canonical_pose
from core.rotations import angle_between, axis_rotation
from core.skeleton import JOINT_INDEX, KEY_BONE_NAMES, key_bone_lengths
from training import augment
from training.dataset import GenerationConfig, generate, iter_sequences, read_index, sequence_count
from training.imu_synth import ImuNoise, synthesize_acceleration, synthesize_imus


def test_acceleration_of_a_circle_and_a_parabola():
    fps, t = 60.0, np.arange(600) / 60.0
    w, r = np.pi, 1.5                                     # half a turn per second
    circle = np.stack([r * np.cos(w * t), r * np.sin(w * t), np.zeros_like(t)], 1)
    acc = synthesize_acceleration(circle, fps)[4:-4]
    truth = -w ** 2 * circle[4:-4]
    assert np.max(np.linalg.norm(acc - truth, axis=1) / np.linalg.norm(truth, axis=1)) < 0.01
    g = np.array([0.3, -9.81, 0.0])
    parabola = 0.5 * t[:, None] ** 2 * g + t[:, None] * [1.0, 4.0, 0.5]
    acc = synthesize_acceleration(parabola, fps)
    np.testing.assert_allclose(acc, np.broadcast_to(g, acc.shape), atol=1e-8)   # exact for a quadratic


def test_virtual_imu_on_a_spinning_body(template, rng):
    """The root spins on the spot: a sensor at radius r feels w^2 r towards the axis."""
    fps, F, w = 60.0, 240, 2.0
    t = np.arange(F) / fps
    local = np.broadcast_to(canonical_pose("tpose"), (F, 24, 3, 3)).copy()
    local[:, 0] = axis_rotation(1, w * t)
    G, J = forward_kinematics(local, template.rest_joints)
    sites = template.imu_sites(SITE_NAMES)
    ori, acc = synthesize_imus(G, J, sites, fps, rng, ImuNoise(0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(ori, sites.orientations(G), atol=1e-12)
    P = sites.positions(G, J)
    radial = (P - J[:, :1])[..., [0, 2]]                   # from the vertical axis through the pelvis
    expected = -w ** 2 * radial
    got = acc[4:-4][..., [0, 2]]
    rel = np.linalg.norm(got - expected[4:-4], axis=-1) / np.maximum(np.linalg.norm(expected[4:-4], axis=-1), 1e-9)
    assert np.median(rel) < 0.01
    noisy_ori, _ = synthesize_imus(G, J, sites, fps, rng, ImuNoise(mount_deg=3.0, ori_deg=1.0))
    err = np.degrees(angle_between(noisy_ori, sites.orientations(G)))
    assert 0.5 < err.mean() < 8.0


def test_mirror_and_heading(template, rng):
    local = random_local_rotations(rng, 5, max_angle=0.8)
    m = Motion(local, rng.normal(size=(5, 3)), 60.0, template.rest_joints)
    J = m.joints
    Jm = augment.mirror(m).joints
    from core.skeleton import MIRROR
    np.testing.assert_allclose(Jm, (J * [-1, 1, 1])[:, MIRROR], atol=2e-3)    # the template is symmetric to 1 mm
    np.testing.assert_allclose(augment.mirror(augment.mirror(m)).joints, J, atol=1e-9)
    Jh = augment.rotate_heading(m, 0.7).joints
    np.testing.assert_allclose(Jh, J @ axis_rotation(1, 0.7).T, atol=1e-9)


def test_time_scale_and_body(template, rng):
    m = Motion(random_local_rotations(rng, 121, max_angle=0.5), np.zeros((121, 3)), 60.0, template.rest_joints)
    fast = augment.time_scale(m, 2.0)
    assert len(fast) == 61
    np.testing.assert_allclose(fast.local_rots[10], m.local_rots[20], atol=1e-9)
    body = augment.scale_body(template.rest_joints, 1.1, {"upper_arm": 1.05})
    kb = dict(zip(KEY_BONE_NAMES, key_bone_lengths(body) / key_bone_lengths(template.rest_joints)))
    assert kb["upper_arm"] == pytest.approx(1.155) and kb["lower_leg"] == pytest.approx(1.1)
    for _ in range(20):
        ratio = key_bone_lengths(augment.random_body(rng, template.rest_joints)) / key_bone_lengths(template.rest_joints)
        assert np.all((ratio > 0.8) & (ratio < 1.22))


def test_generation_is_deterministic_and_streams(template, tmp_path, rng):
    clips = random_clips(template, rng)
    cfg = GenerationConfig(seq_len=60, stride=30, views=3, copies=2, per_shard=3, seed=7, time_scale=(1.0, 1.0))
    a = generate(clips, tmp_path / "a", cfg)
    b = generate(clips, tmp_path / "b", cfg)
    assert a["sequences"] == b["sequences"] == 2 * 2 * 4 and len(a["shards"]) == 6
    for sa, sb in zip(iter_sequences(tmp_path / "a"), iter_sequences(tmp_path / "b")):
        for k in sa:
            assert np.array_equal(sa[k], sb[k]), k
    c = generate(clips, tmp_path / "c", GenerationConfig(**{**cfg.__dict__, "seed": 8}))
    first_a, first_c = next(iter_sequences(tmp_path / "a")), next(iter_sequences(tmp_path / "c"))
    assert not np.array_equal(first_a["kp_pixels"], first_c["kp_pixels"])
    s = first_a
    assert s["kp_pixels"].shape == (3, 60, 33, 2) and s["imu_ori"].shape == (60, 17, 3, 3)
    # Keypoints land near the projection of the ground-truth joints (detector-sized errors).
    from core.camera import Intrinsics, project
    K = s["cam_K"][0]
    intr = Intrinsics.from_matrix(K, *s["image_size"][0])
    wrist = s["joints"][:, JOINT_INDEX["left_wrist"]] @ s["cam_R"][0].T + s["cam_t"][0]
    px, _ = project(wrist, intr)
    seen = s["kp_conf"][0, :, 15] > 0.5
    assert seen.mean() > 0.5
    assert np.median(np.linalg.norm(s["kp_pixels"][0, seen, 15] - px[seen], axis=1)) < 0.05 * intr.height
    assert read_index(tmp_path / "a")["config"]["seed"] == 7
    # Two generations (seeds 7 and 8) train as one dataset: every sequence of both, shuffled together.
    both = [tmp_path / "a", tmp_path / "c"]
    assert sequence_count(both) == 2 * a["sequences"]
    pixels = [seq["kp_pixels"] for seq in iter_sequences(both, np.random.default_rng(0))]
    assert len(pixels) == 2 * a["sequences"]
    assert {p.tobytes() for p in pixels} == {seq["kp_pixels"].tobytes() for d in both for seq in iter_sequences(d)}


def test_streaming_holds_one_shard_at_a_time(template, tmp_path, rng):
    cfg = GenerationConfig(seq_len=60, stride=30, views=2, copies=4, per_shard=2, seed=1)
    index = generate(random_clips(template, rng, n=3), tmp_path, cfg)
    shard_bytes = max((tmp_path / s["file"]).stat().st_size for s in index["shards"])
    total = sum((tmp_path / s["file"]).stat().st_size for s in index["shards"])
    assert total > 8 * shard_bytes
    tracemalloc.start()
    n = sum(1 for _ in iter_sequences(tmp_path, np.random.default_rng(0)))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert n == index["sequences"]
    assert peak < 3 * shard_bytes, (peak, shard_bytes, total)


def test_a_levelled_view_is_the_level_camera_at_the_same_centre(template, tmp_path, rng):
    """training.data.view_arrays(level=True): the view as the capture's stages see a take (its
    camera levelled): targets and IMU inputs turned by the camera's tilt, the level camera's up
    straight up its image, and the keypoints where the same rays meet its Z=1 plane."""
    from core.calibration import tilt_from_up
    from core.camera import turned_view
    from training.data import level_turn, view_arrays
    clips = random_clips(template, rng)
    generate(clips, tmp_path / "d", GenerationConfig(seq_len=60, stride=30, views=3, copies=1, per_shard=4, seed=3,
                                                     time_scale=(1.0, 1.0)))
    seq = next(iter_sequences(tmp_path / "d"))
    for view in range(3):
        R = seq["cam_R"][view].astype(np.float64)
        Q = level_turn(R)
        assert abs(tilt_from_up(R @ [0.0, 1.0, 0.0])[0]) > 0.5          # the camera is pitched
        np.testing.assert_allclose(tilt_from_up(Q.T @ R @ [0.0, 1.0, 0.0]), (0.0, 0.0), atol=1e-9)
        a, b = view_arrays(seq, view, 4), view_arrays(seq, view, 4, level=True)
        np.testing.assert_allclose(b["joints"], a["joints"] @ Q, atol=1e-9)
        np.testing.assert_allclose(b["root"], a["root"] @ Q, atol=1e-9)
        np.testing.assert_allclose(b["imu_ori"], Q.T @ a["imu_ori"], atol=1e-9)
        np.testing.assert_allclose(b["local"][:, 0], Q.T @ a["local"][:, 0], atol=1e-9)
        M = 33                                                            # the input's keypoints, then confidences
        seen = a["x"][:, 2 * M:3 * M] > 0
        turned = turned_view(a["x"][:, :2 * M].reshape(-1, M, 2).astype(np.float64), Q)
        np.testing.assert_allclose(b["x"][:, :2 * M].reshape(-1, M, 2)[seen], turned[seen], atol=2e-6)
