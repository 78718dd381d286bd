"""The camera's tilt from the room's lines (core.scene_tilt): a room of floorboards and wall
tiles drawn from a camera of known pitch and roll, a plain backdrop, and a whole take."""
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import deviating_take, tilted_camera

from core import camera as cam
from core.rotations import angle_between
from core.scene_tilt import MAX_SIGMA_DEG, estimate_scene_tilt, line_segments, performer_box
from core.take import load_take
from core.take_calibration import calibrate_take
from core.video import write_video

INTR = cam.Intrinsics.from_fov(640, 480, 60.0)


def room_lines(floor=True, wall_rows=True, wall_columns=True, depth_lines=True):
    """3D segments (N, 2, 3) of a room in the core world (Y up, the performer at the origin, the
    camera at +Z): floorboards across (x) and running away (z), a wall 5 m behind with rows and
    columns of tiles."""
    out = []
    if floor and depth_lines:
        out += [((x, 0.0, -5.0), (x, 0.0, 3.0)) for x in np.arange(-4.0, 4.01, 0.5)]
    if floor:
        out += [((-4.0, 0.0, z), (4.0, 0.0, z)) for z in np.arange(-5.0, 3.01, 0.5)]
    if wall_rows:
        out += [((-4.0, y, -5.0), (4.0, y, -5.0)) for y in np.arange(0.6, 3.01, 0.6)]
    if wall_columns:
        out += [((x, 0.0, -5.0), (x, 3.0, -5.0)) for x in np.arange(-4.0, 4.01, 0.4)]
    return np.array(out, dtype=np.float64)


def room_image(ext, lines, seed=0, noise=3.0):
    """A grey picture of the room's lines from camera `ext`: each 3D line cut into short pieces,
    those in front of the camera drawn, then blurred and noised like a video frame."""
    import cv2
    rng = np.random.default_rng(seed)
    img = np.full((INTR.height, INTR.width), 120, np.uint8)
    for a, b in lines:
        pts = a + np.linspace(0, 1, 41)[:, None] * (b - a)
        p = ext.to_camera(pts)
        px, _ = cam.project(p, INTR)
        for k in range(len(pts) - 1):
            if p[k, 2] > 0.3 and p[k + 1, 2] > 0.3:
                cv2.line(img, tuple(np.round(px[k] * 16).astype(int)), tuple(np.round(px[k + 1] * 16).astype(int)),
                         60, 2, cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(img, (3, 3), 0.8).astype(np.float64) + rng.normal(0, noise, img.shape)
    return cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def write_room_video(path, ext, lines, frames=20):
    write_video(path, (room_image(ext, lines, seed=k) for k in range(frames)), 30.0)


def performer(frames):
    """Keypoints of a small performer at the image's centre, on every frame."""
    px = np.tile([[300.0, 200.0], [340.0, 330.0]], (frames, 1, 1))
    return px, np.ones((frames, 2))


@pytest.mark.parametrize("pitch,roll", [(0.0, 0.0), (5.0, -2.0), (-4.0, 1.5), (12.0, 3.0), (-10.0, -4.0)])
def test_a_room_gives_the_camera_tilt(tmp_path, pitch, roll):
    ext = tilted_camera(pitch, roll, 4.0, 1.0)
    write_room_video(tmp_path / "room.mp4", ext, room_lines())
    found = estimate_scene_tilt(tmp_path / "room.mp4", *performer(20), INTR)
    assert not isinstance(found, str), found
    assert abs(found.pitch_deg - pitch) < 0.4 and abs(found.roll_deg - roll) < 0.4
    assert found.fixes_tilt and found.families[0] > 0 and len(found.families) == 3
    assert "pitch" in found.describe()


def test_floorboards_alone_fix_the_pitch_and_wall_rows_alone_do_not(tmp_path):
    """A family running away from the camera pins the pitch without any vertical line; rows
    across the image only say where the horizon leans, not where it is."""
    ext = tilted_camera(6.0, 1.0, 4.0, 1.0)
    write_room_video(tmp_path / "floor.mp4", ext, room_lines(wall_rows=False, wall_columns=False))
    found = estimate_scene_tilt(tmp_path / "floor.mp4", *performer(20), INTR)
    assert not isinstance(found, str) and found.families[0] == 0
    assert abs(found.pitch_deg - 6.0) < 0.5 and found.fixes_tilt
    write_room_video(tmp_path / "rows.mp4", ext, room_lines(floor=False, wall_columns=False))
    rows = estimate_scene_tilt(tmp_path / "rows.mp4", *performer(20), INTR)
    assert isinstance(rows, str) and "too few to fix" in rows


def test_a_plain_backdrop_gives_no_tilt(tmp_path):
    write_video(tmp_path / "plain.mp4", (room_image(tilted_camera(0, 0, 4, 1), np.zeros((0, 2, 3)), seed=k)
                                         for k in range(10)), 30.0)
    found = estimate_scene_tilt(tmp_path / "plain.mp4", *performer(10), INTR)
    assert isinstance(found, str) and "no straight lines" in found


def test_the_performers_box_is_left_out():
    import cv2
    img = np.full((480, 640), 120, np.uint8)
    cv2.line(img, (300, 100), (300, 400), 40, 2)          # inside the performer's box
    cv2.line(img, (50, 100), (50, 400), 40, 2)            # beside it
    kp = np.array([[280.0, 150.0], [340.0, 350.0]])
    box = performer_box(kp, np.ones(2))
    assert box[0] < 280 and box[2] > 340 and box[1] < 150 and box[3] > 350
    xs = line_segments(img, box)[:, [0, 2]]
    assert len(xs) and np.all(np.abs(xs - 50) < 3)
    assert np.any(np.abs(line_segments(img)[:, 0] - 300) < 3)
    assert performer_box(kp, np.zeros(2)) is None


def test_a_take_in_a_room_is_calibrated_with_the_rooms_tilt(tmp_path, template):
    """calibrate_take on a take whose video shows a room: the camera's tilt comes from its lines
    (tilt_source "scene") where the limb-plane fit would not be sure of it; calibration.tilt
    "level" keeps the camera level."""
    pitch, roll = 5.0, -2.0
    take_dir, truth = _room_take(tmp_path, template, tilt_mode="auto")
    result = calibrate_take(load_take(take_dir))
    c = result.calibration
    assert c.tilt_source == "scene"
    assert abs(c.pitch_deg - pitch) < 0.5 and abs(c.roll_deg - roll) < 0.5
    assert max(c.tilt_sigma_deg) <= MAX_SIGMA_DEG
    assert np.degrees(angle_between(c.R_i2c, truth["R_i2c"])) < 1.0
    assert any("the room's lines" in n and "used: pitch" in n for n in result.notes)

    spec = json.loads((take_dir / "take.json").read_text())
    spec["calibration"]["tilt"] = "level"
    (take_dir / "take.json").write_text(json.dumps(spec))
    level = calibrate_take(load_take(take_dir)).calibration
    assert level.tilt_source == "level" and (level.pitch_deg, level.roll_deg) == (0.0, 0.0)


REAL_VIDEO = Path(__file__).resolve().parents[2] / "shared" / "interop" / "openpose" / "OpenPoseR" / "du_wohn_wo.mp4"


@pytest.mark.skipif(not REAL_VIDEO.is_file(), reason="../shared/interop is not here")
@pytest.mark.parametrize("fov", [40.0, 60.0, 80.0])
def test_a_real_video_before_a_plain_curtain_gives_no_tilt(fov):
    """A real recording (../shared/interop, OpenPoseR): a person before a plain curtain. Its few
    lines (the curtain's folds and edge) must not give a tilt, whatever the lens."""
    from core.openpose import read_openpose_folder
    from core.video import probe
    info = probe(REAL_VIDEO)
    kp = read_openpose_folder(REAL_VIDEO.with_suffix(""), info.fps, info.width, info.height)
    found = estimate_scene_tilt(REAL_VIDEO, kp.pixels, kp.confidence,
                                cam.Intrinsics.from_fov(info.width, info.height, fov))
    assert isinstance(found, str) or not found.fixes_tilt


def _room_take(tmp_path, template, video_frames=None, **kwargs):
    """A deviating_take (pitch 5, roll -2) with a video of the room drawn from its camera, or of
    the frames given (video_frames(n) -> n BGR frames)."""
    take_dir = tmp_path / "take"
    truth = deviating_take(take_dir, template, 5.0, -2.0, seed=2, noise_px=1.0, **kwargs)
    frames = len(truth["joints_cam"])
    if video_frames is None:
        ext = tilted_camera(5.0, -2.0, 4.0, template.rest_joints[0, 1])
        write_room_video(take_dir / "video.mp4", ext, room_lines(), frames=frames)
    else:
        write_video(take_dir / "video.mp4", video_frames(frames), 30.0)
    spec = json.loads((take_dir / "take.json").read_text())
    spec["video"] = "video.mp4"
    (take_dir / "take.json").write_text(json.dumps(spec))
    return take_dir, truth


def test_a_given_tilt_does_not_read_the_lines(tmp_path, template, monkeypatch):
    import core.take_calibration as tc
    take_dir, _ = _room_take(tmp_path, template, give_tilt=True)

    def fail(*args, **kwargs):
        raise AssertionError("the room's lines were read although the tilt was given")
    monkeypatch.setattr(tc, "estimate_scene_tilt", fail)
    c = calibrate_take(load_take(take_dir)).calibration
    assert c.tilt_source == "given" and (c.pitch_deg, c.roll_deg) == (5.0, -2.0)


def test_a_room_without_lines_leaves_the_tilt_to_the_limbs(tmp_path, template):
    plain = lambda n: (room_image(tilted_camera(0, 0, 4, 1), np.zeros((0, 2, 3)), seed=k) for k in range(n))
    take_dir, _ = _room_take(tmp_path, template, video_frames=plain, tilt_mode="estimate")
    result = calibrate_take(load_take(take_dir))
    assert result.calibration.tilt_source == "estimated"
    assert any(n.startswith("camera tilt not taken from the video's lines: no straight lines") for n in result.notes)


def test_an_unreadable_video_is_a_note_not_a_failure(tmp_path, template):
    take_dir, truth = _room_take(tmp_path, template, tilt_mode="estimate")
    (take_dir / "video.mp4").write_bytes(b"not a video at all")
    result = calibrate_take(load_take(take_dir))
    assert result.calibration.tilt_source == "estimated"
    assert any("the video cannot be read" in n and "video.mp4" in n for n in result.notes)
    assert np.degrees(angle_between(result.calibration.R_i2c, truth["R_i2c"])) < 1.0


def test_two_edges_close_together_do_not_fix_the_tilt(tmp_path):
    """Two vertical edges 10 px apart say almost nothing of where they converge: a lean of a
    fraction of a degree in one would move the pitch by many degrees, and the sigma says so."""
    import cv2

    def frames(lean_px):
        for k in range(16):
            img = np.full((480, 640), 120, np.uint8)
            cv2.line(img, (100, 60), (100, 420), 40, 2)
            cv2.line(img, (110, 60), (110 + lean_px, 420), 40, 2)
            yield cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    for lean in (0, 2):
        write_video(tmp_path / f"pair{lean}.mp4", frames(lean), 30.0)
        found = estimate_scene_tilt(tmp_path / f"pair{lean}.mp4", *performer(16), INTR)
        assert isinstance(found, str) or not found.fixes_tilt


def test_room_lines_false_in_take_json_skips_them(tmp_path, template, monkeypatch):
    import core.take_calibration as tc
    take_dir, _ = _room_take(tmp_path, template, tilt_mode="estimate")
    spec = json.loads((take_dir / "take.json").read_text())
    spec["calibration"]["room_lines"] = False
    (take_dir / "take.json").write_text(json.dumps(spec))

    def fail(*args, **kwargs):
        raise AssertionError("the room's lines were read although take.json said room_lines false")
    monkeypatch.setattr(tc, "estimate_scene_tilt", fail)
    assert calibrate_take(load_take(take_dir)).calibration.tilt_source == "estimated"
