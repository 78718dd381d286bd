"""The capture pipeline: a take folder -> network -> refiner -> a Motion, as typed stages.

    inputs = load_inputs(take)                      # keypoints, calibration, IMU on video frames, once
    net_out = run_network(net, inputs, "offline")   # the network, batch or frame by frame
    root = solve_pelvis(net_out, inputs)            # closed-form root from keypoints + network pose
    local, root = run_refiner(net_out, root, inputs, config, "offline")   # the refiner

capture() runs them in order; the evaluation tables, the benchmarks and the Blender
operators call the same stages. The Motion is in the camera frame.

The stages see the camera levelled (TakeInputs.view): keypoint rays, IMU orientations and
accelerations turned by the calibration's pitch and roll into a camera at the same centre
that looks level, and the motion turned back (TakeInputs.camera_motion). The network reads
everything in the camera's frame, so it cannot tell a torso tilted towards the camera from
a camera tilted towards the torso; given a tilted camera it leaned the captured torso with
the camera's pitch (neck +65 mm off on a camera looking down 12 degrees, -102 on one
looking up 10). The tilt is what the calibration knows from gravity, so the network and
the refiner work where it is zero.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .acceleration import padded_second_difference, span_frames
from .calibration import Calibration, camera_from_world_tilt, camera_up, load_calibration
from .camera import Intrinsics, turned_view
from .errors import InputError
from .features import assemble
from .grounding import (FloorPitch, Ground, ankle_acceleration, contact_targets, feet_seen, find_ground, floor_pitch,
                        sole_clearance, soles_on_floor)
from .imu_resample import FrameImu, frames_from_recording, resolve_mapping
from .imu_sites import SITE_NAMES, subset
from .keypoint_check import TORSO as KEYPOINT_TORSO
from .keypoint_check import KeypointCheck, check_keypoints, limb_keypoints
from .keypoints import Keypoints, remap_keypoints
from .kinematics import attached_points
from .markers import MARKER_SETS
from .motion import Motion
from .network import NETWORK_PATH, HybridCapNetwork, NetworkOutput
from .refiner import FrameObservations, Refiner, RefinerConfig
from .root_solve import root_normal_equations
from .root_track import track_root
from .skeleton import BONE_CHILD, JOINT_INDEX, JOINT_NAMES
from .smoothing import smooth_motion
from .take import TAKE_FILE, Take
from .performer_size import performer_size
from .take_calibration import (DEFAULT_WINDOW, KEYPOINT_BIAS_PX, calibrate_take, limb_rest_directions,
                               limb_segments, take_keypoints)
from .template import load_template

NETWORK_MARKER_SET = "blazepose33"      # the layout of the shipped network (HybridCapNetwork.marker_set)


# The lower-leg IMU sites and the ankles they carry, in core.grounding's foot order (left, right).
LOWER_LEGS = (("left_lower_leg", "left_ankle"), ("right_lower_leg", "right_ankle"))


def _difference_seen(observed: np.ndarray, n: int) -> np.ndarray:
    """(F,) bool: frames whose padded second difference over +-n (core.acceleration) reads only
    observed frames (that difference run on NaN-marked gaps, so its padding rule is the one
    used); all False where the take is too short to tell."""
    if len(observed) <= 2 * n:
        return np.zeros(len(observed), bool)
    return np.isfinite(padded_second_difference(np.where(observed, 0.0, np.nan), 1.0, n))


@dataclass
class TakeInputs:
    """Everything the network and the refiner read from a take, on the video's frames."""
    keypoints: Keypoints                # one entry per video frame (padded with empty frames)
    intrinsics: Intrinsics
    calibration: Calibration
    imu: FrameImu                       # the take's IMU sites, resampled onto the frames
    body: object                        # core.template.Template (or a rigged scan's)
    notes: list[str] = field(default_factory=list)
    level: bool = True                  # the stages see the camera levelled by its calibrated tilt (view)
    set_aside: np.ndarray | None = None  # (F, M) keypoints the IMUs contradict (core.keypoint_check): unused

    @property
    def fps(self) -> float:
        return self.keypoints.fps

    @property
    def frames(self) -> int:
        return len(self.keypoints)

    @cached_property
    def view(self) -> np.ndarray:
        """(3, 3) the stages' frame -> the camera's: the camera levelled by the calibration's
        pitch and roll (core.calibration.camera_from_world_tilt); the identity for a level
        camera or with level False. The stages' inputs below are in the stages' frame."""
        c = self.calibration
        return camera_from_world_tilt(c.pitch_deg, c.roll_deg) if self.level else np.eye(3)

    @cached_property
    def _turned(self) -> np.ndarray:
        return turned_view(self.keypoints.canonical(self.intrinsics), self.view)

    @cached_property
    def canonical(self) -> np.ndarray:
        """(F, M, 2) keypoints on the Z=1 plane of the stages' (levelled) camera (0 for a ray the
        levelling turns away from it: a camera looking almost straight down or up)."""
        return np.nan_to_num(self._turned)

    @cached_property
    def confidence(self) -> np.ndarray:
        """(F, M) the keypoints' confidences; 0 outside the image (core.keypoints.inside_image),
        where the levelled camera has no point for the ray and where set aside."""
        seen = self.keypoints.inside & np.isfinite(self._turned).all(-1)
        if self.set_aside is not None:
            seen &= ~self.set_aside
        return np.where(seen, self.keypoints.confidence, 0.0)

    @property
    def sites(self) -> tuple[str, ...]:
        return tuple(self.imu.sites)

    @cached_property
    def orientations(self) -> np.ndarray:
        """(F, N, 3, 3) calibrated bone orientations in the stages' frame (zero where unobserved)."""
        ori = self.view.T @ self.calibration.bone_orientations(self.imu.sites, self.imu.quats)
        return np.where(self.imu.observed[..., None, None], ori, 0.0)

    @cached_property
    def accelerations(self) -> np.ndarray:
        """(F, N, 3) accelerations in the stages' frame (zero where unobserved)."""
        acc = self.calibration.accelerations(self.imu.acc) @ self.view             # rows: view^T a
        return np.where(self.imu.observed[..., None], acc, 0.0)

    @cached_property
    def ankle_acceleration(self) -> np.ndarray | None:
        """(F, 2) the left and right ankles' acceleration magnitudes from the lower-leg IMUs
        (core.grounding.ankle_acceleration; NaN where the IMU, or a frame its second
        difference needs, is unobserved), or None when the take has no IMU on a lower leg
        (core.grounding's contact cue)."""
        if not any(site in self.sites for site, _ in LOWER_LEGS):
            return None
        n = span_frames(self.fps)
        out = np.full((self.frames, 2), np.nan)
        rest = self.body.rest_joints
        for k, (site, ankle) in enumerate(LOWER_LEGS):
            if site not in self.sites:
                continue
            i = self.sites.index(site)
            sensor = self.body.imu_sites((site,))
            bone, offset = sensor.bones[0], sensor.offsets[0]
            acc = ankle_acceleration(self.accelerations[:, i], self.orientations[:, i],
                                     rest[JOINT_INDEX[ankle]] - rest[bone] - offset, self.fps)
            out[:, k] = np.where(_difference_seen(self.imu.observed[:, i], n), np.linalg.norm(acc, axis=1), np.nan)
        return out

    def features(self, sites=None) -> np.ndarray:
        """The network's input (core.features) with the IMUs at `sites` (default all the take's)."""
        sites = self.sites if sites is None else tuple(sites)
        missing = [s for s in sites if s not in self.sites]
        if missing:
            raise KeyError(f"the take has IMUs at {', '.join(self.sites)} only")
        idx = [self.sites.index(s) for s in sites]
        return assemble(self.canonical, self.confidence, self.orientations[:, idx], self.accelerations[:, idx],
                        self.body.key_bone_lengths)

    @property
    def stage_tilt(self) -> tuple[float, float]:
        """(pitch_deg, roll_deg) of the stages' camera: zero when levelled, else the calibration's."""
        c = self.calibration
        return (0.0, 0.0) if self.level else (c.pitch_deg, c.roll_deg)

    def camera_motion(self, local: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (F, 24, 3, 3) and pelvis positions (F, 3) in the stages' frame -> the
        camera's (only the root's rotation and the pelvis turn)."""
        local = local.copy()
        local[:, 0] = self.view @ local[:, 0]
        return local, root @ self.view.T

    def camera_ground(self, ground: Ground) -> Ground:
        """A Ground found in the stages' frame -> the camera's (up turned; the calibration's tilt)."""
        c = self.calibration
        return replace(ground, up=self.view @ ground.up, pitch_deg=c.pitch_deg, roll_deg=c.roll_deg)


@dataclass
class CaptureResult:
    motion: Motion
    network_motion: Motion              # the network alone, before refinement
    frames: int
    no_person: list[int]                # frames where no keypoints were found
    imu_unobserved: dict                # site -> frames without IMU data
    residual_deg: dict                  # calibration residuals
    seconds: dict                       # time per stage
    notes: list[str] = field(default_factory=list)
    keypoints: Keypoints | None = None  # the 2D input, one entry per frame
    intrinsics: object = None           # core.camera.Intrinsics of the video
    ground: Ground | None = None        # the floor under the motion, its contacts and world frame

    @property
    def fps_achieved(self) -> float:
        busy = self.seconds.get("network", 0.0) + self.seconds.get("refiner", 0.0)
        return self.frames / busy if busy > 0 else float("inf")


def _pad(kp: Keypoints, n: int) -> tuple[Keypoints, int]:
    """Keypoints for fewer frames than the video: pad with empty frames."""
    missing = n - len(kp)
    if missing <= 0:
        return kp, 0
    px = np.concatenate([kp.pixels, np.zeros((missing,) + kp.pixels.shape[1:])])
    conf = np.concatenate([kp.confidence, np.zeros((missing,) + kp.confidence.shape[1:])])
    return Keypoints(kp.marker_set, px, conf, kp.width, kp.height, kp.fps, kp.source), missing


def height_setting(take: Take) -> float | str:
    """take.json's performer.height_m: metres, "template" or "estimate" (the default)."""
    return take.performer.get("height_m", "estimate")


def performer_body(take: Take, body=None) -> tuple[object, str]:
    """The body the capture solves with before the take is measured, and a note saying where
    its size came from: `body` (a rigged scan) as given; else the template, scaled to
    take.json's performer.height_m where it gives metres. Otherwise the template's own size,
    with no note: with "estimate" (the default) sized_from_jump scales it next."""
    if body is not None:
        return body, ""
    template = load_template()
    height = height_setting(take)
    if height == "template":
        return template, (f"performer solved as the template's {template.height:.2f} m (performer.height_m "
                          "\"template\" in take.json; the root's depth scales with it)")
    if height == "estimate":
        return template, ""
    return template.scaled(float(height) / template.height), \
        f"performer height {float(height):.2f} m from take.json (the template scaled x{float(height) / template.height:.3f})"


def sized_from_jump(take: Take, kp: Keypoints, calib: Calibration, template) -> tuple[object, str]:
    """The template scaled to the height core.performer_size measures from the opening jump and
    the held A-pose, and a note; where it cannot, the template as it is and a note saying why."""
    window = int(take.calibration.get("window", DEFAULT_WINDOW))
    apose = calib.apose_frame if calib.apose_frame is not None else take.calibration.get("apose_frame")
    size = "neither the calibration nor take.json names the A-pose frame"
    if apose is not None:
        rec = take.load_imu()
        sites = template.imu_sites(take.sites)
        site_to_sensor = resolve_mapping(rec, take.sensor_map, take.sites)
        streams = [rec.sensor(site_to_sensor[s]) for s in sites.names]
        hold = np.arange(max(0, int(apose) - window), min(len(kp), int(apose) + window + 1))
        size = performer_size(kp, take.intrinsics(kp.width, kp.height), streams, sites, rec.up, calib.R_i2c,
                              calib.offset_s, hold, template, KEYPOINT_BIAS_PX, take.imu_acceleration)
    if isinstance(size, str):
        return template, (f"performer height not estimated ({size}): solved as the template's "
                          f"{template.height:.2f} m (set performer.height_m in take.json; the root's depth "
                          "scales with it)")
    return template.scaled(size.scale), size.describe(template.height)


def network_keypoints(take: Take, kp: Keypoints, marker_set: str, notes: list[str]) -> Keypoints:
    """A take's keypoints as the network reads them: in `marker_set`'s layout (keypoints in
    another one, OpenPose BODY_25 or COCO-18, mapped onto it, the points it lacks unseen) and
    padded with empty frames to the video's length. What was done goes in notes."""
    if kp.marker_set != marker_set:
        layout = kp.marker_set
        kp, carried = remap_keypoints(kp, marker_set)
        notes.append(f"{layout} keypoints mapped onto the network's {marker_set} input: {carried} of "
                     f"{len(MARKER_SETS[marker_set])} points the same landmark, others from the nearest one "
                     "(core.keypoints.NEAR_LANDMARKS) or unseen")
    n_frames = len(kp)
    if take.video is not None:
        from .video import probe
        n_frames = max(n_frames, probe(take.video).frame_count)
    kp, padded = _pad(kp, n_frames)
    if padded:
        notes.append(f"keypoints end {padded} frames before the video: those frames have no 2D input")
    return kp


def inputs_on_frames(take: Take, kp: Keypoints, template, calib: Calibration, notes: list[str]) -> TakeInputs:
    """TakeInputs from the network's keypoints (network_keypoints) and a calibration: the IMU
    log resampled onto the video's frames (frames the log does not cover, or dropouts, are
    marked unobserved rather than fatal)."""
    rec = take.load_imu()
    site_to_sensor = resolve_mapping(rec, take.sensor_map, take.sites)
    imu = frames_from_recording(rec, site_to_sensor, np.arange(len(kp)) / kp.fps, calib.offset_s, allow_partial=True)
    notes += imu.notes
    return TakeInputs(kp, take.intrinsics(kp.width, kp.height), calib, imu, template, notes)


def keypoint_check(inputs: TakeInputs, markers) -> KeypointCheck:
    """core.keypoint_check on a take's inputs: each sensor's limb (forearm, shin) as its
    calibrated IMU points it, against the limb's keypoints (markers: the body's, in the
    keypoints' layout)."""
    sites = inputs.body.imu_sites(inputs.sites)
    segments = limb_segments(markers, sites)
    rest = limb_rest_directions(sites, markers, inputs.body.rest_joints)
    directions = np.einsum("fnij,nj->fni", inputs.orientations, np.nan_to_num(rest))
    limb_kps = [None if seg is None else limb_keypoints(markers, seg, JOINT_INDEX[BONE_CHILD[JOINT_NAMES[b]]])
                for seg, b in zip(segments, sites.bones)]
    torso = [markers.landmarks.index(name) for name in KEYPOINT_TORSO if name in markers.landmarks]
    return check_keypoints(inputs.canonical, inputs.confidence, directions, inputs.imu.observed, segments,
                           limb_kps, torso, markers.mirror_permutation())


def checked_inputs(inputs: TakeInputs) -> TakeInputs:
    """The inputs with keypoint_check applied: the keypoints it sets aside unused, the frames it
    finds swapped read with left and right exchanged; its note added."""
    kp = inputs.keypoints
    markers = inputs.body.marker_set(kp.marker_set)
    check = keypoint_check(inputs, markers)
    if check.note:
        inputs.notes.append(check.note)
    if not check.used:
        return inputs
    if check.swapped.any():
        mirror = markers.mirror_permutation()
        pixels, confidence, s = kp.pixels.copy(), kp.confidence.copy(), check.swapped
        pixels[s], confidence[s] = kp.pixels[s][:, mirror], kp.confidence[s][:, mirror]
        kp = replace(kp, pixels=pixels, confidence=confidence)
    return replace(inputs, keypoints=kp, set_aside=check.set_aside)


def load_inputs(take: Take, body=None, progress=None, marker_set: str = NETWORK_MARKER_SET) -> TakeInputs:
    """Stage 1: the take's keypoints (read or detected once), its calibration (calibration.json,
    made from the same keypoints if missing) and its IMU data on the video's frames; the
    keypoints the calibrated IMUs contradict are set aside, or read exchanged where the detector
    swapped left and right (core.keypoint_check).
    marker_set: the layout the network takes (network_keypoints). progress(done, total) runs
    through detection and may raise core.errors.Cancelled."""
    kp, source = take_keypoints(take, progress)
    if progress is not None:
        progress(len(kp), len(kp))          # detection done (or read from a file)
    notes = [source]
    calibration_kp = (kp, source)           # calibration uses the keypoints as they came
    kp = network_keypoints(take, kp, marker_set, notes)
    template, size_note = performer_body(take, body)
    if size_note:
        notes.append(size_note)
    take_file = take.root / TAKE_FILE
    # A calibration made before take.json last changed may rest on other frames or another sync.
    stale = take.calibration_path.exists() and take_file.exists() and \
        take.calibration_path.stat().st_mtime < take_file.stat().st_mtime
    if stale:
        notes.append(f"{take.calibration_path.name} is older than {TAKE_FILE}: calibrated again")
    if take.calibration_path.exists() and not stale:
        calib = load_calibration(take.calibration_path)
        notes.append(f"calibration from {take.calibration_path.name} (IMU offset {calib.offset_s:+.3f} s)")
    else:
        tc = calibrate_take(take, keypoints=calibration_kp, body=template)
        calib = tc.calibration
        notes += tc.notes[1:]
    if body is None and height_setting(take) == "estimate":
        template, size_note = sized_from_jump(take, kp, calib, template)
        notes.append(size_note)
    # after the calibration, which judges its keypoints its own way (core.limb_planes)
    return checked_inputs(inputs_on_frames(take, kp, template, calib, notes))


def floor_pitch_of_take(take: Take, calibration: Calibration, keypoints: tuple[Keypoints, str], body,
                        net: HybridCapNetwork | None = None) -> FloorPitch | None:
    """The camera's pitch from the floor under the network's motion (core.grounding.floor_pitch):
    the shipped network and the pelvis track on the take calibrated as `calibration` says, the
    soles on the floor (core.grounding.soles_on_floor, the feet the camera sees) found along that
    calibration's up and then, once, along the floor's. For core.take_calibration, where no limb
    anchors the limb-plane fit's pitch. None where the take lacks the network's IMUs or the feet
    are never on the floor in two stretches."""
    net = net or HybridCapNetwork(NETWORK_PATH)
    kp = network_keypoints(take, keypoints[0], net.marker_set, [])
    inputs = inputs_on_frames(take, kp, body, calibration, [])
    sites = subset(str(net.num_imus))           # the IMUs the network was trained with
    if not set(sites) <= set(inputs.sites):
        return None
    out = net.run(inputs.features(sites), body.rest_joints)[0]
    joints = (out.fk_joints + solve_pelvis(out, inputs)[:, None]) @ inputs.view.T      # the camera's frame
    clearance = sole_clearance(body.rest_joints, getattr(body, "vertices", None))
    seen = feet_seen(kp.confidence * kp.inside, body.marker_set(kp.marker_set).joints)
    pitch, found = calibration.pitch_deg, None
    for _ in range(2):
        on = soles_on_floor(joints, inputs.fps, camera_up(pitch, calibration.roll_deg), clearance, seen)
        found = floor_pitch(joints, on, clearance, pitch, calibration.roll_deg)
        if found is None:
            return None
        pitch = found.pitch_deg
    return found


def run_network(net: HybridCapNetwork, inputs: TakeInputs, mode: str = "offline") -> NetworkOutput:
    """Stage 2: the network over the take, in one batch (offline) or causally (streaming: the
    refiner's n frames at a time, the frames its streaming pass solves together)."""
    if net.num_imus != len(inputs.sites):
        raise InputError(f"the network was trained with {net.num_imus} IMUs; the take has {len(inputs.sites)}")
    x = inputs.features()
    rest = inputs.body.rest_joints
    if mode == "offline":
        return net.run(x, rest)[0]
    return net.run_streaming(x, rest, span_frames(inputs.fps))


def network_accelerations(G: np.ndarray, J: np.ndarray, sites, fps: float, n: int) -> np.ndarray:
    """The network's site accelerations (F, S, 3): second differences over +-n frames (the
    refiner's span), the ends repeated; zero for takes too short to difference."""
    return padded_second_difference(attached_points(G, J, sites.bones, sites.offsets), fps, n)


def network_root(out: NetworkOutput, canonical: np.ndarray, confidence: np.ndarray, body, fps: float,
                 mode: str = "offline", marker_set: str = NETWORK_MARKER_SET) -> np.ndarray:
    """The pelvis in the camera frame, (F, 3), from the keypoints (in `marker_set`'s layout)
    and the network's pose: each frame's closed-form solve fused over the take
    (core.root_track; streaming: from past frames only). Starts where the network's own
    root tracker puts the first frame."""
    markers_rel = body.marker_set(marker_set).positions(out.global_rots, out.fk_joints)
    H, g = root_normal_equations(markers_rel, canonical, confidence)
    return track_root(H, g, fps, mode, start=out.root[0] if len(out.root) else None)


def solve_pelvis(out: NetworkOutput, inputs: TakeInputs, mode: str = "offline") -> np.ndarray:
    """Stage 3: network_root on a take's inputs."""
    return network_root(out, inputs.canonical, inputs.confidence, inputs.body, inputs.fps, mode,
                        inputs.keypoints.marker_set)


def ground_of(joints: np.ndarray, inputs: TakeInputs, sites=None) -> Ground:
    """core.grounding.find_ground for a take's joints in the stages' frame (TakeInputs.view):
    up from its calibration, the ankles' stillness from the lower-leg IMUs as a contact cue
    (only those among `sites` when given: an evaluation that leaves an IMU out leaves its cue
    out too). The Ground is in the stages' frame (TakeInputs.camera_ground: the camera's)."""
    body, ankle = inputs.body, inputs.ankle_acceleration
    if ankle is not None and sites is not None:
        ankle = np.where([site in sites for site, _ in LOWER_LEGS], ankle, np.nan)
    return find_ground(joints, inputs.fps, body.rest_joints, getattr(body, "vertices", None),
                       *inputs.stage_tilt, None if ankle is None else ankle[:len(joints)])


def refine_motion(out: NetworkOutput, root: np.ndarray, canonical: np.ndarray, confidence: np.ndarray,
                  ori: np.ndarray, acc: np.ndarray, observed: np.ndarray, sites, body, config: RefinerConfig,
                  mode: str = "offline", progress=None,
                  marker_set: str = NETWORK_MARKER_SET, ground: Ground | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The refiner on a network output: (F, 24, 3, 3) local rotations and (F, 3) pelvis.

    ori (F, N, 3, 3) and acc (F, N, 3): the observed IMUs' bone orientations and
    accelerations in the camera frame, observed (F, N) where they hold data; `sites`
    their names. The other sites' accelerations come from the network (trust gamma_network).
    ground: the floor and contacts found on the network's motion (offline only: a planted
    foot's place is its mean over the contact, which streaming has not seen yet). Offline, the
    refined motion is smoothed over time (config.smooth_s, core.smoothing)."""
    n_frames = len(root)
    all_sites = body.imu_sites(SITE_NAMES)
    joints_cam = out.fk_joints + root[:, None]
    vertices = getattr(body, "vertices", None)
    clearance = sole_clearance(body.rest_joints, vertices)
    use_ground = ground is not None and mode == "offline" and config.w_contact > 0
    targets = contact_targets(joints_cam, ground, clearance) if use_ground else None
    net_acc = network_accelerations(out.global_rots, joints_cam, all_sites, config.fps,
                                    span_frames(config.fps, config.acc_span_s))
    obs_idx = [SITE_NAMES.index(s) for s in sites]
    observations = []
    for t in range(n_frames):
        site_acc = net_acc[t].copy()
        trust = np.full(len(SITE_NAMES), config.gamma_network)
        for n, s in enumerate(obs_idx):
            if observed[t, n]:
                site_acc[s], trust[s] = acc[t, n], config.gamma_observed
        observations.append(FrameObservations(joints_cam[t], canonical[t], confidence[t], ori[t],
                                              observed[t], site_acc, trust,
                                              *((targets[t], ground.up, -ground.camera_height) if use_ground else ())))
    refiner = Refiner(body.rest_joints, body.marker_set(marker_set), body.imu_sites(sites), all_sites, config,
                      clearance)
    if mode != "offline":
        return refiner.run_streaming(out.local, root, observations, progress)
    local, root = refiner.run_offline(out.local, root, observations, progress)
    return smooth_motion(local, root, config.fps, config.smooth_s)


def run_refiner(out: NetworkOutput, root: np.ndarray, inputs: TakeInputs, config: RefinerConfig,
                mode: str = "offline", progress=None, ground: Ground | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stage 4: refine_motion on a take's inputs, every IMU of the take observed as recorded;
    offline, the feet held where ground_of the network's motion finds them planted."""
    if ground is None and mode == "offline":
        ground = ground_of(out.fk_joints + root[:, None], inputs)
    return refine_motion(out, root, inputs.canonical, inputs.confidence, inputs.orientations, inputs.accelerations,
                         inputs.imu.observed, inputs.sites, inputs.body, config, mode, progress,
                         inputs.keypoints.marker_set, ground)


def capture(take: Take, mode: str = "offline", weights=NETWORK_PATH, refine: bool = True,
            config: RefinerConfig | None = None, progress=None, body=None, workers: int = 1,
            smooth_s: float | None = None) -> CaptureResult:
    """progress(done, total) is called through detection, then through refinement; it may
    raise core.errors.Cancelled to stop. body: the performer's Template (e.g. core.rig_fit of a scan); default the shipped one.
    Its rest joints, key bone lengths, markers and IMU sites drive the network and refiner.
    workers: offline refinement in that many processes (windows of the sequence); keep 1
    inside Blender, whose process should not be forked. smooth_s: the offline smoothing's sigma
    in seconds (RefinerConfig.smooth_s; 0: off), when given."""
    if mode not in ("offline", "streaming"):
        raise ValueError("mode must be 'offline' or 'streaming'")
    seconds = {}
    net = HybridCapNetwork(weights)
    t0 = time.perf_counter()
    inputs = load_inputs(take, body, progress, net.marker_set)
    seconds["inputs"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    out = run_network(net, inputs, mode)
    seconds["network"] = time.perf_counter() - t1
    rest = inputs.body.rest_joints
    root = solve_pelvis(out, inputs, mode)
    local = out.local
    cam_local, cam_root = inputs.camera_motion(local, root)
    net_motion = Motion(cam_local, cam_root - rest[0], inputs.fps, rest, "camera", {"stage": "network"})
    if refine:
        t2 = time.perf_counter()
        cfg = config or RefinerConfig(fps=inputs.fps, workers=workers)
        if smooth_s is not None:
            cfg = replace(cfg, smooth_s=float(smooth_s))
        local, root = run_refiner(out, root, inputs, cfg, mode, progress)
        seconds["refiner"] = time.perf_counter() - t2
    cam_local, cam_root = inputs.camera_motion(local, root)
    motion = Motion(cam_local, cam_root - rest[0], inputs.fps, rest, "camera",
                    {"stage": "refined" if refine else "network"})
    imu = inputs.imu
    unobserved = {s: np.flatnonzero(~imu.observed[:, n]).tolist() for n, s in enumerate(imu.sites)
                  if not imu.observed[:, n].all()}
    kp = inputs.keypoints
    ground = inputs.camera_ground(ground_of(motion.joints @ inputs.view, inputs))      # rows: view^T p
    motion.meta.update(ground.meta())
    notes = inputs.notes + [ground.describe()]
    return CaptureResult(motion, net_motion, inputs.frames, np.flatnonzero(~kp.detected).tolist(), unobserved,
                         inputs.calibration.residual_deg, seconds, notes, kp, inputs.intrinsics, ground)
