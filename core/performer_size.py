"""The performer's height without a scan: metric depth from the opening jump, then the
held A-pose's length at that depth.

One camera sees a body only up to scale: a person 10 % taller standing 10 % further away
gives the same picture, so a capture that takes the template's size puts the root that
much off in depth. The IMUs' accelerations are metric. In the calibration routine's
opening jump each sensor's vertical free acceleration, integrated twice, is how far its
site rose in metres; in the image the site rose by that over its depth (jump_depth).

At that depth the standing performer's ankles-to-shoulders line in the held A-pose frames
(closest points of the keypoint rays to the body's vertical line through the torso) gives
its length in metres; against the template's markers (core.markers, with the detector
marker model) it scales the template's height (performer_size).

Measured (README, "The performer's height"): on the 28 renders and the demo take -0.9 % (sd
1.3); from their true motion read as a sensor's readings -1.3 % (sd 1.2). A clap, or no jump
in the opening seconds, gives no estimate, and the reason says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .acceleration import ACC_SPAN_S
from .camera import Intrinsics
from .imu_log import SensorStream
from .imu_sites import ImuSites
from .keypoints import Keypoints, canonicalize
from .skeleton import BONE_CHILD, JOINT_INDEX
from .sync import keypoint_vertical_acceleration, opening_burst, torso_centre
from .take_calibration import limb_segments
from .take_schema import ACCELERATION_KINDS

# joint index -> its limb child's index (the far end of the bone a sensor sits on)
BONE_CHILD_INDEX = {JOINT_INDEX[a]: JOINT_INDEX[b] for a, b in BONE_CHILD.items()}

JUMP_WINDOW_S = 1.0           # either side of the burst's peak
MIN_JUMP_CORRELATION = 0.8    # the image and the IMUs must tell the same rise
MIN_JUMP_RISE_M = 0.02        # RMS over the window: a clap or a shrug is no jump
SCALE_RANGE = (0.75, 1.3)     # of the template's height; outside it the estimate is refused
# The method's own error, relative, beyond the fit's noise: on the renders with MediaPipe -0.9 %
# (sd 1.3, worst -4.4), -1.3 % from their true motion (README, "The performer's height").
SYSTEMATIC_REL = 0.02
# (shoulders, ankles) per keypoint layout
SHOULDERS_ANKLES = {"blazepose33": (("left_shoulder", "right_shoulder"), ("left_ankle", "right_ankle")),
                    "body25": (("LShoulder", "RShoulder"), ("LAnkle", "RAnkle")),
                    "coco18": (("LShoulder", "RShoulder"), ("LAnkle", "RAnkle"))}


@dataclass(frozen=True)
class JumpDepth:
    depth_m: float            # the torso's camera-frame depth during the jump
    sigma_m: float            # 1-sigma, from the fit's residuals
    correlation: float
    frames: tuple[int, int]   # the window compared [start, end)


@dataclass(frozen=True)
class PerformerSize:
    height_m: float
    sigma_m: float            # 1-sigma: the fit's, a keypoint bias's and SYSTEMATIC_REL
    scale: float              # of the template's height
    depth: JumpDepth

    def describe(self, template_height: float) -> str:
        return (f"performer height {self.height_m:.2f} m +- {self.sigma_m:.2f} estimated from the opening jump "
                f"(the torso {self.depth.depth_m:.2f} m away, frames {self.depth.frames[0]}-"
                f"{self.depth.frames[1] - 1}, image and IMUs correlate {self.depth.correlation:.2f}) and the "
                f"held A-pose (the template scaled x{self.scale:.3f} from {template_height:.2f} m; "
                "performer.height_m in take.json overrides it)")


def jump_depth(kp: Keypoints, intr: Intrinsics, streams: list[SensorStream], sites: ImuSites, markers,
               rest_joints: np.ndarray, up_inertial: np.ndarray, up_camera: np.ndarray, offset_s: float,
               acceleration: str = "measured") -> JumpDepth | str:
    """The body's depth in metres from the opening jump, or a sentence saying why there is none.
    streams: one per site of `sites`; up_inertial: the log's up axis; up_camera: the same
    direction in the camera frame (R_I2C up).

    Each sensor's vertical free acceleration, integrated twice, is its site's rise in metres
    (up to a quadratic in time: the unknown start height and speed, and the sensor's bias);
    its site's image point (between its limb's two keypoints, where the template puts the
    sensor) rises by that over the depth, along the image direction of up. One least-squares
    fit over the sensors gives the depth. Displacements, not accelerations: the image side is
    not differenced (keypoint noise stays small), and the quadratic takes up the IMUs' bias.

    acceleration (take.json's imu.acceleration) says what the log's accelerations are. A
    sensor's reading ("measured") is the acceleration at its instant: integrated twice it is the
    rise the image shows, compared as it is. A synthetic log's ("second_difference", what
    training.imu_synth writes) are second differences over +-1/15 s of positions
    (core.acceleration), and integrated twice they give the position smoothed by a triangle of
    that half-width: the image's rise is smoothed so before the two are compared (on a grid 8
    times finer than the video, since at 30 fps the triangle has 3 taps and a quarter too little
    variance). Read as the other kind, a log with a sharp push-off and landing puts the body
    about 3 % too near (a second-difference log read as measured) or 4 % too far (the other way;
    tests/test_performer_size.py)."""
    fps = kp.fps
    centre = opening_burst(keypoint_vertical_acceleration(kp), fps)
    half = int(round(JUMP_WINDOW_S * fps))
    lo, hi = max(0, centre - half), min(len(kp), centre + half + 1)
    frames = np.arange(lo, hi)
    t = frames / fps
    canon = kp.canonical(intr)[lo:hi]
    conf = kp.confidence[lo:hi]
    u = np.asarray(up_camera, dtype=np.float64)
    up = np.asarray(up_inertial, dtype=np.float64)
    columns, metres_of_rows, rows, targets, site_of_row = [], [], [], [], []
    if acceleration not in ACCELERATION_KINDS:
        raise ValueError(f"unknown acceleration kind {acceleration!r}")
    reach = int(np.ceil(ACC_SPAN_S * fps)) if acceleration == "second_difference" else 0
    interior = np.zeros(len(t), dtype=bool)
    interior[reach:len(t) - reach] = True              # frames the smoothing fills from outside the window
    segments = limb_segments(markers, sites)
    for n, (stream, seg) in enumerate(zip(streams, segments)):
        if seg is None:
            continue
        i, j = seg
        a, b = rest_joints[sites.bones[n]], rest_joints[BONE_CHILD_INDEX[int(sites.bones[n])]]
        f = float(np.clip((sites.offsets[n]) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0))
        seen = (conf[:, [i, j]] > 0.5).all(1)
        if seen.mean() < 0.8:
            continue
        point = (1.0 - f) * canon[:, i] + f * canon[:, j]            # (n, 2) the site, Z=1
        along = np.stack([u[0] - point[:, 0] * u[2], u[1] - point[:, 1] * u[2]], axis=1)
        gain = float(np.nanmean(np.linalg.norm(along[seen], axis=1)))
        e = np.nanmean(along[seen], axis=0)
        rise_img = (point - point[seen][0]) @ (e / np.linalg.norm(e))   # Z=1 units: gain * metres / depth
        rise_img = np.interp(t, t[seen], rise_img[seen])
        if acceleration == "second_difference":
            rise_img = _smoothed_as_second_difference(rise_img, fps)
        seen = seen & interior
        rise_imu = _double_integral(stream, t + offset_s, up)
        if rise_imu is None:
            continue
        seen = seen & np.isfinite(rise_imu)
        columns.append(gain * rise_imu[seen])
        metres_of_rows.append(rise_imu[seen])
        rows.append(t[seen] - t.mean())
        targets.append(rise_img[seen])
        site_of_row.append(np.full(int(seen.sum()), len(columns) - 1))
    if not columns:
        return f"no sensor's limb is seen, with the IMU log, through the opening jump (frames {lo}-{hi - 1})"
    k = len(columns)
    site = np.concatenate(site_of_row)
    tt = np.concatenate(rows)
    # image rise = (gain / depth) * IMU rise + a quadratic per sensor (start height, speed and the
    # sensor's bias). The IMU side is the regressor: integrated twice it is nearly noise-free,
    # where keypoint noise in a regressor would shrink the slope (and the depth with it).
    A = np.zeros((len(site), 1 + 3 * k))
    A[:, 0] = np.concatenate(columns)
    for p in range(3):
        A[np.arange(len(site)), 1 + 3 * site + p] = tt ** p
    d = np.concatenate(targets)
    quadratic = A[:, 1:]
    metres = np.concatenate(metres_of_rows)
    moved = metres - quadratic @ np.linalg.lstsq(quadratic, metres, rcond=None)[0]
    if np.sqrt(np.mean(moved ** 2)) < MIN_JUMP_RISE_M:
        return (f"no jump in the IMUs around frame {centre} (the sensors rise and fall "
                f"{100 * np.sqrt(np.mean(moved ** 2)):.1f} cm RMS there, a jump over {100 * MIN_JUMP_RISE_M:g})")
    x, *_ = np.linalg.lstsq(A, d, rcond=None)
    rise = A[:, 0] - quadratic @ np.linalg.lstsq(quadratic, A[:, 0], rcond=None)[0]
    image = d - quadratic @ np.linalg.lstsq(quadratic, d, rcond=None)[0]
    r = float(np.corrcoef(rise, image)[0, 1])
    if not x[0] > 0 or not r >= MIN_JUMP_CORRELATION:
        return (f"the video's and the IMUs' opening jump disagree (correlation {r:.2f}, at least "
                f"{MIN_JUMP_CORRELATION:g} needed): the performer moved otherwise than up and down")
    residual = d - A @ x
    cov = np.linalg.pinv(A.T @ A) * (residual @ residual) / max(len(d) - A.shape[1], 1)
    depth = 1.0 / float(x[0])
    return JumpDepth(depth, float(depth * np.sqrt(cov[0, 0]) / x[0]), r, (lo, hi))


def _smoothed_as_second_difference(samples: np.ndarray, fps: float, upsample: int = 8) -> np.ndarray:
    """samples (one per frame at fps) smoothed by the triangle of half-width ACC_SPAN_S that a
    second difference over +-ACC_SPAN_S puts on a position, on a grid `upsample` times finer
    (the frames joined by straight lines; so the width is not rounded to whole frames) and read
    back at the frames."""
    fine_span = max(1, int(round(ACC_SPAN_S * fps * upsample)))
    fine = np.interp(np.arange((len(samples) - 1) * upsample + 1) / upsample, np.arange(len(samples)), samples)
    triangle = (fine_span - np.abs(np.arange(1 - fine_span, fine_span))) / fine_span ** 2
    if len(fine) < len(triangle):                      # too short to smooth ("same" would return the kernel's length)
        return np.asarray(samples, dtype=np.float64)
    return np.convolve(fine, triangle, mode="same")[::upsample]


def _double_integral(stream: SensorStream, times: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """The sensor's rise along `up` (m) at `times`, from its free acceleration integrated twice
    from the first of them the log covers (start height and speed 0); NaN at times it does not
    cover, None where it covers fewer than half of them."""
    v = stream.valid
    tv = stream.times[v]
    covered = (times >= tv[0]) & (times <= tv[-1]) if len(tv) >= 2 else np.zeros(len(times), bool)
    if covered.mean() < 0.5:
        return None
    inside = times[covered]
    lo = max(int(np.searchsorted(tv, inside[0])) - 1, 0)
    hi = min(int(np.searchsorted(tv, inside[-1])) + 1, len(tv) - 1)
    ts = tv[lo:hi + 1]
    acc = stream.acc[v][lo:hi + 1] @ up
    dt = np.diff(ts)
    speed = np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dt)])
    rise = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    return np.where(covered, np.interp(times, ts, rise), np.nan)


def performer_size(kp: Keypoints, intr: Intrinsics, streams: list[SensorStream], sites: ImuSites,
                   up_inertial: np.ndarray, R_i2c: np.ndarray, offset_s: float, hold: np.ndarray, template,
                   keypoint_bias_px: float, acceleration: str = "measured") -> PerformerSize | str:
    """The performer's height from the opening jump's depth (jump_depth) and the A-pose held on
    the frames `hold`, or a sentence saying why there is none. template: the body whose markers
    define where the detector's shoulders and ankles sit; acceleration: what the log's
    accelerations are (jump_depth)."""
    up_camera = R_i2c @ np.asarray(up_inertial, dtype=np.float64)
    markers = template.marker_set(kp.marker_set)
    depth = jump_depth(kp, intr, streams, sites, markers, template.rest_joints, up_inertial, up_camera, offset_s,
                       acceleration)
    if isinstance(depth, str):
        return depth
    shoulders, ankles = SHOULDERS_ANKLES[kp.marker_set]
    sh, an = [markers.index(k) for k in shoulders], [markers.index(k) for k in ankles]
    hold = np.asarray(hold)
    canon = kp.canonical(intr)[hold]
    conf = kp.confidence[hold]
    centre = torso_centre(kp)[hold]
    ok = (conf[:, sh + an] > 0.5).all(1) & np.isfinite(centre).all(1)
    if ok.sum() < 3:
        return f"the shoulders and ankles are not seen in the held A-pose (frames {hold[0]}-{hold[-1]})"
    torso = canonicalize(centre[ok], intr).mean(0)
    anchor = depth.depth_m * np.append(torso, 1.0)                # the torso, on the body's vertical line
    lengths = [_along_line(anchor, up_camera, np.append(canon[f, sh].mean(0), 1.0))
               - _along_line(anchor, up_camera, np.append(canon[f, an].mean(0), 1.0)) for f in np.flatnonzero(ok)]
    length = float(np.median(lengths))
    rest = markers.positions(np.broadcast_to(np.eye(3), (24, 3, 3)), template.rest_joints)
    template_length = float(rest[sh, 1].mean() - rest[an, 1].mean())   # Y up, legs straight
    scale = length / template_length
    if not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
        return (f"the opening jump and the held A-pose give {scale * template.height:.2f} m, outside "
                f"{SCALE_RANGE[0] * template.height:.2f}-{SCALE_RANGE[1] * template.height:.2f} m: not used")
    # Relative error: the depth fit's, a constant keypoint bias on both ends of the line, the method's.
    pixels = length / depth.depth_m * intr.fy
    rel = np.sqrt((depth.sigma_m / depth.depth_m) ** 2 + (np.sqrt(2.0) * keypoint_bias_px / pixels) ** 2
                  + SYSTEMATIC_REL ** 2)
    height = scale * template.height
    return PerformerSize(height, float(rel * height), float(scale), depth)


def _along_line(point: np.ndarray, direction: np.ndarray, ray: np.ndarray) -> float:
    """Where along the line point + s * direction (unit) the ray t * ray passes closest: s."""
    d = direction / np.linalg.norm(direction)
    r = ray / np.linalg.norm(ray)
    b = d @ r
    # minimise |point + s d - t r|^2 over s, t
    return float((b * (point @ r) - point @ d) / (1.0 - b * b))
