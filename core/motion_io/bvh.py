"""BVH: read any skeleton, write one back exactly, and write our 24-joint motions.

Channel convention (the BVH standard): a joint's local rotation is the
product of its rotation channels in the order listed, R = R_c1 @ R_c2 @ R_c3,
and its position is parent + parent_rotation @ t, with t = OFFSET, or per axis the
position channel where the joint has one (it replaces OFFSET, as Blender reads and writes).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..rotations import axis_rotation, matrix_to_euler
from .source import SourceMotion

_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class Bvh:
    names: list[str]               # joints then end sites ("<parent>_end"), hierarchy order
    parents: list[int]
    offsets: np.ndarray            # (J, 3) file units
    channels: list[list[str]]      # per joint; end sites have none
    motion: np.ndarray             # (F, total channels), file units and degrees
    frame_time: float

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def channel_slices(self) -> list[slice]:
        out, start = [], 0
        for ch in self.channels:
            out.append(slice(start, start + len(ch)))
            start += len(ch)
        return out


def read_bvh(path) -> Bvh:
    path = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", path=path) from None
    lines = text.splitlines()
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    pending = None
    i = 0

    def err(msg):
        return InputError(msg, path=path, line=i + 1)

    while i < len(lines):
        tok = lines[i].split()
        i += 1
        if not tok:
            continue
        key = tok[0]
        if key == "HIERARCHY":
            continue
        if key in ("ROOT", "JOINT"):
            if len(tok) < 2:
                raise err(f"{key} without a name")
            pending = (" ".join(tok[1:]), stack[-1] if stack else -1)
        elif key == "End":
            if not stack:
                raise err("End Site outside a joint")
            pending = (names[stack[-1]] + "_end", stack[-1])
        elif key == "{":
            if pending is None:
                raise err("'{' without a joint")
            names.append(pending[0])
            parents.append(pending[1])
            offsets.append(None)
            channels.append([])
            stack.append(len(names) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise err("unbalanced '}'")
            stack.pop()
        elif key == "OFFSET":
            if not stack or len(tok) != 4:
                raise err("OFFSET needs three numbers inside a joint")
            try:
                offsets[stack[-1]] = [float(v) for v in tok[1:]]
            except ValueError:
                raise err("OFFSET holds a value that is not a number") from None
        elif key == "CHANNELS":
            if not stack or len(tok) < 2 or not tok[1].isdigit() or int(tok[1]) != len(tok) - 2:
                raise err("CHANNELS must give a count and that many names")
            bad = [c for c in tok[2:] if not re.fullmatch(r"[XYZ](position|rotation)", c)]
            if bad:
                raise err(f"unknown channel {bad[0]!r}")
            channels[stack[-1]] = tok[2:]
        elif key == "MOTION":
            break
        else:
            raise err(f"unexpected {key!r} in HIERARCHY")
    if not names or stack:
        raise InputError("no complete HIERARCHY", path=path)
    if any(o is None for o in offsets):
        raise InputError(f"joint {names[[o is None for o in offsets].index(True)]!r} has no OFFSET", path=path)
    header = {}
    while i < len(lines) and len(header) < 2:
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        m = re.fullmatch(r"(Frames|Frame Time):\s*(\S+)", line)
        if not m:
            raise err(f"expected 'Frames:' and 'Frame Time:', found {line[:40]!r}")
        header[m.group(1)] = m.group(2)
    try:
        n_frames, frame_time = int(header["Frames"]), float(header["Frame Time"])
    except (KeyError, ValueError):
        raise InputError("bad 'Frames:' or 'Frame Time:' line", path=path) from None
    if not frame_time > 0:
        raise InputError(f"Frame Time must be positive, not {frame_time}", path=path)
    total = sum(len(c) for c in channels)
    rows = []
    for k in range(i, len(lines)):
        if not lines[k].strip():
            continue
        vals = lines[k].split()
        if len(vals) != total:
            raise InputError(f"{len(vals)} values, expected {total}", path=path, line=k + 1)
        try:
            rows.append([float(v) for v in vals])
        except ValueError:
            raise InputError("a motion value is not a number", path=path, line=k + 1) from None
    if len(rows) != n_frames:
        raise InputError(f"the header says {n_frames} frames but the file has {len(rows)}", path=path)
    motion = np.array(rows).reshape(n_frames, total)
    if not np.isfinite(motion).all():
        raise InputError("motion holds NaN or infinite values", path=path)
    return Bvh(names, parents, np.array(offsets, dtype=np.float64), channels, motion, frame_time)


def local_transforms(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations (F, J, 3, 3) and translations (F, J, 3), file units."""
    F, J = len(bvh.motion), len(bvh.names)
    R = np.tile(np.eye(3), (F, J, 1, 1))
    T = np.broadcast_to(bvh.offsets, (F, J, 3)).copy()
    for j, (ch, sl) in enumerate(zip(bvh.channels, bvh.channel_slices())):
        values = bvh.motion[:, sl]
        for c, name in enumerate(ch):
            axis = _AXIS[name[0]]
            if name.endswith("rotation"):
                R[:, j] = R[:, j] @ axis_rotation(axis, np.radians(values[:, c]))
            else:
                # A position channel is the whole translation from the parent: it replaces
                # OFFSET (as Blender's importer reads and its exporter writes them).
                T[:, j, axis] = values[:, c]
    return R, T


def to_source(bvh: Bvh, scale: float = 0.01, source: str = "") -> SourceMotion:
    """Forward kinematics -> SourceMotion; `scale` converts file units to metres (cm: 0.01)."""
    R, T = local_transforms(bvh)
    F, J = R.shape[:2]
    G = np.empty_like(R)
    P = np.empty((F, J, 3))
    for j, p in enumerate(bvh.parents):
        if p < 0:
            G[:, j], P[:, j] = R[:, j], T[:, j]
        else:
            G[:, j] = G[:, p] @ R[:, j]
            P[:, j] = P[:, p] + np.einsum("fab,fb->fa", G[:, p], T[:, j])
    rest = np.zeros((J, 3))                      # zero pose: offsets chained, no rotation
    for j, p in enumerate(bvh.parents):
        rest[j] = bvh.offsets[j] + (rest[p] if p >= 0 else 0.0)
    return SourceMotion(list(bvh.names), np.array(bvh.parents), P * scale, G, bvh.fps, source, rest * scale)


def read_bvh_motion(path, scale: float = 0.01) -> SourceMotion:
    return to_source(read_bvh(path), scale, str(path))


def write_bvh(bvh: Bvh, path) -> None:
    """Write exactly what read_bvh gives (17 significant digits)."""
    out = ["HIERARCHY"]
    children = {j: [k for k, p in enumerate(bvh.parents) if p == j] for j in range(len(bvh.names))}
    written = []                       # joints in the order the file lists them (depth first)

    def emit(j, depth):
        written.append(j)
        pad = "  " * depth
        if bvh.names[j].endswith("_end") and not bvh.channels[j] and not children[j]:
            out.append(f"{pad}End Site")
        else:
            out.append(f"{pad}{'ROOT' if bvh.parents[j] < 0 else 'JOINT'} {bvh.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET " + " ".join(repr(float(v)) for v in bvh.offsets[j]))
        if bvh.channels[j]:
            out.append(f"{pad}  CHANNELS {len(bvh.channels[j])} " + " ".join(bvh.channels[j]))
        for c in children[j]:
            emit(c, depth + 1)
        out.append(f"{pad}}}")

    for root in (j for j, p in enumerate(bvh.parents) if p < 0):
        emit(root, 0)
    slices = bvh.channel_slices()
    motion = np.concatenate([bvh.motion[:, slices[j]] for j in written], axis=1)   # channels follow the file
    out += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {bvh.frame_time!r}"]
    out += [" ".join(repr(float(v)) for v in row) for row in motion]
    Path(path).write_text("\n".join(out) + "\n")


def motion_to_bvh(local_rots: np.ndarray, trans: np.ndarray, rest_joints: np.ndarray, fps: float,
                  names, parents, scale: float = 100.0) -> Bvh:
    """Our skeleton's motion (world-aligned rest frames) as a BVH in centimetres,
    ZXY rotation channels (R = Rz Rx Ry), root with position channels."""
    order = ("Z", "X", "Y")
    J = len(names)
    # The root's place is all in its position channels (they replace OFFSET, here 0).
    offsets = np.array([rest_joints[j] - rest_joints[p] if p >= 0 else np.zeros(3) for j, p in enumerate(parents)]) * scale
    # R = Rz Rx Ry is Blender's "YXZ" (Y applied first): angles come back as (x, y, z).
    euler = np.degrees(matrix_to_euler(local_rots, "YXZ"))
    cols = []
    for j in range(J):
        if parents[j] < 0:
            cols += [(trans + rest_joints[j]) * scale]
        cols += [euler[:, j, [_AXIS[a] for a in order]]]
    motion = np.concatenate(cols, axis=1)
    channels = [(["Xposition", "Yposition", "Zposition"] if p < 0 else []) + [f"{a}rotation" for a in order]
                for p in parents]
    return Bvh(list(names), list(parents), offsets, channels, motion, 1.0 / fps)
