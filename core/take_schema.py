# SPDX-License-Identifier: GPL-3.0-or-later
"""The one schema of take.json: every key, its type and range, in one table.

`validate(data, text, path)` checks a parsed take.json before any work starts
and returns it with defaults filled in; the first problem is an InputError
naming take.json, the key (dotted, e.g. "calibration.apose_frame"), its line
and what to write instead. Unknown keys are errors too, with a "did you
mean" for near misses, so a typo never silently drops a setting.

To add a key: add one entry to SCHEMA (or to the nested Obj it belongs in).
Paths are only checked for type here; core.take resolves them inside the
take folder.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field

from .errors import InputError
from .imu_formats import IMU_FORMATS as FORMATS
from .imu_log import GENERIC_OPTION_CHOICES
from .imu_sites import SITE_NAMES, SUBSETS

IMU_FORMATS = tuple(FORMATS)         # the registry's names (core.imu_formats)
# What a log's accelerations are: a sensor's reading ("measured", the default), or central second
# differences of positions over +-1/15 s (core.acceleration), as training.imu_synth writes them.
ACCELERATION_KINDS = ("measured", "second_difference")


class Spec:
    what = "a value"

    def check(self, value, key: str, ctx: Context):
        raise NotImplementedError


@dataclass
class Number(Spec):
    lo: float | None = None
    hi: float | None = None
    integer: bool = False
    lo_open: bool = False                # lo itself is not allowed (e.g. focal length > 0)

    @property
    def what(self) -> str:
        kind = "a whole number" if self.integer else "a number"
        if self.lo is not None and self.hi is not None:
            return f"{kind} from {self.lo:g} to {self.hi:g}"
        if self.lo is not None:
            return f"{kind} {'above' if self.lo_open else 'of at least'} {self.lo:g}"
        return kind

    def check(self, value, key, ctx):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if ok and self.integer and value != int(value):
            ok = False
        if ok and self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            ok = False
        if ok and self.hi is not None and value > self.hi:
            ok = False
        if not ok:
            ctx.fail(key, f"must be {self.what}, not {_show(value)}")
        return int(value) if self.integer else float(value)


@dataclass
class Choice(Spec):
    choices: tuple

    @property
    def what(self) -> str:
        return "one of " + ", ".join(f'"{c}"' for c in self.choices)

    def check(self, value, key, ctx):
        if isinstance(value, int) and not isinstance(value, bool) and str(value) in self.choices:
            value = str(value)                       # "imu_set": 4 means "4"
        if not isinstance(value, str) or value not in self.choices:
            hint = _did_you_mean(value, self.choices) if isinstance(value, str) else ""
            ctx.fail(key, f"must be {self.what}, not {_show(value)}{hint}")
        return value


@dataclass
class Text(Spec):
    what: str = "a file name"

    def check(self, value, key, ctx):
        if not isinstance(value, str) or not value.strip():
            ctx.fail(key, f"must be {self.what} (text), not {_show(value)}")
        return value


@dataclass
class Flag(Spec):
    what: str = "true or false"

    def check(self, value, key, ctx):
        if not isinstance(value, bool):
            ctx.fail(key, f"must be true or false, not {_show(value)}")
        return value


@dataclass
class ListOf(Spec):
    item: Spec
    what: str = "a list"

    def check(self, value, key, ctx):
        if not isinstance(value, list) or not value:
            ctx.fail(key, f"must be {self.what} with at least one entry, not {_show(value)}")
        return [self.item.check(v, f"{key}[{i}]", ctx) for i, v in enumerate(value)]


@dataclass
class MapOf(Spec):
    item: Spec
    what: str = "an object"

    def check(self, value, key, ctx):
        if not isinstance(value, dict):
            ctx.fail(key, f"must be {self.what}, not {_show(value)}")
        return {k: self.item.check(v, f"{key}.{k}", ctx) for k, v in value.items()}


@dataclass
class Either(Spec):
    options: tuple
    what: str = "a value"

    def check(self, value, key, ctx):
        for spec in self.options:
            if isinstance(value, dict) and isinstance(spec, Obj):
                return spec.check(value, key, ctx)       # an object: its own keys' messages
        for spec in self.options:
            try:
                return spec.check(value, key, ctx)
            except InputError:
                continue
        ctx.fail(key, f"must be {self.what}, not {_show(value)}")


@dataclass
class Obj(Spec):
    fields: dict
    required: tuple = ()
    what: str = "an object"
    example: str = ""
    together: tuple = ()                # groups of keys that must be given all or none

    def check(self, value, key, ctx):
        if not isinstance(value, dict):
            ctx.fail(key, f"must be {self.what}{' such as ' + self.example if self.example else ''}, "
                          f"not {_show(value)}")
        out = {}
        for k, v in value.items():
            sub = f"{key}.{k}" if key else k
            if k not in self.fields:
                ctx.fail(sub, f"is not a known key{_did_you_mean(k, self.fields)} "
                              f"(known here: {', '.join(self.fields)})")
            out[k] = self.fields[k].check(v, sub, ctx)
        for k in self.required:
            if k not in value:
                ctx.fail(f"{key}.{k}" if key else k, "is missing", at=key)
        for group in self.together:
            given = [k for k in group if k in value]
            if given and len(given) != len(group):
                missing = [k for k in group if k not in value]
                ctx.fail(f"{key}.{missing[0]}" if key else missing[0],
                         f"is missing: give {', '.join(group)} together", at=key)
        return out


CALIBRATION = Obj({
    "apose_frame": Number(0, integer=True),
    "tpose_frame": Number(0, integer=True),
    "yaw_deg": Number(-360, 360),
    "pitch_deg": Number(-90, 90),        # absent: estimated from the video
    "roll_deg": Number(-90, 90),         # absent: estimated from the video
    "tilt": Choice(("auto", "estimate", "level")),   # without pitch/roll: how the estimate is used
    "room_lines": Flag(),                # false: the tilt is not read from the room's lines (core.scene_tilt)
    "window": Number(0, 100, integer=True),
}, example='{"apose_frame": 10, "tpose_frame": 70}')

SCHEMA = Obj({
    "video": Text("a video file name inside the take folder"),
    "keypoints": Either((Text(), Obj({"openpose": Text("a folder name")}, required=("openpose",))),
                        'a keypoints file name or {"openpose": "folder"}'),
    "imu": Obj({
        "format": Choice(IMU_FORMATS),
        "files": ListOf(Text("a log file name"), "a list of log file names"),
        "options": Obj({k: Choice(v) for k, v in GENERIC_OPTION_CHOICES.items()},
                       example='{"units": "g"}'),
        "sensors": MapOf(Choice(SITE_NAMES), "an object mapping log sensor names to body sites"),
        "acceleration": Choice(ACCELERATION_KINDS),
    }, required=("format", "files"), example='{"format": "generic_csv", "files": ["imu.csv"]}'),
    "imu_set": Choice(tuple(SUBSETS)),
    "sync": Obj({"offset_s": Either((Number(-3600, 3600), Choice(("auto",))),
                                    'a number of seconds (IMU time minus video time) or "auto"')},
                example='{"offset_s": "auto"} or {"offset_s": 0.25}'),
    "calibration": CALIBRATION,
    "camera": Obj({"fx": Number(0, lo_open=True), "fy": Number(0, lo_open=True), "cx": Number(), "cy": Number(),
                   "hfov_deg": Number(1, 179)},
                  together=(("fx", "fy", "cx", "cy"),), example='{"hfov_deg": 60} or {"fx": 900, "fy": 900, '
                                                                 '"cx": 320, "cy": 240}'),
    "performer": Obj({"height_m": Either((Number(0.5, 2.5), Choice(("estimate", "template"))),
                                         'a number of metres from 0.5 to 2.5, "estimate" or "template"')},
                     example='{"height_m": 1.75}'),
    # Shared footage: video, IMU logs and an OpenPose folder may lie outside the take
    # (read only; whatever HybridCap writes still goes inside the take folder).
    "external_inputs": Flag(),
}, required=("imu",))


@dataclass
class Context:
    text: str
    path: str
    _lines: dict = field(default_factory=dict)

    def line_of(self, key: str) -> int | None:
        """Line of the last component of a dotted key in the JSON text (best effort:
        each component is looked for after the previous one)."""
        pos, found = 0, None
        for part in re.split(r"\.|\[\d+\]", key):
            if not part:
                continue
            m = re.compile(r'"' + re.escape(part) + r'"\s*:').search(self.text, pos)
            if m is None:
                break
            pos, found = m.end(), m.start()
        return None if found is None else self.text.count("\n", 0, found) + 1

    def fail(self, key: str, message: str, at: str | None = None):
        raise InputError(f'"{key}" {message}', path=self.path, line=self.line_of(at if at is not None else key))


def validate(data, text: str, path: str) -> dict:
    """take.json's parsed `data` (its `text` for line numbers) -> the checked dict."""
    return SCHEMA.check(data, "", Context(text, path))


def _did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f' (did you mean "{close[0]}"?)' if close else ""


def _show(value) -> str:
    """A short rendering of a bad value (never a whole file's worth)."""
    if isinstance(value, str):
        return f'"{value[:40]}"' + ("..." if len(value) > 40 else "")
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "null"
    return str(value)[:40]
