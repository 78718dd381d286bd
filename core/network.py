"""The HybridCap network in numpy: batch over a sequence, or one frame at a time.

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
    w_ih: np.ndarray      # (4H, in), PyTorch's gate order i, f, g, o
    w_hh: np.ndarray      # (4H, H)
    b: np.ndarray         # (4H,)

    def __post_init__(self):
        # sigmoid(x) = (1 + tanh(x / 2)) / 2: with the i, f and o rows halved, one tanh over all
        # four gates gives every gate (a frame's step is a handful of numpy calls, not twenty).
        half = np.ones(4 * self.hidden, self.b.dtype)
        half[: 2 * self.hidden] = half[3 * self.hidden:] = 0.5
        self._w_ih_t = (self.w_ih * half[:, None]).T
        self._w_hh_t = (self.w_hh * half[:, None]).T
        self._b = self.b * half

    @property
    def hidden(self) -> int:
        return self.w_hh.shape[1]

    def run(self, x: np.ndarray, state=None):
        """x (T, in) -> (T, H), final (h, c)."""
        H = self.hidden
        h, c = state if state is not None else (np.zeros(H, x.dtype), np.zeros(H, x.dtype))
        pre = x @ self._w_ih_t + self._b                     # input part for all frames at once
        out = np.empty((len(x), H), x.dtype)
        for t in range(len(x)):
            z = np.tanh(pre[t] + h @ self._w_hh_t)
            s = 0.5 + 0.5 * z                                # sigmoid of the i, f, o gates
            c = s[H:2 * H] * c + s[:H] * z[2 * H:3 * H]
            h = s[3 * H:] * np.tanh(c)
            out[t] = h
        return out, (h, c)


class _Block:
    def __init__(self, arrays, name: str, skip: bool, dtype):
        def lstm(prefix):
            return _Lstm(*(arrays[f"{prefix}.{k}"].astype(dtype) for k in ("w_ih", "w_hh", "b")))
        k, self.body = 0, []
        while f"{name}.{k}.w_ih" in arrays:
            self.body.append(lstm(f"{name}.{k}"))
            k += 1
        self.skip = skip
        self.linear = f"{name}.head.weight" in arrays
        if self.linear:
            self.head_w = arrays[f"{name}.head.weight"].astype(dtype)
            self.head_b = arrays[f"{name}.head.bias"].astype(dtype)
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
            return h @ self.head_w.T + self.head_b, new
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


class HybridCapNetwork:
    """One trained network, or an ensemble of networks trained apart (training.export
    --members): every member runs on the same input and their estimates are averaged (the
    joints and the root as means, each rotation as the chordal mean; forward kinematics
    from the mean rotations), which cancels part of what each training settled on its own."""

    def __init__(self, path=NETWORK_PATH, dtype=np.float32):
        arrays = load_weight_arrays(path)
        self.meta = json.loads(str(arrays.get("meta", "{}")))
        self.dtype = dtype
        self.members = [_SingleNetwork(a, path, dtype) for a in member_arrays(arrays)]
        first = self.members[0]
        for m in self.members[1:]:
            if (m.num_markers, m.num_imus, m.marker_set) != (first.num_markers, first.num_imus, first.marker_set):
                raise InputError("the ensemble's networks take different inputs (keypoints, IMUs or marker set)",
                                 path=str(path))
        self.config = first.config if len(self.members) == 1 else \
            {**first.config, "members": [m.config for m in self.members]}
        self.num_markers, self.num_imus, self.marker_set = first.num_markers, first.num_imus, first.marker_set
        self.input_size = first.input_size

    def run(self, x: np.ndarray, rest_joints: np.ndarray, state: dict | None = None):
        """x (T, D) network input (core.features), rest_joints (24, 3) the performer's skeleton.

        Returns (NetworkOutput, state)."""
        if len(self.members) == 1:
            return self.members[0].run(x, rest_joints, state)
        states = (state or {}).get("members", [None] * len(self.members))
        runs = [m.run(x, rest_joints, s) for m, s in zip(self.members, states)]
        outs = [o for o, _ in runs]
        local = mean_rotation(np.stack([o.local for o in outs]))
        rest = np.asarray(rest_joints, dtype=np.float64)
        G, J = forward_kinematics(local, rest - rest[0])
        out = NetworkOutput(np.mean([o.tracked_joints for o in outs], 0), local, G, J - J[:, :1],
                            np.mean([o.root for o in outs], 0))
        return out, {"members": [s for _, s in runs]}

    def step(self, x_t: np.ndarray, rest_joints: np.ndarray, state: dict | None = None):
        """One frame (D,) in streaming mode: a one-frame NetworkOutput and the new state."""
        return self.run(np.asarray(x_t)[None], rest_joints, state)

    def run_streaming(self, x: np.ndarray, rest_joints: np.ndarray) -> NetworkOutput:
        """Frame by frame, as a live capture would (same numbers as run, one call per frame)."""
        state, parts = None, []
        for t in range(len(x)):
            out, state = self.step(x[t], rest_joints, state)
            parts.append(out)
        return NetworkOutput.concatenate(parts)


class _SingleNetwork:
    """One network's blocks and input stage."""

    def __init__(self, arrays: dict, path, dtype=np.float32):
        self.config = json.loads(str(arrays["config"]))
        self.dtype = dtype
        skip = self.config.get("skip", True)
        self.blocks = {n: _Block(arrays, n, skip, dtype) for n in ("limb", "body", "ik", "root")}
        self.num_markers, self.num_imus = self.config["num_markers"], self.config["num_imus"]
        # The keypoint layout the network takes (every shipped network: BlazePose-33).
        self.marker_set = self.config.get("marker_set", "blazepose33")
        layout = InputLayout(self.num_markers, self.num_imus)
        self.input_size = layout.size
        self._column_scale = layout.column_scale(self.config.get("use_keypoints", True),
                                                 self.config.get("use_bone_lengths", True)).astype(dtype)
        self._layout = layout
        frame = self.config.get("keypoint_frame", "camera")
        if frame not in KEYPOINT_FRAMES:
            raise InputError(f"network keypoint_frame {frame!r} is not one of {', '.join(KEYPOINT_FRAMES)}",
                             path=str(path))
        self._torso = torso_keypoints(self.marker_set) if frame == "torso" else None

    def _mask(self, x):
        if self._torso is not None:
            x = centre_keypoints(x, self._layout, self._torso)
        return x * self._column_scale

    def run(self, x: np.ndarray, rest_joints: np.ndarray, state: dict | None = None):
        """x (T, D) network input (core.features), rest_joints (24, 3) the performer's skeleton.

        Returns (NetworkOutput, state)."""
        x = np.asarray(x, dtype=self.dtype)
        if x.ndim != 2 or x.shape[1] != self.input_size:
            raise ValueError(f"network input must be (T, {self.input_size}), not {x.shape}")
        x = self._mask(x)
        st = state or {}
        T = len(x)
        limb, s_limb = self.blocks["limb"].run(x, st.get("limb"))
        body, s_body = self.blocks["body"].run(np.concatenate([x, limb * POSITION_SCALE], -1), st.get("body"))
        joints = np.zeros((T, NUM_JOINTS, 3), self.dtype)
        joints[:, list(LIMB_JOINTS)] = (limb * POSITION_SCALE).reshape(T, -1, 3)
        joints[:, list(BODY_JOINTS)] = (body * POSITION_SCALE).reshape(T, -1, 3)
        rot6d, s_ik = self.blocks["ik"].run(np.concatenate([x, joints[:, 1:].reshape(T, -1)], -1), st.get("ik"))
        local = rot6d_to_matrix(rot6d.reshape(T, NUM_JOINTS, 6).astype(np.float64))
        rest = np.asarray(rest_joints, dtype=np.float64)
        G, J = forward_kinematics(local, rest - rest[0])
        J = J - J[:, :1]
        root, s_root = self.blocks["root"].run(np.concatenate([x, J[:, 1:].reshape(T, -1).astype(self.dtype)], -1),
                                               st.get("root"))
        out = NetworkOutput(joints.astype(np.float64), local, G, J,
                            root.astype(np.float64) * TRANSLATION_SCALE + np.array(ROOT_OFFSET))
        return out, {"limb": s_limb, "body": s_body, "ik": s_ik, "root": s_root}
