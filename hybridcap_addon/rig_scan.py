# SPDX-License-Identifier: GPL-3.0-or-later
"""Rig a scanned body mesh: core.rig_fit places the 24 joints and transfers the
template's weights; this module reads the mesh and writes the armature, the
vertex groups and the Armature modifier.

The scan should stand upright on Blender's Z-up axes, face -Y (Blender's front
view) and hold a T- or A-pose, in metres. The rig keeps the body's surface
landmarks and IMU sites as custom properties, so capture uses this
performer's proportions (body_from_rig).
"""
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ..core.errors import InputError
from ..core.frames import points_zup_to_yup
from ..core.rig_fit import fit_template
from ..core.skeleton import JOINT_NAMES
from ..core.template import Template, load_template
from . import template_rig

LANDMARKS_PROP, SITES_PROP = "hybridcap_landmarks", "hybridcap_sites"
IMPORTERS = {".obj": ("wm", "obj_import"), ".ply": ("wm", "ply_import"), ".stl": ("wm", "stl_import"),
             ".glb": ("import_scene", "gltf"), ".gltf": ("import_scene", "gltf"), ".fbx": ("import_scene", "fbx")}


@dataclass
class RigScanResult:
    rig: object
    mesh: object
    body: Template
    report: list


def _mesh_arrays(obj):
    mesh = obj.data
    n = len(mesh.vertices)
    co = np.empty(n * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    M = np.array(obj.matrix_world)
    world = co.reshape(n, 3) @ M[:3, :3].T + M[:3, 3]
    mesh.calc_loop_triangles()
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return world, tris.reshape(-1, 3)


def store_body(rig, body: Template):
    rig[LANDMARKS_PROP] = {k: [float(x) for x in v] for k, v in body.landmarks.items()}
    rig[SITES_PROP] = {k: [float(x) for x in v] for k, v in body.sites.items()}


def body_from_rig(rig) -> Template:
    """The performer's body for capture: joints from the rig's bones (Z-up -> Y-up),
    landmarks and IMU sites from its custom properties (the template's if absent)."""
    template = load_template()
    heads = np.array([rig.data.bones[n].head_local for n in JOINT_NAMES])
    M = np.array(rig.matrix_world)
    joints = points_zup_to_yup(heads @ M[:3, :3].T + M[:3, 3])
    if LANDMARKS_PROP not in rig:
        return template if np.allclose(joints, template.rest_joints, atol=1e-5) else \
            Template(joints, template.vertices, template.faces, template.weights, template.landmarks,
                     template.sites, "rig joints with the template's surface")
    landmarks = {k: np.array(v) for k, v in rig[LANDMARKS_PROP].items()}
    sites = {k: np.array(v) for k, v in rig[SITES_PROP].items()}
    return Template(joints, template.vertices, template.faces, template.weights, landmarks, sites,
                    f"rig {rig.name}")


def rig_mesh(context, mesh_obj, weights="TRANSFER", name=None) -> RigScanResult:
    """Fit and skin `mesh_obj`; returns the new armature and what was found."""
    if mesh_obj is None or mesh_obj.type != "MESH":
        raise InputError("select the scanned body mesh")
    V_zup, faces = _mesh_arrays(mesh_obj)
    fit = fit_template(load_template(), points_zup_to_yup(V_zup), faces)
    body = fit.body
    rig = template_rig.create_armature(context, body, name=name or f"{mesh_obj.name} Rig")
    store_body(rig, body)
    report = [f"fitted: height scale {fit.scale:.3f}, mean surface distance {1000 * fit.residual_m:.1f} mm"]
    if len(fit.islands) > 1:
        sizes = ", ".join(str(len(i)) for i in fit.islands[1:6])
        report.append(f"{len(fit.islands) - 1} loose island(s) besides the body ({sizes} vertices): "
                      "weighted from the nearest body surface")
    for g in list(mesh_obj.vertex_groups):
        if g.name in JOINT_NAMES:
            mesh_obj.vertex_groups.remove(g)
    world = mesh_obj.matrix_world.copy()
    if weights == "AUTOMATIC":
        for o in context.selected_objects:
            o.select_set(False)
        mesh_obj.select_set(True)
        rig.select_set(True)
        context.view_layer.objects.active = rig
        bpy.ops.object.parent_set(type="ARMATURE_AUTO")
        unweighted = _unweighted(mesh_obj)
        if len(unweighted):
            template_rig.write_vertex_groups(mesh_obj, body.weights, unweighted, 1e-4, 4)
            report.append(f"automatic weights left {len(unweighted)} vertices unweighted (loose islands): "
                          "gave them the transferred weights")
    else:
        template_rig.write_vertex_groups(mesh_obj, body.weights, None, 1e-4, 4)
        mesh_obj.parent = rig
        mesh_obj.matrix_world = world
        if not any(m.type == "ARMATURE" and m.object == rig for m in mesh_obj.modifiers):
            mesh_obj.modifiers.new("Armature", "ARMATURE").object = rig
    left = _unweighted(mesh_obj)
    if len(left):
        report.append(f"{len(left)} vertices have no weight")
    return RigScanResult(rig, mesh_obj, body, report)


def _unweighted(mesh_obj) -> np.ndarray:
    names = set(JOINT_NAMES)
    index = {g.index for g in mesh_obj.vertex_groups if g.name in names}
    return np.array([v.index for v in mesh_obj.data.vertices
                     if not any(e.group in index and e.weight > 0 for e in v.groups)], dtype=np.int64)


def import_mesh(context, path):
    path = Path(path)
    if not path.exists():
        raise InputError("no such file", path=str(path))
    kind = IMPORTERS.get(path.suffix.lower())
    if kind is None:
        raise InputError(f"cannot import {path.suffix!r} meshes; use one of {', '.join(IMPORTERS)}", path=str(path))
    before = set(bpy.data.objects)
    getattr(getattr(bpy.ops, kind[0]), kind[1])(filepath=str(path))
    meshes = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    if not meshes:
        raise InputError("the file holds no mesh", path=str(path))
    if len(meshes) > 1:
        with context.temp_override(active_object=meshes[0], selected_editable_objects=meshes):
            bpy.ops.object.join()
    return meshes[0]


def rig_scanned_file(context, path, weights="TRANSFER") -> RigScanResult:
    result = rig_mesh(context, import_mesh(context, path), weights)
    for line in result.report:
        print(f"  {line}")
    return result
