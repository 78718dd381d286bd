# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the shipped SMPL-24 template in a Blender scene: armature and skinned mesh.

All geometry comes from core.template; this module only turns it into Blender
data (core Y-up -> Blender Z-up). The armature object stays at the identity so
core.bone_space's channel conversion applies as is.
"""
import bpy
import numpy as np

from ..core.frames import points_yup_to_zup
from ..core.skeleton import JOINT_NAMES, PARENTS, bone_tails

RIG_TAG = "hybridcap_rig"   # custom property marking armatures built here


def create_armature(context, template, name="HybridCap Rig"):
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    obj[RIG_TAG] = 1
    context.collection.objects.link(obj)
    heads = points_yup_to_zup(template.rest_joints)
    tails = points_yup_to_zup(bone_tails(template.rest_joints))
    with context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
        context.view_layer.objects.active = obj
        bpy.ops.object.mode_set(mode="EDIT")
        bones = []
        for i, joint in enumerate(JOINT_NAMES):
            eb = arm.edit_bones.new(joint)
            eb.head, eb.tail, eb.roll = heads[i], tails[i], 0.0
            bones.append(eb)
        for i, p in enumerate(PARENTS):
            if p >= 0:
                bones[i].parent = bones[p]
        bpy.ops.object.mode_set(mode="OBJECT")
    for pb in obj.pose.bones:
        pb.rotation_mode = "QUATERNION"
    return obj


def bone_rest_rotations(armature_obj):
    """(24, 3, 3) rest rotation of each joint's bone (bone.matrix_local), by joint name."""
    bones = armature_obj.data.bones
    return np.array([np.array(bones[name].matrix_local)[:3, :3] for name in JOINT_NAMES])


def create_skinned_mesh(context, template, armature_obj, name="HybridCap Body"):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(points_yup_to_zup(template.vertices).tolist(), [], template.faces.tolist())
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(obj)
    obj.parent = armature_obj
    write_vertex_groups(obj, template.weights)
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = armature_obj
    return obj


def write_vertex_groups(mesh_obj, weights, vertices=None, min_weight=0.0, decimals=None):
    """One vertex group per joint (made if missing) from (V, 24) weights, for the rows
    `vertices` (default all); weights <= min_weight are left out, optionally rounded.
    group.add takes one weight per call, so vertices sharing a weight go in one call."""
    vertices = np.arange(len(weights)) if vertices is None else np.asarray(vertices)
    for j, joint in enumerate(JOINT_NAMES):
        group = mesh_obj.vertex_groups.get(joint) or mesh_obj.vertex_groups.new(name=joint)
        w = weights[vertices, j]
        keep = w > min_weight
        values = w[keep] if decimals is None else np.round(w[keep], decimals)
        ids = vertices[keep]
        for value in np.unique(values):
            group.add(ids[values == value].tolist(), float(value), "REPLACE")


def apply_pose(armature_obj, local_rots, trans):
    """Set the rig to one core pose: local rotations (24, 3, 3), root translation (3,)."""
    from ..core.bone_space import local_rotations_to_bone_quats, root_translation_to_location
    B = bone_rest_rotations(armature_obj)
    quats = local_rotations_to_bone_quats(np.asarray(local_rots)[None], B)[0]
    for j, name in enumerate(JOINT_NAMES):
        armature_obj.pose.bones[name].rotation_quaternion = quats[j].tolist()
    armature_obj.pose.bones["pelvis"].location = root_translation_to_location(np.asarray(trans), B[0]).tolist()


# Clothing colours by the joint that moves each vertex most: a shirt, trousers,
# shoes and skin. MediaPipe tells left from right far more reliably on a
# dressed body than on a bare one (see ../shared/FACTS.md).
SKIN, SHIRT, TROUSERS, SHOES = (0.80, 0.60, 0.50), (0.15, 0.35, 0.75), (0.12, 0.12, 0.15), (0.55, 0.10, 0.08)
PART_COLOUR = {
    **{j: SHIRT for j in ("pelvis", "spine1", "spine2", "spine3", "left_collar", "right_collar",
                          "left_shoulder", "right_shoulder")},
    **{j: TROUSERS for j in ("left_hip", "right_hip", "left_knee", "right_knee")},
    **{j: SHOES for j in ("left_ankle", "right_ankle", "left_foot", "right_foot")},
}


def add_clothing_colours(mesh_obj, template, name="clothing"):
    dominant = np.argmax(template.weights, axis=1)
    colours = np.array([PART_COLOUR.get(JOINT_NAMES[j], SKIN) + (1.0,) for j in dominant], dtype=np.float32)
    attr = mesh_obj.data.color_attributes.new(name, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", colours.ravel())
    mesh_obj.data.color_attributes.active_color = attr
    return attr


def add_template_body(context, template, name="HybridCap Rig"):
    """The dressed template: armature, skinned mesh and clothing colours; returns (rig, body)."""
    rig = create_armature(context, template, name=name)
    body = create_skinned_mesh(context, template, rig, name=f"{name} Body")
    add_clothing_colours(body, template)
    return rig, body
