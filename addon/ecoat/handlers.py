"""Blender's event hooks for the coatings; the work is done elsewhere.

A light added, deleted or retyped changes the scene's light signature; the
next depsgraph update (or render) re-syncs the drivers (``lights.py``), so a
deleted light stops lighting the coating and a new one starts. A .blend opened
before the add-on gets its drivers revived and its missing packs made again,
in the background: a timer applies each pack when it is done and shows the
progress in the status bar, and a render that starts before then waits for it.
Enabling the add-on runs its register() where Blender forbids touching
bpy.data (addon_utils' RestrictBlend), so the restoring waits for the first
moment it can: a timer, the next depsgraph update or the next render.
Handlers never raise.
"""

from __future__ import annotations

import threading
import time

import bpy
from bpy.app.handlers import persistent

from . import lights, material, packing, world

POLL_SECONDS = 0.25  # how often the timer looks at the background packs
_restore_pending = False  # register() ran where bpy.data was out of reach


def _data_reachable() -> bool:
    """False inside Blender's RestrictBlend (bpy.data is a _RestrictData). Both
    bpy.data and bpy.path's are asked: in module mode (bpy from PyPI) they
    are two modules and RestrictBlend restricts the second."""
    try:
        bpy.data.filepath  # noqa: B018 (the attribute a restricted bpy.data lacks)
        bpy.path.abspath("//")
        return True
    except AttributeError:
        return False


def _say(problems) -> None:
    for problem in problems:
        print(f"ecoat: error: {problem} (the coating renders magenta)")


def _restore() -> None:
    """Revives the drivers and relinks the packs; missing packs start in the
    background and the timer finishes them."""
    global _restore_pending
    _restore_pending = False
    material.revive_drivers()
    _say(material.relink_packs(wait=False))
    if material.rebuilding() and not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=POLL_SECONDS)


def _status(text: str | None) -> None:
    """The status bar's text in every window (none in background mode)."""
    wm = getattr(bpy.context, "window_manager", None)
    for window in wm.windows if wm else []:
        try:
            window.workspace.status_text_set(text)
        except (AttributeError, RuntimeError, TypeError):
            pass


def _poll() -> float | None:
    """The timer: applies the background packs that are done, shows the rest's
    progress; stops when none is left."""
    try:
        if _restore_pending and _data_reachable():
            _restore()
        _say(material.finish_rebuilds())
        left = material.rebuilding()
        if left:
            _status(
                "ecoat: packing the coatings again: "
                + ", ".join(f"{dataset.name} {fraction:.0%}" for dataset, fraction in left.items())
            )
            return POLL_SECONDS
        _status(None)
    except Exception as e:  # a timer must never break Blender
        print(f"ecoat: could not restore the coatings: {e}")
    return None


@persistent
def _on_load(*_args) -> None:
    try:
        material.cancel_rebuilds()  # the previous file's
        _restore()
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not restore the coatings: {e}")


def _wait_for_packs() -> None:
    """Before a render: the coatings' packs ready. On the main thread (a
    background or scripted render) the packs are finished here; on a render
    job's thread the main thread's timer finishes them while this waits. A
    pack that fails, or outlasts the pack timeout, is reported."""
    if not (_restore_pending or material.rebuilding()):
        return
    main = threading.current_thread() is threading.main_thread()
    deadline = time.monotonic() + packing.pack_timeout()
    last = 0.0
    while _restore_pending or material.rebuilding():
        if main:
            if _restore_pending:
                _restore()
            _say(material.finish_rebuilds(wait=False))
        if time.monotonic() > deadline:
            print("ecoat: error: the coatings' packs are not ready; this render shows them magenta")
            return
        if time.monotonic() - last > 5.0 and material.rebuilding():
            last = time.monotonic()
            left = ", ".join(f"{d.name} {f:.0%}" for d, f in material.rebuilding().items())
            print(f"ecoat: info: the render waits for the coatings' packs: {left}")
        time.sleep(0.05)


@persistent
def _on_render(*_args) -> None:
    try:
        _wait_for_packs()
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not restore the coatings before the render: {e}")


@persistent
def _on_update(scene, depsgraph=None) -> None:
    try:
        if _restore_pending and _data_reachable():
            _restore()
        if world.baking():  # the world's own bake render: nothing of the scene's
            return
        lights.sync_if_changed(scene)
    except Exception as e:  # a handler must never break Blender
        print(f"ecoat: could not sync the coating's lights: {e}")


def register() -> None:
    global _restore_pending
    for handlers in (bpy.app.handlers.render_init, bpy.app.handlers.render_pre):
        if _on_render not in handlers:
            handlers.insert(0, _on_render)  # before the lights' sync
    for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_init):
        if _on_update not in handlers:
            handlers.append(_on_update)
    if _on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_on_load)
    # Enabled after a file was opened: restore it now where bpy.data can be
    # touched, else as soon as it can.
    if _data_reachable():
        _on_load()
    else:
        _restore_pending = True
        if not bpy.app.timers.is_registered(_poll):
            bpy.app.timers.register(_poll, first_interval=0.0)


def unregister() -> None:
    global _restore_pending
    _restore_pending = False
    if bpy.app.timers.is_registered(_poll):
        bpy.app.timers.unregister(_poll)
    material.cancel_rebuilds()
    for handlers in (bpy.app.handlers.render_init, bpy.app.handlers.render_pre):
        while _on_render in handlers:
            handlers.remove(_on_render)
    for handlers in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_init):
        while _on_update in handlers:
            handlers.remove(_on_update)
    while _on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_on_load)
