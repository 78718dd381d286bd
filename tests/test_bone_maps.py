"""Bone maps: presets, detection, custom JSON maps and their errors."""
import json

import numpy as np
import pytest

from core.bone_maps import PRESETS, detect_preset, load_bone_map, resolve_bone_map
from core.camera import Extrinsics
from core.errors import InputError
from core.motion import Motion, in_world, standing_camera
from core.skeleton import JOINT_INDEX
from helpers import random_local_rotations


def test_presets_detected_from_bone_names():
    assert detect_preset(PRESETS["mixamo"].values()) == "mixamo"
    assert detect_preset(list(PRESETS["rigify"].values()) + ["root", "DEF-spine"]) == "rigify"
    assert detect_preset(["Bone", "Bone.001"]) is None
    with pytest.raises(InputError, match="match no preset"):
        resolve_bone_map(None, ["Bone"])


def test_resolve_keeps_bones_the_rig_has_and_needs_a_pelvis():
    names = [b for j, b in PRESETS["mixamo"].items() if "wrist" not in j]
    m = resolve_bone_map("mixamo", names)
    assert "left_wrist" not in m and m["pelvis"] == "mixamorig:Hips"
    with pytest.raises(InputError, match="no bone 'mixamorig:Hips'"):
        resolve_bone_map("mixamo", names[1:])
    with pytest.raises(InputError, match="unknown bone map preset 'maya'"):
        resolve_bone_map("maya", names)


def test_custom_map_file(tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps({"pelvis": "Hips", "left_knee": "Knee.L"}))
    assert load_bone_map(p) == {"pelvis": "Hips", "left_knee": "Knee.L"}
    p.write_text(json.dumps({"pelvis": "Hips", "left_kne": "Knee.L"}))
    with pytest.raises(InputError, match="unknown joint names \\['left_kne'\\]") as e:
        load_bone_map(p)
    assert str(p) in str(e.value)
    p.write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        load_bone_map(p)


def test_standing_camera_puts_the_lowest_foot_on_the_floor(template):
    rng = np.random.default_rng(0)
    rots = random_local_rotations(rng, 20, max_angle=0.5)
    rots[:, 0] = np.diag([1.0, -1.0, -1.0]) @ rots[:, 0]            # upright in OpenCV camera axes
    trans = np.array([0.2, 0.3, 4.0]) + rng.normal(scale=0.05, size=(20, 3))
    cam = Motion(rots, trans, 30.0, template.rest_joints, "camera")
    ext = standing_camera(cam)
    world = in_world(cam, ext)
    feet = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    assert world.frame == "world" and abs(world.joints[:, feet, 1].min()) < 1e-9
    np.testing.assert_allclose(ext.to_camera(world.joints), cam.joints, atol=1e-9)   # same motion, seen again
    assert world.joints[:, JOINT_INDEX["head"], 1].mean() > 1.0                       # head up, not down
    with pytest.raises(ValueError):
        in_world(world, Extrinsics.identity())
