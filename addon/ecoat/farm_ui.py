"""File > Export > ecoat Farm Job...: the saved .blend and the chosen coatings as
a farm job bundle (jobbundle.py), the same bundle `python -m ecoat.batch --job
JOB --job-bundle DIR` writes."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import IntProperty, StringProperty

from . import batch_job, batch_render, jobbundle
from .errors import EcoatError, reported


def _split(text: str, sep: str) -> list[str]:
    return [part.strip() for part in text.split(sep) if part.strip()]


class ECOAT_OT_export_farm_job(bpy.types.Operator):
    """Write a Deadline Cloud / OpenJD job bundle that renders the saved .blend
    with each chosen coating, camera and frame on a farm"""

    bl_idname = "ecoat.export_farm_job"
    bl_label = "Export Farm Job..."
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Bundle Folder", subtype="DIR_PATH")
    coatings: StringProperty(
        name="Coatings",
        description="Datasets to render, separated by ';' (default: the scene's coatings)",
    )
    cameras: StringProperty(name="Cameras", description="Cameras, separated by ',' (default: the scene's camera)")
    frames: StringProperty(name="Frames", description="47, 1-30 or 3,5-10 (default: the scene's range)")
    out: StringProperty(
        name="Output Folder", subtype="DIR_PATH", default="//renders", description="Where the farm writes the frames"
    )
    chunk: IntProperty(name="Frames per Task", default=jobbundle.DEFAULT_CHUNK, min=1, max=batch_job.MAX_FRAMES)
    samples: IntProperty(name="Samples", default=0, min=0, max=batch_job.MAX_SAMPLES, description="0: the scene's")

    @reported
    def invoke(self, context, event):
        scene = context.scene
        if not self.coatings:
            self.coatings = ";".join(batch_render.scene_datasets(scene))
        if not self.cameras and scene.camera is not None:
            self.cameras = scene.camera.name
        if not self.frames:
            self.frames = f"{scene.frame_start}-{scene.frame_end}"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reported
    def execute(self, context):
        try:
            path = self._export(context.scene)
        except (batch_job.BatchError, jobbundle.BundleError, EcoatError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"ecoat: wrote the farm job '{path}'")
        return {"FINISHED"}

    def _export(self, scene) -> Path:
        if not bpy.data.filepath:
            raise batch_job.BatchError("Export Farm Job: save the .blend first (the farm renders the saved file)")
        if not self.directory:
            raise batch_job.BatchError("Export Farm Job: choose a bundle folder")
        if bpy.data.is_dirty:
            self.report({"WARNING"}, f"'{bpy.data.filepath}' has unsaved changes: the farm renders the saved file")
        job = {
            "blend": bpy.data.filepath,
            "out": bpy.path.abspath(self.out),
            "coatings": [bpy.path.abspath(c) for c in _split(self.coatings, ";")],
            "cameras": _split(self.cameras, ","),
            "chunk": self.chunk,
        }
        if self.samples:
            job["samples"] = self.samples
        folder = Path(bpy.path.abspath(self.directory))
        jobbundle.check_folder(folder)
        batch_render.check_inputs(job)
        frames = batch_job.parse_frames(self.frames or None, scene.frame_current)
        combos = [(c, cam) for c in job["coatings"] or [None] for cam in job["cameras"] or [None]]
        batch_job.check_outputs(
            [(batch_job.output_stem(job["blend"], *combo), f) for combo in combos for f in frames], Path(job["out"])
        )
        return jobbundle.write(folder, job, frames, inputs=batch_render.scene_datasets(scene))


def _menu(self, context):
    self.layout.operator(ECOAT_OT_export_farm_job.bl_idname, text="ecoat Farm Job (OpenJD)...")


def register() -> None:
    bpy.utils.register_class(ECOAT_OT_export_farm_job)
    bpy.types.TOPBAR_MT_file_export.append(_menu)


def unregister() -> None:
    bpy.types.TOPBAR_MT_file_export.remove(_menu)
    bpy.utils.unregister_class(ECOAT_OT_export_farm_job)
