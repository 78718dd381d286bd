# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-scene settings of the HybridCap panel (scene.hybridcap)."""
import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty, BoolProperty, PointerProperty

from ..core import imu_formats
from ..core.bone_maps import PRESETS
from ..core.smoothing import DEFAULT_SIGMA_S

# The Bone Map menu: detection, every preset of core.bone_maps' one registry, a saved map.
BONE_MAP_ITEMS = (
    [("AUTO", "Detect", "Choose the preset from the armature's bone names")]
    + [(name, p.label, p.description) for name, p in PRESETS.items()]
    + [("CUSTOM", "Saved Map", "A bone map saved as JSON ({joint: bone}; Save Bone Map writes one)")])


class HybridCapSettings(bpy.types.PropertyGroup):
    take_dir: StringProperty(name="Take", subtype="DIR_PATH", description="Take folder (with take.json)")
    openpose_dir: StringProperty(name="OpenPose JSON", subtype="DIR_PATH",
                                 description="Folder of OpenPose *_keypoints.json files to import instead of detecting")
    imu_format: EnumProperty(name="IMU Format", items=imu_formats.enum_items())
    imu_path: StringProperty(name="IMU Log", subtype="FILE_PATH",
                             description="The log file, or for Movella DOT the folder of its CSV exports")
    sensor_left_lower_arm: StringProperty(name="Left Forearm", description="Log sensor on the left forearm "
                                          "(empty: recognised by name)")
    sensor_right_lower_arm: StringProperty(name="Right Forearm", description="Log sensor on the right forearm")
    sensor_left_lower_leg: StringProperty(name="Left Shin", description="Log sensor on the left shin")
    sensor_right_lower_leg: StringProperty(name="Right Shin", description="Log sensor on the right shin")
    imu_sensors: StringProperty(name="Sensors in the Log", description="What the last IMU import found")
    offset_auto: BoolProperty(name="Automatic Sync", default=True,
                              description="Estimate the IMU time offset from the jump at the start of the take")
    offset_s: FloatProperty(name="IMU Offset", unit="TIME_ABSOLUTE", description="IMU time minus video time (s)")
    apose_frame: IntProperty(name="A-pose Frame", min=0, description="Video frame (from 0) of the A-pose")
    tpose_frame: IntProperty(name="T-pose Frame", min=0, description="Video frame (from 0) of the T-pose")
    residuals: StringProperty(name="Calibration Residuals", description="Per-sensor residuals of the last calibration")
    mode: EnumProperty(name="Mode", items=(("offline", "Offline", "Whole take at once (windows over the sequence)"),
                                           ("streaming", "Streaming", "Causally, as a live capture would (each result under 1/15 s behind its frame)")))
    smooth_s: FloatProperty(name="Smoothing", default=DEFAULT_SIGMA_S, min=0.0, soft_max=0.2, step=1, precision=3,
                            unit="TIME_ABSOLUTE",
                            description="Offline: smooth the refined motion over time by a centred Gaussian of this "
                                        "sigma (0: off; streaming is never smoothed)")
    motion_path: StringProperty(name="Motion", subtype="FILE_PATH", description="The captured motion (.npz)")
    action_name: StringProperty(name="Action", description="Name of the new action (default: the take's name)")
    frame_start: IntProperty(name="Start Frame", default=1, description="Scene frame of the motion's first frame")
    bake_frame: EnumProperty(name="Place", items=(
        ("world", "On the Floor", "The motion on the floor the capture found (up from the IMUs' gravity)"),
        ("camera", "Camera Frame", "The motion as the camera saw it, the camera at the origin")), default="world")
    bone_map: EnumProperty(name="Bone Map", items=BONE_MAP_ITEMS,
                           description="Which bone of the armature plays each joint")
    bone_map_file: StringProperty(name="Bone Map File", subtype="FILE_PATH",
                                  description="A saved bone map (.json, see Save Bone Map)")
    keep_active_action: BoolProperty(name="Keep Active Action", default=False,
                                     description="Leave the armature's active action playing and add the take "
                                                 "as an NLA strip under it (default: the take becomes the "
                                                 "active action and the old one goes to a muted NLA track)")
    weights: EnumProperty(name="Weights", items=(
        ("TRANSFER", "Transfer", "SMPL-style weights of the shipped template, by nearest surface point"),
        ("AUTOMATIC", "Automatic", "Blender's automatic weights (bone heat)")))
    overlay_path: StringProperty(name="Overlay", subtype="FILE_PATH", default="//overlay.mp4",
                                 description="Overlay video (.mp4) or folder for PNG frames")
    status: StringProperty(name="Status")


CLASSES = (HybridCapSettings,)


def attach():
    bpy.types.Scene.hybridcap = PointerProperty(type=HybridCapSettings)


def detach():
    del bpy.types.Scene.hybridcap
