"""Calibrate a take: keypoints, IMU log, sync offset and the two pose frames
-> calibration.json (the steps behind `hybridcap calibrate` and the Blender panel)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .calibration import Calibration, calibrate, mean_rotation
from .detector import DETECTOR_ID, Progress, detect_cached
from .errors import InputError
from .imu_resample import frames_from_recording, resolve_mapping
from .keypoints import Keypoints, load_keypoints
from .openpose import read_openpose_folder
from .rotations import quat_to_matrix
from .sync import SyncEstimate, estimate_offset
from .take import Take
from .template import load_template
from .video import probe

DEFAULT_WINDOW = 5      # frames either side of each pose frame, averaged


@dataclass
class TakeCalibration:
    calibration: Calibration
    offset_s: float
    sync: SyncEstimate | None          # set when the offset was estimated
    notes: list[str]


def take_keypoints(take: Take, progress: Progress | None = None) -> tuple[Keypoints, str]:
    """The take's 2D keypoints: a keypoints file, an OpenPose folder, or detection
    (cached next to the video). Returns them and a line saying where they came from."""
    if take.keypoints is not None and take.keypoints.exists():
        kp, _ = load_keypoints(take.keypoints)
        # Keypoints from elsewhere are used as given; our own cache is checked against the video.
        if take.video is None or kp.source != DETECTOR_ID:
            return kp, f"keypoints from {take.keypoints.name}"
    if take.openpose is not None:
        if take.video is None:
            raise InputError("importing OpenPose JSON needs the take's video (for its frame rate and size)",
                             path=str(take.root))
        info = probe(take.video)
        return (read_openpose_folder(take.openpose, info.fps, info.width, info.height),
                f"OpenPose keypoints from {take.openpose.name}/")
    if take.video is None:
        raise InputError(f"keypoints file {take.keypoints} does not exist and the take has no video",
                         path=str(take.root))
    kp, cached = detect_cached(take.video, take.keypoints, progress)
    return kp, ("keypoints from cache" if cached else "keypoints detected") + f" ({len(kp)} frames)"


def _pose_window(frame: int, n: int, window: int, what: str, take: Take) -> np.ndarray:
    if not 0 <= frame < n:
        raise InputError(f"the {what} frame {frame} is outside the video (frames 0 to {n - 1})",
                         path=str(take.root), frame=frame)
    return np.arange(max(0, frame - window), min(n, frame + window + 1))


def _pose_frames(kp: Keypoints, apose_frame, tpose_frame, take: Take, notes: list[str],
                 explicit: dict) -> tuple[int, int]:
    """The given pose frames, or ones found in the keypoints where take.json's are missing
    or invalid (an explicit argument outside the video is checked later, as an error)."""
    from .pose_frames import find_pose_frames
    given = {"A-pose": apose_frame, "T-pose": tpose_frame}
    bad = {k: v for k, v in given.items()
           if v is None or (not explicit[k] and not 0 <= int(v) < len(kp))}
    if not bad:
        return int(apose_frame), int(tpose_frame)
    found = find_pose_frames(kp)
    out = dict(given)
    for what, value in bad.items():
        frame = found.apose if what == "A-pose" else found.tpose
        why = "not given" if value is None else f"{value} is outside the video (0 to {len(kp) - 1})"
        if frame is None:
            raise InputError(f"{what} frame {why}, and no still {what} was found in the keypoints; "
                             "give calibration.apose_frame / tpose_frame in take.json (or --apose-frame / "
                             "--tpose-frame)", path=str(take.root))
        notes.append(f"{what} frame {why}: found the {what} held at frame {frame}")
        out[what] = frame
    return int(out["A-pose"]), int(out["T-pose"])


def calibrate_take(take: Take, apose_frame: int | None = None, tpose_frame: int | None = None,
                   yaw_deg: float | None = None, pitch_deg: float | None = None, window: int | None = None,
                   offset: float | str | None = None, progress: Progress | None = None) -> TakeCalibration:
    """Arguments left None come from take.json; the result is saved to calibration.json.

    A pose frame that take.json does not give, or gives outside the video, is looked
    for in the keypoints (core.pose_frames) and the notes say so; only when no frame
    holds the pose does calibration stop. Frames passed as arguments are used as given."""
    cfg = take.calibration
    for what, frame in (("A-pose", apose_frame), ("T-pose", tpose_frame)):
        if frame is not None and frame < 0:
            raise InputError(f"the {what} frame {frame} is negative", path=str(take.root), frame=frame)
    explicit = {"A-pose": apose_frame is not None, "T-pose": tpose_frame is not None}
    apose_frame = cfg.get("apose_frame") if apose_frame is None else apose_frame
    tpose_frame = cfg.get("tpose_frame") if tpose_frame is None else tpose_frame
    yaw_deg = float(cfg.get("yaw_deg", 0.0) if yaw_deg is None else yaw_deg)
    pitch_deg = float(cfg.get("pitch_deg", 0.0) if pitch_deg is None else pitch_deg)
    window = int(cfg.get("window", DEFAULT_WINDOW) if window is None else window)
    offset = take.sync_offset if offset is None else offset

    kp, source = take_keypoints(take, progress)
    notes = [source]
    apose_frame, tpose_frame = _pose_frames(kp, apose_frame, tpose_frame, take, notes, explicit)
    rec = take.load_imu()
    notes += rec.notes
    site_to_sensor = resolve_mapping(rec, take.sensor_map, take.sites)
    sync = None
    if offset == "auto":
        sync = estimate_offset(kp, [rec.sensor(s) for s in site_to_sensor.values()], rec.up)
        offset = sync.offset_s
        notes.append(f"IMU offset estimated: {offset:+.3f} s (confidence {sync.confidence:.2f})")
    frames = {}
    for what, frame in (("A-pose", int(apose_frame)), ("T-pose", int(tpose_frame))):
        idx = _pose_window(frame, len(kp), window, what, take)
        imu = frames_from_recording(rec, site_to_sensor, idx / kp.fps, float(offset))
        notes += imu.notes
        mats = []
        for n, site in enumerate(imu.sites):
            seen = imu.observed[:, n]
            if not seen.any():
                raise InputError(f"sensor for {site} has no data around the {what} frame {frame}",
                                 path=rec.source, frame=frame)
            mats.append(mean_rotation(quat_to_matrix(imu.quats[seen, n])))
        frames[what] = np.stack(mats)
    template = load_template()
    result = calibrate(frames["A-pose"], frames["T-pose"], template.imu_sites(take.sites), template.rest_joints,
                       rec.up, yaw_deg, pitch_deg)
    result.apose_frame, result.tpose_frame = int(apose_frame), int(tpose_frame)
    result.offset_s = float(offset)
    result.save(take.calibration_path)
    return TakeCalibration(result, float(offset), sync, notes)
