"""Operators: the domain errors become Blender reports, never exceptions."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from . import assignment, lights, material, packing
from .errors import EcoatError, reported
from .modal import ModalJob


def _sync_lights(operator, scene) -> int:
    """Drives the coatings from the scene's lights, reporting what is left out."""
    count = lights.sync(scene)
    for warning in lights.warnings(scene):
        operator.report({"WARNING"}, f"ecoat: {warning}")
    return count


SLOT_CHOICES = (
    ("ACTIVE", "Active Slot", "Coat each mesh's active material slot only"),
    ("ALL", "All Slots", "Coat every material slot of each mesh"),
)


class ECOAT_OT_assign_coating(ModalJob, bpy.types.Operator):
    """Assign a measured coating to the chosen material slots of the selected meshes"""

    bl_idname = "ecoat.assign_coating"
    bl_label = "Assign Effect Coating"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="Dataset", description="ecoat dataset (.exr)", subtype="FILE_PATH")
    tiles_per_uv: FloatProperty(
        name="Tiles per UV Unit",
        description="UV mapping: coating tiles per unit of the mesh's UV map; 0 sets it from the mesh's UV "
        "density and the tile's size in mm, so the flakes have their measured size",
        default=0.0,
        min=0.0,
    )
    mapping: EnumProperty(
        name="Mapping",
        items=(("UV", "UV", "The mesh's UV map"), ("TRIPLANAR", "Triplanar", "Object space, the tile's size in mm")),
        default="UV",
    )
    quality: EnumProperty(
        name="Quality",
        description="How the new coating renders (a shared material keeps its own)",
        items=(
            ("NATIVE", "Native", "Cycles' and EEVEE's own closures: every device and engine"),
            ("MEASURED", "Measured", "The OSL shader where Cycles runs it on the CPU, else Native"),
        ),
        default="MEASURED",
    )
    slots: EnumProperty(name="Slots", description="Which material slots to coat", items=SLOT_CHOICES, default="ACTIVE")
    slot_indices: StringProperty(
        name="Slot Indices",
        description="Comma-separated material slot indices to coat (overrides Slots), e.g. '0,2'",
        default="",
    )
    share: bpy.props.BoolProperty(
        name="Share Material",
        description="Use the material other objects already show this dataset with (one set of settings for all), "
        "instead of a material of their own",
        default=False,
    )
    page_size: IntProperty(
        name="Texture Page Size",
        description="Edge of one packed texture page in pixels (lower it for GPUs with small texture limits); "
        "0: the pack's default",
        default=0,
        min=0,
        max=16384,
        subtype="PIXEL",
    )

    _job = None

    @classmethod
    def poll(cls, context):
        from . import ui

        if ui.native_problem():
            cls.poll_message_set(ui.native_problem())
            return False
        if any(o.type == "MESH" for o in context.selected_objects):
            return True
        cls.poll_message_set("select at least one mesh to assign the coating to")
        return False

    def _targets(self, context):
        targets = [o for o in context.selected_objects if o.type == "MESH"]
        if not targets:
            raise EcoatError("select at least one mesh to assign the coating to")
        return targets

    def _dataset(self) -> Path:
        if not self.filepath.strip():
            raise EcoatError("choose a coating first (the library, Import, or the Dataset field)")
        return Path(bpy.path.abspath(self.filepath))

    def _indices(self) -> list[int] | None:
        if not self.slot_indices.strip():
            return None
        try:
            return [int(part) for part in self.slot_indices.replace(" ", "").split(",") if part]
        except ValueError:
            raise EcoatError(f"slot indices '{self.slot_indices}': expected numbers like '0,2'") from None

    def _assign(self, context, targets, pack):
        scene = context.scene
        dataset = self._dataset()
        done = assignment.assign_coating(
            scene,
            targets,
            dataset,
            pack,
            which=self.slots,
            indices=self._indices(),
            mapping=self.mapping,
            quality=self.quality,
            tiles_per_uv=self.tiles_per_uv,
            share=self.share,
        )
        mat, shared = done.material, done.shared
        for warning in done.warnings:
            self.report({"WARNING"}, f"ecoat: {warning}")
        if material.osl_would_help(scene):
            self.report({"WARNING"}, "ecoat: Effect Coating panel > Use Cycles OSL turns it on (the device stays)")
        if shared:
            scale = "shared settings"
        elif mat.ecoat.mapping == "TRIPLANAR":
            scale = f"triplanar, {mat.ecoat.tile_mm:.4g} mm tiles"
        else:
            scale = f"{mat.ecoat.tiles_per_uv:.4g} tiles per UV unit"
        self.report(
            {"INFO"},
            f"ecoat: {dataset.name} on {len(targets)} mesh(es) as '{mat.name}' ({scale}), "
            f"{len(lights.scene_lights(scene))} light(s) driven",
        )
        return {"FINISHED"}

    @reported
    def execute(self, context):
        targets = self._targets(context)
        dataset = self._dataset()
        wm = context.window_manager
        wm.progress_begin(0, 1)
        try:
            pack = packing.ensure_pack(dataset, page_size=self.page_size or None)
        finally:
            wm.progress_end()
        return self._assign(context, targets, pack)

    @reported
    def invoke(self, context, event):
        # In the UI a pack that is not cached yet is made in the background:
        # Blender stays responsive, shows progress, and Esc cancels.
        self._targets(context)
        if packing.cached_pack(self._dataset(), page_size=self.page_size or None) is not None:
            return self.execute(context)
        self._job = packing.start_pack(self._dataset(), page_size=self.page_size or None)
        self.report({"INFO"}, "ecoat: packing the coating's textures (Esc cancels)")
        return self.start_job(context, 0.1)

    cancel_message = "ecoat: packing cancelled; nothing changed"

    def job_step(self, context):
        return None if self._job.done() else self._job.progress()

    def job_finish(self, context):
        return self._assign(context, self._targets(context), self._job.result())

    def job_cancel(self, context):
        if self._job is not None:
            self._job.cancel()


class ECOAT_OT_use_osl(bpy.types.Operator):
    """Render with Cycles and Open Shading Language, which the coating needs (the render device stays)"""

    bl_idname = "ecoat.use_osl"
    bl_label = "Use Cycles OSL"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        scene = context.scene
        return scene.render.engine != "CYCLES" or not scene.cycles.shading_system

    @reported
    def execute(self, context):
        material.use_cycles_osl(context.scene)
        for problem in material.osl_problems(context.scene):
            self.report({"WARNING"}, f"ecoat: {problem}")
        return {"FINISHED"}


class ECOAT_OT_physical_scale(bpy.types.Operator):
    """Set the coating's tiles per UV unit from the active mesh's UV density and the tile's size in mm"""

    bl_idname = "ecoat.physical_scale"
    bl_label = "Scale from Mesh"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.object
        return obj is not None and obj.type == "MESH" and material.is_coating(obj.active_material)

    @reported
    def execute(self, context):
        mat = context.object.active_material
        mat.ecoat.tiles_per_uv = material.physical_tiles_per_uv([context.object], mat.ecoat.tile_mm)
        self.report({"INFO"}, f"ecoat: {mat.ecoat.tiles_per_uv:.4g} tiles per UV unit")
        return {"FINISHED"}


class ECOAT_OT_refresh_lights(bpy.types.Operator):
    """Drive the coating materials from the scene's current lights"""

    bl_idname = "ecoat.refresh_lights"
    bl_label = "Refresh Coating Lights"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return bool(material.coating_materials())

    @reported
    def execute(self, context):
        count = _sync_lights(self, context.scene)
        self.report({"INFO"}, f"ecoat: {count} light(s) driven")
        return {"FINISHED"}


classes = (ECOAT_OT_assign_coating, ECOAT_OT_use_osl, ECOAT_OT_physical_scale, ECOAT_OT_refresh_lights)
