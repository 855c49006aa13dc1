"""Render helpers shared by the demo, the benchmark and the tests (bpy layer).

Outputs are written under a temporary name in the target folder and renamed
into place (outputs.py), so an interrupted render never leaves a half-written file.
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy

from . import outputs


def node_tree(idblock):
    """The node tree of a material or world, created on Blender versions that
    still need ``use_nodes`` (before 5.0); 5.0 deprecates setting it."""
    if idblock.node_tree is None:
        idblock.use_nodes = True
    return idblock.node_tree


def configure_cycles(
    scene: bpy.types.Scene,
    resolution: tuple[int, int],
    samples: int,
    point_samples: bool = False,
) -> None:
    """Cycles on the CPU with OSL, linear output, no denoiser.

    `point_samples` narrows the pixel filter so that every sample of a pixel
    lands on its centre: renders then compare pixel by pixel with lookups.
    """
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = True
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    if point_samples:
        scene.cycles.filter_width = 0.01


def black_world(scene: bpy.types.Scene) -> None:
    world = bpy.data.worlds.new("ecoat black world")
    node_tree(world).nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world


def add_car_paint(obj, name: str, color, metallic: float, roughness: float, coat_roughness: float = 0.05):
    """A Principled car paint on OBJ: a metal of COLOR under a full clear coat,
    no flakes (what measured coatings are compared with)."""
    mat = bpy.data.materials.new(name)
    bsdf = node_tree(mat).nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Coat Weight"].default_value = 1.0
    bsdf.inputs["Coat Roughness"].default_value = coat_roughness
    obj.data.materials.append(mat)
    return mat


def add_sun(scene, rotation, strength: float, angle: float = 0.0) -> bpy.types.Object:
    """A sun of `strength` W/m² turned by `rotation` (Euler XYZ), `angle` its disc."""
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy, sun.data.angle = strength, angle
    sun.rotation_euler = rotation
    scene.collection.objects.link(sun)
    return sun


def add_point_light(scene, name: str, location, power: float, color=(1.0, 1.0, 1.0)) -> bpy.types.Object:
    data = bpy.data.lights.new(name, "POINT")
    data.energy = power
    data.color = color
    data.shadow_soft_size = 0.0
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    scene.collection.objects.link(obj)
    return obj


def add_camera(scene, location, rotation=(0.0, 0.0, 0.0), ortho_scale: float | None = None, lens: float = 50.0):
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.location = location
    cam.rotation_euler = rotation
    if ortho_scale is not None:
        cam.data.type = "ORTHO"
        cam.data.ortho_scale = ortho_scale
    else:
        cam.data.lens = lens
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def write_still(scene: bpy.types.Scene, exr: Path, png: Path | None = None) -> None:
    """Renders the current frame into exactly these files, with no temporary
    names of its own: a linear OpenEXR (and an 8-bit PNG through the scene's
    view transform, if asked). For a caller that writes its own temporaries
    (the batch checks a frame's pair before renaming it into place)."""
    scene.render.filepath = str(exr)
    scene.render.use_file_extension = False  # the name as given, temporary or not
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    bpy.ops.render.render(write_still=True)
    if png is not None:
        settings.file_format = "PNG"
        settings.color_depth = "8"
        bpy.data.images["Render Result"].save_render(str(png), scene=scene)


def render_still(scene: bpy.types.Scene, exr: Path, png: Path | None = None) -> Path:
    """Renders the current frame to a linear OpenEXR (and an 8-bit PNG through
    the scene's view transform, if asked), each written under its temporary
    name (outputs.partial_path) and renamed into place."""
    targets = [Path(exr), *([Path(png)] if png is not None else [])]
    for target in targets:
        target.parent.mkdir(parents=True, exist_ok=True)
    temporaries = [outputs.partial_path(t) for t in targets]
    try:
        write_still(scene, *temporaries)
        for tmp, target in zip(temporaries, targets, strict=True):
            os.replace(tmp, target)
    finally:
        for tmp in temporaries:
            tmp.unlink(missing_ok=True)
    return targets[0]
