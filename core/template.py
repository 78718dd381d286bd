"""The shipped template body: an SMPL-24 rig of the CC0 MakeHuman/MPFB2 base mesh.

Built by tools/build_template.py (see core/data/NOTICE.md); loaded here with
numpy only. Everything is in the core frame (Y-up, metres, T-pose).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from .imu_sites import DEFAULT_SUBSET, ImuSites, build_imu_sites, subset
from .kinematics import forward_kinematics, linear_blend_skinning
from .markers import MarkerSet, build_marker_set
from .skeleton import NUM_JOINTS, key_bone_lengths

TEMPLATE_PATH = Path(__file__).resolve().parent / "data" / "template_smpl24.npz"


@dataclass(frozen=True)
class Template:
    rest_joints: np.ndarray              # (24, 3)
    vertices: np.ndarray                 # (V, 3) rest (T-pose) mesh
    faces: np.ndarray                    # (T, 3) triangles
    weights: np.ndarray                  # (V, 24) skin weights, rows sum to 1
    landmarks: dict = field(repr=False)  # surface landmark -> rest position
    sites: dict = field(repr=False)      # IMU site -> rest position
    source: str = ""

    @property
    def key_bone_lengths(self) -> np.ndarray:
        return key_bone_lengths(self.rest_joints)

    @property
    def height(self) -> float:
        return float(self.vertices[:, 1].max() - self.vertices[:, 1].min())

    def scaled(self, factor: float) -> "Template":
        """The same body `factor` times as tall (every length scaled about the origin)."""
        f = float(factor)
        return replace(self, rest_joints=self.rest_joints * f, vertices=self.vertices * f,
                       landmarks={k: v * f for k, v in self.landmarks.items()},
                       sites={k: v * f for k, v in self.sites.items()},
                       source=f"{self.source} scaled x{f:.3f}")

    def marker_set(self, name: str = "blazepose33", detector_model: bool = True) -> MarkerSet:
        """The markers of a detector's layout on this body (core.markers.build_marker_set:
        with the detector marker model; detector_model=False: the landmarks themselves)."""
        return build_marker_set(name, self.rest_joints, self.landmarks, detector_model)

    def imu_sites(self, names=None) -> ImuSites:
        return build_imu_sites(subset(DEFAULT_SUBSET) if names is None else names,
                               self.rest_joints, self.sites)

    def pose_mesh(self, local_rots: np.ndarray, trans: np.ndarray | None = None) -> np.ndarray:
        """Skinned vertices (..., V, 3) for local rotations (..., 24, 3, 3)."""
        G, J = forward_kinematics(local_rots, self.rest_joints, trans)
        return linear_blend_skinning(self.vertices, self.weights, G, J, self.rest_joints)


def load_template(path: str | Path = TEMPLATE_PATH) -> Template:
    return _load(str(path))


@lru_cache(maxsize=4)
def _load(path: str) -> Template:
    with np.load(path, allow_pickle=False) as d:
        rest = d["rest_joints"].astype(np.float64)
        if rest.shape != (NUM_JOINTS, 3):
            raise ValueError(f"{path}: rest_joints has shape {rest.shape}, expected ({NUM_JOINTS}, 3)")
        landmarks = dict(zip(d["landmark_names"].tolist(), d["landmark_positions"].astype(np.float64)))
        sites = dict(zip(d["site_names"].tolist(), d["site_positions"].astype(np.float64)))
        return Template(rest, d["vertices"].astype(np.float64), d["faces"].astype(np.int64),
                        d["weights"].astype(np.float64), landmarks, sites, str(d["source"]))
