"""The pack cache (no bpy): reuse, and rebuilding partial or stale packs."""

from __future__ import annotations

import json

import pytest

from ecoat import contract, packing
from ecoat.errors import EcoatError

from conftest import sha256


def test_pack_is_cached_by_content(tmp_path, metallic_dataset):
    cache = tmp_path / "cache"
    first = packing.ensure_pack(metallic_dataset, cache)
    stamp = first.pages[0].stat().st_mtime_ns
    again = packing.ensure_pack(metallic_dataset, cache)
    assert again.folder == first.folder
    assert again.pages[0].stat().st_mtime_ns == stamp  # reused, not packed again
    assert first.folder.name == sha256(metallic_dataset)  # the cache is keyed by the dataset's SHA-256


@pytest.mark.parametrize("damage", ["delete_manifest", "corrupt_manifest", "delete_atlas", "old_version"])
def test_partial_or_stale_pack_is_rebuilt(tmp_path, metallic_dataset, damage):
    cache = tmp_path / "cache"
    pack = packing.ensure_pack(metallic_dataset, cache)
    manifest = pack.folder / packing.MANIFEST
    if damage == "delete_manifest":
        manifest.unlink()
    elif damage == "corrupt_manifest":
        manifest.write_text('{"format_version": 1, "atl')
    elif damage == "delete_atlas":
        pack.pages[0].unlink()
    else:
        manifest.write_text(json.dumps(dict(pack.manifest, format_version=0)))
    assert packing.read_pack(pack.folder) is None
    rebuilt = packing.ensure_pack(metallic_dataset, cache)
    # The same pack again; only the files' checksums may differ (OpenEXR
    # headers carry the time they were written).
    assert packing.pack_problem(rebuilt.folder) is None
    assert {k: v for k, v in rebuilt.manifest.items() if k != "files"} == {
        k: v for k, v in pack.manifest.items() if k != "files"
    }


def test_shader_inputs_address_the_pack(tmp_path, metallic_dataset):
    inputs = packing.shader_inputs(packing.ensure_pack(metallic_dataset, tmp_path))
    assert inputs["theta_h_count"] == 18 and inputs["theta_h_kind"] == contract.get("AXIS_SQUARE_ROOT") == 1
    assert inputs["phi_d_count"] == inputs["phi_h_count"] == 1
    assert inputs["theta_d_count"] == 6 and inputs["theta_d_step"] == 15.0
    # Each 32 px tile inside a gutter of half a tile of its wrapped edges (MIP-filtered).
    assert inputs["atlas_mip"] == 1 and inputs["atlas_gutter_x"] == inputs["tile_width"] // 2 == 16
    assert inputs["atlas_width"] == inputs["atlas_columns"] * (inputs["tile_width"] + 2 * inputs["atlas_gutter_x"])


def test_missing_dataset_is_named(tmp_path):
    with pytest.raises(EcoatError, match="none.exr': file not found"):
        packing.ensure_pack(tmp_path / "none.exr", tmp_path / "cache")


def test_a_cancelled_pack_leaves_nothing(tmp_path):
    from conftest import run_ecoat

    big = tmp_path / "btf.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset lambert --representation btf --tile-size 24 --out".split(),
        str(big),
    )
    assert r.returncode == 0, r.stderr
    cache = tmp_path / "cache"
    job = packing.start_pack(big, cache)
    job.cancel()
    assert not job.folder.exists()
    # No partial folder either; only the cache's (empty) lock files.
    assert [p.name for p in cache.iterdir()] == [packing.LOCKS]
    assert packing.cached_pack(big, cache) is None
    assert packing.ensure_pack(big, cache).manifest["slot_count"] == 6561  # and it packs afterwards
