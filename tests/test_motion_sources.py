"""The motion catalogue (training/sources.py) and its newer CMU conversions: the Daz-named BVH
collection (core.retarget.DAZ, CMU_ASF_BVH) and keijiro's FBX clips (training/fbx_motion.py)."""
from pathlib import Path

import numpy as np
import pytest
from test_retarget import DATA, LOWER, proportion_scaled, torso_matches_source

from core.errors import InputError
from core.joint_limits import outside_limits_deg
from core.motion_io import bvh
from core.retarget import DAZ, retarget
from core.skeleton import JOINT_INDEX, PARENTS, bone_lengths
from training import sources

SHARED = sources.MOCAP / "cmu"
needs_daz = pytest.mark.skipif(not (SHARED / "bvh_daz").is_dir(), reason="no ../shared/mocap/cmu/bvh_daz")
needs_fbx = pytest.mark.skipif(not (SHARED / "fbx_keijiro" / "Base.fbx").is_file(),
                               reason="no ../shared/mocap/cmu/fbx_keijiro")
FEET = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]


def plausible(m, template, upright=True):
    """What every retargeted training clip must be: 60 fps, finite, the template's bones,
    the floor under the feet and a person's pelvis height above it."""
    assert m.fps == 60.0 and len(m) > 30
    J = m.joints
    assert np.isfinite(J).all() and np.isfinite(m.local_rots).all()
    lengths = np.linalg.norm(J[:, 1:] - J[:, PARENTS[1:]], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(bone_lengths(template.rest_joints)[1:], lengths.shape), atol=1e-6)
    lowest = J[:, FEET, 1].min(1)
    assert lowest.min() == pytest.approx(0.05, abs=1e-6)            # load_clip's floor: 5 cm under the lowest foot joint
    assert np.median(lowest) < 0.13                                  # and the feet are on it most of the time
    pelvis = np.median(J[:, 0, 1])
    if upright:
        assert 0.8 < pelvis < 1.05, pelvis
        torso = J[:, JOINT_INDEX["neck"]] - J[:, 0]
        assert np.median(torso[:, 1] / np.linalg.norm(torso, axis=1)) > 0.95
    else:
        assert 0.4 < pelvis < 1.05, pelvis
    return J


# ---- the Daz-named BVH collection ----

def test_daz_excerpt_drops_its_tpose_lead_in_and_retargets(template):
    """A committed excerpt (08_01, walk, first 150 frames at 120 fps): frame 0 is the T-pose and
    frames 1-5 blend out of it; the map's limbs follow the source's directions exactly."""
    src, jmap = sources.read_daz_bvh(DATA / "08_01_daz_first150.bvh")
    assert jmap is DAZ and src.meta["dropped_frames"] == sources.DAZ_LEAD_IN == 6 and len(src) == 144
    raw = bvh.read_bvh_motion(DATA / "08_01_daz_first150.bvh")
    off = np.linalg.norm(raw.positions[:10] - raw.rest_positions - raw.positions[:10, :1], axis=-1)
    assert off[0].max() < 0.07 and off[9, raw.index("lHand")] > 0.4     # frame 0: the T-pose, to a few degrees
    m = retarget(src, jmap, template.rest_joints)
    assert m.fps == 60.0 and len(m) == 72 and 0.9 < m.meta["scale"] < 1.1
    m120 = retarget(src, jmap, template.rest_joints, fps=None)
    J = m120.joints
    err = np.linalg.norm(J - proportion_scaled(src, jmap, J[:, 0], template.rest_joints), axis=-1)
    assert err[:, LOWER].mean() < 0.025, err.mean(0).round(3)       # as CC_Base's 2 cm (the spine's Kabsch fits)
    assert torso_matches_source(m120, src, jmap)
    from core.retarget import mapped_positions
    P = mapped_positions(src, jmap)
    for a, b in (("left_shoulder", "left_elbow"), ("right_knee", "right_ankle"), ("left_hip", "left_knee")):
        i, k = JOINT_INDEX[a], JOINT_INDEX[b]
        d_src, d_tgt = P[:, k] - P[:, i], J[:, k] - J[:, i]
        cos = np.sum(d_src * d_tgt, 1) / np.linalg.norm(d_src, axis=1) / np.linalg.norm(d_tgt, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_daz_lead_in_also_skips_early_root_jumps():
    src = bvh.read_bvh_motion(DATA / "08_01_daz_first150.bvh")
    src.positions = src.positions.copy()
    src.positions[:20] -= [0.0, 1.0, 0.0]                            # 20 frames far below, then a jump
    assert sources._lead_in(src, daz=True) == 20
    assert sources._lead_in(bvh.read_bvh_motion(DATA / "08_01_daz_first150.bvh"), daz=False) == 0


@needs_daz
def test_daz_clips_load_plausibly(template):
    """A walk on the Daz skeleton and a jump on the ASF-named one (16_01, 30 fps), through
    load_clip: 60 fps, upright, on the floor, and walking the way they face."""
    clips = {c.name: c for c in sources.catalogue() if c.kind == "bvh_daz"}
    walk = sources.load_clip(clips["08_01"], use_cache=False)
    J = plausible(walk, template)
    facing = np.cross(J[:, JOINT_INDEX["left_hip"]] - J[:, JOINT_INDEX["right_hip"]], [0.0, 1.0, 0.0])[:, [0, 2]]
    v = np.gradient(J[:, 0, [0, 2]], axis=0) * 60.0
    cos = np.sum(facing * v, 1) / np.linalg.norm(facing, axis=1) / np.linalg.norm(v, axis=1)
    assert np.median(cos) > 0.9                                      # forward is forward, left is left
    jump = sources.load_clip(clips["16_01"], use_cache=False)
    assert jump.meta["joint_map"] == "cmu_asf_bvh" and len(jump) == 642     # 322 frames at 30 fps
    plausible(jump, template)


# ---- keijiro's FBX clips ----

@needs_fbx
def test_fbx_clip_loads_plausibly(template):
    """85_03 (breakdance, upright sequence) through Blender's importer in a child process: the
    T-pose comes from Base.fbx, and the retarget follows the rig's bone directions."""
    from core.retarget import KEIJIRO_NEO
    from training.fbx_motion import read_fbx_motion
    fbx = SHARED / "fbx_keijiro"
    src = read_fbx_motion(fbx / "85_03.fbx", fbx / "Base.fbx")
    assert src.fps == 30.0 and len(src) == 813 and "Neo_LeftHand_end" in src.names
    # The rest pose is a T-pose: arms level and out to the sides, left at +X.
    rest = src.rest_positions
    arm = rest[src.index("Neo_LeftHand")] - rest[src.index("Neo_LeftArm")]
    assert arm[0] > 0.45 and abs(arm[1]) < 0.01 and abs(arm[2]) < 0.01
    # Rotations from the T-pose carry each bone's offset (forward kinematics holds).
    for child in ("Neo_LeftForeArm", "Neo_RightLeg", "Neo_Head"):
        c = src.index(child)
        p = src.parents[c]
        moved = np.einsum("fab,b->fa", src.rotations[:, p], rest[c] - rest[p])
        np.testing.assert_allclose(src.positions[:, c] - src.positions[:, p], moved, atol=1e-5)
    m = retarget(src, KEIJIRO_NEO, template.rest_joints, fps=None)
    err = np.linalg.norm(m.joints - proportion_scaled(src, KEIJIRO_NEO, m.joints[:, 0], template.rest_joints), axis=-1)
    assert err[:, LOWER].mean() < 0.05, err.mean(0).round(3)
    assert torso_matches_source(m, src, KEIJIRO_NEO)
    clip = next(c for c in sources.catalogue() if c.kind == "fbx_keijiro" and c.name == "85_03")
    plausible(sources.load_clip(clip, use_cache=False), template, upright=False)


def test_fbx_reader_names_the_file_it_cannot_read(tmp_path):
    from training.fbx_motion import read_fbx_motion
    with pytest.raises(InputError, match="no such FBX file"):
        read_fbx_motion(tmp_path / "absent.fbx", tmp_path / "absent_rest.fbx")
    bad = tmp_path / "not_a_clip.fbx"
    bad.write_bytes(b"Kaydara FBX Binary  \x00" + bytes(64))
    with pytest.raises(InputError) as exc:
        read_fbx_motion(bad, bad)
    assert str(bad) in str(exc.value) and "could not read the FBX clip" in str(exc.value)


# ---- the catalogue ----

def test_a_trial_is_listed_once_and_held_out_trials_stay_out_of_train():
    clips = sources.catalogue()
    names = [(c.source, c.name) for c in clips]
    assert len(names) == len(set(names))
    trials = [c.trial for c in clips if c.trial]
    assert len(trials) == len(set(trials))
    held = set(sources.VALIDATION) | set(sources.TEST)
    assert not held & {c.trial_id for c in clips if c.split == "train"}
    assert all(c.source == "cmu" for c in clips if c.split == "train")
    if (sources.MOCAP / "cmu" / "asf_amc").is_dir():
        for split, names_ in (("val", sources.VALIDATION), ("test", sources.TEST)):
            assert sorted(c.trial_id for c in clips if c.split == split) == sorted(names_)
    kinds = sources.CMU_KINDS
    for dup, kept in sources.duplicate_trials():
        assert dup.trial == kept.trial and kinds.index(kept.kind) < kinds.index(dup.kind)
        assert kept in clips and dup not in clips
    assert not {("bvh_daz", c.name) for c in clips} & set(sources.EXCLUDED)
    # The split goes by the trial, however a conversion spells it.
    odd = sources.Clip("005_16", "cmu", "bvh_cc_base", Path("x.bvh"), 60.0, "")
    assert odd.trial_id == "05_16" and odd.split == "test"


@needs_daz
def test_daz_duplicates_of_earlier_conversions_are_left_out():
    pairs = {(d.kind, d.trial_id): k.kind for d, k in sources.duplicate_trials()}
    assert pairs[("bvh_daz", "05_01")] == "asf_amc" and pairs[("bvh_daz", "07_12")] == "bvh_cc_base"
    daz = [c for c in sources.catalogue() if c.kind == "bvh_daz"]
    assert len(daz) == 37 and {"08_01", "13_10", "16_02"} <= {c.name for c in daz}


def test_data_card_keeps_the_sections_other_tools_wrote(tmp_path):
    card = tmp_path / "card.md"
    card.write_text("# Data card\n\nold table\n\n<!-- varied-set: x -->\n## Varied\nkept\n<!-- /varied-set -->\n")
    assert sources._kept_sections(card) == "<!-- varied-set: x -->\n## Varied\nkept\n<!-- /varied-set -->\n"
    daz = sources.Clip("08_01", "cmu", "bvh_daz", DATA / "08_01_daz_first150.bvh", 120.0, "walk")
    cc = sources.Clip("001_01", "cmu", "bvh_cc_base", DATA / "001_01_first150.bvh", 60.0, "walk")
    text = sources.data_card([cc], [(daz, cc)])
    assert "| cmu | bvh_cc_base | train | 1 | 0.0 | 0.0 | 0 |" in text
    assert "1 bvh_daz clip left out as bvh_cc_base holds it (08_01)" in text
    assert sources.clip_seconds(daz) == pytest.approx(150 / 120.0)


# ---- the retarget's checks (the data card), from the sources' standing frames ----

needs_bandai = pytest.mark.skipif(not sources.BANDAI_STANDING.is_file(), reason="no ../shared/mocap/bandai_namco")
needs_cc_base = pytest.mark.skipif(not sources.CC_BASE_STANDING.is_file(), reason="no ../shared/mocap/cmu/bvh_cc_base")


@needs_cc_base
def test_the_data_card_reports_the_retargets_checks():
    """001_01 (its first 150 frames) retargeted from the standing reference: its left elbow, which
    its own first frame twisted on every frame, is inside; the card gives the row's share and the
    torso's lean against the source's (CC_Base's spine divides like the template's: about 1 degree)."""
    from core.retarget import CC_BASE, mapped_positions, torso_pitch_deg
    cc = sources.Clip("001_01", "cmu", "bvh_cc_base", DATA / "001_01_first150.bvh", 60.0, "walk")
    checks = sources.retarget_checks([cc])
    m = sources.load_clip(cc, use_cache=False)
    share = 100.0 * (outside_limits_deg(m.local_rots) > sources.OUTSIDE_DEG).mean()
    source = bvh.read_bvh_motion(cc.path)
    change = torso_pitch_deg(m.joints).mean() - torso_pitch_deg(mapped_positions(source, CC_BASE)[1:]).mean()
    check = checks[("cmu", "bvh_cc_base", "train")]
    assert check.outside_pct == pytest.approx(share) and share < 1.0
    assert check.torso_change_deg == pytest.approx(change) and abs(change) < 3.0
    text = sources.data_card([cc], checks=checks)
    assert "outside the joint limits (%) | torso lean, retargeted minus source" in text and "--checks" in text
    assert f"| cmu | bvh_cc_base | train | 1 | 0.0 | 0.0 | 0 | {share:.2f} | {change:+.1f} |" in text


def test_torso_pitch_reads_the_lean_of_the_pelvis_to_head_line(template):
    """The template's rest pose turned 10 degrees forward about its hips' axis, and then facing
    the other way: +10 more than its own either way; a lean to the side does not read."""
    from core.retarget import torso_pitch_deg
    from core.rotations import axis_rotation
    rest = template.rest_joints - template.rest_joints[0]
    own = float(torso_pitch_deg(rest))
    assert abs(own) < 3.0
    forward = rest @ axis_rotation(0, np.radians(10.0)).T                 # +X is the left: Z (front) goes down
    turned = forward @ axis_rotation(1, np.pi).T
    side = rest @ axis_rotation(2, np.radians(10.0)).T
    np.testing.assert_allclose(torso_pitch_deg(np.stack([forward, turned])), own + 10.0, atol=0.2)
    assert abs(torso_pitch_deg(side) - own) < 0.3


# ---- the standing reference frames (CC_Base; Bandai Namco, evaluation only) ----

def limbs_from_pelvis(m) -> np.ndarray:
    """(F, 8, 3) the elbows, wrists, knees and ankles relative to the pelvis."""
    limbs = [JOINT_INDEX[f"{s}_{j}"] for s in ("left", "right") for j in ("elbow", "wrist", "knee", "ankle")]
    return m.joints[:, limbs] - m.joints[:, :1]


@needs_bandai
def test_a_clip_that_begins_in_a_guard_keeps_its_elbows_inside_their_limits(template):
    """The punching clip begins in a boxing guard. Retargeted from that first frame, the smallest
    turns set each forearm's twist, and the elbows lay far outside their hinge on every frame (the
    renders' IMUs then carried that twist); from the standing reference every joint stays inside,
    and the joints are where the clip puts them either way."""
    from core.retarget import BANDAI_NAMCO
    path = sources.MOCAP / "bandai_namco" / "data" / "dataset-1_punch_normal_001.bvh"
    own = retarget(bvh.read_bvh_motion(path), BANDAI_NAMCO, template.rest_joints)
    standing = sources.retarget_bandai(path, template.rest_joints)
    elbows = [JOINT_INDEX["left_elbow"] - 1, JOINT_INDEX["right_elbow"] - 1]
    assert np.median(outside_limits_deg(own.local_rots)[:, elbows]) > 90
    assert np.percentile(outside_limits_deg(standing.local_rots), 99) < 5
    assert np.abs(limbs_from_pelvis(standing) - limbs_from_pelvis(own)).max() < 0.03


def test_a_reference_without_the_maps_joints_is_refused(template):
    from dataclasses import replace
    from core.retarget import CC_BASE
    src = bvh.read_bvh_motion(DATA / "001_01_first150.bvh")
    other = replace(src, names=[n + "_x" for n in src.names], source="other.bvh")
    with pytest.raises(KeyError, match="other.bvh: no joint"):
        retarget(src, CC_BASE, template.rest_joints, reference=other)


@needs_cc_base
def test_a_cc_base_clip_that_begins_with_a_bent_arm_keeps_its_joints_inside_their_limits(template):
    """001_01 begins with the left arm bent (no T-pose frame): from that frame its left elbow lay
    far outside its hinge on every frame of the training clip; through load_clip, from the
    standing reference, every joint stays inside, the joints where the clip puts them."""
    from core.retarget import CC_BASE
    clip = {c.name: c for c in sources.catalogue() if c.kind == "bvh_cc_base"}["001_01"]
    own = retarget(bvh.read_bvh_motion(clip.path), CC_BASE, template.rest_joints).slice(1, None)
    standing = sources.load_clip(clip, use_cache=False)
    plausible(standing, template)
    elbow = JOINT_INDEX["left_elbow"] - 1
    assert np.median(outside_limits_deg(own.local_rots)[:, elbow]) > 90
    assert np.median(outside_limits_deg(standing.local_rots)[:, elbow]) < 1
    assert (outside_limits_deg(standing.local_rots) > 20).mean() < 0.01          # 4.6 % of joint-frames from its own
    assert np.abs(limbs_from_pelvis(standing) - limbs_from_pelvis(own)).max() < 0.03
