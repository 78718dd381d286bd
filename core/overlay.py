"""Geometry of the video overlay: 2D keypoints and the solved skeleton, placed
on a plane just in front of the camera so they project where they belong and
are never hidden by the body. Pure math; hybridcap_addon.preview draws it.
"""
from __future__ import annotations

import numpy as np

from .camera import Extrinsics
from .skeleton import PARENTS

OVERLAY_DEPTH = 0.5            # metres in front of the camera (beyond any sane clip_start)
BONE_SEGMENTS = np.array([(int(p), j) for j, p in enumerate(PARENTS) if p >= 0])   # (23, 2) parent, child


def canonical_on_plane(canonical: np.ndarray, ext: Extrinsics, depth: float = OVERLAY_DEPTH) -> np.ndarray:
    """Z=1-plane keypoints (..., 2) -> world points (..., 3) at `depth` on their camera rays."""
    c = np.asarray(canonical, dtype=np.float64)
    cam = np.concatenate([c, np.ones(c.shape[:-1] + (1,))], -1) * depth
    return ext.to_world(cam)


def world_on_plane(points_world: np.ndarray, ext: Extrinsics, depth: float = OVERLAY_DEPTH) -> np.ndarray:
    """World points (..., 3) slid along their camera rays onto the plane at `depth`.

    Points at or behind the camera have no ray: they come back as NaN."""
    cam = ext.to_camera(points_world)
    z = cam[..., 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        on_plane = np.where(z > 1e-6, cam * (depth / z), np.nan)
    return ext.to_world(on_plane)
