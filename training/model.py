"""The HybridCap network (the paper's Fig. 3), in torch.

Pure residual recurrent block: stacked uni-directional LSTMs whose last layer
sees the block's input again (the skip connection) and whose hidden size is
the block's output size; no fully connected layers. Its outputs (LSTM hidden
states in (-1, 1)) are scaled by a fixed constant to metres, or used as is
for 6D rotations.

    limb tracker  x                    -> 8 limb endpoints (root-relative)
    body tracker  x + limbs            -> the other 15 joints
    hybrid IK     x + all joints       -> 6D root rotation + 23 local rotations
    FK(rotations, bone lengths)        -> refined joints
    root tracker  x + refined joints   -> root translation in the camera frame

Ablations (the paper's Table 3): skip=False, fc_head=True (TransPose-style
LSTM + FC), use_bone_lengths=False; the input modalities are set by
`num_imus` (0 = RGB only) and `use_keypoints` (False = IMU only).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

# The input layout, joint split and output scales are the product's: one definition, in core.
from core.features import InputLayout, centre_keypoints, torso_keypoints
from core.network import BODY_JOINTS, LIMB_JOINTS, POSITION_SCALE, ROOT_OFFSET, TRANSLATION_SCALE
from core.skeleton import NUM_JOINTS, PARENTS


@dataclass
class NetConfig:
    num_markers: int = 33
    num_imus: int = 4
    hidden: int = 128
    layers: int = 2                 # LSTM layers per block
    dropout: float = 0.5
    skip: bool = True
    fc_head: bool = False
    use_bone_lengths: bool = True
    use_keypoints: bool = True
    keypoint_frame: str = "camera"  # or "torso": core.features.centre_keypoints at the input

    @property
    def input_size(self) -> int:
        return InputLayout(self.num_markers, self.num_imus).size

    def to_dict(self) -> dict:
        return asdict(self)


class ResidualRecurrentBlock(nn.Module):
    def __init__(self, in_dim: int, hidden: int, out_dim: int, layers: int = 2, dropout: float = 0.5,
                 skip: bool = True, fc_head: bool = False):
        super().__init__()
        self.skip, self.fc_head = skip, fc_head
        self.body = nn.ModuleList()
        d = in_dim
        for _ in range(layers - 1):
            self.body.append(nn.LSTM(d, hidden, batch_first=True))
            d = hidden
        self.drop = nn.Dropout(dropout)
        if fc_head:                                   # TransPose-style: LSTM, then a linear layer
            self.body.append(nn.LSTM(d, hidden, batch_first=True))
            self.head = nn.Linear(hidden + (in_dim if skip else 0), out_dim)
        else:
            self.head = nn.LSTM(d + (in_dim if skip else 0), out_dim, batch_first=True)

    def forward(self, x: torch.Tensor, state: list | None = None):
        """x (B, T, in) -> (B, T, out), and the LSTM states to carry (streaming)."""
        new_state = []
        h = x
        for k, lstm in enumerate(self.body):
            h, s = lstm(h, None if state is None else state[k])
            new_state.append(s)
            h = self.drop(h)
        if self.skip:
            h = torch.cat([h, x], -1)
        if self.fc_head:
            return self.head(h), new_state
        out, s = self.head(h, None if state is None else state[len(self.body)])
        new_state.append(s)
        return out, new_state


def rot6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """Gram-Schmidt, the torch twin of core.rotations.rot6d_to_matrix (columns layout)."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = nn.functional.normalize(a1, dim=-1, eps=1e-8)
    b2 = nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=1e-8)
    return torch.stack([b1, b2, torch.cross(b1, b2, dim=-1)], -1)


def forward_kinematics(local: torch.Tensor, rest: torch.Tensor):
    """local (B, T, J, 3, 3), rest (B, J, 3) -> global rotations and root-relative joints."""
    G = [local[..., 0, :, :]]
    J = [torch.zeros_like(rest[:, None, 0, :]).expand(local.shape[0], local.shape[1], 3)]
    offsets = rest - rest[:, PARENTS.clip(min=0)]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        G.append(G[p] @ local[..., j, :, :])
        J.append(J[p] + (G[p] @ offsets[:, None, j, :, None])[..., 0])
    return torch.stack(G, -3), torch.stack(J, -2)


class HybridCapNet(nn.Module):
    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.input_size
        blk = dict(layers=cfg.layers, dropout=cfg.dropout, skip=cfg.skip, fc_head=cfg.fc_head)
        self.limb = ResidualRecurrentBlock(d, cfg.hidden, 3 * len(LIMB_JOINTS), **blk)
        self.body = ResidualRecurrentBlock(d + 3 * len(LIMB_JOINTS), cfg.hidden, 3 * len(BODY_JOINTS), **blk)
        self.ik = ResidualRecurrentBlock(d + 3 * (NUM_JOINTS - 1), cfg.hidden, 6 * NUM_JOINTS, **blk)
        self.root = ResidualRecurrentBlock(d + 3 * (NUM_JOINTS - 1), cfg.hidden, 3, **blk)
        self._layout = InputLayout(cfg.num_markers, cfg.num_imus)
        # The shipped layout (core.network: marker_set blazepose33) is the one NetConfig trains.
        self._torso = torso_keypoints("blazepose33") if cfg.keypoint_frame == "torso" else None

    def mask_input(self, x: torch.Tensor) -> torch.Tensor:
        """Keypoints relative to the torso where the config says so, accelerations scaled to about
        unit size (as TransPose), and zeros for the inputs an ablation does without (the input
        layout stays fixed)."""
        if self._torso is not None:               # an input transform: numpy, the product's own code
            x = torch.as_tensor(centre_keypoints(x.detach().cpu().numpy(), self._layout, self._torso),
                                dtype=x.dtype, device=x.device)
        scale = self._layout.column_scale(self.cfg.use_keypoints, self.cfg.use_bone_lengths)
        return x * torch.as_tensor(scale, dtype=x.dtype, device=x.device)

    def forward(self, x: torch.Tensor, rest: torch.Tensor, state: dict | None = None):
        """x (B, T, D) network input, rest (B, 24, 3) the performer's rest skeleton.

        Returns a dict of outputs and the recurrent state to carry."""
        x = self.mask_input(x)
        st = state or {}
        limb, s_limb = self.limb(x, st.get("limb"))
        limb = limb * POSITION_SCALE
        body, s_body = self.body(torch.cat([x, limb], -1), st.get("body"))
        body = body * POSITION_SCALE
        B, T = x.shape[:2]
        joints = x.new_zeros(B, T, NUM_JOINTS, 3)
        joints[:, :, list(LIMB_JOINTS)] = limb.reshape(B, T, -1, 3)
        joints[:, :, list(BODY_JOINTS)] = body.reshape(B, T, -1, 3)
        rot6d, s_ik = self.ik(torch.cat([x, joints[:, :, 1:].reshape(B, T, -1)], -1), st.get("ik"))
        local = rot6d_to_matrix(rot6d.reshape(B, T, NUM_JOINTS, 6))
        G, refined = forward_kinematics(local, rest)
        trans, s_root = self.root(torch.cat([x, refined[:, :, 1:].reshape(B, T, -1)], -1), st.get("root"))
        out = {"joints": joints, "local": local, "global": G, "refined": refined,
               "root": trans * TRANSLATION_SCALE + trans.new_tensor(ROOT_OFFSET)}
        return out, {"limb": s_limb, "body": s_body, "ik": s_ik, "root": s_root}
