"""Batch renders: frames, turntables and JSON jobs, from the command line.

With the bpy module (from the repository, or with the folder holding an installed `ecoat` on PYTHONPATH):
    PYTHONPATH=addon .venv/bin/python -m ecoat.batch --blend scene.blend --out renders/ --frames 1-24
With a Blender binary (the .blend opened by Blender), the script inside the repository or the installed extension:
    blender -b scene.blend -P addon/ecoat/batch.py -- --out renders/ --turntable 72 --turn object:Car
    blender -b scene.blend -P ~/.config/blender/4.2/extensions/user_default/ecoat/batch.py -- --out renders/
With the extension enabled (its package is bl_ext.<repo>.ecoat):
    blender -b --python-expr "import bl_ext.user_default.ecoat.batch as b; b.cli()" -- --job job.json

Options:
    --blend FILE          the .blend to open (module mode)
    --out DIR             where EXR and PNG files go (required)
    --frames LIST         frames to render: 47, 1-30 or 3,5-10 (default: the scene's frame; with
                          --turntable, which of the turntable's frames)
    --turntable N         add a full turn of --turn in N frames and render them (the dynamics case)
    --turn KIND:NAME      object:NAME turns about its own vertical axis through its origin,
                          light:NAME orbits the world Z axis
    --coating DATASET     assign this coating ...
    --objects A,B         ... to these objects, and/or
    --materials M,N       ... to the objects using these materials (default: the objects already coated)
    --camera NAME         render through this camera
    --resolution WxH, --samples N
    --overwrite           render frames whose outputs exist again (default: skip them)
    --job FILE.json       many renders: {"blend": ..., "out": ..., "coatings": [...], "objects": [...],
                          "cameras": [...], "frames": "1-4", "samples": 16, "resolution": "320x180",
                          "turntable": 72, "turn": "object:Car", "overwrite": false, "chunk": 4};
                          every coating x camera x frame is rendered; paths are relative
                          to the job file
    --job-bundle DIR      with --job: write a farm job bundle (OpenJD template.yaml, Deadline Cloud's
                          parameter_values.yaml and asset_references.yaml) instead of rendering
    --pack-cache DIR      the pack cache to use (default: ECOAT_CACHE_DIR or the user's cache)
    --pack-only           pack the coatings (and the .blend's own) into the cache, render nothing
    --require-packs       never pack: fail when a coating's pack is not in the cache (farm render tasks)
Outputs are named <blend>_<coating>-<digest>_<camera>_<frame>.exr/.png (coating and camera
when given; <digest> is the start of the dataset's SHA-256, so a/paint.exr and b/paint.exr
differ; names keep letters, digits and . _ + - only, so nothing lands outside --out).
A coating override keeps each slot's settings (mapping, scale,
randomize, exposure, tint, flake scale, quality). Frames whose EXR and PNG already exist and
read back complete are skipped, so an interrupted job resumes; a frame is written
under temporary names, checked, then renamed. A frame that fails is reported and the
others still render (exit 1 names every failed frame).
Ctrl-C (SIGINT) stops after the frame being rendered; a second Ctrl-C stops at once (exit 130);
SIGTERM (a farm cancelling a task) stops at once (exit 143); neither leaves a partial output.
At most MAX_FRAMES renders a run.
On a farm: docs/farm.md (OpenJD / Deadline Cloud bundles, and the Flamenco job type in farm/ecoat_batch.js).
Exit codes: 0 done, 1 a render or file failed, 2 bad options, 130 stopped by Ctrl-C, 143 by SIGTERM.
"""

# The command line only: what a job is, its checks and its output names are
# batch_job.py's (no bpy); opening the .blend and rendering are
# batch_render.py's, imported once the options are known to be good.

from __future__ import annotations

import importlib
import sys
from pathlib import Path

if __package__ in (None, ""):
    # Run as a script by Blender (-P). Inside an installed, enabled extension the
    # package is already loaded as bl_ext.<repo>.ecoat: this file's modules are
    # its modules (one copy of the add-on's state). Otherwise the folder above
    # this one makes `ecoat` importable (the repository's addon/).
    _here = Path(__file__).resolve().parent
    __package__ = next(
        (
            name
            for name, module in list(sys.modules.items())
            if name.split(".")[-1] == "ecoat"
            and any(Path(p).resolve() == _here for p in (getattr(module, "__path__", None) or ()))
        ),
        None,
    )
    if __package__ is None:
        sys.path.insert(0, str(_here.parent))
        __package__ = "ecoat"
    importlib.import_module(__package__)

from .batch_job import BatchError, Interrupted, OptionError, job_from_options, parser  # noqa: E402
from .errors import EcoatError  # noqa: E402


def main(argv: list[str]) -> int:
    """The batch's exit code for a command line (the options after '--')."""
    try:
        args = parser(__doc__).parse_args(argv)
    except SystemExit as e:
        return 2 if e.code else 0
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("batch: stopped by Ctrl-C", file=sys.stderr)
        return 130


def cli() -> int:
    """The entry for Blender's --python-expr: the options after '--'; exits."""
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    sys.exit(main(argv))


def _run(args) -> int:
    try:
        # Checked before Blender is involved: a wrong option costs no .blend's load.
        job, job_path = job_from_options(args)
        from . import batch_render  # the Blender side (bpy)

        batch_render.use_pack_cache(args.pack_cache)
        watch = batch_render.watch_signals()
        try:
            if args.job_bundle:
                batch_render.write_bundle(job, job_path, Path(args.job_bundle), args.pack_cache)
                return 0
            return batch_render.run_job(job, job_path, args.pack_only, args.require_packs)
        finally:
            batch_render.unwatch_signals(watch)
    except Interrupted as e:
        print(f"batch: {e}", file=sys.stderr)
        return 130
    except (BatchError, EcoatError) as e:
        print(f"batch: error: {e}", file=sys.stderr)
        return 2 if isinstance(e, OptionError) else 1


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
