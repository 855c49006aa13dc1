"""Farm job bundles: a batch job as an Open Job Description template
(specification 2023-09) with Deadline Cloud's parameter_values.yaml and
asset_references.yaml beside it.

No bpy here, and no dependency: the files are written as JSON, which is YAML.
openjd-model validates the template when it is installed.

The job has two steps. **Pack** packs each coating (one task a coating, and
the .blend's own coatings) into the pack cache the job parameter PackCache
names. **Render** depends on it; its tasks run over coatings x cameras x
chunks of frames, each running the batch for its chunk with --require-packs,
so a render task never packs. Outputs are named as the batch names them, and
a task whose outputs exist and read back whole skips them (re-queue safe).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from . import outputs

SPECIFICATION = "jobtemplate-2023-09"
# Written into every bundle folder ecoat writes: a folder without it that is
# not empty is someone else's and is never written into.
MARKER = ".ecoat-job-bundle"
FILES = ("template.yaml", "parameter_values.yaml", "asset_references.yaml")
DEFAULT_CHUNK = 4


class BundleError(Exception):
    """A bundle that cannot be written: the message names the folder and why."""


def chunks(frames: list[int], size: int) -> list[str]:
    """Frames in groups of `size`, in order, each as the batch's --frames reads
    it: '1-4', or '1-3,7' where a group has gaps."""
    out = []
    for start in range(0, len(frames), size):
        group, parts, run = frames[start : start + size], [], []
        for f in group:
            if run and f != run[-1] + 1:
                parts.append(run)
                run = []
            run.append(f)
        parts.append(run)
        out.append(",".join(str(r[0]) if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in parts))
    return out


def _runner(runner: str) -> tuple[str, list[str]]:
    """The command and its first arguments for each kind of worker program:
    'python' is a Python with the bpy module, 'blender' a Blender binary."""
    if runner == "python":
        return "{{Param.Python}}", ["-m", "ecoat.batch"]
    return "{{Param.Blender}}", ["-b", "--python", "{{Param.EcoatAddon}}/ecoat/batch.py", "--"]


def _settings_args(job: dict) -> list[str]:
    """The job's render settings as batch options (the same in every task)."""
    args = []
    if "samples" in job:
        args += ["--samples", str(job["samples"])]
    if "resolution" in job:
        args += ["--resolution", job["resolution"]]
    if job.get("objects"):
        args += ["--objects", ",".join(job["objects"])]
    if job.get("materials"):
        args += ["--materials", ",".join(job["materials"])]
    if "turntable" in job:
        args += ["--turntable", str(job["turntable"]), "--turn", job["turn"]]
    if job.get("overwrite"):
        args += ["--overwrite"]
    for value in args:
        if "{{" in value:  # OpenJD would read it as a format string
            raise BundleError(f"'{value}': a name with '{{{{' cannot go into a job template")
    return args


def template(job: dict, frames: list[int], runner: str = "python") -> dict:
    """The OpenJD job template of a resolved batch job (absolute paths)."""
    coatings = job.get("coatings") or []
    cameras = job.get("cameras") or []
    size = job.get("chunk", DEFAULT_CHUNK)
    command, first = _runner(runner)
    common = ["--blend", "{{Param.BlendFile}}", "--pack-cache", "{{Param.PackCache}}"]
    params = [
        {"name": "BlendFile", "type": "PATH", "objectType": "FILE", "dataFlow": "IN", "description": "The .blend"},
        {
            "name": "OutputDir",
            "type": "PATH",
            "objectType": "DIRECTORY",
            "dataFlow": "OUT",
            "description": "Where the EXR and PNG frames go",
        },
        {
            "name": "PackCache",
            "type": "PATH",
            "objectType": "DIRECTORY",
            "dataFlow": "INOUT",
            "description": "The job's pack cache: written by Pack, read by Render",
        },
        {
            "name": "EcoatAddon",
            "type": "PATH",
            "objectType": "DIRECTORY",
            "description": "The folder holding the ecoat package (ecoat/batch.py) on the workers",
        },
    ]
    if runner == "python":
        params.append({"name": "Python", "type": "STRING", "description": "A Python with the bpy module"})
    else:
        params.append({"name": "Blender", "type": "STRING", "description": "The Blender binary", "default": "blender"})

    pack_step: dict = {
        "name": "Pack",
        "script": {
            "actions": {"onRun": {"command": command, "args": [*first, *common, "--pack-only"]}},
        },
    }
    if coatings:
        pack_step["parameterSpace"] = {
            "taskParameterDefinitions": [{"name": "Coating", "type": "PATH", "range": coatings}]
        }
        pack_step["script"]["actions"]["onRun"]["args"] += ["--coating", "{{Task.Param.Coating}}"]

    task_params = [{"name": "Frames", "type": "STRING", "range": chunks(frames, size)}]
    render_args = [*first, *common, "--out", "{{Param.OutputDir}}", "--require-packs"]
    render_args += ["--frames", "{{Task.Param.Frames}}"]
    if coatings:
        task_params.insert(0, {"name": "Coating", "type": "PATH", "range": coatings})
        render_args += ["--coating", "{{Task.Param.Coating}}"]
    if cameras:
        task_params.insert(len(task_params) - 1, {"name": "Camera", "type": "STRING", "range": cameras})
        render_args += ["--camera", "{{Task.Param.Camera}}"]
    render_args += _settings_args(job)
    render_step = {
        "name": "Render",
        "dependencies": [{"dependsOn": "Pack"}],
        "parameterSpace": {"taskParameterDefinitions": task_params},
        "script": {"actions": {"onRun": {"command": command, "args": render_args}}},
    }
    doc = {
        "specificationVersion": SPECIFICATION,
        "name": f"ecoat batch: {Path(job['blend']).name}",
        "description": "Written by ecoat (python -m ecoat.batch --job-bundle, or Export Farm Job...)",
        "parameterDefinitions": params,
        "steps": [pack_step, render_step],
    }
    if runner == "python":
        doc["jobEnvironments"] = [{"name": "ecoat", "variables": {"PYTHONPATH": "{{Param.EcoatAddon}}"}}]
    return doc


def parameter_values(job: dict, pack_cache: Path, addon: Path, runner: str, program: str) -> dict:
    values = {
        "BlendFile": job["blend"],
        "OutputDir": job["out"],
        "PackCache": str(pack_cache),
        "EcoatAddon": str(addon),
        ("Python" if runner == "python" else "Blender"): program,
    }
    return {"parameterValues": [{"name": k, "value": v} for k, v in values.items()]}


def asset_references(job: dict, pack_cache: Path, inputs: list[str] = ()) -> dict:
    """The .blend, the job's datasets and `inputs` (the .blend's own coatings'
    datasets, where they exist) in; the frames and the pack cache out."""
    files = [job["blend"], *(job.get("coatings") or []), *(p for p in inputs if Path(p).is_file())]
    return {
        "assetReferences": {
            "inputs": {"filenames": list(dict.fromkeys(files)), "directories": []},
            "outputs": {"directories": [job["out"], str(pack_cache)]},
            "referencedPaths": [],
        }
    }


def validate(doc: dict) -> str | None:
    """What openjd-model finds wrong with the template, or None (also when
    openjd-model is not installed: the add-on writes bundles without it)."""
    try:
        from openjd.model import DecodeValidationError, decode_job_template
    except ImportError:
        return None
    try:
        decode_job_template(template=doc)
    except DecodeValidationError as e:
        return str(e)
    return None


def check_folder(folder: Path) -> None:
    """A folder ecoat may write a bundle into: new, empty, or one ecoat wrote."""
    if folder.exists() and not folder.is_dir():
        raise BundleError(f"job bundle '{folder}': exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / MARKER).is_file():
        raise BundleError(f"job bundle '{folder}': the folder exists and was not written by ecoat; not overwritten")


def write(
    folder: Path,
    job: dict,
    frames: list[int],
    pack_cache: Path | None = None,
    runner: str | None = None,
    inputs: list[str] = (),
) -> Path:
    """Writes the bundle of a resolved job (absolute paths) into `folder`;
    each file under a temporary name, then renamed. `inputs`: more files the
    job reads (the .blend's own datasets). Returns the template."""
    folder = Path(folder)
    check_folder(folder)
    addon = Path(__file__).resolve().parents[1]
    if runner is None:
        import bpy

        runner = "blender" if bpy.app.binary_path else "python"
    program = sys.executable if runner == "python" else None
    if runner == "blender":
        import bpy

        program = bpy.app.binary_path
    pack_cache = Path(pack_cache).resolve() if pack_cache else folder.resolve() / "packs"
    doc = template(job, frames, runner)
    problem = validate(doc)
    if problem:
        raise BundleError(f"job bundle '{folder}': the template is not valid OpenJD: {problem}")
    contents = {
        "template.yaml": doc,
        "parameter_values.yaml": parameter_values(job, pack_cache, addon, runner, program),
        "asset_references.yaml": asset_references(job, pack_cache, inputs),
    }
    try:
        folder.mkdir(parents=True, exist_ok=True)
        marker = folder / MARKER
        outputs.write_text(marker, json.dumps({"written_by": "ecoat", "files": list(FILES)}) + "\n")
        for name, content in contents.items():
            text = f"# Written by ecoat. JSON, which is YAML.\n{json.dumps(content, indent=2)}\n"
            outputs.write_text(folder / name, text)
    except OSError as e:
        raise BundleError(f"job bundle '{folder}': cannot write: {e}") from None
    return folder / "template.yaml"
