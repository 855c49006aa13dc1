"""The add-on recovers: damaged packs are made again, packs that hang are
stopped and end with the process that started them, concurrent packs of one
dataset agree, and a failed assign leaves existing materials alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import bpy
import pytest

from ecoat import packing

import scenes
from conftest import ROOT


def _damage(pack: packing.Pack, how: str) -> None:
    page = pack.pages[0]
    if how == "truncated":
        page.write_bytes(page.read_bytes()[: page.stat().st_size // 2])
    elif how == "emptied":
        page.write_bytes(b"")
    elif how == "zeroed":
        page.write_bytes(bytes(page.stat().st_size))
    elif how == "manifest without a key":
        manifest = json.loads((pack.folder / packing.MANIFEST).read_text())
        del manifest["shader_inputs"]
        (pack.folder / packing.MANIFEST).write_text(json.dumps(manifest))


@pytest.mark.parametrize("how", ["truncated", "emptied", "zeroed", "manifest without a key"])
def test_a_damaged_pack_is_named_and_made_again(tmp_path, metallic_dataset, how):
    pack = packing.ensure_pack(metallic_dataset, tmp_path)
    _damage(pack, how)
    problem = packing.pack_problem(pack.folder)
    assert problem is not None, f"a {how} pack passed the check"
    assert ("lacks shader_inputs" in problem) if how.startswith("manifest") else ("ecoat_atlas_0.exr" in problem)
    assert packing.cached_pack(metallic_dataset, tmp_path) is None
    again = packing.ensure_pack(metallic_dataset, tmp_path)
    assert packing.pack_problem(again.folder) is None


def _hanging_ecoat(tmp_path: Path) -> Path:
    """A stand-in for an `ecoat pack` that never ends (the same process: exec)."""
    script = tmp_path / "ecoat"
    script.write_text("#!/bin/sh\nexec sleep 120\n")
    script.chmod(0o755)
    return script


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def test_a_hanging_pack_is_stopped_at_its_timeout(tmp_path, monkeypatch, metallic_dataset):
    monkeypatch.setenv("ECOAT_BIN", str(_hanging_ecoat(tmp_path)))
    job = packing.PackJob(metallic_dataset, tmp_path / "cache" / "p", timeout=0.5)
    pid = job._process.pid
    start = time.monotonic()
    with pytest.raises(packing.EcoatError, match="did not finish within 0 s|did not finish within 1 s"):
        job.result()
    assert time.monotonic() - start < 15, "the timeout did not stop the wait"
    time.sleep(0.2)
    assert not _alive(pid), "the stopped pack is still running"


def test_a_pack_ends_with_the_process_that_started_it(tmp_path, metallic_dataset):
    """Blender quitting (here: a Python process exiting at once) ends its packs."""
    code = (
        f"import sys; sys.path.insert(0, {str(ROOT / 'addon')!r}); from pathlib import Path; import os\n"
        "from ecoat import packing\n"
        f"job = packing.PackJob(Path({str(metallic_dataset)!r}), Path({str(tmp_path / 'cache' / 'p')!r}))\n"
        # Once the pack has started (setpriv has set the death signal and
        # exec'd it): Blender is never gone within microseconds of a pack.
        "import time\n"
        "while open(f'/proc/{job._process.pid}/comm').read().strip() != 'sleep': time.sleep(0.01)\n"
        "print(job._process.pid, flush=True); os._exit(0)\n"
    )
    env = dict(os.environ, ECOAT_BIN=str(_hanging_ecoat(tmp_path)))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60, check=True)
    pid = int(r.stdout.split()[0])
    deadline = time.monotonic() + 5
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid), "the pack outlived the process that started it"


def test_concurrent_packs_of_one_dataset_agree(tmp_path, metallic_dataset):
    """Two processes packing one dataset into one cache, ten times over: every
    call gets the same whole pack (the issue saw 1 failure in 40)."""
    code = (
        f"import sys; sys.path.insert(0, {str(ROOT / 'addon')!r}); from pathlib import Path\n"
        "from ecoat import packing\n"
        f"pack = packing.ensure_pack(Path({str(metallic_dataset)!r}), Path(sys.argv[1]))\n"
        "assert packing.pack_problem(pack.folder) is None\n"
        "print(pack.folder)\n"
    )
    for round_ in range(10):
        cache = tmp_path / f"cache{round_}"
        procs = [
            subprocess.Popen([sys.executable, "-c", code, str(cache)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            for _ in range(2)
        ]
        outputs = [p.communicate(timeout=120) for p in procs]
        for p, (_out, err) in zip(procs, outputs, strict=True):
            assert p.returncode == 0, f"round {round_}: {err.decode()}"
        assert outputs[0][0] == outputs[1][0]
        assert sorted(q.name for q in cache.iterdir()) == sorted(
            [packing.LOCKS, Path(outputs[0][0].decode().strip()).name]
        )


def test_a_failed_assign_leaves_the_assigned_coating_alone(scene, tmp_path, monkeypatch, metallic_dataset):
    """Another file of the same name fails late (its shader does not compile):
    the coating already on the first object keeps its node tree and renders."""
    first = scenes.top_down_scene(scene)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    mat = first.material_slots[0].material
    before = sorted(n.bl_idname for n in mat.node_tree.nodes), mat.name, len(bpy.data.materials)

    other = tmp_path / "other" / metallic_dataset.name
    other.parent.mkdir()
    other.write_bytes(metallic_dataset.read_bytes())
    broken = tmp_path / "osl"
    broken.mkdir()
    (broken / "ecoat_coating.osl").write_text("shader ecoat_coating( { this is not OSL }\n")
    (broken / "ecoat_contract.h").write_text((ROOT / "osl" / "ecoat_contract.h").read_text())
    monkeypatch.setenv("ECOAT_OSL_DIR", str(broken))
    bpy.ops.mesh.primitive_cube_add(location=(3, 0, 0))
    second = bpy.context.active_object
    with pytest.raises(RuntimeError, match="did not compile"):
        bpy.ops.ecoat.assign_coating(filepath=str(other))
    assert first.material_slots[0].material == mat
    assert (sorted(n.bl_idname for n in mat.node_tree.nodes), mat.name, len(bpy.data.materials)) == before
    assert not second.material_slots or second.material_slots[0].material is None


def test_pack_progress_moves_with_ecoats_own_report(tmp_path, metallic_dataset):
    """The progress a pack job shows is read from `ecoat pack`'s own lines:
    a pack of 102-px pages (ten of them) reaches 100% when it is done."""
    job = packing.PackJob(metallic_dataset, tmp_path / "cache" / "p", page_size=102)
    assert 0.0 <= job.progress() < 1.0
    pack = job.result()
    assert len(pack.pages) > 4
    assert job._fraction == pytest.approx(1.0), "ecoat's 100% line was not read"
