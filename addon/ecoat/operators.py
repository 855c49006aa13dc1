"""Operators: the domain errors become Blender reports, never exceptions."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from .errors import EcoatError


def _sync_lights(operator, scene) -> int:
    """Drives the coatings from the scene's lights, reporting what is left out."""
    from . import material

    count = material.sync_scene(scene)
    for warning in material.light_warnings(scene):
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
        description="Edge of one packed texture page in pixels (lower it for GPUs with small texture limits)",
        default=4096,
        min=64,
        max=16384,
    )

    def execute(self, context):
        from . import material, packing

        try:
            targets = [o for o in context.selected_objects if o.type == "MESH"]
            if not targets:
                raise EcoatError("select at least one mesh to assign the coating to")
            dataset = Path(bpy.path.abspath(self.filepath))
            wm = context.window_manager
            wm.progress_begin(0, 1)
            try:
                pack = packing.ensure_pack(dataset, page_size=self.page_size)
            finally:
                wm.progress_end()
            material.use_cycles_osl(context.scene)
            mat = material.build_material(
                f"ecoat: {dataset.stem}", pack, str(dataset), self.tiles_per_uv, mapping=self.mapping
            )
            material.assign(targets, mat)
            count = _sync_lights(self, context.scene)
        except EcoatError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Exception as e:  # never let an exception reach Blender
            self.report({"ERROR"}, f"ecoat: unexpected failure: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"ecoat: {dataset.name} on {len(targets)} mesh(es), {count} light(s) driven")
        return {"FINISHED"}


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
