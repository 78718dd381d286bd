"""A take folder and its take.json: what the CLI and the Blender extension read.

    my_take/
      take.json                 describes the take (below)
      video.mp4                 the camera's video
      video.keypoints.npz       2D keypoints (written by `hybridcap detect`; optional)
      imu.csv | *.csv | *.mvnx | *.pkl   the IMU log(s)
      calibration.json          written by `hybridcap calibrate`

take.json (checked against core.take_schema before any work; only "imu" is required with a
video). Every path is relative to the take folder and must stay inside it, links and '..'
followed; with "external_inputs": true the video, IMU logs and OpenPose folder may lie
elsewhere (read only: the keypoints file and everything else HybridCap writes stay inside):

    {
      "video": "video.mp4",
      "keypoints": "video.keypoints.npz",       # or {"openpose": "openpose_json/"}
      "imu": {"format": "generic_csv",           # generic_csv | movella_dot | mvnx | dip
              "files": ["imu.csv"],
              "options": {"units": "g"},         # generic CSV options (core.imu_log.GenericCsvOptions)
              "sensors": {"LeftWrist": "left_lower_arm"},    # log sensor -> body site
              "acceleration": "measured"},       # or "second_difference": synthetic logs (core.take_schema)
      "imu_set": "4",                           # which sites are required (core.imu_sites.SUBSETS)
      "sync": {"offset_s": 0.0},                # or "auto": estimated from a jump at the start
      "calibration": {"apose_frame": 10, "tpose_frame": 70, "yaw_deg": 0, "window": 5,
                      "pitch_deg": 0, "roll_deg": 0},   # camera tilt; absent: estimated from the video
      "camera": {"fx": 900, "fy": 900, "cx": 320, "cy": 240},  # or {"hfov_deg": 60}; default 60 deg
      "performer": {"height_m": 1.75}           # optional: or "estimate" (the default: from the
                                                # opening jump, core.performer_size) or "template"
    }
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write_text
from .camera import Intrinsics
from .errors import InputError
from .imu_formats import IMU_FORMATS
from .imu_log import ImuRecording
from .imu_sites import subset
from .take_schema import Context, validate

TAKE_FILE = "take.json"
CALIBRATION_FILE = "calibration.json"
DEFAULT_HFOV_DEG = 60.0


@dataclass
class Take:
    root: Path
    video: Path | None
    keypoints: Path | None
    openpose: Path | None
    imu_format: str
    imu_files: list[Path]
    imu_options: dict
    sensor_map: dict[str, str] | None
    imu_set: str
    sync_offset: float | str                    # seconds, or "auto"
    calibration: dict = field(default_factory=dict)
    camera: dict = field(default_factory=dict)
    performer: dict = field(default_factory=dict)
    external_inputs: bool = False               # video / logs may be shared footage outside the folder
    imu_acceleration: str = "measured"          # "second_difference": the log's are the model's (synthetic)
    _imu: ImuRecording | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def sites(self) -> tuple[str, ...]:
        return subset(self.imu_set)

    @property
    def calibration_path(self) -> Path:
        return self.root / CALIBRATION_FILE

    def load_imu(self, progress=None) -> ImuRecording:
        """The take's IMU log, read once per Take (a long log is not parsed again by each
        stage); progress(done, total) in bytes while a generic CSV is read."""
        if self._imu is None:
            self._imu = self._read_imu(progress)
        return self._imu

    def _read_imu(self, progress=None) -> ImuRecording:
        return IMU_FORMATS[self.imu_format].load(self.imu_files, self.imu_options, progress,
                                                 where=str(self.root / TAKE_FILE))

    def intrinsics(self, width: int, height: int) -> Intrinsics:
        c = self.camera
        if all(k in c for k in ("fx", "fy", "cx", "cy")):
            return Intrinsics(float(c["fx"]), float(c["fy"]), float(c["cx"]), float(c["cy"]), width, height)
        return Intrinsics.from_fov(width, height, float(c.get("hfov_deg", DEFAULT_HFOV_DEG)))


def _resolve(root: Path, rel: str, key: str, ctx, external_ok: bool | None) -> Path:
    """A take.json path inside the take folder (after following '..' and links); outside
    it only for read-only inputs of a take that sets "external_inputs": true."""
    given = Path(rel)
    full = given if given.is_absolute() else root / given
    if not full.resolve().is_relative_to(root.resolve()):
        if external_ok is None:           # a file HybridCap may write
            ctx.fail(key, f"names {rel!r}, which is outside the take folder: HybridCap writes this file, "
                          "and only inside the take folder; give a name inside it")
        if not external_ok:
            ctx.fail(key, f"names {rel!r}, which is outside the take folder: copy the file into the take "
                          "folder, or (for shared footage, read only) set \"external_inputs\": true")
    return full


def load_take(folder) -> Take:
    """Read and check take.json (core.take_schema) and resolve its paths; every problem
    is an InputError naming take.json, the key and its line, before any work starts."""
    root = Path(folder)
    path = root / TAKE_FILE
    if not root.is_dir():
        raise InputError(f"no {TAKE_FILE} in the take folder: " + ("the folder does not exist" if not root.exists()
                                                                    else "this is not a folder"), path=str(root))
    try:
        text = path.read_text(encoding="utf-8")
        d = json.loads(text)
    except FileNotFoundError:
        raise InputError(f"no {TAKE_FILE} in the take folder", path=str(root)) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", path=str(path)) from None
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", path=str(path)) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg}, column {exc.colno})", path=str(path), line=exc.lineno) from None
    if not isinstance(d, dict):
        raise InputError("must hold a JSON object", path=str(path))
    d = validate(d, text, str(path))
    ctx = Context(text, str(path))
    external = d.get("external_inputs", False)

    def existing(rel: str, key: str, what: str, folder: bool = False) -> Path:
        p = _resolve(root, rel, key, ctx, external)
        if not (p.is_dir() if folder else p.is_file()):
            ctx.fail(key, f"names {what} {rel!r}, which " + ("does not exist" if not p.exists() else
                                                                f"is not a {'folder' if folder else 'file'}"))
        return p

    video = existing(d["video"], "video", "the video") if "video" in d else None
    keypoints = openpose = None
    kp = d.get("keypoints")
    if isinstance(kp, dict):
        openpose = existing(kp["openpose"], "keypoints.openpose", "the OpenPose folder", folder=True)
    elif kp is not None:
        keypoints = _resolve(root, kp, "keypoints", ctx, None)       # written by detection: always inside
    if keypoints is None and video is not None:
        # The detection cache lives in this take, even for shared footage (never beside it).
        keypoints = root / (video.stem + ".keypoints.npz")
    if video is None and kp is None:
        raise InputError('a take needs a "video" or "keypoints"', path=str(path))
    imu = d["imu"]
    fmt = imu["format"]
    if "options" in imu and fmt != "generic_csv":
        ctx.fail("imu.options", f"applies to the generic_csv format only, not {fmt}")
    files = [existing(f, f"imu.files[{i}]", "the IMU log") for i, f in enumerate(imu["files"])]
    if fmt != "movella_dot" and len(files) != 1:
        ctx.fail("imu.files", f"must name exactly one file for {fmt} ({len(files)} given)")
    offset = d.get("sync", {}).get("offset_s", 0.0)
    return Take(root, video, keypoints, openpose, fmt, files, dict(imu.get("options", {})), imu.get("sensors"),
                d.get("imu_set", "4"), offset, dict(d.get("calibration", {})), dict(d.get("camera", {})),
                dict(d.get("performer", {})), external, imu.get("acceleration", "measured"))


def write_take_json(folder, data: dict) -> Path:
    """Write take.json atomically (checked against the schema first, so an edit can
    never leave a take that does not load)."""
    path = Path(folder) / TAKE_FILE
    text = json.dumps(data, indent=2)
    validate(data, text, str(path))
    return atomic_write_text(path, text + "\n")


def frame_times(n: int, fps: float) -> np.ndarray:
    return np.arange(n) / fps
