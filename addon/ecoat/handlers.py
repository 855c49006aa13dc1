"""Keeps the coatings' light inputs in step with the scene's lights.

A light added, deleted or retyped changes the scene's light signature; the
next depsgraph update (or render) re-syncs the drivers, so a deleted light
stops lighting the coating and a new one starts. Handlers never raise.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import material

SIGNATURE_KEY = "ecoat_light_signature"


def light_signature(scene: bpy.types.Scene) -> str:
    parts = []
    for obj in material.scene_lights(scene):
        data = obj.data
        parts.append(
            f"{obj.name}:{data.name}:{data.type}:{getattr(data, 'shape', '')}:{getattr(data, 'use_soft_falloff', '')}"
        )
    return "|".join(parts)


def sync_if_changed(scene: bpy.types.Scene) -> bool:
    """Re-syncs when the lights changed since the last sync; True if it did."""
    if not material.coating_materials():
        return False
    signature = light_signature(scene)
    if scene.get(SIGNATURE_KEY) == signature:
        return False
    material.sync_scene(scene)
    scene[SIGNATURE_KEY] = signature
    return True


def revive_drivers() -> int:
    """Drivers that failed while the add-on was not registered (a .blend opened
    before it) are marked invalid and never run again; mark them valid."""
    revived = 0
    for mat in material.coating_materials():
        anim = mat.node_tree.animation_data
        for fcurve in anim.drivers if anim else []:
            if not fcurve.driver.is_valid:
                fcurve.driver.is_valid = True
                revived += 1
    return revived


def relink_packs() -> list[str]:
    """Coatings whose packed textures are missing (a .blend opened on another
    machine, or a cleared cache) are packed again from their dataset.
    Returns what could not be relinked, for the console."""
    from pathlib import Path

    from . import packing
    from .errors import EcoatError

    problems = []
    for mat in material.coating_materials():
        script = mat.node_tree.nodes.get("ecoat_coating")
        if script is None:
            continue
        files = [script.inputs["atlas0"].default_value, script.inputs["cells"].default_value]
        if all(Path(f).is_file() for f in files):
            continue
        dataset = Path(bpy.path.abspath(mat.ecoat.dataset))
        try:
            pack = packing.ensure_pack(dataset)
        except EcoatError as e:
            problems.append(f"{mat.name}: {e}")
            continue
        for key, value in packing.shader_inputs(pack).items():
            script.inputs[key].default_value = value
    return problems


@persistent
def _on_load(*_args) -> None:
    try:
        revive_drivers()
        for problem in relink_packs():
            print(f"ecoat: {problem} (the coating renders magenta)")
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not restore the coatings: {e}")


@persistent
def _on_update(scene, depsgraph=None) -> None:
    try:
        sync_if_changed(scene)
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not sync the coating's lights: {e}")


def register() -> None:
    for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_init):
        if _on_update not in handlers:
            handlers.append(_on_update)
    if _on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_on_load)
    _on_load()  # enabled after a file was opened


def unregister() -> None:
    for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_init):
        while _on_update in handlers:
            handlers.remove(_on_update)
    while _on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_on_load)
