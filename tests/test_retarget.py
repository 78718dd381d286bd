"""core.retarget: mocap skeletons onto ours."""
from pathlib import Path

import numpy as np

from core.motion_io import asf_amc, bvh
from core.retarget import CC_BASE, CMU_ASF, mapped_positions, retarget
from core.skeleton import JOINT_NAMES, PARENTS, bone_lengths

DATA = Path(__file__).parent / "data" / "mocap"


LOWER = [JOINT_NAMES.index(n) for n in ("pelvis", "spine1", "left_hip", "right_hip", "left_knee", "right_knee",
                                         "left_ankle", "right_ankle", "left_foot", "right_foot")]


def torso_matches_source(m, src, jmap, tol_deg=0.1):
    """The pelvis-to-neck line points as the source's on every frame (core.retarget turns the
    spine above spine1 so: the template divides the spine differently from the sources)."""
    neck = JOINT_NAMES.index("neck")
    a = m.joints[:, neck] - m.joints[:, 0]
    b = mapped_positions(src, jmap)[:, neck] - mapped_positions(src, jmap)[:, 0]
    if len(b) != len(a):                                          # the source at another frame rate
        b = b[np.linspace(0, len(b) - 1, len(a)).round().astype(int)]
    cos = np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max() < tol_deg


def proportion_scaled(src, jmap, root, rest):
    """The source's joints re-chained with the template's bone lengths along the
    source's own bone directions (what a perfect retarget would give)."""
    P = mapped_positions(src, jmap)
    Q = np.empty_like(P)
    Q[:, 0] = root
    lengths = bone_lengths(rest)
    for j in range(1, len(JOINT_NAMES)):
        d = P[:, j] - P[:, PARENTS[j]]
        Q[:, j] = Q[:, PARENTS[j]] + lengths[j] * d / np.linalg.norm(d, axis=1, keepdims=True)
    return Q


def test_cmu_cc_base_clip_retargets_within_2cm(template):
    src = bvh.read_bvh_motion(DATA / "001_01_first150.bvh")
    m = retarget(src, CC_BASE, template.rest_joints)
    assert m.fps == 60.0 and len(m) == 150
    J = m.joints
    err = np.linalg.norm(J - proportion_scaled(src, CC_BASE, J[:, 0], template.rest_joints), axis=-1)
    assert err[:, LOWER].mean() < 0.02, err.mean(0).round(3)        # above spine1 the torso is turned
    assert torso_matches_source(m, src, CC_BASE)
    # Limbs hang off single-child chains: their directions match the source exactly.
    for a, b in (("left_shoulder", "left_elbow"), ("right_knee", "right_ankle")):
        i, k = JOINT_NAMES.index(a), JOINT_NAMES.index(b)
        P = mapped_positions(src, CC_BASE)
        d_src = P[:, k] - P[:, i]
        d_tgt = J[:, k] - J[:, i]
        cos = np.sum(d_src * d_tgt, 1) / np.linalg.norm(d_src, axis=1) / np.linalg.norm(d_tgt, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_cmu_asf_amc_clip_retargets(template):
    """The VICON skeleton's pelvis and chest branch differently from the template's,
    which shifts whole limbs by a constant 2-4 cm; bone directions still match."""
    src = asf_amc.read_asf_amc(DATA / "05.asf", DATA / "05_02_first240.amc", fps=120.0)
    assert len(src) == 240
    m = retarget(src, CMU_ASF, template.rest_joints)
    assert m.fps == 60.0 and len(m) == 120               # 120 fps resampled to 60
    src60 = asf_amc.SourceMotion(src.names, src.parents, src.positions[::2], src.rotations[::2], 60.0, src.source)
    J = m.joints
    err = np.linalg.norm(J - proportion_scaled(src60, CMU_ASF, J[:, 0], template.rest_joints), axis=-1)
    assert err[:, LOWER].mean() < 0.035, err.mean(0).round(3)
    assert torso_matches_source(m, src, CMU_ASF, tol_deg=0.5)       # (60 fps against 120)
    # Height: after scaling by leg length the performer stands about the template's height.
    assert 0.8 < m.meta["scale"] < 1.2
