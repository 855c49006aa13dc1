"""Operators: the domain errors become Blender reports, never exceptions."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from .errors import EcoatError


def _sync_lights(operator, scene) -> int:
    """Drives the coatings from the scene's lights, reporting what is left out."""
    from . import lights

    count = lights.sync(scene)
    for warning in lights.warnings(scene):
        operator.report({"WARNING"}, f"ecoat: {warning}")
    return count


class ECOAT_OT_assign_coating(bpy.types.Operator):
    """Assign a measured coating to the selected meshes"""

    bl_idname = "ecoat.assign_coating"
    bl_label = "Assign Effect Coating"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="Dataset", description="ecoat dataset (.exr)", subtype="FILE_PATH")
    tiles_per_uv: FloatProperty(
        name="Tiles per UV unit",
        description="How many coating tiles span one unit of the mesh's UV map",
        default=1.0,
        min=1e-4,
    )
    mapping: EnumProperty(
        name="Mapping",
        items=(("UV", "UV", "The mesh's UV map"), ("TRIPLANAR", "Triplanar", "Object space, the tile's size in mm")),
        default="UV",
    )
    page_size: IntProperty(
        name="Texture page size",
        description="Edge of one packed texture page in pixels (lower it for GPUs with small texture limits); "
        "0: the pack's default",
        default=0,
        min=0,
        max=16384,
    )

    _timer = None
    _job = None

    def _targets(self, context):
        targets = [o for o in context.selected_objects if o.type == "MESH"]
        if not targets:
            raise EcoatError("select at least one mesh to assign the coating to")
        return targets

    def _dataset(self) -> Path:
        return Path(bpy.path.abspath(self.filepath))

    def _assign(self, context, targets, pack):
        from . import material

        material.use_cycles_osl(context.scene)
        dataset = self._dataset()
        mat = material.build_material(
            f"ecoat: {dataset.stem}", pack, str(dataset), self.tiles_per_uv, mapping=self.mapping
        )
        material.assign(targets, mat)
        count = _sync_lights(self, context.scene)
        self.report({"INFO"}, f"ecoat: {dataset.name} on {len(targets)} mesh(es), {count} light(s) driven")
        return {"FINISHED"}

    def _guarded(self, step):
        try:
            return step()
        except EcoatError as e:
            self.report({"ERROR"}, str(e))
        except Exception as e:  # never let an exception reach Blender
            self.report({"ERROR"}, f"ecoat: unexpected failure: {e}")
        return {"CANCELLED"}

    def execute(self, context):
        from . import packing

        def step():
            targets = self._targets(context)
            wm = context.window_manager
            wm.progress_begin(0, 1)
            try:
                pack = packing.ensure_pack(self._dataset(), page_size=self.page_size or None)
            finally:
                wm.progress_end()
            return self._assign(context, targets, pack)

        return self._guarded(step)

    def invoke(self, context, event):
        # In the UI a pack that is not cached yet is made in the background:
        # Blender stays responsive, shows progress, and Esc cancels.
        from . import packing

        def step():
            self._targets(context)
            if packing.cached_pack(self._dataset(), page_size=self.page_size or None) is not None:
                return self.execute(context)
            self._job = packing.start_pack(self._dataset(), page_size=self.page_size or None)
            wm = context.window_manager
            wm.progress_begin(0, 1)
            self._timer = wm.event_timer_add(0.1, window=context.window)
            wm.modal_handler_add(self)
            self.report({"INFO"}, "ecoat: packing the coating's textures (Esc cancels)")
            return {"RUNNING_MODAL"}

        return self._guarded(step)

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._job.cancel()
            self._stop(wm)
            self.report({"WARNING"}, "ecoat: packing cancelled; nothing changed")
            return {"CANCELLED"}
        if event.type != "TIMER" or not self._job.done():
            return {"PASS_THROUGH"}
        self._stop(wm)
        return self._guarded(lambda: self._assign(context, self._targets(context), self._job.result()))

    def _stop(self, wm):
        wm.event_timer_remove(self._timer)
        wm.progress_end()


class ECOAT_OT_refresh_lights(bpy.types.Operator):
    """Drive the coating materials from the scene's current lights"""

    bl_idname = "ecoat.refresh_lights"
    bl_label = "Refresh Coating Lights"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            count = _sync_lights(self, context.scene)
        except Exception as e:  # never let an exception reach Blender
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"ecoat: {count} light(s) driven")
        return {"FINISHED"}


classes = (ECOAT_OT_assign_coating, ECOAT_OT_refresh_lights)
