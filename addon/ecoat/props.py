"""Settings that live in the .blend: per coating material and per scene.

Every setting of a material's ``ecoat`` group that the shader reads is driven
into its input by a driver that reads the property, so each can be keyframed
and renders frame by frame (material.DRIVEN_SETTINGS).
"""

from __future__ import annotations

import bpy
from bpy.props import FloatProperty, FloatVectorProperty, IntProperty, StringProperty

MAPPINGS = (
    ("UV", "UV", "Tiles follow the mesh's UV map (tiles per UV unit)"),
    ("TRIPLANAR", "Triplanar", "Object-space projection with the tile's physical size, for meshes without good UVs"),
)
QUALITIES = (
    (
        "NATIVE",
        "Native",
        "The data distilled into Cycles' and EEVEE's own closures with per-texel flake textures: every device "
        "and engine, the denoiser's passes, at a Principled BSDF's speed",
    ),
    (
        "MEASURED",
        "Measured",
        "The measured data through the OSL shader (Cycles on the CPU), the faithful look; where it cannot run "
        "(a GPU device, EEVEE, OSL off) the material renders Native, the device as it is",
    ),
)
MAGNIFICATIONS = (
    ("LINEAR", "Bilinear", "Straight lines between texels: sharp, the data as measured"),
    ("SMOOTH", "Smooth", "Bicubic between texels: no visible texel grid in extreme close-ups"),
)


def _on_quality(self, context) -> None:
    """Cycles' output follows the new Quality at once (the lights' sync does
    the same for every coating when the scene's engine or device changes)."""
    from . import material

    mat = self.id_data
    scene = getattr(context, "scene", None) or bpy.context.scene
    if isinstance(mat, bpy.types.Material) and material.is_coating(mat):
        material.route(mat, scene is not None and material.osl_runs(scene))


class EcoatMaterialSettings(bpy.types.PropertyGroup):
    dataset: StringProperty(
        name="Dataset",
        description="The measured coating this material shows (relative to the .blend when saved)",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )
    representation: StringProperty(name="Representation", description="How the dataset was captured")
    images: IntProperty(name="Images", description="Images (light/camera pairs) in the dataset")
    # Measured by default: the faithful look wherever it can run, and Native
    # (never black) wherever it cannot, so an artist never has to pick to get
    # a picture, and the final CPU render shows the data as measured.
    quality: bpy.props.EnumProperty(
        name="Quality",
        description="How the coating renders: Native on every device and engine, Measured where Cycles runs OSL "
        "on the CPU",
        items=QUALITIES,
        default="MEASURED",
        update=_on_quality,
    )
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
    mapping: bpy.props.EnumProperty(
        name="Mapping", description="How the coating's tiles are laid on the surface", items=MAPPINGS, default="UV"
    )
    tiles_per_uv: FloatProperty(
        name="Tiles per UV Unit",
        description="UV mapping: how many coating tiles span one unit of the UV map (set from the mesh's UV "
        "density and the tile's size in mm when the coating is assigned, so flakes have their measured size)",
        default=1.0,
        min=1e-4,
        soft_max=10000.0,
    )
    tile_mm: FloatProperty(
        name="Tile Size (mm)",
        description="Triplanar: the physical size of one tile in millimetres (from the dataset; object scale is "
        "taken into account)",
        default=5.0,
        min=0.001,
    )
    randomize: bpy.props.BoolProperty(
        name="Randomize Tiles",
        description="Turn and shift each tile cell at random, blended at the borders, to hide repetition",
        default=True,
    )
    blend_width: FloatProperty(
        name="Blend Width",
        description="Band at the cell borders where neighbouring tiles blend, in tiles",
        default=0.1,
        min=0.001,
        max=0.5,
    )
    random_seed: IntProperty(name="Seed", description="Seed of the tiles' turns and shifts", default=0)
    filter_lookups: bpy.props.BoolProperty(
        name="Filter Flakes",
        description="Filter the flakes over each pixel (MIP-mapped): a distant tile blends into its mean and "
        "converges in a few samples instead of aliasing; off reads single points",
        default=True,
    )
    stochastic_lookups: bpy.props.BoolProperty(
        name="Stochastic Lookups",
        description="Where a tile is filtered towards its mean (a quarter tile or more per pixel), and for the "
        "world's light everywhere, a lookup reads one of the images it interpolates, picked with the probability "
        "of its weight: a pixel's samples average to the interpolation at a fraction of the texture reads. Close "
        "up, lamps read every image (one picked would be noise); off reads every image always",
        default=True,
    )
    magnification: bpy.props.EnumProperty(
        name="Close-up",
        description="How flakes larger than a pixel are reconstructed between their texels",
        items=MAGNIFICATIONS,
        default="LINEAR",
    )


def _library_items(self, context):
    from . import library_ui

    return library_ui.library_items(self, context)


def _on_library_choice(self, context):
    from . import library_ui

    library_ui.on_library_choice(self, context)


class EcoatSceneSettings(bpy.types.PropertyGroup):
    dataset: StringProperty(
        name="Coating",
        description="Dataset to assign (.exr)",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
    )
    library_choice: bpy.props.EnumProperty(
        name="Library",
        description="Coatings of the library, with previews made from their data",
        items=_library_items,
        update=_on_library_choice,
    )
    tiles_per_uv: FloatProperty(
        name="Tiles per UV Unit",
        description="Scale of the next assignment: tiles per unit of the UV map; 0 sets it from the mesh's UV "
        "density and the tile's size in mm (the flakes' measured size)",
        default=0.0,
        min=0.0,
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
