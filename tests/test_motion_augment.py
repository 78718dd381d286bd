"""Wider-motion augmentations (training/augment.py) and their switches in GenerationConfig."""
import numpy as np
import pytest
from helpers import random_clips, random_local_rotations
from test_retarget import DATA

from core.joint_limits import LIMITS_RAD
from core.motion import Motion
from core.motion_io import bvh
from core.retarget import CC_BASE, retarget
from core.rotations import angle_between, axis_rotation, matrix_to_euler_per_joint
from core.skeleton import EULER_ORDER, JOINT_INDEX
from training import augment
from training.dataset import GenerationConfig, generate, iter_sequences, widened

FEET = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]


@pytest.fixture(scope="module")
def walk():
    """CMU 01_01 (CC_Base excerpt) retargeted: 149 frames at 60 fps, a standing walk."""
    from core.template import load_template
    m = retarget(bvh.read_bvh_motion(DATA / "001_01_first150.bvh"), CC_BASE, load_template().rest_joints)
    return m.slice(1, len(m))


def test_combined_clip_has_the_upper_body_of_one_and_the_legs_of_the_other(template, rng):
    a = Motion(random_local_rotations(rng, 80, 0.8), rng.normal(size=(80, 3)), 60.0, template.rest_joints)
    b = Motion(random_local_rotations(rng, 50, 0.8), rng.normal(size=(50, 3)), 60.0, template.rest_joints)
    c = augment.combine_bodies(a, b, upper_start=20)
    assert len(c) == 50
    np.testing.assert_array_equal(c.local_rots[:, augment.UPPER_BODY], a.local_rots[20:70, augment.UPPER_BODY])
    np.testing.assert_array_equal(c.local_rots[:, augment.LOWER_BODY], b.local_rots[:, augment.LOWER_BODY])
    np.testing.assert_array_equal(c.trans, b.trans)
    Gc, Jc = c.forward()
    Ga, Ja = a.forward()
    Jb = b.joints
    legs = [JOINT_INDEX[f"{s}_{j}"] for s in ("left", "right") for j in ("hip", "knee", "ankle", "foot")]
    np.testing.assert_allclose(Jc[:, legs], Jb[:, legs], atol=1e-12)                # B's legs, where B had them
    # A's upper body, as A held it relative to its pelvis.
    arms = [JOINT_INDEX[n] for n in ("neck", "head", "left_wrist", "right_elbow")]

    def in_pelvis(G, J):
        return np.einsum("fba,fjb->fja", G[:, 0], J[:, arms] - J[:, :1])
    np.testing.assert_allclose(in_pelvis(Gc, Jc), in_pelvis(Ga, Ja)[20:70], atol=1e-12)
    assert set(augment.UPPER_BODY) == {3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23}
    with pytest.raises(ValueError):
        augment.combine_bodies(a, Motion(b.local_rots, b.trans, 30.0, b.rest_joints))


def test_joint_perturbation_stays_inside_the_limits(walk):
    angles = matrix_to_euler_per_joint(walk.local_rots[:, 1:], EULER_ORDER[1:])
    lo, hi = LIMITS_RAD[..., 0], LIMITS_RAD[..., 1]
    inside = (angles >= lo) & (angles <= hi)
    out = augment.perturb_joints(walk, np.random.default_rng(3), sigma_deg=8.0)
    moved = matrix_to_euler_per_joint(out.local_rots[:, 1:], EULER_ORDER[1:])
    eps = 1e-9
    assert np.all((moved[inside] >= lo[np.nonzero(inside)[1:]] - eps) & (moved[inside] <= hi[np.nonzero(inside)[1:]] + eps))
    # An angle the clip already has outside its range goes no further out.
    below, above = angles < lo, angles > hi
    assert np.all(moved[below] >= angles[below] - eps) and np.all(moved[above] <= angles[above] + eps)
    change = np.degrees(np.abs(moved - angles))
    free = inside & (angles - lo > np.radians(25)) & (hi - angles > np.radians(25))   # far from a limit
    assert 4.0 < change[free].mean() < 9.0                                             # about sigma (8 degrees)
    # Smooth: frame to frame, a joint turns at most a degree more than the clip's own (a walk's ankle: 15).
    speed = np.degrees(angle_between(out.local_rots[1:, 1:], out.local_rots[:-1, 1:]))
    assert (speed - np.degrees(angle_between(walk.local_rots[1:, 1:], walk.local_rots[:-1, 1:]))).max() < 1.0
    np.testing.assert_array_equal(out.local_rots[:, 0], walk.local_rots[:, 0])
    # The lowest foot point keeps its height: feet on the floor stay on it.
    np.testing.assert_allclose(out.joints[:, FEET, 1].min(1), walk.joints[:, FEET, 1].min(1), atol=1e-9)
    again = augment.perturb_joints(walk, np.random.default_rng(3), sigma_deg=8.0)
    np.testing.assert_array_equal(again.local_rots, out.local_rots)


@pytest.mark.parametrize("forward, side", [(25.0, 0.0), (-12.0, 0.0), (0.0, 15.0), (20.0, -10.0)])
def test_lean_turns_the_neck_pelvis_line_by_the_asked_degrees(walk, forward, side):
    out = augment.lean(walk, forward, side, start_s=0.5, length_s=1.4, ramp_s=0.3)
    J0, J1 = walk.joints, out.joints
    neck = JOINT_INDEX["neck"]
    v0, v1 = J0[:, neck] - J0[:, 0], J1[:, neck] - J1[:, 0]
    hold = slice(int(0.85 * 60), int(1.55 * 60))                     # inside the window, past the ramps
    # Seen along the lean's (horizontal) axis, the neck-pelvis line turns by exactly the lean.
    axis = augment.lean_axis(walk, forward, side)
    np.testing.assert_allclose(np.abs(axis[:, 1]), 0.0, atol=1e-12)
    turned = np.degrees(augment._turned_angle(v0, v1, axis))
    np.testing.assert_allclose(turned[hold], np.hypot(forward, side), atol=1e-3)
    # Its plain 3D angle: that of a turn about the axis of a line `off` out of its normal plane
    # (this clip's torso bends forward 13-36 degrees, so a side lean's is smaller), to 0.3 degrees.
    cos = np.sum(v0 * v1, 1) / np.linalg.norm(v0, axis=1) / np.linalg.norm(v1, axis=1)
    off = np.arcsin(np.abs(np.sum(v0 * axis, 1)) / np.linalg.norm(v0, axis=1))
    expected = 2 * np.arcsin(np.cos(off) * np.sin(np.radians(np.hypot(forward, side)) / 2))
    np.testing.assert_allclose(np.arccos(np.clip(cos, -1, 1))[hold], expected[hold], atol=np.radians(0.3))
    # And the way asked: forward is where the performer faces, left their left (the hips' line).
    left = J0[:, JOINT_INDEX["left_hip"]] - J0[:, JOINT_INDEX["right_hip"]]
    facing = np.cross(left, [0.0, 1.0, 0.0])
    shift = (v1 - v0)[hold]
    if forward:
        assert np.all(np.sign(np.sum(shift * facing[hold], 1)) == np.sign(forward))
    if side:
        assert np.all(np.sign(np.sum(shift * left[hold], 1)) == np.sign(side))
    # Outside the window nothing moves; the legs and root never do.
    np.testing.assert_allclose(J1[:20], J0[:20], atol=1e-12)
    np.testing.assert_allclose(J1[:, FEET], J0[:, FEET], atol=1e-12)
    np.testing.assert_array_equal(out.trans, walk.trans)


def test_turn_ramps_the_root_yaw_and_stays_turned(walk):
    out = augment.turn(walk, 120.0, start_s=0.8, duration_s=0.6)
    before, after = slice(0, 47), slice(int(1.45 * 60), None)
    np.testing.assert_allclose(out.joints[before], walk.joints[before], atol=1e-12)
    turned = out.local_rots[:, 0] @ np.swapaxes(walk.local_rots[:, 0], -1, -2)      # the added rotation
    np.testing.assert_allclose(turned[after], np.broadcast_to(axis_rotation(1, np.radians(120.0)), turned[after].shape),
                               atol=1e-9)
    yaw = np.degrees(np.arctan2(turned[:, 0, 2], turned[:, 0, 0]))
    assert np.all(np.diff(yaw) >= -1e-9) and np.max(np.diff(yaw)) < 120.0 / (0.6 * 60) * 1.6   # a smooth ramp
    np.testing.assert_array_equal(out.local_rots[:, 1:], walk.local_rots[:, 1:])
    # The path turns about the pelvis where the turn starts: no jump, the height kept.
    step = np.linalg.norm(np.diff(out.joints[:, 0], axis=0), axis=1)
    assert step.max() < 2.0 * np.linalg.norm(np.diff(walk.joints[:, 0], axis=0), axis=1).max() + 0.01
    np.testing.assert_allclose(out.trans[:, 1], walk.trans[:, 1], atol=1e-12)


def test_squat_is_motion_edits_one_and_keeps_the_feet_down(walk):
    """The generator's squats are training.motion_edits.squat (no second copy): knees bend,
    the pelvis goes down, the lowest foot stays on the clip's floor."""
    from training import motion_edits
    out = motion_edits.squat(walk, start_s=0.3, length_s=2.0, period_s=1.2, depth_deg=60.0, ramp_s=0.3)
    J0, J1 = walk.joints, out.joints
    bottom = int((0.3 + 0.6) * 60)                                   # half a period in: the deepest
    assert J0[bottom, 0, 1] - J1[bottom, 0, 1] > 0.15
    floor = J0[:, FEET, 1].min()
    assert J1[:, FEET, 1].min(1).min() == pytest.approx(floor, abs=0.02)


def test_wider_motion_is_off_by_default_and_draws_nothing(template, rng, walk):
    cfg = GenerationConfig()
    state = rng.bit_generator.state
    assert widened(walk, cfg, rng, [walk]) is walk and rng.bit_generator.state == state
    on = GenerationConfig(combine_prob=1.0, perturb_deg=5.0, lean_prob=1.0, squat_prob=1.0, turn_prob=1.0)
    m = widened(walk, on, np.random.default_rng(0), [walk.slice(10, 149)])
    assert len(m) == 139 and {"perturbed_deg", "lean_deg", "turn_deg", "upper_body_from"} <= set(m.meta)
    assert np.isfinite(m.joints).all()


def test_generation_with_wider_motion_is_deterministic(template, tmp_path, rng):
    clips = random_clips(template, rng, n=3)
    cfg = GenerationConfig(seq_len=60, stride=30, views=2, copies=2, per_shard=4, seed=5, combine_prob=0.5,
                           perturb_deg=5.0, lean_prob=0.5, squat_prob=0.5, turn_prob=0.5)
    a = generate(clips, tmp_path / "a", cfg)
    b = generate(clips, tmp_path / "b", cfg)
    assert a["sequences"] == b["sequences"] > 0 and a["config"]["turn_prob"] == 0.5
    for sa, sb in zip(iter_sequences(tmp_path / "a"), iter_sequences(tmp_path / "b")):
        assert all(np.array_equal(sa[k], sb[k]) for k in sa)


def test_wide_motion_configs_turn_them_on_and_the_others_leave_them_off():
    import json
    from pathlib import Path

    from training.generate import generation_fields
    from training.train import TrainConfig
    configs = Path(__file__).resolve().parents[1] / "training" / "configs"
    wide = TrainConfig.load(configs / "wide_motion.json")
    base = json.loads((configs / "capture_cameras.json").read_text())
    assert {k: v for k, v in wide.__dict__.items() if k not in ("generation", "train_data", "out")} == \
        {k: v for k, v in TrainConfig(**base).__dict__.items() if k not in ("generation", "train_data", "out")}
    on = GenerationConfig(**generation_fields(json.loads((configs / "wide_motion.json").read_text())))
    assert on.combine_prob > 0 and on.perturb_deg > 0 and on.lean_prob > 0 and on.squat_prob > 0 and on.turn_prob > 0
    wide_data = {"wide_motion.json", "wide_finetune.json"}            # the wide set, trained or fine-tuned
    tune = json.loads((configs / "wide_finetune.json").read_text())
    assert tune["generation"] == json.loads((configs / "wide_motion.json").read_text())["generation"]
    for path in configs.rglob("*.json"):
        if path.name not in wide_data:
            off = GenerationConfig(**generation_fields(json.loads(path.read_text())))
            assert (off.combine_prob, off.perturb_deg, off.lean_prob, off.squat_prob, off.turn_prob) == (0, 0, 0, 0, 0)
