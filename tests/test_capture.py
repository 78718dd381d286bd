"""The capture pipeline on a synthetic take (keypoints + IMU log, no video) with the shipped weights."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import synthetic_take

from core import cli
from core.capture import capture
from core.imu_log import read_generic_csv, write_generic_csv
from core.joint_limits import LIMITS_RAD
from core.motion import load_motion
from core.network import NETWORK_PATH
from core.rotations import matrix_to_euler_per_joint
from core.skeleton import EULER_ORDER
from core.take import load_take

pytestmark = pytest.mark.skipif(not NETWORK_PATH.exists(), reason="no shipped network weights")


def _reprojection(motion, kp, intr):
    from core.camera import project
    from core.template import load_template
    ms = load_template().marker_set("blazepose33")
    G, J = motion.forward()
    px, _ = project(ms.positions(G, J), intr)
    return float(np.nanmean(np.linalg.norm(px - kp.pixels, axis=-1)))


def test_capture_command_and_refinement(template, tmp_path, capsys):
    truth = synthetic_take(tmp_path / "take", template, offset=0.3)
    assert cli.main(["capture", str(tmp_path / "take"), "-o", str(tmp_path / "m.npz"), "--mode", "streaming"]) == 0
    out = capsys.readouterr().out
    assert "120 frames at 30 fps, streaming" in out and "frames with no person: 0" in out
    m = load_motion(tmp_path / "m.npz")
    assert m.frame == "camera" and len(m) == 120 and m.joints.shape == (120, 24, 3)
    angles = matrix_to_euler_per_joint(m.local_rots[:, 1:], EULER_ORDER[1:])
    assert np.all(angles >= LIMITS_RAD[..., 0] - 1e-6) and np.all(angles <= LIMITS_RAD[..., 1] + 1e-6)
    # The refiner pulls the network's pose onto the keypoints.
    take = load_take(tmp_path / "take")
    result = capture(take, "offline")
    from core.keypoints import load_keypoints
    kp, _ = load_keypoints(tmp_path / "take" / "keypoints.npz")
    intr = truth["intrinsics"]
    assert _reprojection(result.motion, kp, intr) < 0.8 * _reprojection(result.network_motion, kp, intr)


def test_capture_survives_dropouts_and_short_keypoints(template, tmp_path):
    synthetic_take(tmp_path / "take", template, offset=0.0)
    take_json = json.loads((tmp_path / "take" / "take.json").read_text())
    take_json["sync"] = {"offset_s": 0.0}
    (tmp_path / "take" / "take.json").write_text(json.dumps(take_json))
    rec = read_generic_csv(tmp_path / "take" / "imu.csv")
    s = rec.sensors["left_lower_leg"]
    gap = (s.times > 3.0) & (s.times < 3.5)                 # the sensor drops out for half a second
    s.quats[gap] = np.nan
    s.acc[gap] = np.nan
    write_generic_csv(rec, tmp_path / "take" / "imu.csv")
    from core.keypoints import Keypoints, load_keypoints
    kp, _ = load_keypoints(tmp_path / "take" / "keypoints.npz")
    kp.confidence[50:55] = 0.0                              # nobody detected for five frames
    Keypoints(kp.marker_set, kp.pixels, kp.confidence, kp.width, kp.height, kp.fps, kp.source).save(
        tmp_path / "take" / "keypoints.npz")
    result = capture(load_take(tmp_path / "take"), "streaming")
    assert result.no_person == [50, 51, 52, 53, 54]
    assert 10 <= len(result.imu_unobserved["left_lower_leg"]) <= 16
    assert np.isfinite(result.motion.joints).all()


@pytest.mark.parametrize("layout", ["body25", "coco18"])
def test_openpose_layouts_capture_about_as_well_as_blazepose(tmp_path, template, layout):
    """OpenPose takes are mapped onto the network's BlazePose-33 input (the same landmarks,
    the nearest for the rest). The demo take's true motion projected in each layout (2 px
    noise): BlazePose 63.2, BODY_25 62.5, COCO-18 68.0 mm MPJPE refined (measured 2026-12-15).
    The performer is given as the template's size, so the layouts are compared on the mapping
    alone: the height from the jump differs between them (over five noise draws of this take,
    2026-12-22: BlazePose 1.68 m, BODY_25 1.72, COCO-18 1.72 for 1.67; with this draw COCO-18
    reads 1.78, and its body that much larger scores 62.7 mm)."""
    from core import camera as cam
    from core.keypoints import Keypoints
    from core.metrics import mpjpe
    demo = Path(__file__).resolve().parents[1] / "samples" / "demo_take"
    gt = load_motion(demo / "gt.npz")
    G, J = gt.forward()
    first = int(gt.meta["first_clip_frame"])
    rng = np.random.default_rng(0)
    scores = {}
    for name in ("blazepose33", layout):
        take = tmp_path / name
        shutil.copytree(demo, take, ignore=shutil.ignore_patterns("*.keypoints.npz", "calibration.json"))
        spec = json.loads((take / "take.json").read_text())
        intr = cam.Intrinsics(*(spec["camera"][k] for k in ("fx", "fy", "cx", "cy")), 640, 480)
        px, _ = cam.project(template.marker_set(name).positions(G, J), intr)
        px += rng.normal(scale=2.0, size=px.shape)
        Keypoints(name, px, np.ones(px.shape[:2]), 640, 480, gt.fps, "projected").save(take / "kp.npz")
        spec["keypoints"] = "kp.npz"
        spec["performer"] = {"height_m": "template"}
        (take / "take.json").write_text(json.dumps(spec))
        result = capture(load_take(take), mode="offline", refine=False)
        scores[name] = mpjpe(result.motion.joints[first:], gt.joints[first:len(result.motion.joints)])
        if name != "blazepose33":
            assert any(f"{layout} keypoints mapped onto the network's blazepose33 input" in n for n in result.notes)
    # The network alone (the refiner would take minutes here): measured 74.3 / 73.4 / 81.1 mm;
    # 2026-12-22, the template's size: 49.9 / 48.4 / 51.0.
    assert scores[layout] < scores["blazepose33"] * 1.15, scores


def test_an_upright_torso_is_captured_upright(tmp_path, template):
    """The demo take's dance with the torso held upright, exact keypoints and calibration: the
    neck's mean signed error relative to the pelvis along the camera axis within 15 mm.
    Each network leans its own way here (2026-12-18: the camera-plane member -25 mm refined -21,
    the torso-keypoint member +27 / +3); the ensemble of the two measured 0 / -11 then, -4 / -15.0
    after the contact term and the batched refiner, when E_3D held every joint in the camera frame
    (the pelvis dragged under a held upper body). With E_3D holding the pelvis and the shape
    relative to it, and the torso member fine-tuned on levelled views: -1.1 / -8.6; with the
    offline smoothing -8.7. Since 2026-12-22 (sixteenth session) the take's thighs keep their turn
    (straightening the pelvis had folded the body 23 degrees at the hips, where the dance's median
    is 9) and its accelerations are second differences: +5.1 / -2.5."""
    from core.metrics import torso_lean_mm
    from helpers import upright_take
    truth, first = upright_take(tmp_path / "take", template)
    result = capture(load_take(tmp_path / "take"), mode="offline", workers=2)
    lean_mm = torso_lean_mm(result.motion.joints[first:], truth[first:])
    assert abs(lean_mm) < 15.0, lean_mm


@pytest.mark.parametrize("pitch_deg", [12.0, -10.0])
def test_a_pitched_camera_does_not_lean_the_captured_torso(tmp_path, template, pitch_deg):
    """The upright dance seen by a camera looking down 12 or up 10 degrees (the pitch given):
    the stages see the camera levelled (core.capture), so the torso is not tilted with the
    camera. Measured 2026-12-18 (network alone / refined, mm of lean): pitch 12: +79 / +64
    before the levelled view, -6 / -17 with it, -3.6 / -12.6 with the pelvis-relative E_3D and
    the levelled torso member (-12.7 smoothed); pitch -10: -68 / -75 before, -6 / -13, then
    -3.3 / -8.1 (the same smoothed). The lean is scale-free (core.metrics.torso_lean_mm): the
    performer's height is estimated from the jump here (2026-12-22: 1.71 m +- 0.04 for 1.67 at
    pitch 12, 1.68 at -10), and before a pitched camera a torso 2.9 % large reads
    2.9 % x sin(12 deg) x its length, -3 mm, of lean without leaning (measured: pitch 12
    -6.5 / -17.1 raw, -3.4 / -13.5 scale-free; with the true height -3.6 / -14.0; pitch -10
    -2.5 / -11.2 raw, -3.6 / -12.5 scale-free). The captured motion is in the camera frame (its
    pelvis where the truth's is, within 0.2 m). With the take's thighs keeping their turn and its
    accelerations read as the second differences they are (2026-12-22, sixteenth session; height
    1.69 and 1.66 m), with the pair shipped then: pitch 12 +6.3 / -6.1 scale-free, pelvis 0.05 m
    off; pitch -10 +1.2 / -4.1, 0.03 m. The torso pair trained on the torso-matched data (shipped since the seventeenth
    session) refined pitch 12 to -15.1 with the LM's damping at 1.0: E_ori on the forearms with
    E_2D turned its spine within the 4 iterations; with the damping 0.3 it reads network / refined
    -6.2 / -11.5 (pitch 12), -2.0 / -7.7 (pitch -10) (docs/evaluation_varied.md)."""
    from core.metrics import torso_lean_mm
    from helpers import upright_take
    truth, first = upright_take(tmp_path / "take", template, pitch_deg=pitch_deg)
    result = capture(load_take(tmp_path / "take"), mode="offline", workers=2)
    q = truth[first:]
    lean = {}
    for stage, motion in (("network", result.network_motion), ("refined", result.motion)):
        p = motion.joints[first:]
        lean[stage] = torso_lean_mm(p, q, scale_free=True)
        assert np.median(np.linalg.norm(p[:, 0] - q[:, 0], axis=-1)) < 0.2, stage
    assert abs(lean["network"]) < 15.0, lean
    assert abs(lean["refined"]) < 15.0, lean
    np.testing.assert_allclose(result.ground.up, [0.0, -np.cos(np.radians(pitch_deg)), -np.sin(np.radians(pitch_deg))],
                               atol=1e-9)


def test_a_tall_performer_is_placed_at_depth_from_the_jump_or_the_height_take_json_gives(tmp_path, template):
    """A performer 8 % taller than the template: solved as the template (performer.height_m
    "template"), the pelvis lands about 8 % too near; sized from the opening jump (the default,
    core.performer_size), or with the height in take.json, within 4 % and 2 % of its depth
    (measured 2026-12-22, sixteenth session: -7.6, +0.7 and -0.1 %)."""
    from helpers import upright_take
    height = 1.08 * template.height
    bias = {}
    for given in ("template", None, height):
        truth, first = upright_take(tmp_path / str(given), template, scale=1.08, height_m=given)
        result = capture(load_take(tmp_path / str(given)), refine=False)
        depth = result.motion.joints[first:, 0, 2]
        bias[given] = float(np.median(depth / truth[first:, 0, 2] - 1.0))
        assert any(("performer" in n and "height" in n) for n in result.notes), result.notes
    assert bias["template"] < -0.05, bias
    assert abs(bias[None]) < 0.04, bias
    assert abs(bias[height]) < 0.02, bias
    assert any("estimated from the opening jump" in n for n in capture(load_take(tmp_path / "None"),
                                                                      refine=False).notes)
