"""core.keypoints: the keypoints file."""
import numpy as np
import pytest
from helpers import mutate, mutation_ops
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import InputError
from core.keypoints import Keypoints, load_keypoints


def test_keypoints_file_round_trip(tmp_path, rng):
    kp = Keypoints("body25", rng.uniform(0, 600, (7, 25, 2)), rng.uniform(0, 1, (7, 25)), 640, 480, 30.0, "test")
    kp.save(tmp_path / "k.npz", video="a.mp4")
    back, meta = load_keypoints(tmp_path / "k.npz")
    np.testing.assert_allclose(back.pixels, kp.pixels, rtol=1e-6)
    assert back.marker_set == "body25" and meta == {"video": "a.mp4"} and back.fps == 30.0
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(InputError, match="not a HybridCap keypoints file"):
        load_keypoints(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="need shapes"):
        Keypoints("body25", np.zeros((2, 33, 2)), np.zeros((2, 33)), 1, 1, 1.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=mutation_ops(), seed=st.integers(0, 100))
def test_fuzzed_keypoints_file_raises_only_input_error(tmp_path_factory, ops, seed):
    folder = tmp_path_factory.mktemp("kp")
    rng = np.random.default_rng(seed)
    Keypoints("coco18", rng.uniform(0, 9, (3, 18, 2)), rng.uniform(0, 1, (3, 18)), 9, 9, 30.0).save(folder / "k.npz")
    (folder / "k.npz").write_bytes(mutate((folder / "k.npz").read_bytes(), ops))
    try:
        load_keypoints(folder / "k.npz")
    except InputError as exc:
        assert "k.npz" in str(exc)


def test_inside_image_is_the_half_open_pixel_rectangle():
    from core.keypoints import inside_image
    px = np.array([[0.0, 0.0], [639.9, 479.9], [640.0, 10.0], [10.0, 480.0], [-0.1, 5.0], [np.nan, 5.0]])
    np.testing.assert_array_equal(inside_image(px, 640, 480), [True, True, False, False, False, False])
