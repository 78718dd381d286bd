"""Fit the shipped template's skeleton and skin weights to a scanned body mesh.

The paper rigs a scanned template by transferring SMPL's weights; here the
shipped template stands in for SMPL:

1. align: scale the template to the scan's height, stand it on the scan's
   floor and centre it on the scan's main island;
2. fit: move each joint by a translation delta_j; template vertices move by
   the skin-weighted sum of their joints' deltas. A few rounds of closest
   points (both ways) and a linear least-squares solve for the deltas (with a
   smoothness term along the bones) fit limb lengths and proportions;
3. transfer: every scan vertex takes the weights of its nearest points on the
   fitted template (inverse-distance blend of the 3 nearest vertices), so
   loose islands (hair, accessories) get weights too and are reported.

The scan must stand upright (Y-up here), face +Z and hold a T- or A-pose
close to the template's; all in metres. Pure numpy/scipy.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .errors import InputError
from .skeleton import NUM_JOINTS, PARENTS
from .template import Template


@dataclass
class RigFit:
    body: Template                 # the scan as a template: fitted joints, transferred weights
    scale: float                   # template -> scan height ratio
    islands: list[np.ndarray]      # vertex indices of each connected piece, largest first
    residual_m: float              # mean distance of scan vertices to the fitted template


def mesh_islands(n_vertices: int, faces: np.ndarray) -> list[np.ndarray]:
    """Connected pieces of a triangle mesh (vertex index arrays, largest first)."""
    f = np.asarray(faces, dtype=np.int64)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    n, labels = connected_components(graph, directed=False)
    pieces = [np.flatnonzero(labels == k) for k in range(n)]
    return sorted(pieces, key=len, reverse=True)


def _deltas(template_v, W, residual_t, scan_idx_w, residual_s, smooth):
    """Least-squares joint translations (24, 3) from vertex residuals, with smoothness."""
    A = np.concatenate([W, scan_idx_w])                       # rows: vertices, cols: joints
    b = np.concatenate([residual_t, residual_s])
    L = np.zeros((NUM_JOINTS - 1, NUM_JOINTS))                 # delta_child - delta_parent
    for k, j in enumerate(range(1, NUM_JOINTS)):
        L[k, j], L[k, PARENTS[j]] = 1.0, -1.0
    lhs = A.T @ A + smooth * len(A) / NUM_JOINTS * (L.T @ L) + 1e-6 * np.eye(NUM_JOINTS)
    return np.linalg.solve(lhs, A.T @ b)


def fit_template(template: Template, scan_vertices: np.ndarray, scan_faces: np.ndarray,
                 iterations: int = 8, smooth: float = 0.05) -> RigFit:
    V = np.asarray(scan_vertices, dtype=np.float64)
    F = np.asarray(scan_faces, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 100:
        raise InputError(f"the scan needs at least 100 vertices (has {len(V)})")
    if not np.isfinite(V).all():
        raise InputError("the scan has vertices that are not finite numbers")
    islands = mesh_islands(len(V), F)
    main = V[islands[0]]
    height = main[:, 1].max() - main[:, 1].min()
    if height < 0.3 or height > 3.0:
        raise InputError(f"the scan is {height:.2f} m tall: it must be in metres, standing upright (Y-up)")
    # 1. align
    tv = template.vertices
    scale = height / template.height
    centre_t = np.array([np.median(tv[:, 0]), tv[:, 1].min(), np.median(tv[:, 2])])
    centre_s = np.array([np.median(main[:, 0]), main[:, 1].min(), np.median(main[:, 2])])

    def place(p):
        return (np.asarray(p) - centre_t) * scale + centre_s

    base_v, joints0 = place(tv), place(template.rest_joints)
    W = template.weights
    # 2. fit (closest points both ways, joint deltas by least squares)
    scan_tree = cKDTree(main)
    delta = np.zeros((NUM_JOINTS, 3))
    for _ in range(iterations):
        moved = base_v + W @ delta
        _, nearest_s = scan_tree.query(moved)
        res_t = main[nearest_s] - moved
        _, nearest_t = cKDTree(moved).query(main)
        res_s = main - moved[nearest_t]
        delta = delta + _deltas(base_v, W, res_t, W[nearest_t], res_s, smooth)
    fitted_v = base_v + W @ delta
    # A joint sits where its parent's region meets its own: each region's delta is the
    # mean over its vertices (a bone's middle), so the joint takes the mean of the two.
    joint_delta = delta.copy()
    joint_delta[1:] = 0.5 * (delta[1:] + delta[PARENTS[1:]])
    joints = joints0 + joint_delta
    # 3. transfer weights (every vertex, loose islands included)
    dist, idx = cKDTree(fitted_v).query(V, k=3)
    inv = 1.0 / np.maximum(dist, 1e-6)
    weights = np.einsum("vk,vkj->vj", inv, W[idx]) / inv.sum(1, keepdims=True)
    weights /= weights.sum(1, keepdims=True)
    # Landmarks and IMU sites ride along with their nearest template vertex.
    near_tree = cKDTree(tv)

    def carry(points: dict) -> dict:
        names = list(points)
        p = np.array([points[n] for n in names])
        _, i = near_tree.query(p)
        return dict(zip(names, place(p) + W[i] @ delta))

    body = replace(template, rest_joints=joints, vertices=V, faces=F, weights=weights,
                   landmarks=carry(template.landmarks), sites=carry(template.sites),
                   source=f"fitted to a scan ({len(V)} vertices) from {template.source}")
    residual = float(np.mean(cKDTree(fitted_v).query(main)[0]))
    return RigFit(body, float(scale), islands, residual)
