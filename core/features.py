"""The network's per-frame input, as in the paper:

    [p_c (2M), sigma (M), R_b (9N), A (3N), L_k (7)]

canonical 2D keypoints on the Z=1 plane, their confidences, each IMU's bone
orientation (row-major 3x3) and acceleration in the camera frame, and the
seven key bone lengths. Unobserved IMU frames carry zeros (the network was
trained with such dropouts); detected-nothing frames carry zero confidence.
InputLayout names the parts' slices; core.capture.TakeInputs.features builds
the vector for a take.

A network may also say (config `keypoint_frame: "torso"`) that it takes its
keypoints relative to the torso's centre in the image (`centre_keypoints`),
applied at its input like the column scale: where the performer stands in
the picture is then not something the network has to learn to ignore.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .markers import MARKER_SETS

NUM_KEY_BONES = 7
ACC_INPUT_SCALE = 30.0         # m/s^2 per unit the network sees (core.network and training/model.py)
KEYPOINT_FRAMES = ("camera", "torso")
TORSO_LANDMARKS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
# Torso-relative Z=1 offsets times a typical capture distance (m): about metric, about unit size.
CENTRED_KEYPOINT_SCALE = 4.0


@dataclass(frozen=True)
class InputLayout:
    """Where each part of the input vector sits, for M keypoints and N IMUs."""
    num_markers: int
    num_imus: int

    def _edges(self) -> list[int]:
        M, N = self.num_markers, self.num_imus
        return np.cumsum([0, 2 * M, M, 9 * N, 3 * N, NUM_KEY_BONES]).tolist()

    @property
    def keypoints(self) -> slice:
        return slice(*self._edges()[0:2])

    @property
    def confidence(self) -> slice:
        return slice(*self._edges()[1:3])

    @property
    def orientations(self) -> slice:
        return slice(*self._edges()[2:4])

    @property
    def accelerations(self) -> slice:
        return slice(*self._edges()[3:5])

    @property
    def bone_lengths(self) -> slice:
        return slice(*self._edges()[4:6])

    @property
    def size(self) -> int:
        return self._edges()[-1]

    def column_scale(self, use_keypoints: bool = True, use_bone_lengths: bool = True) -> np.ndarray:
        """(size,) factors the networks apply to their input: accelerations to about unit size
        (as TransPose), and zeros for the parts an ablation does without (the layout stays)."""
        scale = np.ones(self.size)
        scale[self.accelerations] = 1.0 / ACC_INPUT_SCALE
        if not use_keypoints:
            scale[self.keypoints] = scale[self.confidence] = 0.0
        if not use_bone_lengths:
            scale[self.bone_lengths] = 0.0
        return scale


def input_size(num_markers: int, num_imus: int) -> int:
    return InputLayout(num_markers, num_imus).size


def assemble(canonical_kp: np.ndarray, confidence: np.ndarray, bone_ori: np.ndarray, acc: np.ndarray,
             key_bone_lengths: np.ndarray) -> np.ndarray:
    """(F, M, 2), (F, M), (F, N, 3, 3), (F, N, 3), (7,) -> (F, 3M + 12N + 7) float32, each part
    in its InputLayout slice."""
    F, M = np.shape(confidence)
    layout = InputLayout(M, np.shape(acc)[1])
    conf = np.asarray(confidence, dtype=np.float64)
    x = np.empty((F, layout.size), np.float32)
    x[:, layout.keypoints] = np.where(conf[..., None] > 0, canonical_kp, 0.0).reshape(F, -1)
    x[:, layout.confidence] = conf
    x[:, layout.orientations] = np.asarray(bone_ori).reshape(F, -1)
    x[:, layout.accelerations] = np.asarray(acc).reshape(F, -1)
    x[:, layout.bone_lengths] = np.asarray(key_bone_lengths, dtype=np.float64)
    return x


def torso_keypoints(marker_set: str) -> list[int]:
    """Indices of TORSO_LANDMARKS among the keypoints of marker set `marker_set` (core.markers)."""
    keypoint_names = [landmark for _, landmark in MARKER_SETS[marker_set]]
    missing = [n for n in TORSO_LANDMARKS if n not in keypoint_names]
    if missing:
        raise ValueError(f"the marker set has no {', '.join(missing)} keypoint")
    return [keypoint_names.index(n) for n in TORSO_LANDMARKS]


def centre_keypoints(x: np.ndarray, layout: InputLayout, torso: list[int]) -> np.ndarray:
    """(..., D) network inputs -> a copy whose keypoints are relative to the confidence-weighted
    centre of the torso keypoints (all keypoints where no torso one was seen), times
    CENTRED_KEYPOINT_SCALE. Unseen keypoints stay zero; so do frames where nothing was seen."""
    x = np.array(x, copy=True)
    kp = x[..., layout.keypoints].reshape(*x.shape[:-1], -1, 2)
    conf = np.clip(x[..., layout.confidence], 0.0, None)
    w_torso = conf[..., torso]
    centre_torso = (w_torso[..., None] * kp[..., torso, :]).sum(-2) / np.maximum(w_torso.sum(-1), 1e-9)[..., None]
    centre_all = (conf[..., None] * kp).sum(-2) / np.maximum(conf.sum(-1), 1e-9)[..., None]
    centre = np.where(w_torso.sum(-1, keepdims=True) > 0, centre_torso, centre_all)
    centred = np.where(conf[..., None] > 0, (kp - centre[..., None, :]) * CENTRED_KEYPOINT_SCALE, 0.0)
    x[..., layout.keypoints] = centred.reshape(*x.shape[:-1], -1)
    return x
