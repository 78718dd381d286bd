"""Bad input never costs data (issue 16): takes stay inside their folder, take.json is
checked against one schema before any work, writes are atomic and never replace a file
the command did not make, every expected failure is one sentence (exit 1), bad
arguments exit 2 and Ctrl-C exits 130."""
import errno
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import synthetic_take

from core import cli
from core.atomic import TEMP_PREFIX, atomic_write, check_writable
from core.errors import InputError
from core.motion import Motion, load_motion
from core.take import load_take, write_take_json


def _edit(take: Path, change) -> None:
    d = json.loads((take / "take.json").read_text())
    change(d)
    (take / "take.json").write_text(json.dumps(d, indent=2))


@pytest.fixture
def take(tmp_path, template):
    synthetic_take(tmp_path / "take", template)
    return tmp_path / "take"


def _one_sentence(capsys, *needles):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    # Progress bars (tqdm, carriage-return lines) are not messages.
    lines = [line.split("\r")[-1] for line in err.splitlines() if line.strip()]
    lines = [line for line in lines if not re.search(r"\d+%\|", line)]
    assert len(lines) == 1 and lines[0].startswith("hybridcap: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _motion(frames=40, fps=30.0, frame="camera", seed=0):
    from helpers import random_local_rotations

    from core.template import load_template
    rng = np.random.default_rng(seed)
    rots = random_local_rotations(rng, frames, 0.3)
    trans = np.cumsum(rng.normal(0, 0.01, (frames, 3)), 0) + [0, 0, 3]
    return Motion(rots, trans, fps, load_template().rest_joints, frame)


# --- a take stays inside its folder ------------------------------------------------

def test_a_log_outside_the_take_is_refused_and_never_echoed(take, tmp_path, capsys):
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$saltsalt$hashhashhash:19000:0:99999:7:::\n")
    _edit(take, lambda d: d["imu"].update(files=[str(secret)]))
    assert cli.main(["calibrate", str(take), "--offset", "0"]) == 1
    line = _one_sentence(capsys, "take.json, line ", '"imu.files[0]"', "outside the take folder", "external_inputs")
    assert "saltsalt" not in line
    # Allowed as shared footage, a file that is not a log is still never quoted.
    _edit(take, lambda d: d.update(external_inputs=True))
    assert cli.main(["calibrate", str(take), "--offset", "0"]) == 1
    assert "saltsalt" not in _one_sentence(capsys, "not column names")


@pytest.mark.parametrize("key,value", [
    ("imu", {"format": "generic_csv", "files": ["../base/imu.csv"]}),
    ("video", "../full/video.mp4"),
    ("keypoints", "/tmp/elsewhere/video.keypoints.npz"),
    ("keypoints", {"openpose": "../other/openpose"}),
])
def test_paths_leaving_the_take_folder_are_refused(take, tmp_path, key, value):
    for sub in ("base", "full", "other/openpose"):
        (tmp_path / sub).mkdir(parents=True, exist_ok=True)
    (tmp_path / "base" / "imu.csv").write_text((take / "imu.csv").read_text())
    (tmp_path / "full" / "video.mp4").write_bytes(b"x")
    _edit(take, lambda d: d.update({key: value}))
    with pytest.raises(InputError, match="outside the take folder") as err:
        load_take(take)
    assert "take.json" in str(err.value) and err.value.line is not None


def test_a_link_out_of_the_take_is_outside_too(take, tmp_path):
    (tmp_path / "elsewhere.csv").write_text((take / "imu.csv").read_text())
    (take / "linked.csv").symlink_to(tmp_path / "elsewhere.csv")
    _edit(take, lambda d: d["imu"].update(files=["linked.csv"]))
    with pytest.raises(InputError, match="outside the take folder"):
        load_take(take)


def test_shared_footage_is_read_but_the_cache_is_written_inside_the_take(take, tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "imu.csv").write_text((take / "imu.csv").read_text())
    (shared / "video.mp4").write_bytes(b"not read here")
    _edit(take, lambda d: (d.update(external_inputs=True, video=str(shared / "video.mp4")), d.pop("keypoints"),
                           d["imu"].update(files=["../shared/imu.csv"])))
    t = load_take(take)
    assert t.imu_files[0].resolve() == (shared / "imu.csv").resolve()
    assert t.keypoints == take / "video.keypoints.npz"        # never beside the shared video
    assert len(t.load_imu().sensors) == 4
    # The keypoints file is written by detection, so even then it must be inside.
    _edit(take, lambda d: d.update(keypoints=str(shared / "k.npz")))
    with pytest.raises(InputError, match="HybridCap writes this file, and only inside the take folder"):
        load_take(take)


# --- take.json: one schema, checked before any work --------------------------------

@pytest.mark.parametrize("change,needles", [
    (lambda d: d.update(camera="abc"), ['"camera" must be an object']),
    (lambda d: d["camera"].update(fx="wide"), ['"camera.fx" must be a number above 0, not "wide"']),
    (lambda d: d["calibration"].update(apose_frame="forty"), ['"calibration.apose_frame" must be a whole number']),
    (lambda d: d.update(calibration="none"), ['"calibration" must be an object']),
    (lambda d: d.update(sync="auto"), ['"sync" must be an object such as {"offset_s": "auto"}']),
    (lambda d: d["imu"].update(options=["g"]), ['"imu.options" must be an object']),
    (lambda d: d["imu"].update(options={"unit": "g"}), ['"imu.options.unit" is not a known key (did you mean "units"?)']),
    (lambda d: d["imu"].update(options={"units": "furlongs"}), ['"imu.options.units" must be one of']),
    (lambda d: d.update(calibraton=d.pop("calibration")), ['"calibraton" is not a known key (did you mean "calibration"?)']),
    (lambda d: d["calibration"].update(window=-1), ['"calibration.window" must be a whole number from 0 to 100']),
    (lambda d: d["camera"].pop("cy"), ['"camera.cy" is missing: give fx, fy, cx, cy together']),
    (lambda d: d["sync"].update(offset_s=float("nan")), ['"sync.offset_s" must be a number of seconds', "not nan"]),
    (lambda d: d.update(performer={"height_m": 17}),
     ['"performer.height_m" must be a number of metres from 0.5 to 2.5, "estimate" or "template"']),
    (lambda d: d["imu"].update(sensors={"left_lower_arm": "left_forearm"}), ['"imu.sensors.left_lower_arm" must be one of']),
    (lambda d: d["imu"].update(acceleration="raw"), ['"imu.acceleration" must be one of', '"measured"']),
])
def test_take_json_type_errors_are_one_sentence_before_any_work(take, capsys, monkeypatch, change, needles):
    import core.take_calibration
    monkeypatch.setattr(core.take_calibration, "take_keypoints",
                        lambda *a, **k: pytest.fail("work started before take.json was checked"))
    _edit(take, change)
    assert cli.main(["calibrate", str(take)]) == 1
    _one_sentence(capsys, "take.json, line ", *needles)


def test_the_calibration_keys_being_added_are_accepted(take):
    _edit(take, lambda d: d.update(performer={"height_m": 1.72}) or d["calibration"].update(
        pitch_deg=4.0, roll_deg=-1.5, yaw_deg=10, window=3))
    t = load_take(take)
    assert t.performer == {"height_m": 1.72} and t.calibration["roll_deg"] == -1.5
    assert t.imu_acceleration == "measured"                  # a sensor's reading unless take.json says
    _edit(take, lambda d: d["imu"].update(acceleration="second_difference"))
    assert load_take(take).imu_acceleration == "second_difference"


def test_write_take_json_is_checked_and_atomic(take):
    d = json.loads((take / "take.json").read_text())
    before = (take / "take.json").read_bytes()
    with pytest.raises(InputError, match='"camera.fx" must be a number'):
        write_take_json(take, {**d, "camera": {"fx": "wide"}})
    assert (take / "take.json").read_bytes() == before
    write_take_json(take, {**d, "imu_set": "4"})
    assert load_take(take).imu_set == "4"
    assert not list(take.glob(TEMP_PREFIX + "*"))


@pytest.mark.parametrize("argv,needle", [
    (["calibrate", "TAKE", "--offset", "abc"], "'abc' is not a number of seconds or 'auto'"),
    (["calibrate", "TAKE", "--tpose-frame", "-3"], "-3 is negative"),
    (["eval", "m.npz", "--gt", "g.npz", "--start", "-50"], "-50 is negative"),
    (["capture", "TAKE", "-o", "x.npz", "--workers", "0"], "must be at least 1"),
])
def test_bad_arguments_exit_2_with_a_sentence(capsys, argv, needle):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


# --- nothing is overwritten or half-written ----------------------------------------

def test_capture_never_replaces_a_file_it_did_not_make(take, capsys, monkeypatch):
    import core.capture
    gt = take / "gt.npz"
    _motion().save(gt)
    before = gt.read_bytes()
    monkeypatch.setattr(core.capture, "capture", lambda *a, **k: pytest.fail("capture ran before the -o check"))
    assert cli.main(["capture", str(take), "-o", str(gt)]) == 1
    _one_sentence(capsys, str(gt), "exists and was not made by this command; pass --force")
    assert gt.read_bytes() == before


def test_capture_writes_the_name_given_into_a_new_folder_and_may_replace_its_own_output(take, capsys):
    out = take / "new" / "folder" / "mymotion"
    assert cli.main(["capture", str(take), "-o", str(out), "--no-refine"]) == 0
    assert f"wrote {out}\n" in capsys.readouterr().out
    assert out.is_file() and len(load_motion(out)) == 120
    assert cli.main(["capture", str(take), "-o", str(out), "--no-refine"]) == 0     # its own file: replaced
    assert not list(out.parent.glob(TEMP_PREFIX + "*"))


def test_an_unwritable_output_folder_stops_before_the_work(take, capsys, monkeypatch):
    import tempfile

    import core.capture
    monkeypatch.setattr(core.capture, "capture", lambda *a, **k: pytest.fail("capture ran"))
    real = tempfile.mkstemp

    def read_only(*a, dir=None, **k):
        if dir is not None and Path(dir) == take / "ro":
            raise PermissionError(errno.EACCES, "Permission denied")
        return real(*a, dir=dir, **k)
    (take / "ro").mkdir()
    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    assert cli.main(["capture", str(take), "-o", str(take / "ro" / "m.npz")]) == 1
    _one_sentence(capsys, "cannot write the motion file in this folder (Permission denied)")


def test_detect_never_replaces_a_file_that_is_not_its_cache(tmp_path, capsys):
    from core import video
    clip = tmp_path / "clip.mp4"
    video.write_video(clip, [np.zeros((48, 64, 3), np.uint8)] * 3, fps=10.0)
    for name, content in (("gt.npz", None), ("junk.npz", b"\x00garbage")):
        target = tmp_path / name
        if content is None:
            _motion().save(target)
        else:
            target.write_bytes(content)
        before = target.read_bytes()
        assert cli.main(["detect", str(clip), "-o", str(target)]) == 1
        _one_sentence(capsys, str(target))
        assert target.read_bytes() == before


class _Killed(Exception):
    pass


@pytest.mark.parametrize("failure", ["kill", "disk full"])
def test_a_failed_write_leaves_the_old_motion_whole(tmp_path, monkeypatch, failure):
    path = tmp_path / "motion.npz"
    good = _motion(seed=1)
    good.save(path)
    before = path.read_bytes()
    real_savez = np.savez

    def dies_half_way(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")               # some bytes reach the disk, then...
        if failure == "kill":
            raise _Killed()
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(np, "savez", dies_half_way)
    with pytest.raises(_Killed if failure == "kill" else InputError) as err:
        _motion(seed=2).save(path)
    if failure == "disk full":
        assert "No space left on device" in str(err.value) and "nothing was replaced" in str(err.value)
    monkeypatch.setattr(np, "savez", real_savez)
    assert path.read_bytes() == before
    assert not list(tmp_path.glob(TEMP_PREFIX + "*"))
    np.testing.assert_allclose(load_motion(path).trans, good.trans, atol=1e-6)


def test_atomic_write_keeps_the_mode_of_the_file_it_replaces(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("old")
    os.chmod(p, 0o640)
    atomic_write(p, lambda tmp: tmp.write_text("new"))
    assert p.read_text() == "new" and (p.stat().st_mode & 0o777) == 0o640


def test_check_writable(tmp_path):
    assert check_writable(tmp_path / "a" / "b.npz") == tmp_path / "a" / "b.npz"
    assert (tmp_path / "a").is_dir()
    with pytest.raises(InputError, match="is a folder"):
        check_writable(tmp_path / "a")
    (tmp_path / "a" / "b.npz").write_text("mine")
    with pytest.raises(InputError, match="pass --force"):
        check_writable(tmp_path / "a" / "b.npz")
    check_writable(tmp_path / "a" / "b.npz", force=True)
    check_writable(tmp_path / "a" / "b.npz", ours=lambda p: True)


# --- stopped by the user -------------------------------------------------------------

def test_ctrl_c_is_one_line_and_exit_130(take, capsys, monkeypatch):
    import core.capture

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(core.capture, "capture", interrupted)
    assert cli.main(["capture", str(take), "-o", str(take / "m.npz")]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hybridcap: stopped") and "Traceback" not in err
    assert not (take / "m.npz").exists()


# --- misleading results --------------------------------------------------------------

def _eval(tmp_path, pred, gt, *extra):
    pred.save(tmp_path / "m.npz")
    gt.save(tmp_path / "g.npz")
    return cli.main(["eval", str(tmp_path / "m.npz"), "--gt", str(tmp_path / "g.npz"), *extra])


def test_eval_with_nothing_to_score_is_an_error_not_nan(tmp_path, capsys):
    gt = _motion(40)
    gt.meta["first_clip_frame"] = 60                 # the default start lies beyond a short capture
    assert _eval(tmp_path, _motion(40), gt) == 1
    _one_sentence(capsys, "nothing to score", "first_clip_frame", "only 40 frames")
    assert _eval(tmp_path, _motion(40), _motion(40), "--start", "45") == 1
    _one_sentence(capsys, "--start")


def test_eval_resamples_a_ground_truth_at_another_rate(tmp_path, capsys):
    slow = _motion(40, fps=30.0)
    fast = slow.resampled(60.0)
    fast.meta["first_clip_frame"] = 20                # 20 frames at 60 fps = frame 10 at 30 fps
    assert _eval(tmp_path, slow, fast) == 0
    out = capsys.readouterr().out
    assert "ground truth is at 60 fps and the motion at 30 fps" in out
    assert "frames 10-39: MPJPE 0.0 mm" in out and "accel error 0.00" in out


def test_eval_refuses_motions_in_different_frames_and_nan_ground_truth(tmp_path, capsys):
    assert _eval(tmp_path, _motion(frame="camera"), _motion(frame="world")) == 1
    _one_sentence(capsys, "camera coordinates", "world coordinates")
    nan = _motion()
    nan.trans[:] = np.nan
    assert _eval(tmp_path, _motion(), nan) == 1
    _one_sentence(capsys, "g.npz", "no frame from 0 to 39 has finite joints")


def test_units_contradicting_the_log_header_are_warned(tmp_path, template):
    from core.imu_log import read_generic_csv
    synthetic_take(tmp_path / "take", template)
    log = tmp_path / "take" / "imu.csv"
    assert read_generic_csv(log).notes == []
    notes = read_generic_csv(log, {"units": "g"}).notes
    assert any("declares units=m/s2 but take.json's imu.options say g" in n for n in notes)
    # A log in g declared as m/s^2 with gravity included: its rest reads about 1 g, not 0.
    notes = read_generic_csv(log, {"gravity": "included", "units": "m/s2"}).notes
    assert any("quietest samples read 9.8 m/s^2" in n and "units and gravity" in n for n in notes)


def test_auto_sync_names_the_edge_of_its_window_and_a_dead_sensor(template):
    from dataclasses import replace

    from helpers import jump_take

    from core import sync
    kp, streams = jump_take(template, 0.37)
    up = (0.0, 1.0, 0.0)
    assert abs(sync.estimate_offset(kp, streams, up).offset_s - 0.37) < 0.04
    with pytest.raises(InputError, match=r"edge of the search window \(\+0.30 s of \+-0.3 s\).*sync.offset_s"):
        sync.estimate_offset(kp, streams, up, max_offset_s=0.3)
    far_kp, far_streams = jump_take(template, 2.5)
    with pytest.raises(InputError, match=r"no clear match .* within \+-1 s .*outside that window"):
        sync.estimate_offset(far_kp, far_streams, up, max_offset_s=1.0)
    dead = replace(streams[0], quats=np.full_like(streams[0].quats, np.nan))
    with pytest.raises(InputError, match=f"IMU sensor '{dead.name}' has no valid samples"):
        sync.estimate_offset(kp, [dead] + streams[1:], up)


def test_a_log_ending_early_names_the_takes_frame_not_the_windows(template, tmp_path):
    from core.imu_resample import frames_from_recording
    synthetic_take(tmp_path / "take", template)
    rec = load_take(tmp_path / "take").load_imu()
    mapping = {s: s for s in rec.sensors}
    frames = np.arange(300, 311)                       # a pose window far beyond the log's end
    with pytest.raises(InputError, match=r"video frame 300 \(video time 10.000 s\)") as err:
        frames_from_recording(rec, mapping, frames / 30.0, frames=frames)
    assert err.value.frame == 300


# --- fixes that belong in files another engineer is rewriting -------------------------

def test_network_accelerations_of_a_one_frame_video(template):
    from core.capture import network_accelerations
    G, J = _motion(1).forward()
    acc = network_accelerations(G, J, template.imu_sites(), 30.0, 2)
    assert acc.shape[0] == 1 and np.allclose(acc, 0.0)


def test_no_person_in_any_frame_says_so(take, capsys):
    from core.keypoints import Keypoints, load_keypoints
    kp, _ = load_keypoints(take / "keypoints.npz")
    Keypoints(kp.marker_set, kp.pixels, np.zeros_like(kp.confidence), kp.width, kp.height, kp.fps,
              kp.source).save(take / "keypoints.npz")
    assert cli.main(["calibrate", str(take), "--offset", "0"]) == 1
    line = _one_sentence(capsys, "no person")
    assert "T-pose" not in line


def test_a_stale_calibration_is_not_reused_silently(take, capsys):
    assert cli.main(["calibrate", str(take), "--offset", "0"]) == 0
    time.sleep(0.05)
    _edit(take, lambda d: d["calibration"].update(window=2))
    assert cli.main(["capture", str(take), "-o", str(take / "m.npz"), "--no-refine"]) == 0
    assert "calibration.json is older than take.json" in capsys.readouterr().out


def test_a_log_ending_before_the_tpose_names_the_takes_frame(take, capsys):
    log = take / "imu.csv"
    lines = log.read_text().splitlines()
    keep = [ln for ln in lines if ln.startswith("#") or ln.startswith("time_s") or float(ln.split(",")[0]) < 2.5]
    log.write_text("\n".join(keep) + "\n")
    assert cli.main(["calibrate", str(take), "--offset", "0"]) == 1
    _one_sentence(capsys, "video frame 105 ")          # the T-pose window 105-115, not its index 0
