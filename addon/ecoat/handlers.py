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


def unregister() -> None:
    for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_init):
        while _on_update in handlers:
            handlers.remove(_on_update)
