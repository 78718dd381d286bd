# SPDX-License-Identifier: GPL-3.0-or-later
"""The HybridCap tab of the 3D viewport sidebar: one panel per step, in order."""
import textwrap

import bpy
import numpy as np

from ..core.frames import points_zup_to_yup
from ..core.skeleton import JOINT_NAMES, KEY_BONE_NAMES, key_bone_lengths
from .template_rig import RIG_TAG


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "HybridCap"


class HYBRIDCAP_PT_template(_Panel, bpy.types.Panel):
    bl_label = "1. Template"
    bl_idname = "HYBRIDCAP_PT_template"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        row = layout.row(align=True)
        row.operator("hybridcap.add_template", icon="ARMATURE_DATA")
        layout.prop(s, "weights")
        layout.operator("hybridcap.rig_template", icon="MOD_ARMATURE")
        obj = context.active_object
        if obj is None or obj.type != "ARMATURE" or not obj.get(RIG_TAG):
            return
        heads = np.array([obj.data.bones[n].head_local for n in JOINT_NAMES])
        col = layout.column(align=True)
        col.label(text="Key bone lengths (m):")
        for name, value in zip(KEY_BONE_NAMES, key_bone_lengths(points_zup_to_yup(heads))):
            col.label(text=f"{name.replace('_', ' ')}: {value:.3f}")


class HYBRIDCAP_PT_take(_Panel, bpy.types.Panel):
    bl_label = "2. Take"
    bl_idname = "HYBRIDCAP_PT_take"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        layout.prop(s, "take_dir")
        layout.operator("hybridcap.import_take", icon="FILE_MOVIE")
        layout.operator("hybridcap.detect_keypoints", icon="POSE_HLT")
        row = layout.row(align=True)
        row.prop(s, "openpose_dir", text="")
        row.operator("hybridcap.import_openpose", text="OpenPose")
        box = layout.box()
        box.prop(s, "imu_format")
        box.prop(s, "imu_path")
        col = box.column(align=True)
        for site in ("left_lower_arm", "right_lower_arm", "left_lower_leg", "right_lower_leg"):
            col.prop(s, f"sensor_{site}")
        box.operator("hybridcap.import_imu", icon="IMPORT")
        if s.imu_sensors:
            box.label(text=f"In the log: {s.imu_sensors}")
        row = layout.row(align=True)
        row.prop(s, "offset_auto")
        sub = row.row()
        sub.enabled = not s.offset_auto
        sub.prop(s, "offset_s")


class HYBRIDCAP_PT_calibrate(_Panel, bpy.types.Panel):
    bl_label = "3. Calibrate"
    bl_idname = "HYBRIDCAP_PT_calibrate"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        for pose, prop in (("A", "apose_frame"), ("T", "tpose_frame")):
            row = layout.row(align=True)
            row.prop(s, prop)
            row.operator("hybridcap.set_pose_frame", text="", icon="TIME").pose = pose
        layout.operator("hybridcap.calibrate", icon="ORIENTATION_GIMBAL")
        if s.residuals:
            col = layout.column(align=True)
            for item in s.residuals.split("; "):
                col.label(text=item)


class HYBRIDCAP_PT_capture(_Panel, bpy.types.Panel):
    bl_label = "4. Capture"
    bl_idname = "HYBRIDCAP_PT_capture"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        layout.prop(s, "mode", expand=True)
        row = layout.row()
        row.enabled = s.mode == "offline"
        row.prop(s, "smooth_s")
        layout.operator("hybridcap.capture", icon="REC")
        layout.prop(s, "motion_path")


class HYBRIDCAP_PT_bake(_Panel, bpy.types.Panel):
    bl_label = "5. Bake"
    bl_idname = "HYBRIDCAP_PT_bake"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        layout.prop(s, "action_name")
        layout.prop(s, "frame_start")
        layout.prop(s, "bake_frame")
        layout.prop(s, "bone_map")
        if s.bone_map == "CUSTOM":
            layout.prop(s, "bone_map_file")
        row = layout.row(align=True)
        row.operator("hybridcap.load_bone_map", text="Load Map", icon="FILEBROWSER")
        row.operator("hybridcap.save_bone_map", text="Save Map", icon="FILE_TICK")
        obj = context.active_object
        if obj is not None and obj.type == "ARMATURE":
            from .bake import rig_status               # said before baking: preset, unmapped joints, refusals
            ok, lines = rig_status(obj, s)
            col = layout.box().column(align=True)
            wrapped = [part for line in lines for part in textwrap.wrap(line, 44)]   # the sidebar does not wrap
            for i, line in enumerate(wrapped):
                col.label(text=line, icon=("CHECKMARK" if ok else "ERROR") if i == 0 else "BLANK1")
        layout.prop(s, "keep_active_action")
        layout.operator("hybridcap.bake", icon="ACTION")
        row = layout.row(align=True)
        row.operator("export_anim.bvh", text="BVH")
        row.operator("export_scene.fbx", text="FBX")


class HYBRIDCAP_PT_preview(_Panel, bpy.types.Panel):
    bl_label = "6. Preview"
    bl_idname = "HYBRIDCAP_PT_preview"

    def draw(self, context):
        layout, s = self.layout, context.scene.hybridcap
        layout.operator("hybridcap.preview", icon="OUTLINER_OB_GREASEPENCIL")
        layout.prop(s, "overlay_path")
        layout.operator("hybridcap.render_overlay", icon="RENDER_ANIMATION")


CLASSES = (HYBRIDCAP_PT_template, HYBRIDCAP_PT_take, HYBRIDCAP_PT_calibrate, HYBRIDCAP_PT_capture,
           HYBRIDCAP_PT_bake, HYBRIDCAP_PT_preview)
