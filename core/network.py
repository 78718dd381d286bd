"""The HybridCap network in numpy: batch over a sequence, or a few frames at a time.

Runs the weights exported by training/export.py (see its docstring for the
file layout) with the same maths as training/model.py: residual recurrent
blocks of LSTMs, 6D rotations by Gram-Schmidt, forward kinematics with the
performer's bone lengths. Streaming carries each LSTM's (h, c) between calls,
which is the paper's real-time mode.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .calibration import mean_rotation
from .errors import InputError
from .features import KEYPOINT_FRAMES, InputLayout, centre_keypoints, torso_keypoints
from .kinematics import forward_kinematics
from .rotations import rot6d_to_matrix
from .skeleton import JOINT_INDEX, NUM_JOINTS

NETWORK_PATH = Path(__file__).resolve().parent / "data" / "hybridcap_net.npz"
LIMB_JOINTS = tuple(JOINT_INDEX[n] for n in (
    "left_elbow", "left_wrist", "right_elbow", "right_wrist", "left_knee", "left_ankle", "right_knee", "right_ankle"))
BODY_JOINTS = tuple(j for j in range(1, NUM_JOINTS) if j not in LIMB_JOINTS)
POSITION_SCALE = 1.0           # metres per unit of LSTM output (root-relative joints stay within 1 m)
TRANSLATION_SCALE = 8.0        # metres per unit for the root in the camera frame
ROOT_OFFSET = (0.0, 0.0, 4.0)  # metres: the root starts out in front of the camera
# Up to this many frames a call (streaming hands over the refiner's n = 2-4), each frame's input
# product is its own: OpenBLAS packs the weights for every matrix product of several rows, so one
# product of 4 rows costs more than four of one row (an ensemble's LSTM of 223 inputs over 4 frames:
# 249 vs 167 us; over 8, 342 vs 312; from 16 frames the one product wins).
FRAMEWISE_INPUT_MAX_FRAMES = 4


@dataclass
class NetworkOutput:
    """The network's estimate for T frames (before the refiner, core.capture's last stage)."""
    tracked_joints: np.ndarray   # (T, 24, 3) root-relative joints from the limb and body trackers
    local: np.ndarray            # (T, 24, 3, 3) hybrid IK's local rotations, the root's camera-frame one first
    global_rots: np.ndarray      # (T, 24, 3, 3) their global rotations
    fk_joints: np.ndarray        # (T, 24, 3) root-relative joints: forward kinematics of `local`
    root: np.ndarray             # (T, 3) the root tracker's pelvis in the camera frame

    def __len__(self) -> int:
        return len(self.local)

    def frames(self, index) -> NetworkOutput:
        return NetworkOutput(*(getattr(self, f.name)[index] for f in fields(self)))

    @classmethod
    def concatenate(cls, parts: list[NetworkOutput]) -> NetworkOutput:
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))


@dataclass
class _Lstm:
    """One LSTM layer of M networks at once (an ensemble's members run in lock step)."""
    w_ih: np.ndarray      # (M, 4H, in), PyTorch's gate order i, f, g, o
    w_hh: np.ndarray      # (M, 4H, H)
    b: np.ndarray         # (M, 4H)

    def __post_init__(self):
        # sigmoid(x) = (1 + tanh(x / 2)) / 2: with the i, f and o rows halved, one tanh over all
        # four gates gives every gate (a frame's step is a handful of numpy calls, not twenty).
        half = np.ones(4 * self.hidden, self.b.dtype)
        half[: 2 * self.hidden] = half[3 * self.hidden:] = 0.5
        self._w_ih_t = np.ascontiguousarray(np.swapaxes(self.w_ih * half[:, None], -1, -2))
        self._w_hh_t = np.ascontiguousarray(np.swapaxes(self.w_hh * half[:, None], -1, -2))
        self._b = (self.b * half)[:, None, :]

    @property
    def hidden(self) -> int:
        return self.w_hh.shape[-1]

    def run(self, x: np.ndarray, state=None):
        """x (M, T, in) -> (M, T, H), final (h, c) each (M, 1, H)."""
        M, T, H = len(x), x.shape[1], self.hidden
        h, c = state if state is not None else (np.zeros((M, 1, H), x.dtype), np.zeros((M, 1, H), x.dtype))
        framewise = T <= FRAMEWISE_INPUT_MAX_FRAMES
        pre = None if framewise else x @ self._w_ih_t + self._b       # input part for all frames at once
        out = np.empty((M, T, H), x.dtype)
        for t in range(T):
            x_t = x[:, t:t + 1] @ self._w_ih_t + self._b if framewise else pre[:, t:t + 1]
            z = np.tanh(x_t + h @ self._w_hh_t)
            s = 0.5 + 0.5 * z                                # sigmoid of the i, f, o gates
            c = s[..., H:2 * H] * c + s[..., :H] * z[..., 2 * H:3 * H]
            h = s[..., 3 * H:] * np.tanh(c)
            out[:, t:t + 1] = h
        return out, (h, c)


class _Block:
    """One residual recurrent block of M networks (member_arrays of each, same shapes)."""

    def __init__(self, members: list[dict], name: str, skip: bool, dtype):
        def stacked(key):
            return np.stack([a[key] for a in members]).astype(dtype)

        def lstm(prefix):
            return _Lstm(*(stacked(f"{prefix}.{k}") for k in ("w_ih", "w_hh", "b")))
        k, self.body = 0, []
        while f"{name}.{k}.w_ih" in members[0]:
            self.body.append(lstm(f"{name}.{k}"))
            k += 1
        self.skip = skip
        self.linear = f"{name}.head.weight" in members[0]
        if self.linear:
            self.head_w_t = np.swapaxes(stacked(f"{name}.head.weight"), -1, -2)
            self.head_b = stacked(f"{name}.head.bias")[:, None, :]
        else:
            self.head = lstm(f"{name}.head")

    def run(self, x, state=None):
        new = []
        h = x
        for k, lstm in enumerate(self.body):
            h, s = lstm.run(h, None if state is None else state[k])
            new.append(s)
        if self.skip:
            h = np.concatenate([h, x], -1)
        if self.linear:
            return h @ self.head_w_t + self.head_b, new
        out, s = self.head.run(h, None if state is None else state[len(self.body)])
        new.append(s)
        return out, new


def load_weight_arrays(path) -> dict:
    """Every array of a weights file (training/export.py's layout), read once."""
    try:
        with np.load(path, allow_pickle=False) as d:
            return {k: d[k] for k in d.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot load network weights ({exc})", path=str(path)) from None


def member_arrays(arrays: dict) -> list[dict]:
    """The networks a weights file holds: one, or an ensemble's members (key `members`, the
    JSON list of their prefixes; each member's arrays under `<prefix>/`)."""
    if "members" not in arrays:
        return [arrays]
    prefixes = json.loads(str(arrays["members"]))
    return [{k[len(p) + 1:]: v for k, v in arrays.items() if k.startswith(p + "/")} for p in prefixes]


# What an ensemble's members must share to run in lock step (their input stages may differ).
SHARED_ARCHITECTURE = ("num_markers", "num_imus", "marker_set", "hidden", "layers", "skip", "fc_head")


class _InputStage:
    """One network's own view of the input: its keypoint frame and the columns it uses."""

    def __init__(self, config: dict, layout: InputLayout, path, dtype):
        self.column_scale = layout.column_scale(config.get("use_keypoints", True),
                                                config.get("use_bone_lengths", True)).astype(dtype)
        frame = config.get("keypoint_frame", "camera")
        if frame not in KEYPOINT_FRAMES:
            raise InputError(f"network keypoint_frame {frame!r} is not one of {', '.join(KEYPOINT_FRAMES)}",
                             path=str(path))
        self.torso = torso_keypoints(config["marker_set"]) if frame == "torso" else None
        self.layout = layout

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.torso is not None:
            x = centre_keypoints(x, self.layout, self.torso)
        return x * self.column_scale


class HybridCapNetwork:
    """One trained network, or an ensemble of networks trained apart (training.export
    --members): every member runs on the same input and their estimates are averaged (the
    joints and the root as means, each rotation as the chordal mean; forward kinematics
    from the mean rotations), which cancels part of what each training settled on its own.
    The members share one architecture and run in lock step, a member axis on every array,
    so an ensemble costs fewer numpy calls than its members one after another."""

    def __init__(self, path=NETWORK_PATH, dtype=np.float32):
        arrays = load_weight_arrays(path)
        self.meta = json.loads(str(arrays.get("meta", "{}")))
        self.dtype = dtype
        members = member_arrays(arrays)
        configs = [json.loads(str(a["config"])) for a in members]
        for c in configs:
            c.setdefault("marker_set", "blazepose33")   # every network shipped so far: BlazePose-33
        differ = [k for k in SHARED_ARCHITECTURE if len({json.dumps(c.get(k)) for c in configs}) > 1]
        if differ:
            raise InputError(f"the ensemble's networks differ in {', '.join(differ)}: they must share an "
                             "architecture and input layout", path=str(path))
        first = configs[0]
        self.config = first if len(configs) == 1 else {**first, "members": configs}
        self.num_markers, self.num_imus, self.marker_set = first["num_markers"], first["num_imus"], first["marker_set"]
        layout = InputLayout(self.num_markers, self.num_imus)
        self.input_size = layout.size
        self.inputs = [_InputStage(c, layout, path, dtype) for c in configs]
        skip = first.get("skip", True)
        self.blocks = {n: _Block(members, n, skip, dtype) for n in ("limb", "body", "ik", "root")}

    @property
    def size(self) -> int:
        """How many networks run (1, or an ensemble's members)."""
        return len(self.inputs)

    def run(self, x: np.ndarray, rest_joints: np.ndarray, state: dict | None = None):
        """x (T, D) network input (core.features), rest_joints (24, 3) the performer's skeleton.

        Returns (NetworkOutput, state)."""
        x = np.asarray(x, dtype=self.dtype)
        if x.ndim != 2 or x.shape[1] != self.input_size:
            raise ValueError(f"network input must be (T, {self.input_size}), not {x.shape}")
        x = np.stack([stage(x) for stage in self.inputs])          # (M, T, D)
        st = state or {}
        M, T = x.shape[:2]
        limb, s_limb = self.blocks["limb"].run(x, st.get("limb"))
        body, s_body = self.blocks["body"].run(np.concatenate([x, limb * POSITION_SCALE], -1), st.get("body"))
        joints = np.zeros((M, T, NUM_JOINTS, 3), self.dtype)
        joints[:, :, list(LIMB_JOINTS)] = (limb * POSITION_SCALE).reshape(M, T, -1, 3)
        joints[:, :, list(BODY_JOINTS)] = (body * POSITION_SCALE).reshape(M, T, -1, 3)
        rot6d, s_ik = self.blocks["ik"].run(np.concatenate([x, joints[:, :, 1:].reshape(M, T, -1)], -1), st.get("ik"))
        local = rot6d_to_matrix(rot6d.reshape(M, T, NUM_JOINTS, 6).astype(np.float64))
        rest = np.asarray(rest_joints, dtype=np.float64)
        G, J = forward_kinematics(local, rest - rest[0])
        J = J - J[..., :1, :]
        root, s_root = self.blocks["root"].run(
            np.concatenate([x, J[:, :, 1:].reshape(M, T, -1).astype(self.dtype)], -1), st.get("root"))
        root = root.astype(np.float64) * TRANSLATION_SCALE + np.array(ROOT_OFFSET)
        if M == 1:
            out = NetworkOutput(joints[0].astype(np.float64), local[0], G[0], J[0], root[0])
        else:
            local = mean_rotation(local)
            G, J = forward_kinematics(local, rest - rest[0])
            out = NetworkOutput(joints.astype(np.float64).mean(0), local, G, J - J[:, :1], root.mean(0))
        return out, {"limb": s_limb, "body": s_body, "ik": s_ik, "root": s_root}

    def step(self, x_t: np.ndarray, rest_joints: np.ndarray, state: dict | None = None):
        """One frame (D,) in streaming mode: a one-frame NetworkOutput and the new state."""
        return self.run(np.asarray(x_t)[None], rest_joints, state)

    def run_streaming(self, x: np.ndarray, rest_joints: np.ndarray, frames_per_call: int = 1) -> NetworkOutput:
        """As a live capture would: frames_per_call frames at a time, the recurrent state carried
        from call to call (the same numbers as run). A live feed that hands over n frames at a
        time waits n - 1 frames for the first of them and spends fewer numpy calls per frame
        (the README's speed table: about half the cost at 4 frames a call)."""
        state, parts, step = None, [], max(1, int(frames_per_call))
        for t in range(0, len(x), step):
            out, state = self.run(x[t:t + step], rest_joints, state)
            parts.append(out)
        return NetworkOutput.concatenate(parts)
