"""Assign touches only what it names: the chosen slots, a material of the
object's own, no engine or device switch, the add-on's own light linking,
and a failure puts everything back. Settings are driven (keyframes render),
and the default scale is the dataset's physical tile size."""

from __future__ import annotations

import bpy
import pytest

from ecoat import lights, material, render

import scenes
from conftest import psnr, read_exr, select_only


def _plain(name: str) -> bpy.types.Material:
    return bpy.data.materials.new(name)


def _three_slot_mesh(scene):
    obj = scenes.plane(scene)
    for name in ("body", "glass", "rubber"):
        obj.data.materials.append(_plain(name))
    return obj


def _slots(obj) -> list[str]:
    return [s.material.name if s.material else "" for s in obj.material_slots]


def test_only_the_active_slot_or_the_chosen_slots_are_coated(scene, lambert_dataset):
    scenes.top_down_scene(scene)
    obj = _three_slot_mesh(scene)
    obj.active_material_index = 0
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    coated = _slots(obj)
    assert coated[0].startswith("ecoat: lambert") and coated[1:] == ["glass", "rubber"]
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0, slot_indices="2") == {
        "FINISHED"
    }
    assert _slots(obj)[1] == "glass" and _slots(obj)[2].startswith("ecoat: lambert")
    with pytest.raises(RuntimeError, match="no slot 7"):
        bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0, slot_indices="7")


def test_each_object_keeps_its_own_settings_unless_shared(scene, metallic_dataset):
    scenes.top_down_scene(scene)
    first = bpy.context.active_object
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=300.0) == {"FINISHED"}
    bpy.ops.mesh.primitive_plane_add(location=(5, 0, 0))
    second = bpy.context.active_object
    select_only(second)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=10.0) == {"FINISHED"}
    a, b = first.active_material, second.active_material
    assert a != b and a.ecoat.tiles_per_uv == pytest.approx(300.0) and b.ecoat.tiles_per_uv == pytest.approx(10.0)
    bpy.ops.mesh.primitive_plane_add(location=(10, 0, 0))
    third = bpy.context.active_object
    select_only(third)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), share=True) == {"FINISHED"}
    assert third.active_material in (a, b) and third.active_material.ecoat.tiles_per_uv in (300.0, 10.0)


def _state(scene):
    """Engine, device, materials, slots, collections and light linking."""
    return (
        scene.render.engine,
        scene.cycles.device,
        scene.cycles.shading_system,
        sorted(m.name for m in bpy.data.materials),
        sorted((o.name, tuple(_slots(o))) for o in scene.objects if o.type == "MESH"),
        sorted((c.name, tuple(sorted(o.name for o in c.objects))) for c in bpy.data.collections),
        sorted(
            (o.name, o.light_linking.receiver_collection.name if o.light_linking.receiver_collection else "")
            for o in scene.objects
            if o.type == "LIGHT"
        ),
    )


def test_assign_changes_no_engine_device_or_light_linking_of_the_artist(scene, lambert_dataset):
    obj = scenes.top_down_scene(scene)
    scene.cycles.device = "GPU"
    scene.render.engine = "BLENDER_EEVEE"
    key = render.add_point_light(scene, "key", (0.0, 0.0, 2.0), 10.0)
    fill = render.add_point_light(scene, "fill", (1.0, 0.0, 2.0), 10.0)
    mine = bpy.data.collections.new("my linking")
    bystander = bpy.data.objects.new("bystander", None)
    scene.collection.objects.link(bystander)
    mine.objects.link(bystander)
    fill.light_linking.receiver_collection = mine
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    assert (scene.render.engine, scene.cycles.device) == ("BLENDER_EEVEE", "GPU")
    assert [o.name for o in mine.objects] == ["bystander"], "the artist's collection was changed"
    assert fill.light_linking.receiver_collection == mine
    assert key.light_linking.receiver_collection is None  # the add-on links no lights
    assert material.osl_problems(scene), "OSL off must be reported"
    assert bpy.ops.ecoat.use_osl() == {"FINISHED"}
    assert scene.render.engine == "CYCLES" and scene.cycles.shading_system and scene.cycles.device == "GPU"


def test_a_late_failure_restores_the_scene_exactly(scene, monkeypatch, lambert_dataset):
    obj = scenes.top_down_scene(scene)
    render.add_point_light(scene, "key", (0.0, 0.0, 2.0), 10.0)
    obj.data.materials.append(_plain("body"))
    before = _state(scene)

    def fail(*_args):
        raise RuntimeError("injected failure at the last step")

    monkeypatch.setattr(lights, "sync", fail)
    with pytest.raises(RuntimeError, match="injected failure"):
        bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0)
    assert _state(scene) == before


def test_keyframed_settings_reach_the_shader_frame_by_frame(scene, lambert_dataset):
    obj = scenes.top_down_scene(scene)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    mat = obj.active_material
    script = mat.node_tree.nodes[material.SCRIPT_NODE]
    keys = {"tiles_per_uv": (2.0, 8.0), "blend_width": (0.4, 0.05), "random_seed": (1, 9), "tile_mm": (5.0, 2.0)}
    for frame, k in ((1, 0), (10, 1)):
        for name, values in keys.items():
            setattr(mat.ecoat, name, values[k])
            mat.ecoat.keyframe_insert(name, frame=frame)
        mat.ecoat.randomize = bool(k)
        mat.ecoat.keyframe_insert("randomize", frame=frame)
        mat.ecoat.mapping = ("UV", "TRIPLANAR")[k]
        mat.ecoat.keyframe_insert("mapping", frame=frame)
    for frame, k in ((1, 0), (10, 1), (1, 0)):
        scene.frame_set(frame)
        for name, values in keys.items():
            assert script.inputs[name].default_value == pytest.approx(values[k]), (name, frame)
        assert script.inputs["randomize"].default_value == k and script.inputs["mapping"].default_value == k


def test_the_default_scale_is_the_tiles_physical_size(scene, metallic_dataset):
    obj = scenes.top_down_scene(scene)  # a 2 m plane, UVs [0, 1]^2
    obj.scale = (1.5, 1.5, 1.0)
    bpy.context.view_layer.update()
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    mat = obj.active_material
    # 3 m per UV unit over 5 mm tiles: 600 tiles per UV unit (to float rounding).
    assert mat.ecoat.tile_mm == pytest.approx(5.0)
    assert mat.ecoat.tiles_per_uv == pytest.approx(3000.0 / 5.0, rel=1e-6)
    no_uv = bpy.data.objects.new("no-uv", bpy.data.meshes.new("no-uv"))
    scene.collection.objects.link(no_uv)
    with pytest.raises(Exception, match="no UV map"):
        material.uv_metres_per_unit(no_uv)


def test_triplanar_tiles_keep_their_size_on_a_scaled_object(scene, tmp_path, metallic_dataset):
    """A 2 m plane at scale 1 and a 1 m plane at scale 2 are the same surface:
    triplanar tiles of the dataset's size in world metres look the same."""
    images = []
    for size, scale in ((2.0, 1.0), (1.0, 2.0)):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        render.configure_cycles(scene, (48, 48), 2, point_samples=True)
        render.black_world(scene)
        bpy.ops.mesh.primitive_plane_add(size=size)
        obj = bpy.context.active_object
        obj.scale = (scale, scale, 1.0)
        select_only(obj)
        render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=0.2)
        render.add_point_light(scene, "key", (0.3, 0.2, 1.5), 50.0)
        assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), mapping="TRIPLANAR") == {"FINISHED"}
        images.append(read_exr(render.render_still(scene, tmp_path / f"triplanar-{scale}.exr")))
    assert images[0].max() > 0.01
    value = psnr(images[1], images[0])
    assert value >= 40.0, f"scaled object's tiles differ: {value:.1f} dB"
