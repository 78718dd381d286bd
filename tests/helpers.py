"""Shared test helpers (importable from any test folder)."""
import numpy as np


def random_local_rotations(rng, frames, max_angle=1.2, joints=24):
    """Random local rotations (frames, joints, 3, 3) with angles up to max_angle."""
    from core.rotations import axis_angle_to_matrix
    axis = rng.normal(size=(frames, joints, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.uniform(0, max_angle, size=(frames, joints, 1))
    return axis_angle_to_matrix(axis * angle)


def fixture_motion(name, frames, rate):
    """The analytic motion behind the IMU fixtures: times, quats (w, x, y, z), free acc (m/s^2).

    Each sensor turns at a constant rate about its own axis and accelerates
    along a smooth curve; `name` seeds both so sensors differ."""
    from core.rotations import axis_angle_to_quat
    seed = sum(ord(c) for c in name)
    axis = np.array([np.sin(seed), np.cos(seed), 0.5])
    axis /= np.linalg.norm(axis)
    t = np.arange(frames) / rate
    q = axis_angle_to_quat((0.3 + 2.0 * t)[:, None] * axis)
    acc = np.stack([np.sin(3 * t + seed), np.cos(2 * t), 0.5 * np.sin(t * seed % 7)], axis=1)
    return t, q, acc


def synthetic_take(folder, template, offset=0.0, fps=30.0, imu_rate=100.0, seed=0, heading=0.7):
    """A take folder with keypoints (projected markers, no video) and a generic-CSV
    IMU log of 4 sensors: A-pose, a jump, then T-pose. Returns the truth.

    The inertial frame is Z-up with a heading; sensors are mounted with random
    offsets; IMU time = video time + offset."""
    import json
    from pathlib import Path

    from core import calibration as calib
    from core import camera as cam
    from core.frames import ZUP_TO_YUP
    from core.imu_log import ImuRecording, SensorStream, write_generic_csv
    from core.keypoints import Keypoints
    from core.kinematics import forward_kinematics
    from core.poses import canonical_pose
    from core.rotations import axis_angle_to_matrix, matrix_to_quat

    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    def body(t):
        jump = 0.25 * np.exp(-((t - 1.6) / 0.12) ** 2) - 0.08 * np.exp(-((t - 1.3) / 0.1) ** 2)
        # Arms rise smoothly from the A-pose to the T-pose between 2.6 and 3.4 s.
        u = np.clip((t - 2.6) / 0.8, 0.0, 1.0)
        drop = 45.0 * (1.0 - u * u * (3.0 - 2.0 * u))
        pose = np.stack([canonical_pose("apose", d) for d in drop])
        trans = np.stack([np.zeros_like(t), jump, np.zeros_like(t)], 1)
        return forward_kinematics(pose, template.rest_joints, trans)

    seconds = 4.0
    vt = np.arange(int(seconds * fps)) / fps
    intr = cam.Intrinsics.from_fov(640, 480, 60.0)
    ext = cam.look_at(eye=[0.0, 1.0, 4.0], target=[0.0, 1.0, 0.0])
    G, J = body(vt)
    ms = template.marker_set("blazepose33")
    px, _ = cam.project(ext.to_camera(ms.positions(G, J)), intr)
    Keypoints("blazepose33", px, np.ones(px.shape[:2]), 640, 480, fps, "synthetic").save(folder / "keypoints.npz")

    R_bc = calib.body_to_camera(0.0, 0.0)
    R_i2c = R_bc @ axis_angle_to_matrix(np.array([0.0, heading, 0.0])) @ ZUP_TO_YUP
    sites = template.imu_sites()
    R_s2b = axis_angle_to_matrix(rng.normal(size=(len(sites), 3)))
    true_t = np.arange(-1.0, seconds + 1.0, 1.0 / imu_rate)
    Gi, Ji = body(true_t)
    pos = sites.positions(Gi, Ji)
    acc_world = np.gradient(np.gradient(pos, true_t, axis=0), true_t, axis=0)
    streams = {}
    for k, (name, bone) in enumerate(zip(sites.names, sites.bones)):
        R_n = R_i2c.T @ R_bc @ Gi[:, bone] @ R_s2b[k]
        acc = acc_world[:, k] @ (R_i2c.T @ R_bc).T
        streams[name] = SensorStream(name, true_t + offset, matrix_to_quat(R_n), acc)
    write_generic_csv(ImuRecording(streams, "z"), folder / "imu.csv")
    (folder / "take.json").write_text(json.dumps({
        "keypoints": "keypoints.npz",
        "imu": {"format": "generic_csv", "files": ["imu.csv"]},
        "sync": {"offset_s": "auto"},
        "calibration": {"apose_frame": 15, "tpose_frame": 110},
        "camera": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
    }, indent=2))
    return {"R_i2c": R_i2c, "R_s2b": dict(zip(sites.names, R_s2b)), "offset": offset, "intrinsics": intr}


def held_pose_deviations(rng, max_deg=25.0):
    """Per pose, local-rotation deviations of a calibration pose as a person holds it
    (each limb within max_deg of the canonical): A-pose with the arms anywhere 30-60
    degrees below horizontal and the elbows bent forwards, T-pose with the arms a little
    off horizontal, elbows slightly bent and the legs apart."""
    from core.rotations import axis_rotation
    from core.skeleton import JOINT_INDEX as J

    def bend(lo, hi):
        return np.radians(rng.uniform(lo, hi))

    out = {}
    for pose, arm, elbow, legs in (("apose", (-15, 15), (5, max_deg), (0, 8)),
                                   ("tpose", (-10, 10), (0, 15), (5, 10))):
        dev = {}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            # Arm raised/lowered in the frontal plane, elbow flexed forwards, hip abducted, knee flexed.
            dev[f"{side}_shoulder"] = axis_rotation(2, sign * bend(*arm))
            dev[f"{side}_elbow"] = axis_rotation(1, -sign * bend(*elbow))
            dev[f"{side}_hip"] = axis_rotation(2, sign * bend(*legs))
            dev[f"{side}_knee"] = axis_rotation(0, bend(0, 8))
        out[pose] = {J[k]: v for k, v in dev.items()}
    return out


def tilted_camera(pitch_deg, roll_deg, distance, target_height):
    """Extrinsics of a camera `distance` in front of a performer at the origin (facing +Z),
    pitched down by pitch_deg (roll_deg about its optical axis, calibration's convention)
    and aimed at `target_height`."""
    from core import camera as cam
    from core.calibration import camera_from_world_tilt
    R = camera_from_world_tilt(pitch_deg, roll_deg) @ np.diag([1.0, -1.0, -1.0])
    eye = np.array([0.0, target_height + distance * np.tan(np.radians(pitch_deg)), distance])
    return cam.Extrinsics(R, -R @ eye)


def deviating_take(folder, template, pitch_deg=0.0, roll_deg=0.0, seed=0, fps=30.0, imu_rate=60.0,
                   seconds=8.0, noise_px=0.0, give_tilt=False, distance=4.0, tilt_mode="estimate",
                   marker_set="blazepose33", motion_scale=1.0, stepping=False, bent_elbow_deg=None,
                   held_off=True):
    """A take folder (projected keypoints, generic-CSV IMU log, offset 0) whose calibration
    poses are held imperfectly (held_pose_deviations) under a pitched and rolled camera,
    followed by `seconds` of smooth random limb motion with the performer moving about.
    marker_set: the keypoints' layout (blazepose33, body25, coco18); motion_scale scales the
    limbs' swings (a dance's limbs sweep less of the view than 1.0's). stepping: the legs step
    in place, each foot planted on the floor half of each second, while the performer moves
    1.5 m towards and away from the camera (a floor to stand on). bent_elbow_deg: the left
    elbow bent forwards by this much in both poses and nothing else held off them on that arm
    (its two frames then agree, as for a canonical hold). held_off False: the canonical poses held
    exactly. Returns the truth
    (R_i2c, R_s2b, pitch, roll, camera-frame joints per video frame, the first dance frame)."""
    import json
    from pathlib import Path

    from core import camera as cam
    from core.frames import ZUP_TO_YUP
    from core.imu_log import ImuRecording, SensorStream, write_generic_csv
    from core.keypoints import Keypoints
    from core.kinematics import forward_kinematics
    from core.poses import canonical_pose
    from core.rotations import axis_angle_to_matrix, axis_rotation, matrix_to_quat
    from core.skeleton import JOINT_INDEX

    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    held = held_pose_deviations(rng)
    if not held_off:
        held = {pose: {} for pose in held}
    if bent_elbow_deg is not None:
        for dev in held.values():
            dev[JOINT_INDEX["left_shoulder"]] = np.eye(3)
            dev[JOINT_INDEX["left_elbow"]] = axis_rotation(1, -np.radians(bent_elbow_deg))
    poses = {p: canonical_pose(p).copy() for p in held}
    for p, dev in held.items():
        for j, R in dev.items():
            poses[p][j] = R @ poses[p][j]
    legs = ("left_hip", "right_hip", "left_knee", "right_knee")
    moving = [JOINT_INDEX[n] for n in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_hip",
                                       "right_hip", "left_knee", "right_knee", "spine1", "spine2")
              if not (stepping and n in legs)]
    freqs = rng.uniform(0.2, 0.9, size=(len(moving), 3))
    phases = rng.uniform(0, 2 * np.pi, size=(len(moving), 3))
    amps = motion_scale * rng.uniform(0.3, 1.0, size=(len(moving), 3))
    t_hold, t_raise, t_dance = 1.0, 0.6, 1.0             # A-pose 0-1 s, T-pose 1.6-2.6 s, dance after 2.6 s

    def body(t):
        t = np.atleast_1d(t)
        local = np.tile(np.eye(3), (len(t), 24, 1, 1))
        trans = np.zeros((len(t), 3))
        for k, tk in enumerate(t):
            if tk < t_hold:
                local[k] = poses["apose"]
            elif tk < t_hold + t_raise:
                local[k] = poses["tpose"]        # a jump cut is fine: the calibration only reads the holds
            elif tk < t_hold + t_raise + t_dance:
                local[k] = poses["tpose"]
            else:
                u = tk - (t_hold + t_raise + t_dance)
                local[k] = poses["tpose"]
                aa = amps * np.sin(2 * np.pi * freqs * u + phases) * np.minimum(1.0, u)
                for i, j in enumerate(moving):
                    local[k, j] = axis_angle_to_matrix(aa[i]) @ poses["tpose"][j]
                local[k, 0] = axis_rotation(1, 0.6 * np.sin(0.5 * u))
                trans[k] = [0.8 * np.sin(0.4 * u), 0.0, 0.8 * np.sin(0.3 * u)]
                if stepping:
                    for side, lift in (("left", max(0.0, np.sin(2 * np.pi * u))), ("right", max(0.0, -np.sin(2 * np.pi * u)))):
                        local[k, JOINT_INDEX[f"{side}_hip"]] = axis_rotation(0, -0.6 * lift)
                        local[k, JOINT_INDEX[f"{side}_knee"]] = axis_rotation(0, 1.2 * lift)
                    trans[k] = [0.2 * np.sin(0.3 * u), 0.0, 0.75 * np.sin(0.4 * u)]
        return forward_kinematics(local, template.rest_joints, trans)

    pelvis_height = template.rest_joints[0, 1]
    ext = tilted_camera(pitch_deg, roll_deg, distance, pelvis_height)
    intr = cam.Intrinsics.from_fov(640, 480, 60.0)
    total = t_hold + t_raise + t_dance + seconds
    vt = np.arange(int(total * fps)) / fps
    G, J = body(vt)
    ms = template.marker_set(marker_set)
    px, _ = cam.project(ext.to_camera(ms.positions(G, J)), intr)
    px = px + rng.normal(scale=noise_px, size=px.shape) if noise_px else px
    Keypoints(marker_set, px, np.ones(px.shape[:2]), 640, 480, fps, "synthetic").save(folder / "keypoints.npz")

    R_i2c = ext.R @ axis_angle_to_matrix(np.array([0.0, rng.uniform(-np.pi, np.pi), 0.0])) @ ZUP_TO_YUP
    sites = template.imu_sites()
    R_s2b = axis_angle_to_matrix(rng.normal(size=(len(sites), 3)))
    it = np.arange(int(total * imu_rate)) / imu_rate
    Gi, Ji = body(it)
    acc_world = np.gradient(np.gradient(sites.positions(Gi, Ji), it, axis=0), it, axis=0)
    streams = {}
    for k, (name, bone) in enumerate(zip(sites.names, sites.bones)):
        R_n = R_i2c.T @ ext.R @ Gi[:, bone] @ R_s2b[k]
        streams[name] = SensorStream(name, it, matrix_to_quat(R_n), acc_world[:, k] @ (R_i2c.T @ ext.R).T)
    write_generic_csv(ImuRecording(streams, "z"), folder / "imu.csv")
    calibration = {"apose_frame": int(0.5 * fps), "tpose_frame": int((t_hold + t_raise + 0.5) * fps), "window": 3}
    if give_tilt:
        calibration.update(pitch_deg=pitch_deg, roll_deg=roll_deg)
    (folder / "take.json").write_text(json.dumps({
        "keypoints": "keypoints.npz",
        "imu": {"format": "generic_csv", "files": ["imu.csv"]},
        "sync": {"offset_s": 0.0},
        "calibration": calibration | ({} if give_tilt else {"tilt": tilt_mode}),
        "camera": {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
    }, indent=2))
    return {"R_i2c": R_i2c, "R_s2b": dict(zip(sites.names, R_s2b)), "pitch_deg": pitch_deg, "roll_deg": roll_deg,
            "held": held, "joints_cam": ext.to_camera(J), "first_dance_frame": int((t_hold + t_raise + t_dance) * fps)}


def stretch_legs(points, hip_y, factor):
    """Lengthen everything below the hips by `factor` (a longer-legged performer)."""
    p = np.array(points, dtype=np.float64)
    low = p[..., 1] < hip_y
    p[low, 1] = hip_y + (p[low, 1] - hip_y) * factor
    return p


def scan_of(template, scale=1.08, legs=1.12, shift=(0.4, 0.0, -0.3)):
    """A 'scanned' performer: the template 8 % taller with 12 % longer legs, moved; (vertices, joints)."""
    from core.skeleton import JOINT_INDEX
    hip_y = template.rest_joints[JOINT_INDEX["left_hip"], 1]
    v = stretch_legs(template.vertices, hip_y, legs)
    j = stretch_legs(template.rest_joints, hip_y, legs)
    floor = v[:, 1].min()

    def place(p):
        return (p - [0.0, floor, 0.0]) * scale + shift
    return place(v), place(j)


def with_island(v, f, at):
    """A loose 8-vertex box (an accessory) near `at`."""
    box = np.array([[x, y, z] for x in (0, 0.03) for y in (0, 0.03) for z in (0, 0.03)]) + at
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]) + len(v)
    return np.concatenate([v, box]), np.concatenate([f, faces])


def mutate(data: bytes, ops) -> bytes:
    """Apply hypothesis-drawn byte edits (mutation_ops) to a file's contents."""
    b = bytearray(data)
    for kind, pos, value in ops:
        if not b:
            break
        i = pos % len(b)
        if kind == "flip":
            b[i] = value
        elif kind == "cut":
            del b[i:]
        elif kind == "delete":
            del b[i:i + 1 + value % 40]
        else:  # insert
            b[i:i] = bytes([value]) * (1 + value % 5)
    return bytes(b)


def mutation_ops():
    """A hypothesis strategy of byte edits for mutate()."""
    from hypothesis import strategies as st
    return st.lists(st.tuples(st.sampled_from(["flip", "cut", "delete", "insert"]),
                              st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=6)


def random_clips(template, rng, n=2, frames=150):
    """n short (name, Motion) clips: a random pose with the left elbow bending, walking along x."""
    from core.motion import Motion
    from core.rotations import axis_rotation
    from core.skeleton import JOINT_INDEX
    out = []
    for k in range(n):
        local = random_local_rotations(rng, 1, max_angle=0.4).repeat(frames, 0)
        local[:, JOINT_INDEX["left_elbow"]] = axis_rotation(1, np.linspace(0, 1.5, frames))
        trans = np.stack([np.linspace(0, 1, frames), np.full(frames, 0.9), np.zeros(frames)], 1)
        out.append((f"clip{k}", Motion(local, trans, 60.0, template.rest_joints)))
    return out


def jumping_body(template, times):
    """One jump with a crouch before it (as the README asks), then a slow bob: FK (G, J) at times."""
    from core.kinematics import forward_kinematics
    from core.poses import canonical_pose

    def bump(t, c, w):
        return np.exp(-((t - c) / w) ** 2)
    height = 0.3 * bump(times, 1.6, 0.12) - 0.1 * bump(times, 1.3, 0.1) + 0.03 * np.sin(2.0 * times) * (times > 3)
    local = np.broadcast_to(canonical_pose("apose"), (len(times), 24, 3, 3)).copy()
    trans = np.stack([0.05 * np.sin(times), height, np.zeros_like(times)], 1)
    return forward_kinematics(local, template.rest_joints, trans)


def jump_take(template, offset, fps=30.0, imu_rate=100.0, seconds=6.0, noise=0.0, seed=0):
    """Keypoints of a jumping performer (camera 4 m away) and IMU streams whose clock runs `offset`
    seconds ahead of the video (imu_time = video_time + offset), sampled 1 s beyond both ends."""
    from core import camera as cam
    from core.imu_log import SensorStream
    from core.keypoints import Keypoints
    from core.rotations import matrix_to_quat
    rng = np.random.default_rng(seed)
    intr = cam.Intrinsics.from_fov(640, 480, 60.0)
    ext = cam.look_at(eye=[0.0, 0.9, 4.0], target=[0.0, 0.9, 0.0])
    vt = np.arange(int(seconds * fps)) / fps
    G, J = jumping_body(template, vt)
    ms = template.marker_set("blazepose33")
    px, _ = cam.project(ext.to_camera(ms.positions(G, J)), intr)
    kp = Keypoints("blazepose33", px + rng.normal(scale=noise, size=px.shape), np.ones(px.shape[:2]),
                   640, 480, fps, "synthetic")
    # IMU clock: imu_time = video_time + offset; sample 1 s before and after the video.
    true_t = np.arange(-1.0 - abs(offset), seconds + 1.0 + abs(offset), 1.0 / imu_rate)
    Gi, Ji = jumping_body(template, true_t)
    sites = template.imu_sites()
    pos = sites.positions(Gi, Ji)
    acc = np.gradient(np.gradient(pos, true_t, axis=0), true_t, axis=0)
    streams = [SensorStream(n, true_t + offset, matrix_to_quat(Gi[:, b]), acc[:, k] + rng.normal(scale=0.3 * noise, size=acc[:, k].shape))
               for k, (n, b) in enumerate(zip(sites.names, sites.bones))]
    return kp, streams


def upright_take(folder, template, seed=0, noise_px=1.0, return_motion=False, scale=1.0, height_m=None,
                 pitch_deg=0.0):
    """The demo take's dance with the torso held upright (spine, neck, head and the pelvis's
    tilt straightened; the pelvis keeps its heading and path, the thighs their turn) before a
    level camera: projected keypoints, 4 IMUs at 60 Hz from the same motion (second differences
    over +-1/15 s, as training.imu_synth models them, and take.json says so), and the true
    calibration written as calibration.json. scale: the performer that many times the template's
    size (height_m: the height take.json gives, if any). pitch_deg: the camera instead looks down
    that much (turned about the performer's mean pelvis, at the same distance; take.json and
    the calibration give the pitch). Returns the camera-frame joints per frame (the Motion
    with return_motion) and the first frame of the dance."""
    import json
    from pathlib import Path

    from core import camera as cam
    from core.acceleration import padded_second_difference, span_frames
    from core.calibration import Calibration, camera_from_world_tilt
    from core.frames import ZUP_TO_YUP
    from core.imu_log import ImuRecording, SensorStream, write_generic_csv
    from core.keypoints import Keypoints
    from core.motion import Motion, load_motion
    from core.rotations import axis_angle_to_matrix, axis_rotation, matrix_to_quat
    from core.skeleton import JOINT_INDEX

    rng = np.random.default_rng(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    demo = Path(__file__).resolve().parents[1] / "samples" / "demo_take"
    gt = load_motion(demo / "gt.npz")
    spec = json.loads((demo / "take.json").read_text())
    local = gt.local_rots.copy()
    facing = np.diag([1.0, -1.0, -1.0])                  # an upright body facing a level camera
    forward = np.einsum("fij,j->fi", facing.T @ local[:, 0], [0.0, 0.0, 1.0])
    yaw = np.arctan2(forward[:, 0], forward[:, 2])
    upright = facing @ axis_rotation(1, yaw)
    for hip in ("left_hip", "right_hip"):               # the thighs keep their turn in the camera frame
        local[:, JOINT_INDEX[hip]] = upright.transpose(0, 2, 1) @ local[:, 0] @ local[:, JOINT_INDEX[hip]]
    local[:, 0] = upright
    for name in ("spine1", "spine2", "spine3", "neck", "head"):
        local[:, JOINT_INDEX[name]] = np.eye(3)
    template = template.scaled(scale) if scale != 1.0 else template
    trans = (gt.trans + gt.rest_joints[0]) * scale - template.rest_joints[0]      # the same image, scaled depth
    tilt = camera_from_world_tilt(pitch_deg, 0.0)        # level camera axes -> the pitched camera's
    centre = (trans + template.rest_joints[0]).mean(0)
    local[:, 0] = tilt @ local[:, 0]
    pelvis = (trans + template.rest_joints[0] - centre) @ tilt.T + [0.0, 0.0, np.linalg.norm(centre)]
    trans = pelvis - template.rest_joints[0]
    motion = Motion(local, trans, gt.fps, template.rest_joints, "camera")
    G, J = motion.forward()
    intr = cam.Intrinsics(*(spec["camera"][k] for k in ("fx", "fy", "cx", "cy")), 640, 480)
    px, _ = cam.project(template.marker_set("blazepose33").positions(G, J), intr)
    px = px + rng.normal(scale=noise_px, size=px.shape)
    Keypoints("blazepose33", px, np.ones(px.shape[:2]), 640, 480, gt.fps, "projected").save(folder / "kp.npz")
    m60 = motion.resampled(60.0)
    Gi, Ji = m60.forward()
    sites = template.imu_sites()
    t = np.arange(len(m60)) / 60.0
    acc_cam = padded_second_difference(sites.positions(Gi, Ji), 60.0, span_frames(60.0))   # as imu_synth models
    R_i2c = tilt @ facing @ axis_angle_to_matrix(np.array([0.0, 0.7, 0.0])) @ ZUP_TO_YUP
    R_s2b = axis_angle_to_matrix(rng.normal(size=(len(sites), 3)))
    streams = {name: SensorStream(name, t, matrix_to_quat(R_i2c.T @ Gi[:, b] @ R_s2b[k]), acc_cam[:, k] @ R_i2c)
               for k, (name, b) in enumerate(zip(sites.names, sites.bones))}
    write_generic_csv(ImuRecording(streams, "z"), folder / "imu.csv")
    (folder / "take.json").write_text(json.dumps({
        "keypoints": "kp.npz",
        "imu": {"format": "generic_csv", "files": ["imu.csv"], "acceleration": "second_difference"},
        "sync": {"offset_s": 0.0},
        "calibration": {"apose_frame": spec["calibration"]["apose_frame"],
                        "tpose_frame": spec["calibration"]["tpose_frame"], "pitch_deg": pitch_deg},
        "camera": spec["camera"], **({"performer": {"height_m": height_m}} if height_m else {})}, indent=2))
    Calibration(R_i2c, dict(zip(sites.names, R_s2b)), pitch_deg=pitch_deg,
                tilt_source="given").save(folder / "calibration.json")
    return (motion if return_motion else J), int(gt.meta.get("first_clip_frame", 0))
