"""Fitting the template's skeleton and weights to a scanned body."""
import numpy as np
import pytest

from core.errors import InputError
from core.rig_fit import fit_template, mesh_islands
from core.skeleton import JOINT_INDEX


def _stretch_legs(points, hip_y, factor):
    """Lengthen everything below the hips by `factor` (a longer-legged performer)."""
    p = np.array(points, dtype=np.float64)
    low = p[..., 1] < hip_y
    p[low, 1] = hip_y + (p[low, 1] - hip_y) * factor
    return p


def _scan_of(template, scale=1.08, legs=1.12, shift=(0.4, 0.0, -0.3)):
    hip_y = template.rest_joints[JOINT_INDEX["left_hip"], 1]
    v = _stretch_legs(template.vertices, hip_y, legs)
    j = _stretch_legs(template.rest_joints, hip_y, legs)
    floor = v[:, 1].min()
    def place(p):
        q = (p - [0.0, floor, 0.0]) * scale + shift
        return q
    return place(v), place(j)


def _with_island(v, f, at):
    """A loose 8-vertex box (an accessory) near `at`."""
    box = np.array([[x, y, z] for x in (0, 0.03) for y in (0, 0.03) for z in (0, 0.03)]) + at
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]) + len(v)
    return np.concatenate([v, box]), np.concatenate([f, faces])


def test_fit_recovers_proportions_and_reports_islands(template):
    v, truth = _scan_of(template)
    wrist = truth[JOINT_INDEX["left_wrist"]]
    v, f = _with_island(v, template.faces, wrist + [0.0, 0.0, 0.03])      # a watch
    fit = fit_template(template, v, f)
    err = np.linalg.norm(fit.body.rest_joints - truth, axis=1)
    # Height scaling alone leaves the legs' stretch as error; the fit removes most of it.
    naive = (template.rest_joints - [0, template.vertices[:, 1].min(), 0]) * (v[:-8, 1].ptp() / template.height)
    naive_err = np.linalg.norm(naive + [0.4, 0.0, -0.3] - truth, axis=1)
    legs = [JOINT_INDEX[n] for n in ("left_knee", "right_knee", "left_ankle", "right_ankle")]
    assert err[legs].max() < 0.035 and err[legs].mean() < 0.7 * naive_err[legs].mean()
    assert err.mean() < 0.02, err.round(3)
    assert [len(i) for i in fit.islands] == [len(template.vertices), 8]
    # Every vertex is weighted, the watch to the left forearm/wrist.
    np.testing.assert_allclose(fit.body.weights.sum(1), 1.0, atol=1e-9)
    watch = fit.body.weights[-8:].mean(0)
    assert np.argmax(watch) in (JOINT_INDEX["left_elbow"], JOINT_INDEX["left_wrist"])
    # Body weights: nearly the template's own (same surface, stretched).
    assert np.abs(fit.body.weights[:-8] - template.weights).max(1).mean() < 0.05
    assert fit.residual_m < 0.01
    np.testing.assert_allclose(fit.body.key_bone_lengths[2:4],
                               template.key_bone_lengths[2:4] * 1.08 * 1.12, rtol=0.08)


def test_fit_refuses_a_scan_in_the_wrong_units(template):
    with pytest.raises(InputError, match="must be in metres"):
        fit_template(template, template.vertices * 100.0, template.faces)
    with pytest.raises(InputError, match="at least 100 vertices"):
        fit_template(template, template.vertices[:10], template.faces[:2])


def test_mesh_islands_counts_pieces():
    f = np.array([[0, 1, 2], [3, 4, 5], [5, 6, 3]])
    assert [len(i) for i in mesh_islands(8, f)] == [4, 3, 1]
