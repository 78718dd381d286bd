# SPDX-License-Identifier: GPL-3.0-or-later
"""The panel's operators, in the order an artist works. Each is thin: it reads
the panel settings (scene.hybridcap), calls core or a small bpy module, and
reports. Detection and capture run on a worker thread when started from the
interface (invoke: progress in the status bar, Esc cancels) and in place
when called from a script (execute)."""
from pathlib import Path

import bpy
from bpy.props import EnumProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..core.errors import Cancelled, HybridCapError
from . import jobs, template_rig

MOTION_FILE = "hybridcap_motion.npz"      # written into the take folder by Capture


def _settings(context):
    return context.scene.hybridcap


def _load_take(context):
    from ..core.take import load_take
    folder = bpy.path.abspath(_settings(context).take_dir)
    if not folder:
        raise HybridCapError("choose a take folder first")
    return load_take(folder)


def _take_view(take):
    """The take's 2D keypoints and camera intrinsics (keypoints from the cache or file)."""
    from ..core.take_calibration import take_keypoints
    kp, _ = take_keypoints(take)
    return kp, take.intrinsics(kp.width, kp.height)


def _active_rig(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" else None


class _Guarded:
    """Turns HybridCapError into an operator report instead of a traceback."""

    def execute(self, context):
        try:
            return self.run(context)
        except HybridCapError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}


class _BackgroundOperator:
    """Runs self.make_job(context) -> BackgroundJob; self.finish(context, result) on success."""
    _job = None
    _timer = None

    def execute(self, context):                # scripts and batch: in place
        try:
            job = self.make_job(context)
        except HybridCapError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return self._conclude(context, job.start().wait())

    def invoke(self, context, event):          # the interface: on a thread, polled by a timer
        try:
            self._job = self.make_job(context).start()
        except HybridCapError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._job.cancel()
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(int(100 * self._job.fraction))
        context.workspace.status_text_set(
            f"{self.bl_label}: {self._job.done}/{self._job.total} (Esc to cancel)")
        if not self._job.finished:
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        context.workspace.status_text_set(None)
        return self._conclude(context, self._job)

    def _conclude(self, context, job):
        if isinstance(job.error, Cancelled):
            self.report({"WARNING"}, f"{self.bl_label} cancelled")
            return {"CANCELLED"}
        if isinstance(job.error, HybridCapError):
            self.report({"ERROR"}, str(job.error))
            return {"CANCELLED"}
        if job.error is not None:
            raise job.error
        self.finish(context, job.result)
        return {"FINISHED"}


# --- 1. Template -----------------------------------------------------------------------------

class HYBRIDCAP_OT_add_template(bpy.types.Operator):
    """Add the shipped template body: a 24-joint SMPL-style armature with a skinned mesh"""
    bl_idname = "hybridcap.add_template"
    bl_label = "Add Template Body"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        if context.mode != "OBJECT":
            self.report({"ERROR"}, "Switch to Object Mode to add the template")
            return {"CANCELLED"}
        from ..core.template import load_template
        template = load_template()
        rig, _ = template_rig.add_template_body(context, template)
        context.view_layer.objects.active = rig
        self.report({"INFO"}, f"Added {rig.name}: height {template.height:.2f} m")
        return {"FINISHED"}


class HYBRIDCAP_OT_rig_template(_Guarded, bpy.types.Operator):
    """Fit the 24-joint skeleton to the selected scanned body and skin it"""
    bl_idname = "hybridcap.rig_template"
    bl_label = "Rig Template"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT" and context.active_object is not None \
            and context.active_object.type == "MESH"

    def run(self, context):
        from . import rig_scan
        result = rig_scan.rig_mesh(context, context.active_object, _settings(context).weights)
        for line in result.report[1:]:
            self.report({"WARNING"}, line)
        context.view_layer.objects.active = result.rig
        self.report({"INFO"}, f"Rigged {result.mesh.name} as {result.rig.name}; {result.report[0]}")
        return {"FINISHED"}


# --- 2. Take ---------------------------------------------------------------------------------

class HYBRIDCAP_OT_import_take(_Guarded, bpy.types.Operator):
    """Read the take folder: the video as a movie clip behind a camera with its intrinsics"""
    bl_idname = "hybridcap.import_take"
    bl_label = "Import Take"
    bl_options = {"REGISTER", "UNDO"}

    def run(self, context):
        from ..core.camera import level_camera
        from ..core.video import probe
        from . import shot
        take = _load_take(context)
        if take.video is None:
            raise HybridCapError("this take has no video to import")
        info = probe(take.video)
        intr = take.intrinsics(info.width, info.height)
        # Until a capture puts the performer on the floor, the camera stands level at 1 m.
        cam, clip = shot.place_camera(context, intr, level_camera(1.0), info.frame_count, info.fps, take.video)
        s = _settings(context)
        calib = take.calibration
        s.apose_frame = int(calib.get("apose_frame", s.apose_frame))
        s.tpose_frame = int(calib.get("tpose_frame", s.tpose_frame))
        s.offset_auto = take.sync_offset == "auto"
        if take.sync_offset != "auto":
            s.offset_s = float(take.sync_offset)
        self.report({"INFO"}, f"Imported {take.root.name}: {info.frame_count} frames at {info.fps:g} fps, "
                              f"{info.width}x{info.height}")
        return {"FINISHED"}


class HYBRIDCAP_OT_detect_keypoints(_BackgroundOperator, bpy.types.Operator):
    """Detect 2D keypoints in the take's video with MediaPipe (cached next to the video)"""
    bl_idname = "hybridcap.detect_keypoints"
    bl_label = "Detect Keypoints"

    def make_job(self, context):
        from ..core.detector import detect_cached
        take = _load_take(context)
        if take.video is None:
            raise HybridCapError("this take has no video")
        return jobs.BackgroundJob(detect_cached, take.video, take.keypoints)

    def finish(self, context, result):
        kp, cached = result
        self.report({"INFO"}, f"Keypoints: person found in {int(kp.detected.sum())} of {len(kp)} frames"
                              + (" (from the cache)" if cached else ""))


def _take_path(take, path: Path, data: dict) -> str:
    """How take.json names `path`: relative inside the take folder; outside it the absolute
    path, with "external_inputs" switched on (read only: nothing is written there)."""
    path = path.resolve()
    if path.is_relative_to(take.root.resolve()):
        return str(path.relative_to(take.root.resolve()))
    data["external_inputs"] = True
    return str(path)


def _outside(data: dict) -> str:
    return "; inputs outside the take folder are read from where they are (\"external_inputs\": true)" \
        if data.get("external_inputs") else ""


class HYBRIDCAP_OT_import_openpose(_Guarded, bpy.types.Operator):
    """Use a folder of OpenPose JSON files as the take's keypoints (written into take.json)"""
    bl_idname = "hybridcap.import_openpose"
    bl_label = "Import OpenPose"
    bl_options = {"REGISTER"}

    def run(self, context):
        import json

        from ..core.take import TAKE_FILE, write_take_json
        take = _load_take(context)
        folder = Path(bpy.path.abspath(_settings(context).openpose_dir))
        if not folder.is_dir():
            raise HybridCapError(f"no OpenPose folder {folder}")
        path = take.root / TAKE_FILE
        data = json.loads(path.read_text())
        data["keypoints"] = {"openpose": _take_path(take, folder, data)}
        write_take_json(take.root, data)
        kp, intr = _take_view(_load_take(context))
        self.report({"INFO"}, f"{path.name}: keypoints from {folder.name} ({len(kp)} frames, {kp.marker_set})"
                    + _outside(data))
        return {"FINISHED"}


class HYBRIDCAP_OT_import_imu(_Guarded, bpy.types.Operator):
    """Use IMU logs for the take: read them, check the sensor-to-body assignment, offer the sync
    offset, and write the imu section of take.json"""
    bl_idname = "hybridcap.import_imu"
    bl_label = "Import IMU Logs"
    bl_options = {"REGISTER"}

    def run(self, context):
        import dataclasses
        import json

        from ..core.imu_resample import resolve_mapping
        from ..core.take import TAKE_FILE, write_take_json
        s = _settings(context)
        take = _load_take(context)
        src = Path(bpy.path.abspath(s.imu_path))
        from ..core.imu_formats import IMU_FORMATS
        if IMU_FORMATS[s.imu_format].many_files and src.is_dir():
            files = sorted(src.glob("*.csv"))
        else:
            files = [src]
        if not files or not all(f.is_file() for f in files):
            raise HybridCapError(f"no IMU log at {src}")
        sites = ("left_lower_arm", "right_lower_arm", "left_lower_leg", "right_lower_leg")
        chosen = {getattr(s, f"sensor_{site}").strip(): site for site in sites if getattr(s, f"sensor_{site}").strip()}
        trial = dataclasses.replace(take, imu_format=s.imu_format, imu_files=files, imu_options={},
                                    sensor_map=chosen or None)
        rec = trial.load_imu()                       # the core readers: errors name the file and line
        mapping = resolve_mapping(rec, trial.sensor_map, trial.sites)
        s.imu_sensors = ", ".join(rec.sensors)
        path = take.root / TAKE_FILE
        data = json.loads(path.read_text())
        data["imu"] = {"format": s.imu_format, "files": [_take_path(take, f, data) for f in files]}
        if chosen:
            data["imu"]["sensors"] = chosen
        write_take_json(take.root, data)
        note = ""
        if take.video is not None and s.offset_auto:
            from ..core.sync import estimate_offset
            kp, _ = _take_view(take)
            est = estimate_offset(kp, [rec.sensor(n) for n in mapping.values()], rec.up)
            s.offset_s = est.offset_s
            note = f"; sync offset estimated {est.offset_s:+.3f} s (confidence {est.confidence:.2f})"
        self.report({"INFO"}, f"{path.name}: {s.imu_format}, " +
                    ", ".join(f"{site} <- {sensor}" for site, sensor in mapping.items()) + note + _outside(data))
        return {"FINISHED"}


# --- 3. Calibrate ----------------------------------------------------------------------------

class HYBRIDCAP_OT_set_pose_frame(bpy.types.Operator):
    """Use the current frame as the A-pose or T-pose calibration frame"""
    bl_idname = "hybridcap.set_pose_frame"
    bl_label = "Set Pose Frame"
    bl_options = {"REGISTER", "UNDO"}
    pose: EnumProperty(items=(("A", "A-pose", ""), ("T", "T-pose", "")))

    def execute(self, context):
        s, scene = _settings(context), context.scene
        frame = max(0, scene.frame_current - scene.frame_start)      # video frames count from 0
        if self.pose == "A":
            s.apose_frame = frame
        else:
            s.tpose_frame = frame
        return {"FINISHED"}


class HYBRIDCAP_OT_calibrate(_Guarded, bpy.types.Operator):
    """Solve R_I2C and each sensor's R_S2B from the A-pose and T-pose frames (writes calibration.json)"""
    bl_idname = "hybridcap.calibrate"
    bl_label = "Calibrate"
    bl_options = {"REGISTER"}

    def run(self, context):
        from ..core.take_calibration import calibrate_take
        s = _settings(context)
        take = _load_take(context)
        result = calibrate_take(take, s.apose_frame, s.tpose_frame, offset="auto" if s.offset_auto else s.offset_s)
        c = result.calibration
        s.offset_s = result.offset_s
        s.residuals = "; ".join(f"{site}: {a:.1f}/{t:.1f} deg" for site, (a, t) in c.residual_deg.items())
        for w in c.warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, f"Calibrated: IMU offset {result.offset_s:+.3f} s; residuals (A/T) {s.residuals}")
        return {"FINISHED"}


# --- 4. Capture ------------------------------------------------------------------------------

class HYBRIDCAP_OT_capture(_BackgroundOperator, bpy.types.Operator):
    """Run the network and the refiner on the take (the active HybridCap rig's proportions, if any)"""
    bl_idname = "hybridcap.capture"
    bl_label = "Capture"

    def make_job(self, context):
        from ..core.capture import capture
        from .rig_scan import body_from_rig
        take = _load_take(context)
        rig = _active_rig(context)
        body = body_from_rig(rig) if rig is not None and rig.get(template_rig.RIG_TAG) else None
        self._take = take
        settings = _settings(context)
        return jobs.BackgroundJob(capture, take, settings.mode, body=body, smooth_s=settings.smooth_s)

    def finish(self, context, result):
        path = self._take.root / MOTION_FILE
        result.motion.save(path)
        _settings(context).motion_path = str(path)
        for note in result.notes:
            print(f"HybridCap: {note}")
        self.report({"INFO"}, f"Captured {result.frames} frames at {result.fps_achieved:.0f} frames/s; "
                              f"no person in {len(result.no_person)} frames; wrote {path.name}")


# --- 5. Bake ---------------------------------------------------------------------------------

def _motion(context):
    from ..core.motion import load_motion
    path = bpy.path.abspath(_settings(context).motion_path)
    if not path or not Path(path).exists():
        raise HybridCapError("no captured motion yet: run Capture (or choose a motion file)")
    return load_motion(path)


def _placed_take(context):
    """The take, its keypoints and intrinsics, and the captured motion on the floor, with the
    take's camera moved to see it: (take, kp, intr, ext, world Motion, camera)."""
    from . import shot
    take = _load_take(context)
    kp, intr = _take_view(take)
    ext, world = shot.world_view(_motion(context), _settings(context).bake_frame)
    cam, _ = shot.place_camera(context, intr, ext, len(world), world.fps, take.video,
                               _settings(context).frame_start)
    return take, kp, intr, ext, world, cam


class HYBRIDCAP_OT_bake(_Guarded, bpy.types.Operator):
    """Bake the captured motion onto the active armature as a new action that becomes the active one"""
    bl_idname = "hybridcap.bake"
    bl_label = "Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _active_rig(context) is not None

    def run(self, context):
        from . import bake
        s = _settings(context)
        rig = _active_rig(context)
        bone_map = bake.settings_bone_map(s)
        bake.check_rig(rig, bone_map)                    # an unsupported rig is refused before the capture is read
        take, _, _, _, world, _ = _placed_take(context)
        wanted = s.action_name or take.root.name
        res = bake.bake_motion(rig, world, wanted, s.frame_start,
                               context.scene.render.fps / context.scene.render.fps_base, bone_map,
                               keep_active=s.keep_active_action)
        if res.action.name != wanted:
            self.report({"WARNING"}, f"an action {wanted!r} exists already: baked into {res.action.name!r}")
        for line in res.messages():
            self.report({"WARNING" if "active action" in line else "INFO"}, line)
        self.report({"INFO"}, f"Baked {res.action.name!r}: {len(res.bones)} bones, frames "
                              f"{res.frame_start:g}-{res.frame_end:g}")
        return {"FINISHED"}


class HYBRIDCAP_OT_save_bone_map(_Guarded, bpy.types.Operator, ExportHelper):
    """Save the bone map the active armature gets (preset or detected) as JSON, to edit or reuse"""
    bl_idname = "hybridcap.save_bone_map"
    bl_label = "Save Bone Map"
    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return _active_rig(context) is not None

    def run(self, context):
        from ..core.bone_maps import save_bone_map
        from . import bake
        s = _settings(context)
        resolved = bake.check_rig(_active_rig(context), bake.settings_bone_map(s))
        save_bone_map(resolved, self.filepath)
        s.bone_map, s.bone_map_file = "CUSTOM", self.filepath
        self.report({"INFO"}, f"Saved the bone map ({resolved.describe()}) to {self.filepath}")
        return {"FINISHED"}


class HYBRIDCAP_OT_load_bone_map(_Guarded, bpy.types.Operator, ImportHelper):
    """Use a saved bone map (.json) for the bake"""
    bl_idname = "hybridcap.load_bone_map"
    bl_label = "Load Bone Map"
    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={"HIDDEN"})

    def run(self, context):
        from ..core.bone_maps import load_bone_map, resolve_bone_map
        data = load_bone_map(self.filepath)             # a bad file is refused here, the setting kept
        s = _settings(context)
        s.bone_map, s.bone_map_file = "CUSTOM", self.filepath
        rig = _active_rig(context)
        try:
            text = resolve_bone_map(data, [b.name for b in rig.data.bones]).describe() if rig else "loaded"
        except HybridCapError as exc:                   # a valid map for another rig: kept, and said
            self.report({"WARNING"}, f"Bone map {self.filepath} does not fit {rig.name!r}: {exc}")
            return {"FINISHED"}
        self.report({"INFO"}, f"Bone map {self.filepath}: {text}")
        return {"FINISHED"}


# --- 6. Preview ------------------------------------------------------------------------------

class HYBRIDCAP_OT_preview(_Guarded, bpy.types.Operator):
    """Grease Pencil preview in camera view: detected keypoints (green), solved skeleton (red)"""
    bl_idname = "hybridcap.preview"
    bl_label = "Add Preview"
    bl_options = {"REGISTER", "UNDO"}

    def run(self, context):
        from . import shot
        take, kp, intr, ext, world, cam = _placed_take(context)
        context.scene.camera = cam
        ov = shot.add_preview(context, kp, intr, ext, world, _settings(context).frame_start,
                              name=f"{take.root.name} Preview")
        self.report({"INFO"}, f"Added {ov.name}")
        return {"FINISHED"}


class HYBRIDCAP_OT_render_overlay(_Guarded, bpy.types.Operator):
    """Render the overlay (video behind the render and the preview) to a video or PNG frames"""
    bl_idname = "hybridcap.render_overlay"
    bl_label = "Render Overlay"

    def run(self, context):
        from . import overlay_render, shot
        cam = shot.take_camera(context.scene)
        bg = next(iter(cam.data.background_images), None) if cam is not None else None
        if bg is None or bg.clip is None:
            raise HybridCapError("import the take first (the overlay needs its video)")
        context.scene.camera = cam
        out = bpy.path.abspath(_settings(context).overlay_path)
        overlay_render.render_overlay(context.scene, bg.clip, out)
        self.report({"INFO"}, f"Wrote the overlay to {out}")
        return {"FINISHED"}


CLASSES = (HYBRIDCAP_OT_add_template, HYBRIDCAP_OT_rig_template, HYBRIDCAP_OT_import_take,
           HYBRIDCAP_OT_detect_keypoints, HYBRIDCAP_OT_import_openpose, HYBRIDCAP_OT_import_imu,
           HYBRIDCAP_OT_set_pose_frame,
           HYBRIDCAP_OT_calibrate, HYBRIDCAP_OT_capture, HYBRIDCAP_OT_bake, HYBRIDCAP_OT_save_bone_map,
           HYBRIDCAP_OT_load_bone_map, HYBRIDCAP_OT_preview,
           HYBRIDCAP_OT_render_overlay)
