"""The coating library in Blender: preferences, previews and operators."""

from __future__ import annotations

import os
from pathlib import Path

import bpy
import bpy.utils.previews
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import captures, library, outputs
from .errors import EcoatError, reported
from .modal import ModalJob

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
            _previews.load(key, str(exposed_thumbnail(coating.thumbnail)), "IMAGE")
        icon = _previews[key].icon_id if key in _previews else 0
        _items.append((key, label, key, icon, index))
    _coatings[:] = list(coatings)
    if remember:
        remember_library()


# The library's previews exposed as a product shot is: the coated sphere's
# mean at this display value (sRGB, 0 to 1), about a mid-grey, before a dark
# studio grey (the pixels off the sphere).
PREVIEW_MEAN, PREVIEW_BACKDROP = 0.5, 0.25


def _srgb_to_linear(v):
    import numpy as np

    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(v):
    import numpy as np

    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * v ** (1 / 2.4) - 0.055)


def exposed_thumbnail(thumbnail: Path) -> Path:
    """The preview of `ecoat thumbnail`'s PNG as the library shows it: the
    PNG puts the data's 99th percentile at white, so a coating's glints leave
    its sphere nearly black; here the sphere (the pixels off it are black)
    is scaled, in linear light and alike in the three channels, so that its
    mean display value is PREVIEW_MEAN, and a pixel brighter than white is
    scaled down whole (its hue kept) rather than clipped channel by channel;
    the pixels off it show PREVIEW_BACKDROP.
    Made once beside the thumbnail in the cache (written under a temporary
    name, then renamed); the thumbnail itself where it cannot be made."""
    import numpy as np

    target = thumbnail.with_name(f"{thumbnail.stem}-exposed.png")
    try:
        if target.is_file() and target.stat().st_mtime_ns >= thumbnail.stat().st_mtime_ns:
            return target
        # Where bpy.data is out of reach (register() inside Blender's
        # RestrictBlend, the remembered library) the preview waits for the
        # next refresh: an AttributeError here.
        image = bpy.data.images.load(str(thumbnail), check_existing=False)
    except (OSError, RuntimeError, AttributeError) as e:
        print(f"ecoat: info: preview '{thumbnail}' shown as it is for now: {e}")
        return thumbnail
    try:
        width, height = image.size
        rgba = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(rgba)  # an 8-bit PNG's values as stored: sRGB-encoded
        rgba = rgba.reshape(-1, 4)
        linear = _srgb_to_linear(rgba[:, :3].astype(np.float64))
        sphere = linear.max(axis=1) > 0.0
        if not sphere.any():
            return thumbnail

        def shown(scale):
            v = linear[sphere] * scale
            v /= np.maximum(v.max(axis=1, keepdims=True), 1.0)
            return v

        low, high = 1e-3, 1e4  # the scale, by bisection in log: the mean display value rises with it
        for _ in range(60):
            middle = (low * high) ** 0.5
            if _linear_to_srgb(shown(middle)).mean() < PREVIEW_MEAN:
                low = middle
            else:
                high = middle
        out = rgba.copy()
        out[sphere, :3] = _linear_to_srgb(shown(low))
        out[~sphere, :3] = PREVIEW_BACKDROP
        preview = bpy.data.images.new(f"ecoat preview {thumbnail.stem}", width, height, alpha=True)
        try:
            preview.pixels.foreach_set(out.ravel())
            partial = outputs.partial_path(target)
            preview.filepath_raw = str(partial)
            preview.file_format = "PNG"
            preview.save()
            os.replace(partial, target)
        finally:
            bpy.data.images.remove(preview)
    except (OSError, RuntimeError) as e:  # a preview never stops the library
        print(f"ecoat: warning: preview '{thumbnail}': {e}")
        return thumbnail
    finally:
        bpy.data.images.remove(image)
    return target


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


class ECOAT_OT_library_refresh(ModalJob, bpy.types.Operator):
    """Find the coatings in the library folders and make their previews (Esc cancels)"""

    bl_idname = "ecoat.library_refresh"
    bl_label = "Refresh Coating Library"

    @reported
    def execute(self, context):
        # Scripted: the same job, waited for (Blender's thread does no scan work).
        job = library.ScanJob([*library.default_folders(), *user_folders()])
        job.wait()
        self._job = job
        self._load()
        self.report({"INFO"}, f"ecoat: {len(job.coatings)} coating(s) in the library")
        return {"FINISHED"}

    @reported
    def invoke(self, context, event):
        # The scan (listing, checks, hashes, thumbnails) runs on the job's
        # worker thread, never on Blender's, so Blender stays responsive, a
        # FIFO or a device in a library folder never blocks it, and Esc
        # cancels at once (the thumbnail being made included).
        self._job = library.ScanJob([*library.default_folders(), *user_folders()])
        return self.start_job(context, 0.05)

    cancel_message = "ecoat: library refresh cancelled"

    def job_step(self, context):
        return self._job.fraction() if self._job.running() else None

    def job_finish(self, context):
        self._load()
        return {"FINISHED"}

    def job_cancel(self, context):
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel()
        self._load()  # what was previewed before Esc stays

    def _load(self) -> None:
        job = getattr(self, "_job", None)
        if job is None:
            return
        load_library(job.coatings)
        for problem in job.problems:
            if problem != "cancelled":
                self.report({"WARNING"}, f"ecoat: {problem}")


class ECOAT_OT_import_dataset(bpy.types.Operator, ImportHelper):
    """Choose a coating dataset from a file browser; it is checked and previewed"""

    bl_idname = "ecoat.import_dataset"
    bl_label = "Import Coating Dataset"
    filename_ext = ".exr"
    filter_glob: StringProperty(default="*.exr", options={"HIDDEN"})

    @reported
    def execute(self, context):
        if not self.filepath.strip():
            raise EcoatError("choose a coating dataset (.exr) to import")
        path = Path(bpy.path.abspath(self.filepath))
        add_to_library(context, path)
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

    @reported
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


class ECOAT_OT_import_captures(ModalJob, bpy.types.Operator, ImportHelper):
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
        path = job.result()
        add_to_library(context, path)
        for warning in job.warnings():
            self.report({"WARNING"}, f"ecoat: {warning}")
        self.report({"INFO"}, f"ecoat: {path.name} imported from {Path(self.filepath).name}")
        return {"FINISHED"}

    @reported
    def execute(self, context):
        # Without a window (background mode, scripts): wait for the import.
        job = self._start()
        if bpy.app.background or context.window is None:
            return self._finish_job(context, job)
        self._job = job
        return self.start_job(context, 0.1)

    cancel_message = "ecoat: import of captures cancelled"

    def job_step(self, context):
        return None if self._job.done() else self._job.progress()

    def job_finish(self, context):
        return self._finish_job(context, self._job)

    def job_cancel(self, context):
        if self._job is not None:
            self._job.cancel()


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
