"""The add-on's operator with the real bpy: what it builds, and how it refuses bad input."""

from __future__ import annotations

import os
from pathlib import Path

import bpy
import pytest

from ecoat import lights, packing, render

import scenes
from conftest import leftovers, select_only


def _state(scene):
    """What a failed assignment must leave untouched."""
    return (
        sorted(m.name for m in bpy.data.materials),
        sorted((o.name, tuple(s.material.name if s.material else "" for s in o.material_slots)) for o in scene.objects),
        scene.cycles.shading_system,
        scene.render.engine,
    )


def test_assignment_wires_material_lights_and_linking(scene, metallic_dataset):
    obj = scenes.top_down_scene(scene)
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.cycles.shading_system = False
    added = [render.add_point_light(scene, f"light{k}", (k * 0.3, 0.2, 1.0), 10.0 + k) for k in range(3)]
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=3.0) == {"FINISHED"}

    # The engine stays as the artist set it; one click turns Cycles' OSL on.
    assert scene.render.engine == "BLENDER_WORKBENCH" and not scene.cycles.shading_system
    assert bpy.ops.ecoat.use_osl() == {"FINISHED"}
    assert scene.render.engine == "CYCLES" and scene.cycles.shading_system
    mat = obj.material_slots[0].material
    assert mat.cycles.emission_sampling == "NONE"
    script = mat.node_tree.nodes["ecoat_coating"]
    assert script.inputs["tiles_per_uv"].default_value == pytest.approx(3.0)
    assert Path(script.inputs["atlas0"].default_value).is_file()

    drivers = {d.data_path: d for d in mat.node_tree.animation_data.drivers}
    assert drivers, "no drivers on the shader's light inputs"
    for fcurve in mat.node_tree.animation_data.drivers:
        # SUM of one variable reading one datablock: no Python runs, so the
        # drivers work without auto-exec.
        assert fcurve.driver.type == "SUM" and fcurve.driver.is_valid
        assert len(fcurve.driver.variables) == 1 and fcurve.driver.variables[0].targets[0].id is not None
    # Three lights drive three sets of inputs; the others stay off.
    bpy.context.view_layer.update()
    for k, light in enumerate(sorted(added, key=lambda o: o.name)):
        assert tuple(script.inputs[f"light{k}_position"].default_value) == pytest.approx(
            tuple(light.location), abs=1e-6
        )
        assert script.inputs[f"light{k}_power"].default_value == pytest.approx(light.data.energy)
    assert script.inputs["light3_power"].default_value == 0.0

    # No light linking: the lights reach the fitted closures as any material's.
    assert all(light.light_linking.receiver_collection is None for light in added)


def test_refresh_picks_up_a_new_light(scene, metallic_dataset):
    obj = scenes.top_down_scene(scene)
    render.add_point_light(scene, "a", (0.0, 0.0, 1.0), 10.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    render.add_point_light(scene, "b", (0.5, 0.0, 1.0), 20.0)
    assert bpy.ops.ecoat.refresh_lights() == {"FINISHED"}
    bpy.context.view_layer.update()
    script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    assert script.inputs["light1_power"].default_value == pytest.approx(20.0)


def _bad_datasets(tmp_path: Path, good: Path) -> dict[str, Path]:
    data = good.read_bytes()
    truncated = tmp_path / "truncated.exr"
    truncated.write_bytes(data[: len(data) // 2])
    not_exr = tmp_path / "notes.exr"
    not_exr.write_text("this is not an image\n")
    return {"file not found": tmp_path / "missing.exr", "truncated": truncated, "not an OpenEXR file": not_exr}


def test_bad_datasets_are_reported_and_change_nothing(scene, tmp_path, metallic_dataset):
    scenes.top_down_scene(scene)
    render.add_point_light(scene, "light", (0.0, 0.0, 1.0), 10.0)
    before = _state(scene)
    cache = Path(os.environ["ECOAT_CACHE_DIR"])
    for expected, path in _bad_datasets(tmp_path, metallic_dataset).items():
        with pytest.raises(RuntimeError) as err:  # bpy raises on an ERROR report
            bpy.ops.ecoat.assign_coating(filepath=str(path))
        assert str(path) in str(err.value)
        if expected != "truncated":
            assert expected in str(err.value)
        assert _state(scene) == before
    # No pack, complete or half-written, was left for the bad files.
    for folder in cache.iterdir():
        if folder.name == packing.LOCKS:  # the cache's empty lock files
            continue
        manifest = folder / "ecoat_pack.json"
        assert manifest.is_file(), f"partial pack left in {folder}"
        assert not leftovers(folder)


def test_no_selected_mesh_is_reported(scene, metallic_dataset):
    scenes.top_down_scene(scene)
    bpy.ops.object.select_all(action="DESELECT")
    with pytest.raises(RuntimeError, match="select at least one mesh"):
        bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset))


def test_missing_build_is_reported(scene, tmp_path, monkeypatch, lambert_dataset):
    obj = scenes.top_down_scene(scene)
    select_only(obj)
    monkeypatch.setenv("ECOAT_BIN", str(tmp_path / "no-ecoat"))
    monkeypatch.setenv("ECOAT_CACHE_DIR", str(tmp_path / "empty-cache"))
    with pytest.raises(RuntimeError, match="ecoat command line was not found"):
        bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset))


def test_register_and_unregister_twice(scene):
    import ecoat

    for _ in range(2):
        ecoat.unregister()
        assert not hasattr(bpy.types, "ECOAT_OT_assign_coating")
        ecoat.register()
        assert hasattr(bpy.ops.ecoat, "assign_coating")


def test_lights_the_coating_cannot_use_are_named(scene):
    for k in range(10):
        render.add_point_light(scene, f"l{k:02d}", (0, 0, 1), 1.0)
    area = bpy.data.objects.new("area", bpy.data.lights.new("area", "AREA"))
    area.data.spread = 1.0
    scene.collection.objects.link(area)
    assert len(lights.scene_lights(scene)) == lights.max_lights() == 8
    notes = " | ".join(lights.warnings(scene))
    assert "left out: l07, l08, l09" in notes
    area.name = "a-area"
    notes = " | ".join(lights.warnings(scene))
    assert "spread is taken as 180 degrees for: a-area" in notes
