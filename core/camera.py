"""Pinhole camera: intrinsics, projection, Z=1 canonical keypoints, Blender cameras.

Axes are OpenCV's: x right, y down, z forward. Pixel coordinates are
continuous with the image's top-left corner at (0, 0) (so the centre of a
W x H image is (W/2, H/2)); MediaPipe's normalised landmarks times the image
size and Blender's world_to_camera_view use the same convention.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import BLENDER_CAM_TO_CV, YUP_TO_ZUP, ZUP_TO_YUP


@dataclass(frozen=True)
class Intrinsics:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float = 60.0) -> "Intrinsics":
        """Square pixels, principal point at the centre, horizontal field of view."""
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(f, f, width / 2.0, height / 2.0, int(width), int(height))

    @classmethod
    def from_matrix(cls, K: np.ndarray, width: int, height: int) -> "Intrinsics":
        K = np.asarray(K, dtype=np.float64)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> "Intrinsics":
        """The same camera for an image resized by `factor`."""
        return Intrinsics(self.fx * factor, self.fy * factor, self.cx * factor, self.cy * factor,
                          round(self.width * factor), round(self.height * factor))


@dataclass(frozen=True)
class Extrinsics:
    """World -> camera: x_cam = R @ x_world + t (OpenCV camera axes)."""
    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> "Extrinsics":
        return cls(np.eye(3), np.zeros(3))

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        return np.asarray(points_world, dtype=np.float64) @ self.R.T + self.t

    def to_world(self, points_cam: np.ndarray) -> np.ndarray:
        return (np.asarray(points_cam, dtype=np.float64) - self.t) @ self.R

    @property
    def center(self) -> np.ndarray:
        return -self.R.T @ self.t


def level_camera(height: float) -> Extrinsics:
    """A level camera at (0, height, 0) of the Y-up world looking along -Z (OpenCV axes:
    x right, y down), as the Blender shot places it: world = diag(1, -1, -1) camera."""
    R = np.diag([1.0, -1.0, -1.0])
    return Extrinsics(R, -R @ np.array([0.0, height, 0.0]))


def project(points_cam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (..., 3) -> pixels (..., 2) and depth (...).

    Points at or behind the camera get NaN pixels rather than mirrored ones."""
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    safe = np.where(z > 1e-9, z, np.nan)
    u = intr.fx * p[..., 0] / safe + intr.cx
    v = intr.fy * p[..., 1] / safe + intr.cy
    return np.stack([u, v], -1), z


def canonicalize(pixels: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels (..., 2) -> points on the Z=1 camera plane (..., 2): K^-1 [u, v, 1]."""
    px = np.asarray(pixels, dtype=np.float64)
    return np.stack([(px[..., 0] - intr.cx) / intr.fx, (px[..., 1] - intr.cy) / intr.fy], -1)


def decanonicalize(points_z1: np.ndarray, intr: Intrinsics) -> np.ndarray:
    p = np.asarray(points_z1, dtype=np.float64)
    return np.stack([p[..., 0] * intr.fx + intr.cx, p[..., 1] * intr.fy + intr.cy], -1)


def turned_view(points_z1: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Z=1-plane points (..., 2) of a camera -> where the same rays meet the Z=1 plane of a
    camera at the same centre turned by R (R takes the turned camera's axes to this one's:
    a point p here is R^T p there). Exact, whatever the depth (a pure rotation of a camera
    maps its image by a homography). A ray the turn puts behind the turned camera, or more
    than about 84 degrees off its optical axis, has no such point: NaN."""
    p = np.asarray(points_z1, dtype=np.float64)
    ray = np.concatenate([p, np.ones(p.shape[:-1] + (1,))], -1) @ R            # rows: R^T [x, y, 1]
    ahead = ray[..., 2:] > 0.1 * np.linalg.norm(ray, axis=-1, keepdims=True)
    return ray[..., :2] / np.where(ahead, ray[..., 2:], np.nan)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 1.0, 0.0)) -> Extrinsics:
    """A camera at `eye` looking at `target` in a Y-up world, image y pointing down."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to the up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return Extrinsics(R, -R @ eye)


# --- Blender cameras ----------------------------------------------------------
# Mirrors Blender's BKE_camera_params_compute_viewplane: the sensor spans the
# "fit" dimension (`viewfac`, in x-pixel units); shift is a fraction of it.

@dataclass(frozen=True)
class BlenderCamera:
    """The numbers of a Blender perspective camera and render settings."""
    lens: float                  # focal length, mm
    sensor_width: float          # mm
    sensor_height: float         # mm
    sensor_fit: str              # 'AUTO', 'HORIZONTAL' or 'VERTICAL'
    shift_x: float
    shift_y: float
    resolution_x: int            # final pixels (resolution percentage applied)
    resolution_y: int
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0


def _fit(cam: BlenderCamera) -> tuple[str, float, float]:
    """Resolved fit, the fitted dimension in x-pixel units, and sensor size."""
    ycor = cam.pixel_aspect_y / cam.pixel_aspect_x
    winx, winy = float(cam.resolution_x), float(cam.resolution_y) * ycor
    fit = cam.sensor_fit
    if fit == "AUTO":
        return ("HORIZONTAL" if winx >= winy else "VERTICAL"), max(winx, winy), cam.sensor_width
    if fit == "HORIZONTAL":
        return fit, winx, cam.sensor_width
    if fit == "VERTICAL":
        return fit, winy, cam.sensor_height
    raise ValueError(f"unknown sensor_fit {fit!r}")


def intrinsics_from_blender(cam: BlenderCamera) -> Intrinsics:
    ycor = cam.pixel_aspect_y / cam.pixel_aspect_x
    _, viewfac, sensor = _fit(cam)
    fx = cam.lens * viewfac / sensor
    fy = fx / ycor
    cx = cam.resolution_x / 2.0 - cam.shift_x * viewfac
    cy = cam.resolution_y / 2.0 + cam.shift_y * viewfac / ycor
    return Intrinsics(fx, fy, cx, cy, int(cam.resolution_x), int(cam.resolution_y))


def blender_from_intrinsics(intr: Intrinsics, sensor_width: float = 36.0) -> BlenderCamera:
    """A Blender camera (horizontal fit) reproducing `intr`; fx != fy becomes pixel aspect."""
    aspect_y = intr.fx / intr.fy     # ycor = aspect_y / aspect_x = fx / fy
    viewfac = float(intr.width)
    lens = intr.fx * sensor_width / viewfac
    shift_x = (intr.width / 2.0 - intr.cx) / viewfac
    shift_y = (intr.cy - intr.height / 2.0) * aspect_y / viewfac
    sensor_height = sensor_width * intr.height * aspect_y / intr.width
    return BlenderCamera(lens, sensor_width, sensor_height, "HORIZONTAL", shift_x, shift_y,
                         intr.width, intr.height, 1.0, aspect_y)


def extrinsics_from_blender(matrix_world: np.ndarray, world_is_core: bool = False) -> Extrinsics:
    """World -> OpenCV camera from a Blender camera's 4x4 matrix_world (no scale).

    With world_is_core the returned transform takes core (Y-up) world points;
    otherwise it takes Blender (Z-up) world points."""
    M = np.asarray(matrix_world, dtype=np.float64)
    R_bc = M[:3, :3] / np.linalg.norm(M[:3, :3], axis=0)   # camera axes in world
    R = BLENDER_CAM_TO_CV @ R_bc.T
    t = -R @ M[:3, 3]
    if world_is_core:
        R = R @ YUP_TO_ZUP
    return Extrinsics(R, t)


def blender_matrix_world(ext: Extrinsics, world_is_core: bool = False) -> np.ndarray:
    """Inverse of extrinsics_from_blender: a Blender camera's matrix_world."""
    R = ext.R @ ZUP_TO_YUP if world_is_core else ext.R
    M = np.eye(4)
    M[:3, :3] = R.T @ BLENDER_CAM_TO_CV
    M[:3, 3] = -R.T @ ext.t
    return M
