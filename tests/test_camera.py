import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core import camera as cam
from core.frames import points_yup_to_zup


def test_project_and_canonicalize_round_trip(rng):
    intr = cam.Intrinsics(900.0, 880.0, 330.0, 250.0, 640, 480)
    P = rng.uniform([-1, -1, 2], [1, 1, 6], size=(100, 3))
    px, depth = cam.project(P, intr)
    np.testing.assert_allclose(depth, P[:, 2])
    np.testing.assert_allclose(cam.canonicalize(px, intr), P[:, :2] / P[:, 2:], atol=1e-12)
    np.testing.assert_allclose(cam.decanonicalize(cam.canonicalize(px, intr), intr), px, atol=1e-9)
    # Hand check of one point.
    px1, _ = cam.project(np.array([0.1, -0.2, 2.0]), intr)
    np.testing.assert_allclose(px1, [900 * 0.05 + 330, 880 * -0.1 + 250])


def test_points_behind_camera_are_nan():
    px, _ = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]), cam.Intrinsics.from_fov(640, 480))
    assert np.isnan(px[0]).all() and np.isfinite(px[1]).all()


def test_from_fov():
    intr = cam.Intrinsics.from_fov(640, 480, 90.0)
    np.testing.assert_allclose(intr.fx, 320.0)
    assert (intr.cx, intr.cy) == (320.0, 240.0)
    np.testing.assert_allclose(intr.scaled(0.5).K[:2], intr.K[:2] * 0.5)


@given(st.floats(200, 3000), st.floats(0.8, 1.25), st.floats(-100, 100), st.floats(-100, 100),
       st.sampled_from([(640, 480), (480, 640), (1920, 1080), (500, 500)]))
def test_blender_intrinsics_round_trip(f, aspect, dcx, dcy, size):
    w, h = size
    intr = cam.Intrinsics(f, f * aspect, w / 2 + dcx, h / 2 + dcy, w, h)
    back = cam.intrinsics_from_blender(cam.blender_from_intrinsics(intr))
    np.testing.assert_allclose([back.fx, back.fy, back.cx, back.cy], [intr.fx, intr.fy, intr.cx, intr.cy], rtol=1e-10)


@pytest.mark.parametrize("fit,res", [("AUTO", (640, 480)), ("AUTO", (480, 640)), ("VERTICAL", (640, 480)),
                                     ("HORIZONTAL", (480, 640))])
def test_blender_fits(fit, res):
    b = cam.BlenderCamera(50.0, 36.0, 24.0, fit, 0.0, 0.0, *res)
    intr = cam.intrinsics_from_blender(b)
    w, h = res
    if fit == "VERTICAL":
        expected = 50.0 / 24.0 * h
    elif fit == "HORIZONTAL" or w >= h:
        expected = 50.0 / 36.0 * w
    else:                       # AUTO on a portrait image fits the sensor width to the height
        expected = 50.0 / 36.0 * h
    np.testing.assert_allclose(intr.fx, expected)


def test_look_at_puts_target_on_principal_point():
    intr = cam.Intrinsics.from_fov(640, 480)
    ext = cam.look_at(eye=[0.0, 1.5, -4.0], target=[0.0, 1.0, 0.0])
    px, z = cam.project(ext.to_camera(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]])), intr)
    np.testing.assert_allclose(px[0], [320, 240], atol=1e-9)
    assert px[1, 1] < 240          # world up is image up (smaller v)
    np.testing.assert_allclose(ext.center, [0.0, 1.5, -4.0], atol=1e-12)
    P = np.array([[0.3, 0.2, 0.1]])
    np.testing.assert_allclose(ext.to_world(ext.to_camera(P)), P, atol=1e-12)
    with pytest.raises(ValueError, match="parallel"):
        cam.look_at([0, 5, 0], [0, 0, 0])


def test_blender_extrinsics_round_trip(rng):
    ext = cam.look_at(eye=[1.0, 1.6, -3.0], target=[0.0, 0.9, 0.2])
    for world_is_core in (True, False):
        M = cam.blender_matrix_world(ext, world_is_core=world_is_core)
        back = cam.extrinsics_from_blender(M, world_is_core=world_is_core)
        np.testing.assert_allclose(back.R, ext.R, atol=1e-12)
        np.testing.assert_allclose(back.t, ext.t, atol=1e-12)
    # A core-world camera and the same camera in Blender's world see points identically.
    M = cam.blender_matrix_world(ext, world_is_core=True)
    zup = cam.extrinsics_from_blender(M)
    P = rng.normal(size=(10, 3))
    np.testing.assert_allclose(zup.to_camera(points_yup_to_zup(P)), ext.to_camera(P), atol=1e-12)


def test_a_turned_view_sees_the_same_rays_as_a_turned_camera():
    """turned_view maps one camera's Z=1 points onto those of a camera at the same centre
    turned by R, exactly, at any depth: the keypoints of a pitched camera become a level one's."""
    from core.calibration import camera_from_world_tilt
    rng = np.random.default_rng(3)
    P = rng.uniform([-1.5, -1.5, 2.0], [1.5, 1.5, 8.0], size=(50, 3))     # in front of the camera
    R = camera_from_world_tilt(12.0, -4.0)
    uv = P[:, :2] / P[:, 2:]
    Pt = P @ R                                                             # rows: R^T p
    np.testing.assert_allclose(cam.turned_view(uv, R), Pt[:, :2] / Pt[:, 2:], atol=1e-12)
    np.testing.assert_allclose(cam.turned_view(cam.turned_view(uv, R), R.T), uv, atol=1e-12)
    np.testing.assert_array_equal(cam.turned_view(uv, np.eye(3)), uv)


def test_a_ray_turned_behind_the_camera_has_no_point():
    from core.calibration import camera_from_world_tilt
    uv = np.array([[0.0, -0.5], [0.0, 0.5], [0.0, 0.0]])              # image top, bottom, centre
    turned = cam.turned_view(uv, camera_from_world_tilt(85.0, 0.0))     # a camera looking almost straight down
    # Levelled, the image's top looks 58 degrees down, its centre 85 (too near the image plane),
    # its bottom 112 (behind).
    assert np.isfinite(turned[0]).all() and np.isnan(turned[1:]).all()
