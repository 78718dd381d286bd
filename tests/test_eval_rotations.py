"""The rotation errors training.eval_rotations reports (core.metrics.rotation_errors_deg)."""
import numpy as np

from core.metrics import rotation_errors_deg
from core.rotations import axis_angle_to_matrix
from core.skeleton import JOINT_INDEX
from training.eval_rotations import GROUPS, group_medians, markdown, mean_row


def test_rotation_errors_are_the_geodesic_angles_in_degrees():
    rng = np.random.default_rng(0)
    truth = axis_angle_to_matrix(rng.normal(scale=0.5, size=(5, 24, 3)))
    turn = axis_angle_to_matrix(np.broadcast_to(np.radians([0.0, 30.0, 0.0]), (5, 24, 3)))
    errors = rotation_errors_deg(truth @ turn, truth)
    assert errors.shape == (5, 24)
    np.testing.assert_allclose(errors, 30.0, atol=1e-6)
    np.testing.assert_allclose(rotation_errors_deg(truth, truth), 0.0, atol=1e-5)


def test_group_medians_take_each_group_s_joints_and_the_table_has_a_mean_row():
    errors = np.zeros((4, 24))
    errors[:, JOINT_INDEX["left_foot"]] = 40.0
    errors[:, [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "right_foot")]] = 10.0
    medians = group_medians(errors)
    assert set(medians) == set(GROUPS)
    assert medians["ankles, feet"] == 10.0 and medians["spine"] == 0.0
    rows = [{"take": name, "network": medians | {"mpjpe_mm": m}, "refined": medians | {"mpjpe_mm": m / 2}}
            for name, m in (("a", 60.0), ("b", 80.0))]
    assert mean_row(rows)["refined"]["mpjpe_mm"] == 35.0
    table = markdown(rows)
    assert table.count("\n") == 2 + 2 * 3 and "| mean of 2 | network |" in table
