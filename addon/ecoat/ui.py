"""Panels: Material properties ("Effect Coating") and the 3D view's sidebar."""

from __future__ import annotations

import sys

import bpy

from . import material


def native_problem() -> str | None:
    """What the add-on found missing when it was enabled (its native part)."""
    return getattr(sys.modules.get(__package__), "native_problem", None)


def _draw(layout, context) -> None:
    problem = native_problem()
    if problem:
        layout.label(text=problem, icon="ERROR")
    scene = context.scene
    scene_settings = scene.ecoat
    col = layout.column()
    col.template_icon_view(scene_settings, "library_choice", show_labels=True, scale=5.0)
    row = col.row(align=True)
    row.operator("ecoat.library_refresh", icon="FILE_REFRESH", text="Refresh")
    row.operator("ecoat.import_dataset", icon="IMPORT", text="Import")
    row.operator("ecoat.import_captures", icon="IMAGE_DATA", text="Captures")
    col.prop(scene_settings, "dataset")
    col.prop(scene_settings, "tiles_per_uv")
    op = col.operator("ecoat.assign_coating", icon="MATERIAL")
    op.filepath = scene_settings.dataset
    op.tiles_per_uv = scene_settings.tiles_per_uv
    col.operator("ecoat.refresh_lights", icon="LIGHT")
    problems = material.osl_problems(scene)
    if problems:
        box = col.box()
        for problem in problems:
            box.label(text=problem, icon="ERROR")
        if material.osl_would_help(scene):
            box.operator("ecoat.use_osl", icon="CHECKMARK")
    obj = context.object
    mat = obj.active_material if obj else None
    if mat is not None and material.is_coating(mat):
        box = layout.box()
        box.label(text=f"Assigned: {bpy.path.basename(mat.ecoat.dataset)}", icon="SHADING_RENDERED")
        box.label(text=f"{mat.ecoat.representation}, {mat.ecoat.images} images, {mat.ecoat.tile_mm:g} mm tiles")
        if mat.users > 1:
            box.label(text=f"Shared by {mat.users} users", icon="LINKED")
        box.row().prop(mat.ecoat, "quality", expand=True)
        note = material.quality_note(mat, scene)
        if note:
            box.label(text=note, icon="INFO")
        box.prop(mat.ecoat, "mapping")
        if mat.ecoat.mapping == "TRIPLANAR":
            box.prop(mat.ecoat, "tile_mm")
        else:
            row = box.row(align=True)
            row.prop(mat.ecoat, "tiles_per_uv")
            row.operator("ecoat.physical_scale", text="", icon="DRIVER_DISTANCE")
        box.prop(mat.ecoat, "randomize")
        sub = box.column()
        sub.active = mat.ecoat.randomize
        sub.prop(mat.ecoat, "blend_width")
        sub.prop(mat.ecoat, "random_seed")
        box.prop(mat.ecoat, "exposure")
        box.prop(mat.ecoat, "tint")
        box.prop(mat.ecoat, "flake_scale")
        row = box.row()
        row.prop(mat.ecoat, "filter_lookups")
        row.prop(mat.ecoat, "magnification", text="")
        box.prop(mat.ecoat, "stochastic_lookups")


class _CoatingPanel:
    """The Effect Coating panel's contents, wherever it is shown."""

    bl_label = "Effect Coating"

    def draw(self, context):
        _draw(self.layout, context)


class ECOAT_PT_material(_CoatingPanel, bpy.types.Panel):
    bl_idname = "ECOAT_PT_material"
    bl_space_type, bl_region_type, bl_context = "PROPERTIES", "WINDOW", "material"


class ECOAT_PT_sidebar(_CoatingPanel, bpy.types.Panel):
    bl_idname = "ECOAT_PT_sidebar"
    bl_space_type, bl_region_type, bl_category = "VIEW_3D", "UI", "Coating"


classes = (ECOAT_PT_material, ECOAT_PT_sidebar)
