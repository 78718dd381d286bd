# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-scene settings of the HybridCap panel (scene.hybridcap)."""
import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty, BoolProperty, PointerProperty


class HybridCapSettings(bpy.types.PropertyGroup):
    take_dir: StringProperty(name="Take", subtype="DIR_PATH", description="Take folder (with take.json)")
    openpose_dir: StringProperty(name="OpenPose JSON", subtype="DIR_PATH",
                                 description="Folder of OpenPose *_keypoints.json files to import instead of detecting")
    offset_auto: BoolProperty(name="Automatic Sync", default=True,
                              description="Estimate the IMU time offset from the jump at the start of the take")
    offset_s: FloatProperty(name="IMU Offset", unit="TIME_ABSOLUTE", description="IMU time minus video time (s)")
    apose_frame: IntProperty(name="A-pose Frame", min=0, description="Video frame (from 0) of the A-pose")
    tpose_frame: IntProperty(name="T-pose Frame", min=0, description="Video frame (from 0) of the T-pose")
    residuals: StringProperty(name="Calibration Residuals", description="Per-sensor residuals of the last calibration")
    mode: EnumProperty(name="Mode", items=(("offline", "Offline", "Whole take at once (windows over the sequence)"),
                                           ("streaming", "Streaming", "Frame by frame, as live capture would")))
    motion_path: StringProperty(name="Motion", subtype="FILE_PATH", description="The captured motion (.npz)")
    action_name: StringProperty(name="Action", description="Name of the new action (default: the take's name)")
    frame_start: IntProperty(name="Start Frame", default=1, description="Scene frame of the motion's first frame")
    bone_map: EnumProperty(name="Bone Map", items=(
        ("AUTO", "Detect", "Choose the preset from the armature's bone names"),
        ("hybridcap", "HybridCap", "The template rig's joint names"),
        ("mixamo", "Mixamo", "mixamorig:Hips, mixamorig:LeftArm, ..."),
        ("rigify", "Rigify Metarig", "spine, upper_arm.L, ... (Rigify's human metarig / ORG- bones)"),
        ("CUSTOM", "Custom File", "A JSON file {joint: bone}")))
    bone_map_file: StringProperty(name="Bone Map File", subtype="FILE_PATH")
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
