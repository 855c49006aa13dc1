"""Tiny test scenes (at most 64 x 64 px, few samples)."""

from __future__ import annotations

import math

import bpy

from ecoat import render

from conftest import select_only

PLANE_SIZE = 2.0  # a plane from -1 to 1 on x and y, UVs [0, 1]^2


def plane(scene) -> bpy.types.Object:
    bpy.ops.mesh.primitive_plane_add(size=PLANE_SIZE)
    obj = bpy.context.active_object
    select_only(obj)
    return obj


def top_down_scene(scene, resolution: int = 64, samples: int = 2) -> bpy.types.Object:
    """A plane filling an orthographic camera that looks straight down on it;
    every pixel is one point sample at its centre."""
    render.configure_cycles(scene, (resolution, resolution), samples, point_samples=True)
    render.black_world(scene)
    obj = plane(scene)
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=PLANE_SIZE)
    return obj


def oblique_scene(scene, resolution: int = 48, samples: int = 4) -> bpy.types.Object:
    """A large plane seen by a perspective camera at 45 degrees."""
    render.configure_cycles(scene, (resolution, resolution), samples, point_samples=True)
    render.black_world(scene)
    bpy.ops.mesh.primitive_plane_add(size=20.0)
    obj = bpy.context.active_object
    select_only(obj)
    render.add_camera(scene, (0.0, -3.0, 3.0), rotation=(math.radians(45), 0.0, 0.0), lens=35)
    return obj


def pixel_centres(resolution: int):
    """World (x, y) of the top-down camera's pixel centres, rows from the bottom."""
    step = PLANE_SIZE / resolution
    coords = [-PLANE_SIZE / 2 + (k + 0.5) * step for k in range(resolution)]
    return [(x, y) for y in coords for x in coords]


def diffuse_white(obj) -> None:
    """Cycles' own Diffuse BSDF, white: the calibration reference."""
    mat = bpy.data.materials.new("diffuse")
    tree = render.node_tree(mat)
    tree.nodes.clear()
    bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.0
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    obj.data.materials.append(mat)


def coated_shot(scene, dataset, resolution: int = 16, samples: int = 1, **assign) -> bpy.types.Object:
    """The batch tests' shot: the oblique plane (named 'Plane') coated with
    DATASET by the Assign operator (its options in ASSIGN), under the point
    light 'key'; 16 px at 1 sample by default, so a frame renders in a
    fraction of a second. Returns the light."""
    oblique_scene(scene, resolution=resolution, samples=samples)
    light = render.add_point_light(scene, "key", (0.8, 0.0, 1.4), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), **assign) == {"FINISHED"}
    return light


def save_blend(path):
    """The open scene saved as PATH; PATH."""
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path
