"""Per-pixel geometry of a render, read back from Cycles itself: each attribute
rendered once as the emission of a plain material (one point sample per pixel
centre), so that lookups can be made for exactly the shaded points."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from ecoat import render

from conftest import read_exr

# Texture Coordinate / Geometry / Tangent node outputs rendered as colours.
ATTRIBUTES = {
    "position": ("ShaderNodeNewGeometry", "Position"),
    "normal": ("ShaderNodeNewGeometry", "Normal"),
    "uv": ("ShaderNodeTexCoord", "UV"),
    "tangent": ("ShaderNodeTangent", "Tangent"),
}


def _emission_material(node_type: str, output: str) -> bpy.types.Material:
    mat = bpy.data.materials.new(f"geometry {output}")
    tree = render.node_tree(mat)
    tree.nodes.clear()
    source = tree.nodes.new(node_type)
    if node_type == "ShaderNodeTangent":
        source.direction_type = "UV_MAP"
    emit = tree.nodes.new("ShaderNodeEmission")
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(source.outputs[output], emit.inputs["Color"])
    tree.links.new(emit.outputs["Emission"], out.inputs["Surface"])
    return mat


def capture(scene, objects, tmp_path: Path) -> dict[str, np.ndarray]:
    """Position, normal, UV and tangent per pixel (rows from the bottom), and a
    mask of the pixels that see one of `objects`."""
    for o in objects:
        if not o.material_slots:
            o.data.materials.append(None)
    saved = {o.name: [s.material for s in o.material_slots] for o in objects}
    samples, transparent = scene.cycles.samples, scene.render.film_transparent
    scene.cycles.samples = 1
    scene.render.film_transparent = True
    data = {}
    try:
        for name, (node_type, output) in ATTRIBUTES.items():
            mat = _emission_material(node_type, output)
            for o in objects:
                for slot in o.material_slots:
                    slot.material = mat
            path = render.render_still(scene, tmp_path / f"geometry-{name}.exr")
            data[name] = read_exr(path)
            if name == "position":
                data["mask"] = read_exr(path, alpha=True)[:, :, 3] > 0.999
    finally:
        for o in objects:
            for slot, m in zip(o.material_slots, saved[o.name], strict=True):
                slot.material = m
        scene.cycles.samples, scene.render.film_transparent = samples, transparent
    return data
