"""The coating library in Blender: preferences, previews and operators."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import bpy
import bpy.utils.previews
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import captures, library
from .errors import EcoatError

_previews = None
_items: list[tuple] = []  # kept alive: Blender does not copy enum items
_coatings: list[library.Coating] = []  # what _items shows


class EcoatPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    library_folders: StringProperty(
        name="Library folders",
        description=f"Folders of coating datasets, separated by '{os.pathsep}'",
    )

    def draw(self, context):
        row = self.layout.row(align=True)
        row.prop(self, "library_folders")
        row.operator("ecoat.library_add_folder", text="", icon="FILE_FOLDER")


def user_folders() -> list[Path]:
    addon = bpy.context.preferences.addons.get(__package__)
    if addon is None or not getattr(addon.preferences, "library_folders", ""):
        return []
    return [Path(bpy.path.abspath(p)) for p in addon.preferences.library_folders.split(os.pathsep) if p]


def library_items(_self=None, _context=None) -> list[tuple]:
    return _items or [("", "(no coatings: refresh the library)", "", 0, 0)]


def load_library(coatings: list[library.Coating], remember: bool = True) -> None:
    """Shows `coatings` in the library; `remember` keeps them for the next session."""
    global _previews
    if _previews is None:
        _previews = bpy.utils.previews.new()
    _items.clear()
    for index, (coating, label) in enumerate(zip(coatings, library.display_names(coatings), strict=True)):
        key = str(coating.dataset)
        if coating.thumbnail is not None and key not in _previews:
            _previews.load(key, str(coating.thumbnail), "IMAGE")
        icon = _previews[key].icon_id if key in _previews else 0
        _items.append((key, label, key, icon, index))
    _coatings[:] = list(coatings)
    if remember:
        remember_library()


def remember_library() -> None:
    """The library as shown, kept for the next session (never raises)."""
    try:
        library.save_index(_coatings)
    except EcoatError as e:
        print(f"ecoat: {e}")


def restore_library() -> None:
    """The last session's library, shown until the next refresh."""
    coatings = library.load_index()
    if coatings:
        load_library(coatings, remember=False)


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
        # In the UI: each dataset's thumbnail made on a worker thread, never on
        # Blender's, so that Blender stays responsive and Esc cancels at once.
        self._pending = library.find_datasets([*library.default_folders(), *user_folders()])
        self._done: list[library.Coating] = []
        self._problems: list[str] = []
        self._cancel = threading.Event()
        self._worker = None
        self._result = None
        wm = context.window_manager
        wm.progress_begin(0, max(len(self._pending), 1))
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _start(self, dataset):
        def work():
            try:
                self._result = library.Coating(
                    dataset.stem, dataset, library.make_thumbnail(dataset, cancel=self._cancel)
                )
            except EcoatError as e:
                self._result = e
            except Exception as e:  # never let a worker's surprise reach Blender unreported
                self._result = EcoatError(f"no thumbnail for '{dataset}': {e}")

        self._result = None
        self._worker = threading.Thread(target=work, daemon=True)
        self._worker.start()

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._cancel.set()
            if self._worker is not None:
                self._worker.join(timeout=5)
            return self._finish(context, cancelled=True)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._worker is not None:
            if self._worker.is_alive():
                return {"RUNNING_MODAL"}
            result, self._worker = self._result, None
            if isinstance(result, EcoatError):
                self._problems.append(str(result))
            elif result is not None:
                self._done.append(result)
            wm.progress_update(len(self._done) + len(self._problems))
        if not self._pending:
            return self._finish(context, cancelled=False)
        self._start(self._pending.pop(0))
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
            add_to_library(context, path)
        except EcoatError as e:
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"ecoat: {path.name} imported")
        return {"FINISHED"}


class ECOAT_OT_library_add_folder(bpy.types.Operator):
    """Add a folder of coating datasets to the library (kept in the add-on's preferences)"""

    bl_idname = "ecoat.library_add_folder"
    bl_label = "Add Library Folder"

    directory: StringProperty(name="Folder", description="A folder of coating datasets (.exr)", subtype="DIR_PATH")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        folder = Path(bpy.path.abspath(self.directory))
        if not folder.is_dir():
            self.report({"ERROR"}, f"ecoat: '{folder}' is not a folder")
            return {"CANCELLED"}
        addon = context.preferences.addons.get(__package__)
        if addon is None:
            self.report({"ERROR"}, "ecoat: the add-on's preferences are not available")
            return {"CANCELLED"}
        prefs = addon.preferences
        folders = [p for p in prefs.library_folders.split(os.pathsep) if p]
        if str(folder) not in folders:
            prefs.library_folders = os.pathsep.join([*folders, str(folder)])
            context.preferences.is_dirty = True  # saved with the preferences (auto-save)
        self.report({"INFO"}, f"ecoat: {folder} is in the library; Refresh makes its previews")
        return {"FINISHED"}


def add_to_library(context, path: Path) -> None:
    """Previews a new dataset, adds it to the library and makes it the scene's coating."""
    thumbnail = library.make_thumbnail(path)  # reads and checks the whole dataset
    if all(c.dataset != path for c in _coatings):
        load_library([*_coatings, library.Coating(path.stem, path, thumbnail)])
    context.scene.ecoat.dataset = str(path)


class ECOAT_OT_import_captures(bpy.types.Operator, ImportHelper):
    """Turn a table of captured photographs (CSV or JSON) into a coating dataset (Esc cancels)"""

    bl_idname = "ecoat.import_captures"
    bl_label = "Import Captures"
    filename_ext = ".csv"
    filter_glob: StringProperty(default="*.csv;*.json", options={"HIDDEN"})
    white_reference: StringProperty(
        name="White reference", description="Table of a white reference at the same geometry", subtype="FILE_PATH"
    )
    markers: BoolProperty(name="Find markers", description="Find the four fiducial markers in each photo", default=True)
    tile_size: IntProperty(name="Tile size", description="Tile edge in pixels", default=64, min=1, max=4096)
    tile_mm: FloatProperty(name="Tile size (mm)", description="Tile edge on the sample", default=5.0, min=0.001)
    output: StringProperty(
        name="Dataset", description="Dataset to write (default: beside the table)", subtype="FILE_PATH"
    )

    _timer = None
    _job = None

    def _start(self):
        options = captures.CaptureOptions(
            white_reference=Path(bpy.path.abspath(self.white_reference)) if self.white_reference else None,
            markers=self.markers,
            tile_size=self.tile_size,
            tile_mm=self.tile_mm,
        )
        out = bpy.path.abspath(self.output) if self.output else None
        return captures.start_import(Path(self.filepath), out, options)

    def _finish_job(self, context, job) -> set[str]:
        try:
            path = job.result()
            add_to_library(context, path)
        except EcoatError as e:
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        for warning in job.warnings():
            self.report({"WARNING"}, f"ecoat: {warning}")
        self.report({"INFO"}, f"ecoat: {path.name} imported from {Path(self.filepath).name}")
        return {"FINISHED"}

    def execute(self, context):
        # Without a window (background mode, scripts): wait for the import.
        try:
            job = self._start()
        except EcoatError as e:
            self.report({"ERROR"}, f"ecoat: {e}")
            return {"CANCELLED"}
        if bpy.app.background or context.window is None:
            return self._finish_job(context, job)
        self._job = job
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._job.cancel()
            self._end(context)
            self.report({"WARNING"}, "ecoat: import of captures cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        wm.progress_update(int(100 * self._job.progress()))
        if not self._job.done():
            return {"RUNNING_MODAL"}
        self._end(context)
        return self._finish_job(context, self._job)

    def _end(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()


classes = (
    EcoatPreferences,
    ECOAT_OT_library_refresh,
    ECOAT_OT_library_add_folder,
    ECOAT_OT_import_dataset,
    ECOAT_OT_import_captures,
)


def unregister_previews() -> None:
    global _previews
    if _previews is not None:
        bpy.utils.previews.remove(_previews)
        _previews = None
    _items.clear()
    _coatings.clear()
