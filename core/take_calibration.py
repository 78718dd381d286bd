"""Calibrate a take: keypoints, IMU log, sync offset and the two pose frames
-> calibration.json (the steps behind `hybridcap calibrate` and the Blender panel)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .calibration import Calibration, body_to_camera, calibrate, canonical_bone_orientations, mean_rotation
from .detector import DETECTOR_ID, Progress, detect_cached
from .errors import InputError
from .held_pose import estimate_held_pose
from .imu_resample import frames_from_recording, resolve_mapping
from .imu_sites import DEFAULT_SUBSET, subset
from .keypoints import Keypoints, load_keypoints
from .limb_planes import LimbPlaneFit, fit_limb_planes
from .openpose import read_openpose_folder
from .rotations import quat_to_matrix, rotation_between_vectors
from .scene_tilt import MAX_SIGMA_DEG as SCENE_MAX_SIGMA_DEG, estimate_scene_tilt
from .sync import SyncEstimate, estimate_offset
from .take import Take
from .template import load_template
from .video import probe

DEFAULT_WINDOW = 5      # frames either side of each pose frame, averaged
# How far the limb-plane fit's tilt strays with MediaPipe's keypoints on rendered takes
# (pitch, roll; docs/evaluation.md), beyond its own sigma: the detector's pose-dependent bias.
DETECTOR_TILT_ERROR_DEG = (4.0, 1.0)
# A keypoint bias constant over a take, each limb end in x and y (1-sigma): MediaPipe's median
# offset per keypoint from ideal keypoints (training.eval_detector), RMS over the 8 limb keypoints
# of 20 rendered takes (1.07 px; 1.48 on the four held-out renders). Through the take's geometry
# (core.limb_planes, bias_sigma_deg) it says how faintly the take shows the tilt; where it and the
# fit's noise move an angle by more than MAX_TILT_SIGMA_DEG, the take does not fix that angle and
# the camera is taken as level about it (a performer in place at the image centre: 6.4 deg, and
# MediaPipe read the pitch -15.3 for +4; 27 other renders, the performer moving about: 0.8-3.1).
KEYPOINT_BIAS_PX = 1.1
MAX_TILT_SIGMA_DEG = 5.0
# "auto" decides level or tilted per angle as a choice between two models of where people
# put cameras: level, or tilted by an angle of this spread (pitch, roll; 1-sigma degrees),
# equally likely a priori (level_or_tilted).
TILT_PRIOR_DEG = (8.0, 3.0)
# A sensor whose A- and T-pose frames agree with the canonical poses within this was held in them
# (rendered canonical holds: 0.0-0.3 deg; poses held as people hold them: 2.7-27 deg).
CANONICAL_RESIDUAL_DEG = 2.0
# A limb held off the canonical poses the same way in both frames (an elbow bent as much in the
# A- as in the T-pose) leaves no residual between them; the limb-plane fit shows it. Where the
# keypoints sit on the IMU limbs' planes within TRUSTED_FIT_RMS_DEG (rms), the fit's limb
# directions are good to about a degree, and a limb it sees more than TRUSTED_FIT_DEVIATION_DEG
# off the canonical pose is taken as held off it. MediaPipe's keypoints sit 3-7 deg off (biased by
# several degrees on the forearms): on the 29 rendered takes the fit put the limbs whose two frames
# agreed 0.2-8.0 deg off the poses, and bn_kick's left forearm, held 13 deg off both, 13.7; there
# the bound is DETECTOR_FIT_DEVIATION_DEG.
TRUSTED_FIT_RMS_DEG = 2.5
TRUSTED_FIT_DEVIATION_DEG = 3.0
DETECTOR_FIT_DEVIATION_DEG = 11.0
# A sensor held in the canonical poses (its two frames within CANONICAL_RESIDUAL_DEG) has its limb
# direction in the sensor frame from those frames, whatever the camera's tilt (the tilt turns the
# canonical bones and R_I2C alike). The limb-plane fit keeps it there: moving it this far costs as
# much as one keypoint's noise (core.limb_planes, limb_prior_deg). Free, the limb directions trade
# against the pitch, and MediaPipe's keypoints pulled the fit's pitch 0.8-9.6 deg off on eight
# rendered takes with canonical holds (camera_high with exact keypoints: within 0.1); held, within
# 1.2 deg on seven of them (docs/calibration_evaluation.md). Not where the tilt is known before
# the fit (given, from the room's lines, or level) and another limb's two frames disagreed: there
# is no pitch to anchor, and a performer who held one limb off the poses may have held the others
# off alike, which would turn the heading (bn_kick's left forearm, 13 deg off both poses: with
# its true tilt given, the fit's R_I2C 6.0 deg off held, 2.3 free). Where every limb agrees, held
# they keep a short take's fit steady (a 4-second render with every limb held and the camera
# given: R_I2C 6.6 deg off free, under 2 held; tests/blender/test_render_take.py).
HELD_LIMB_PRIOR_DEG = 0.3
# Where no sensor was held in the canonical poses, the pitch comes from the floor under the
# feet's contacts (core.grounding.floor_pitch) when at least FLOOR_MIN_RUNS contact runs give it
# within FLOOR_PITCH_MOST_SIGMA_DEG (bootstrap), weighed with the limb-plane fit's estimate. On 13
# rendered takes the floor alone was 0.4-2.3 deg off where its spread was within that, 5-18 deg
# where it was not (docs/calibration_evaluation.md). FLOOR_TILT_ERROR_DEG: the bias beyond the
# bootstrap's spread (depth error that grows with distance turns the floor).
FLOOR_MIN_RUNS = 6
FLOOR_PITCH_MOST_SIGMA_DEG = 2.0
FLOOR_TILT_ERROR_DEG = 1.5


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


def _held_keypoints(kp: Keypoints, canon: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (M, 2) and confidences (M,) of a held pose: the median of the window's
    confident detections, and the mean confidence."""
    conf = kp.confidence[idx]
    pts = np.where((conf >= 0.5)[..., None], canon[idx], np.nan)
    with np.errstate(all="ignore"):
        med = np.nanmedian(pts, axis=0)
    seen = np.isfinite(med).all(1)
    return np.where(seen[:, None], med, 0.0), np.where(seen, conf.mean(0), 0.0)


def limb_segments(marker_set, sites) -> list[tuple[int, int]]:
    """Per sensor, the keypoints at its bone's two ends (for the tilt estimate)."""
    from .skeleton import BONE_CHILD, JOINT_NAMES
    out = []
    for b in sites.bones:
        name = JOINT_NAMES[b]
        child = BONE_CHILD.get(name)
        if child in marker_set.landmarks and name in marker_set.landmarks:
            out.append((marker_set.landmarks.index(name), marker_set.landmarks.index(child)))
        else:
            out.append(None)
    return out


def calibrate_take(take: Take, apose_frame: int | None = None, tpose_frame: int | None = None,
                   yaw_deg: float | None = None, pitch_deg: float | None = None, window: int | None = None,
                   offset: float | str | None = None, progress: Progress | None = None,
                   roll_deg: float | None = None, body=None, tilt: str | None = None,
                   keypoints: tuple[Keypoints, str] | None = None, floor: bool = True,
                   floor_tilt: tuple[float, tuple[float, float]] | None = None,
                   scene_lines: bool = True) -> TakeCalibration:
    """Arguments left None come from take.json; the result is saved to calibration.json.

    A pose frame that take.json does not give, or gives outside the video, is looked
    for in the keypoints (core.pose_frames) and the notes say so; only when no frame
    holds the pose does calibration stop. Frames passed as arguments are used as given.

    The camera's pitch and roll: as given (argument or take.json calibration.pitch_deg /
    roll_deg; one given means the other is 0), else (with scene_lines and take.json's
    calibration.room_lines not false, and calibration.tilt not "level") from the room's
    straight lines where they fix both within core.scene_tilt.MAX_SIGMA_DEG (_scene_tilt),
    else the limb-plane fit's estimate over the whole take (core.limb_planes) as
    calibration.tilt says (auto: where it stands out of its uncertainty; estimate; level).
    Then the closed-form two-frame calibration against the canonical poses
    (core.calibration: tilt from gravity, heading from the arms' turns). Sensors whose
    two frames disagree with the canonical poses by over
    CANONICAL_RESIDUAL_DEG were held off them: their bones at the two frames come from
    the limb-plane fit, and R_I2C too; with too little motion for the fit, from the held
    frames' keypoints (core.held_pose). The notes say which.
    Where no sensor was held in the canonical poses, nothing anchors the fit's pitch, and with
    `floor` the pitch comes from the floor under the take's feet instead where that is sure
    (floor_checked); floor_tilt (pitch, (pitch sigma, roll sigma)) is how that second pass is told.
    body: the performer's Template (default the shipped one). keypoints: (Keypoints, where
    they came from) when the caller has read them already (core.capture)."""
    cfg = take.calibration
    for what, frame in (("A-pose", apose_frame), ("T-pose", tpose_frame)):
        if frame is not None and frame < 0:
            raise InputError(f"the {what} frame {frame} is negative", path=str(take.root), frame=frame)
    explicit = {"A-pose": apose_frame is not None, "T-pose": tpose_frame is not None}
    apose_frame = cfg.get("apose_frame") if apose_frame is None else apose_frame
    tpose_frame = cfg.get("tpose_frame") if tpose_frame is None else tpose_frame
    yaw_deg = float(cfg.get("yaw_deg", 0.0) if yaw_deg is None else yaw_deg)
    pitch_deg = cfg.get("pitch_deg") if pitch_deg is None else pitch_deg
    roll_deg = cfg.get("roll_deg") if roll_deg is None else roll_deg
    tilt_mode = str(cfg.get("tilt", "auto") if tilt is None else tilt)
    window = int(cfg.get("window", DEFAULT_WINDOW) if window is None else window)
    offset = take.sync_offset if offset is None else offset

    kp, source = keypoints if keypoints is not None else take_keypoints(take, progress)
    if not kp.detected.any():
        raise InputError(f"no person was found in any of the {len(kp)} frames ({source}): check that the "
                         "video shows the performer (or that the keypoints file is this take's)", path=str(take.root))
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
    template = body if body is not None else load_template()
    sites = template.imu_sites(take.sites)
    markers = template.marker_set(kp.marker_set)
    intrinsics = take.intrinsics(kp.width, kp.height)
    canon = kp.canonical(intrinsics)
    sensors, held_kp = {}, {}
    for pose, what, frame in (("apose", "A-pose", int(apose_frame)), ("tpose", "T-pose", int(tpose_frame))):
        idx = _pose_window(frame, len(kp), window, what, take)
        imu = frames_from_recording(rec, site_to_sensor, idx / kp.fps, float(offset), frames=idx)
        notes += imu.notes
        mats = []
        for n, site in enumerate(imu.sites):
            seen = imu.observed[:, n]
            if not seen.any():
                raise InputError(f"sensor for {site} has no data around the {what} frame {frame}",
                                 path=rec.source, frame=frame)
            mats.append(mean_rotation(quat_to_matrix(imu.quats[seen, n])))
        sensors[pose] = np.stack(mats)
        held_kp[pose] = _held_keypoints(kp, canon, idx)

    def two_frame(pitch: float, roll: float, source: str, sigma=None, lifted: bool = False) -> Calibration:
        """The closed-form calibration from the two held frames, against the canonical poses
        or (lifted) the pose core.held_pose lifts from the keypoints."""
        held = None
        if lifted:
            R_bc = body_to_camera(yaw_deg, pitch, roll)
            held = {pose: estimate_held_pose(pose, *held_kp[pose], markers, template.rest_joints, sites.bones,
                                             R_bc).bones for pose in held_kp}
        return calibrate(sensors["apose"], sensors["tpose"], sites, template.rest_joints, rec.up, yaw_deg,
                         pitch, roll, held, source, sigma)

    if floor_tilt is not None:
        pitch_deg = floor_tilt[0]
    scene = None
    scene_lines = scene_lines and bool(cfg.get("room_lines", True))
    if scene_lines and floor_tilt is None and pitch_deg is None and roll_deg is None and tilt_mode != "level" \
            and take.video is not None:
        scene = _scene_tilt(take, kp, intrinsics, tilt_mode, notes)
        if scene is not None:
            pitch_deg, roll_deg = scene[0]
    numbers = pitch_deg is not None or roll_deg is not None
    given = numbers or tilt_mode == "level"
    tilt = (float(pitch_deg or 0.0), float(roll_deg or 0.0)) if given else None
    source, sigma = ("given" if numbers else "level"), None
    if floor_tilt is not None:
        source, sigma = "floor", tuple(float(v) for v in floor_tilt[1])
    if scene is not None:
        source, sigma = "scene", scene[1]
    fit_pitch = None                   # (estimate, sigma) of the limb-plane fit's pitch, where it made one
    first = two_frame(*(tilt or (0.0, 0.0)), source)
    held_first = tuple(s for s in sites.names if _held_canonically(first, s))
    # the limbs the fit keeps near their two frames' direction (HELD_LIMB_PRIOR_DEG says when)
    held_in_fit = held_first if not given or len(held_first) == len(sites.names) else ()
    verticals = [v for v in (_standing_vertical(markers, *held_kp[p]) for p in held_kp) if v is not None]
    fit = _limb_plane_fit(kp, canon, rec, site_to_sensor, float(offset), sites, markers, template.rest_joints,
                          first, tilt, np.array(verticals).reshape(-1, 2, 2), KEYPOINT_BIAS_PX / intrinsics.fx,
                          held=held_in_fit)
    bias_note = "" if not np.isfinite(fit.bias_sigma_deg).all() else \
        (f"; a keypoint bias of {KEYPOINT_BIAS_PX:g} px constant over the take would move them by "
         + ("" if given else f"{fit.bias_sigma_deg[0]:.1f} / {fit.bias_sigma_deg[1]:.1f} / ")
         + f"{fit.bias_sigma_deg[2]:.1f} deg")
    notes.append(fit.note + bias_note)
    tilt = tilt or (0.0, 0.0)
    if fit.usable and not given:
        # The fit's own sigma is white noise's, which averages out over the frames; a keypoint
        # bias constant over the take does not (fit.bias_sigma_deg), and the detector's
        # pose-dependent bias adds to both. An angle is applied only where the take fixes it
        # (the first two within MAX_TILT_SIGMA_DEG) and it stands out of all three; otherwise
        # the camera is level about it.
        geometric = [float(np.hypot(s, b)) for s, b in zip(fit.sigma_deg[:2], fit.bias_sigma_deg[:2])]
        sigma = tuple(float(np.hypot(g, e)) for g, e in zip(geometric, DETECTOR_TILT_ERROR_DEG))
        fixed = [g <= MAX_TILT_SIGMA_DEG for g in geometric]
        estimate = (fit.pitch_deg, fit.roll_deg)
        fit_pitch = (estimate[0], sigma[0])
        tilt = tilt_used(estimate, sigma, tilt_mode, fixed)
        source = "estimated" if any(tilt) else "level"
        if tilt_mode == "auto":
            notes.append(f"camera tilt used: pitch {tilt[0]:+.1f} deg, roll {tilt[1]:+.1f} deg (an estimate "
                         f"within {level_or_tilted(sigma[0], TILT_PRIOR_DEG[0]):.1f} / "
                         f"{level_or_tilted(sigma[1], TILT_PRIOR_DEG[1]):.1f} deg of level, where a level camera "
                         f"explains it better, is taken as level; uncertainty +-{sigma[0]:.1f} / {sigma[1]:.1f} deg "
                         "with the detector's bias)")
        for what, ok, moved in zip(("pitch", "roll"), fixed, geometric):
            if not ok:
                used = "the camera is taken as level about it" if tilt_mode == "auto" else \
                    "it is used as it is, as calibration.tilt says"
                notes.append(f"the take does not fix the camera's {what}: a keypoint bias of {KEYPOINT_BIAS_PX:g} "
                             f"px constant over the take, with the fit's noise, moves the estimate by {moved:.1f} "
                             f"deg (a performer who stays near the image centre shows it only through "
                             f"perspective); {used}: give calibration.{what}_deg in take.json if you know it")
        if tilt != estimate:
            fit = _limb_plane_fit(kp, canon, rec, site_to_sensor, float(offset), sites, markers,
                                  template.rest_joints, first, tilt, np.zeros((0, 2, 2)), held=held_in_fit)
    # Which pose was held: where a sensor's two frames agree with the canonical A- and T-pose,
    # the canonical bones are exact (and beat any estimate from the keypoints); a limb held
    # off them shows as a residual between its two frames.
    canonical = two_frame(*tilt, source, sigma)
    off = [s for s in sites.names if not _held_canonically(canonical, s)]
    pose_bones = canonical_bone_orientations(template.rest_joints, sites, body_to_camera(yaw_deg, *tilt))
    limb_rest = limb_rest_directions(sites, markers, template.rest_joints)
    limbs = {pose: np.einsum("ij,njk,nk->ni", fit.R_i2c, sensors[pose], fit.limb_in_sensor) for pose in pose_bones}
    if fit.usable:
        # A limb the fit sees held off the canonical pose is off, even where its two frames agree
        # (held the same way off both poses): by more than a degree or so where the keypoints sit
        # on the IMU limbs' planes this well, by more than the detector's own bias otherwise.
        most = TRUSTED_FIT_DEVIATION_DEG if fit.rms_deg < TRUSTED_FIT_RMS_DEG else DETECTOR_FIT_DEVIATION_DEG
        for n, site in enumerate(sites.names):
            seen = [np.degrees(np.arccos(np.clip(limbs[p][n] @ (pose_bones[p][n] @ limb_rest[n]), -1, 1)))
                    for p in pose_bones if np.isfinite(limbs[p][n]).all()]
            if site not in off and seen and max(seen) > most:
                off.append(site)
    if not off:
        result = canonical
        notes.append(f"every sensor's A- and T-pose frames agree with the canonical poses (within "
                     f"{CANONICAL_RESIDUAL_DEG:g} deg): calibrated against them")
    elif fit.usable:
        # Those limbs' directions at the two frames follow from the fit, their twist from the
        # canonical pose (the smallest turn onto each direction); the others stay canonical.
        held = {pose: np.stack([rotation_between_vectors(B @ r, d) @ B if site in off and np.isfinite(d).all()
                                else B for site, B, r, d in zip(sites.names, bones, limb_rest, limbs[pose])])
                for pose, bones in pose_bones.items()}
        result = calibrate(sensors["apose"], sensors["tpose"], sites, template.rest_joints, rec.up, yaw_deg,
                           *tilt, held, source, sigma, R_i2c=fit.R_i2c)
        notes.append(f"held off the canonical poses: {', '.join(off)}; their bones, and R_I2C, from the "
                     "limb-plane fit")
    else:
        result = two_frame(*tilt, source, sigma, lifted=True)
        notes.append(f"held off the canonical poses: {', '.join(off)}; the take has too little motion for the "
                     "limb-plane fit, so the bones are lifted from the held frames' keypoints (less accurate)")
    result.apose_frame, result.tpose_frame = int(apose_frame), int(tpose_frame)
    result.offset_s = float(offset)
    result.held_canonically = held_first
    if floor and not given and not result.held_canonically:
        checked = floor_checked(take, result, fit_pitch, (kp, source), template, window, tilt_mode, notes)
        if checked is not None:
            checked.sync = sync
            return checked
    notes += result.report()
    result.save(take.calibration_path)
    return TakeCalibration(result, float(offset), sync, notes)


def floor_checked(take: Take, calibration: Calibration, fit_pitch: tuple[float, float] | None,
                  keypoints: tuple[Keypoints, str], template, window: int, tilt_mode: str,
                  notes: list[str]) -> TakeCalibration | None:
    """The take calibrated again with the floor's pitch (core.capture.floor_pitch_of_take) where
    the floor is sure of it (FLOOR_PITCH_MOST_SIGMA_DEG), weighed with the limb-plane fit's
    estimate fit_pitch (estimate, sigma; their errors have different causes: the keypoints' bias
    through the free limbs, the depth through the floor) by their variances: as that with tilt
    "estimate", else (auto) level where level explains it better (level_or_tilted). None, with a
    note saying why, where the floor is not sure. The roll stays the limb-plane fit's."""
    from .capture import floor_pitch_of_take    # core.capture builds on this module
    lacking = [site for site in subset(DEFAULT_SUBSET) if site not in take.sites]
    found = None if lacking else floor_pitch_of_take(take, calibration, keypoints, template)
    if found is None or found.runs < FLOOR_MIN_RUNS or found.sigma_deg > FLOOR_PITCH_MOST_SIGMA_DEG:
        why = f"the shipped network also reads {', '.join(lacking)}" if lacking else \
            "too few stretches of the feet on it" if found is None or found.runs < FLOOR_MIN_RUNS else \
            f"its pitch {found.pitch_deg:+.1f} deg is unsure (+-{found.sigma_deg:.1f})"
        notes.append(f"no sensor held in the canonical poses anchors the pitch, and the floor cannot check it "
                     f"({why}): the limb-plane fit's stands")
        return None
    floor_sigma = float(np.hypot(found.sigma_deg, FLOOR_TILT_ERROR_DEG))
    estimates = [(found.pitch_deg, floor_sigma)] + ([fit_pitch] if fit_pitch is not None else [])
    weights = np.array([1.0 / s ** 2 for _, s in estimates])
    both = float(weights @ [p for p, _ in estimates] / weights.sum())
    sigma = float(1.0 / np.sqrt(weights.sum()))
    tilted = tilt_mode == "estimate" or abs(both) > level_or_tilted(sigma, TILT_PRIOR_DEG[0])
    pitch = both if tilted else 0.0
    fit_text = "" if fit_pitch is None else \
        f"; with the limb-plane fit's {fit_pitch[0]:+.1f} +- {fit_pitch[1]:.1f}: {both:+.1f} +- {sigma:.1f}"
    notes.append(f"no sensor held in the canonical poses anchors the pitch: the floor under the feet the camera "
                 f"sees ({found.runs} stretches on it, {found.depth_spread:.1f} m apart in depth) gives "
                 f"{found.pitch_deg:+.1f} +- {floor_sigma:.1f} deg{fit_text} "
                 f"(used: {pitch:+.1f})")
    roll_sigma = calibration.tilt_sigma_deg[1] if calibration.tilt_sigma_deg else 0.0
    again = calibrate_take(take, calibration.apose_frame, calibration.tpose_frame, calibration.yaw_deg,
                           window=window, offset=calibration.offset_s, roll_deg=calibration.roll_deg, body=template,
                           keypoints=keypoints, floor=False, floor_tilt=(pitch, (sigma, roll_sigma)))
    again.notes = notes + [n for n in again.notes[1:] if n not in notes]
    return again


def _scene_tilt(take: Take, kp: Keypoints, intrinsics, tilt_mode: str,
                notes: list[str]) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """((pitch, roll), (their sigmas)) from the room's lines (core.scene_tilt) where they fix both;
    with tilt "auto" an angle within its uncertainty of level is taken as level (level_or_tilted),
    as for the limb-plane fit's. None, with a note saying why, where the lines do not fix them."""
    found = estimate_scene_tilt(take.video, kp.pixels, kp.confidence, intrinsics)
    if isinstance(found, str):
        notes.append(f"camera tilt not taken from the video's lines: {found}")
        return None
    if not found.fixes_tilt:
        notes.append(f"{found.describe()}: not sure enough to use (more than {SCENE_MAX_SIGMA_DEG:g} deg)")
        return None
    tilt = tilt_used((found.pitch_deg, found.roll_deg), found.sigma_deg, tilt_mode)
    notes.append(f"{found.describe()}; used: pitch {tilt[0]:+.1f}, roll {tilt[1]:+.1f} deg")
    return tilt, found.sigma_deg


def _held_canonically(calibration: Calibration, site: str) -> bool:
    """Whether the sensor's two frames agree with the canonical A- and T-pose (a two-frame
    calibration's residuals; the tilt does not change them)."""
    return max(calibration.residual_deg[site]) <= CANONICAL_RESIDUAL_DEG


def tilt_used(estimate, sigma, tilt_mode: str, fixed=(True, True)) -> tuple[float, float]:
    """The (pitch, roll) used from an estimate with its sigmas: as it is with tilt "estimate";
    with "auto" each angle the take fixes and that a tilted camera explains better than a level
    one (level_or_tilted, TILT_PRIOR_DEG), else 0."""
    if tilt_mode == "estimate":
        return tuple(float(v) for v in estimate)
    return tuple(float(v) if ok and abs(v) > level_or_tilted(s, p) else 0.0
                 for v, s, p, ok in zip(estimate, sigma, TILT_PRIOR_DEG, fixed))


def level_or_tilted(sigma: float, prior: float) -> float:
    """The estimate (degrees) beyond which a tilted camera explains it better than a level one:
    the estimate ~ N(angle, sigma^2); level: angle 0; tilted: angle ~ N(0, prior^2); the two
    equally likely. Equal likelihoods at e^2 = ln(1 + prior^2/sigma^2) / (1/sigma^2 - 1/(sigma^2 + prior^2))."""
    s2, p2 = sigma ** 2, sigma ** 2 + prior ** 2
    return float(np.sqrt(np.log(p2 / s2) / (1.0 / s2 - 1.0 / p2)))


def _standing_vertical(markers, canonical_kp: np.ndarray, confidence: np.ndarray) -> np.ndarray | None:
    """A standing performer's vertical (the ankles' midpoint, then the shoulders' midpoint; Z=1
    plane, (2, 2)) from a held frame's keypoints; None unseen."""
    ends = []
    for pair in (("left_ankle", "right_ankle"), ("left_shoulder", "right_shoulder")):
        idx = [markers.landmarks.index(n) for n in pair if n in markers.landmarks]
        if len(idx) != 2 or min(confidence[idx]) < 0.5:
            return None
        ends.append(canonical_kp[idx].mean(0))
    return np.stack(ends)


def limb_rest_directions(sites, markers, rest_joints: np.ndarray) -> np.ndarray:
    """Each sensor bone's limb direction in its own frame (its rest direction: bone frames are
    the identity at rest) as the keypoints show it: from the bone's keypoint to its child's,
    where the markers put them (the detector marker model's offsets, core.markers); NaN
    where the keypoints do not show the limb."""
    at_rest = markers.positions(np.tile(np.eye(3), (len(rest_joints), 1, 1)), rest_joints)
    out = []
    for seg, b in zip(limb_segments(markers, sites), sites.bones):
        if seg is None:
            out.append(np.full(3, np.nan))
        else:
            d = at_rest[seg[1]] - at_rest[seg[0]]
            out.append(d / np.linalg.norm(d))
    return np.stack(out)


def _limb_plane_fit(kp: Keypoints, canon: np.ndarray, rec, site_to_sensor, offset: float, sites, markers,
                    rest_joints: np.ndarray, first: Calibration, tilt, verticals: np.ndarray,
                    keypoint_bias: float = 0.0, held: tuple[str, ...] = ()) -> LimbPlaneFit:
    """core.limb_planes over the whole take, started from the two-frame calibration `first`.
    Sensors on limbs the keypoints do not show keep their two-frame R_S2B (NaN limb); the
    sensors in `held` keep their limb direction near the two frames' (HELD_LIMB_PRIOR_DEG)."""
    imu = frames_from_recording(rec, site_to_sensor, np.arange(len(kp)) / kp.fps, offset, allow_partial=True)
    segments = limb_segments(markers, sites)
    use = [n for n, seg in enumerate(segments) if seg is not None]
    if not use:
        return LimbPlaneFit(0.0, 0.0, first.R_i2c, np.full((len(segments), 3), np.nan), (np.inf,) * 3,
                            (np.inf,) * 3, 0, np.nan, False,
                            "no sensor on a limb the keypoints show: no limb-plane fit")
    rest = limb_rest_directions(sites, markers, rest_joints)
    start = np.stack([first.R_s2b[sites.names[n]].T @ rest[n] for n in use])
    prior = np.array([HELD_LIMB_PRIOR_DEG if sites.names[n] in held else np.inf for n in use])
    fit = fit_limb_planes(canon, kp.confidence, [segments[n] for n in use], quat_to_matrix(imu.quats[:, use]),
                          imu.observed[:, use], rec.up, first.R_i2c, start, tilt, verticals,
                          markers.mirror_permutation(), prior, keypoint_bias)
    limbs = np.full((len(segments), 3), np.nan)
    limbs[use] = fit.limb_in_sensor
    fit.limb_in_sensor = limbs
    return fit
