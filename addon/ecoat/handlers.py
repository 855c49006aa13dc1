"""Blender's event hooks for the coatings; the work is done elsewhere.

A light added, deleted or retyped changes the scene's light signature; the
next depsgraph update (or render) re-syncs the drivers (``lights.py``), so a
deleted light stops lighting the coating and a new one starts. A .blend opened
before the add-on gets its drivers revived and its missing packs made again.
Handlers never raise.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import lights, material, world


@persistent
def _on_load(*_args) -> None:
    try:
        material.revive_drivers()
        for problem in material.relink_packs():
            print(f"ecoat: {problem} (the coating renders magenta)")
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not restore the coatings: {e}")


@persistent
def _on_update(scene, depsgraph=None) -> None:
    try:
        if world.baking():  # the world's own bake render: nothing of the scene's
            return
        lights.sync_if_changed(scene)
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
