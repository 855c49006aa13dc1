"""Settings that live in the .blend: per coating material and per scene.

The artistic controls are driven into the shader's inputs by drivers that read
these properties, so they can be keyframed and render frame by frame.
"""

from __future__ import annotations

import bpy
from bpy.props import FloatProperty, FloatVectorProperty, IntProperty, StringProperty

MAPPINGS = (
    ("UV", "UV", "Tiles follow the mesh's UV map (tiles per UV unit)"),
    ("TRIPLANAR", "Triplanar", "Object-space projection with the tile's physical size, for meshes without good UVs"),
)


def _on_mapping(self, context):
    from . import material

    material.apply_mapping(self.id_data)


class EcoatMaterialSettings(bpy.types.PropertyGroup):
    dataset: StringProperty(name="Dataset", description="The measured coating this material shows", subtype="FILE_PATH")
    representation: StringProperty(name="Representation", description="How the dataset was captured")
    images: IntProperty(name="Images", description="Images (light/camera pairs) in the dataset")
    exposure: FloatProperty(
        name="Exposure",
        description="Brightness in stops; 0 shows the data as measured",
        default=0.0,
        soft_min=-4,
        soft_max=4,
    )
    tint: FloatVectorProperty(
        name="Tint",
        description="Multiplies the coating's colour; white leaves the data as it is",
        subtype="COLOR",
        size=3,
        default=(1.0, 1.0, 1.0),
        min=0.0,
        soft_max=1.0,
    )
    flake_scale: FloatProperty(
        name="Flake Scale",
        description="Scales the flakes on the surface; 1 keeps the measured size",
        default=1.0,
        min=0.01,
        soft_max=10.0,
    )
    mapping: bpy.props.EnumProperty(name="Mapping", items=MAPPINGS, default="UV", update=_on_mapping)
    tile_mm: FloatProperty(
        name="Tile Size (mm)",
        description="Triplanar: the physical size of one tile (from the dataset)",
        default=5.0,
        min=0.001,
        update=_on_mapping,
    )
    randomize: bpy.props.BoolProperty(
        name="Randomize Tiles",
        description="Turn and shift each tile cell at random, blended at the borders, to hide repetition",
        default=False,
        update=_on_mapping,
    )
    blend_width: FloatProperty(
        name="Blend Width",
        description="Band at the cell borders where neighbouring tiles blend, in tiles",
        default=0.1,
        min=0.001,
        max=0.5,
        update=_on_mapping,
    )
    random_seed: IntProperty(
        name="Seed", description="Seed of the tiles' turns and shifts", default=0, update=_on_mapping
    )


def _library_items(self, context):
    from . import library_ui

    return library_ui.library_items(self, context)


def _on_library_choice(self, context):
    from . import library_ui

    library_ui.on_library_choice(self, context)


class EcoatSceneSettings(bpy.types.PropertyGroup):
    dataset: StringProperty(name="Coating", description="Dataset to assign (.exr)", subtype="FILE_PATH")
    library_choice: bpy.props.EnumProperty(
        name="Library",
        description="Coatings of the library, with previews made from their data",
        items=_library_items,
        update=_on_library_choice,
    )
    tiles_per_uv: FloatProperty(
        name="Tiles per UV unit",
        description="How many coating tiles span one unit of the UV map",
        default=1.0,
        min=1e-4,
    )
    light_signature: StringProperty(
        name="Light Signature",
        description="The scene's lights as last synced into the coatings (internal)",
        options={"HIDDEN"},
    )


classes = (EcoatMaterialSettings, EcoatSceneSettings)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Material.ecoat = bpy.props.PointerProperty(type=EcoatMaterialSettings)
    bpy.types.Scene.ecoat = bpy.props.PointerProperty(type=EcoatSceneSettings)


def unregister() -> None:
    del bpy.types.Scene.ecoat
    del bpy.types.Material.ecoat
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
