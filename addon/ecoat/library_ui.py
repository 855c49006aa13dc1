"""The coating library in Blender: preferences, previews and operators."""

from __future__ import annotations

import os
from pathlib import Path

import bpy
import bpy.utils.previews
from bpy.props import StringProperty
from bpy_extras.io_utils import ImportHelper

from . import library
from .errors import EcoatError

_previews = None
_items: list[tuple] = []  # kept alive: Blender does not copy enum items


class EcoatPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    library_folders: StringProperty(
        name="Library folders",
        description=f"Folders of coating datasets, separated by '{os.pathsep}'",
    )

    def draw(self, context):
        self.layout.prop(self, "library_folders")


def user_folders() -> list[Path]:
    addon = bpy.context.preferences.addons.get(__package__)
    if addon is None or not getattr(addon.preferences, "library_folders", ""):
        return []
    return [Path(bpy.path.abspath(p)) for p in addon.preferences.library_folders.split(os.pathsep) if p]


def library_items(_self=None, _context=None) -> list[tuple]:
    return _items or [("", "(no coatings: refresh the library)", "", 0, 0)]


def load_library(coatings: list[library.Coating]) -> None:
    global _previews
    if _previews is None:
        _previews = bpy.utils.previews.new()
    _items.clear()
    for index, coating in enumerate(coatings):
        key = str(coating.dataset)
        if coating.thumbnail is not None and key not in _previews:
            _previews.load(key, str(coating.thumbnail), "IMAGE")
        icon = _previews[key].icon_id if key in _previews else 0
        _items.append((key, coating.name, key, icon, index))


def on_library_choice(self, context) -> None:
    if self.library_choice:
        self.dataset = self.library_choice


class ECOAT_OT_library_refresh(bpy.types.Operator):
    """Find the coatings in the library folders and make their previews (Esc cancels)"""

    bl_idname = "ecoat.library_refresh"
    bl_label = "Refresh Coating Library"

    _timer = None

    def execute(self, context):
        wm = context.window_manager
        datasets = library.find_datasets([*library.default_folders(), *user_folders()])
        wm.progress_begin(0, max(len(datasets), 1))
        try:
            coatings, problems = library.scan(
                [*library.default_folders(), *user_folders()], progress=lambda done, _total: wm.progress_update(done)
            )
        except EcoatError as e:
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        load_library(coatings)
        for problem in problems:
            self.report({"WARNING"}, f"ecoat: {problem}")
        self.report({"INFO"}, f"ecoat: {len(coatings)} coating(s) in the library")
        return {"FINISHED"}

    def invoke(self, context, event):
        # In the UI: one dataset per timer tick, so Blender stays responsive
        # and Esc cancels.
        self._pending = library.find_datasets([*library.default_folders(), *user_folders()])
        self._done: list[library.Coating] = []
        self._problems: list[str] = []
        wm = context.window_manager
        wm.progress_begin(0, max(len(self._pending), 1))
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            return self._finish(context, cancelled=True)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not self._pending:
            return self._finish(context, cancelled=False)
        dataset = self._pending.pop(0)
        try:
            self._done.append(library.Coating(dataset.stem, dataset, library.make_thumbnail(dataset)))
        except EcoatError as e:
            self._problems.append(str(e))
        wm.progress_update(len(self._done) + len(self._problems))
        return {"RUNNING_MODAL"}

    def _finish(self, context, cancelled: bool):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        load_library(self._done)
        for problem in self._problems:
            self.report({"WARNING"}, f"ecoat: {problem}")
        if cancelled:
            self.report({"WARNING"}, "ecoat: library refresh cancelled")
            return {"CANCELLED"}
        return {"FINISHED"}


class ECOAT_OT_import_dataset(bpy.types.Operator, ImportHelper):
    """Choose a coating dataset from a file browser; it is checked and previewed"""

    bl_idname = "ecoat.import_dataset"
    bl_label = "Import Coating Dataset"
    filename_ext = ".exr"
    filter_glob: StringProperty(default="*.exr", options={"HIDDEN"})

    def execute(self, context):
        path = Path(self.filepath)
        try:
            thumbnail = library.make_thumbnail(path)  # reads and checks the whole dataset
        except EcoatError as e:
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        known = [item[0] for item in _items]
        if str(path) not in known:
            load_library(
                [
                    *(library.Coating(Path(i[0]).stem, Path(i[0]), None) for i in _items),
                    library.Coating(path.stem, path, thumbnail),
                ]
            )
        context.scene.ecoat.dataset = str(path)
        self.report({"INFO"}, f"ecoat: {path.name} imported")
        return {"FINISHED"}


classes = (EcoatPreferences, ECOAT_OT_library_refresh, ECOAT_OT_import_dataset)


def unregister_previews() -> None:
    global _previews
    if _previews is not None:
        bpy.utils.previews.remove(_previews)
        _previews = None
    _items.clear()
