"""What an artist does with the add-on, headlessly with the real bpy: the
panel's settings, save and reload, lights deleted and added, the furnace."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import bpy
import numpy as np
import pytest

from ecoat import lights, render

import scenes
from conftest import psnr, read_exr, select_only


def _coated_plane(scene, dataset, resolution=16):
    obj = scenes.oblique_scene(scene, resolution=resolution, samples=1)
    render.add_point_light(scene, "key", (0.5, 0.2, 1.5), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset)) == {"FINISHED"}
    return obj, obj.material_slots[0].material


def test_panels_and_settings_are_registered(scene, lambert_dataset):
    assert hasattr(bpy.types, "ECOAT_PT_material") and hasattr(bpy.types, "ECOAT_PT_sidebar")
    obj, mat = _coated_plane(scene, lambert_dataset)
    assert mat.ecoat.representation == "bivariate-isotropic"
    assert mat.ecoat.images == 83
    assert mat.ecoat.dataset == str(lambert_dataset)
    assert tuple(mat.ecoat.tint) == (1.0, 1.0, 1.0)  # the tint is off by default
    # Randomized tiles and footprint-filtered flakes are on by default.
    script = mat.node_tree.nodes["ecoat_coating"]
    assert mat.ecoat.randomize and script.inputs["randomize"].default_value == 1
    assert mat.ecoat.filter_lookups and script.inputs["filter_lookups"].default_value == 1


def test_exposure_and_tint_scale_the_data(scene, tmp_path, lambert_dataset):
    obj, mat = _coated_plane(scene, lambert_dataset)
    base = read_exr(render.render_still(scene, tmp_path / "base.exr"))
    mat.ecoat.exposure = 1.0
    mat.ecoat.tint = (1.0, 0.5, 0.25)
    brighter = read_exr(render.render_still(scene, tmp_path / "bright.exr"))
    lit = base[..., 0] > 1e-3
    for channel, factor in enumerate((2.0, 1.0, 0.5)):
        assert np.allclose(brighter[..., channel][lit], factor * base[..., channel][lit], rtol=1e-4)


def test_keyframed_exposure_renders_frame_by_frame(scene, tmp_path, lambert_dataset):
    obj, mat = _coated_plane(scene, lambert_dataset)
    mat.ecoat.exposure = 0.0
    mat.keyframe_insert("ecoat.exposure", frame=1)
    mat.ecoat.exposure = 2.0
    mat.keyframe_insert("ecoat.exposure", frame=5)
    frames = {}
    for frame in (1, 5):
        scene.frame_set(frame)
        frames[frame] = read_exr(render.render_still(scene, tmp_path / f"f{frame}.exr"))
    lit = frames[1][..., 1] > 1e-3
    assert np.allclose(frames[5][lit], 4.0 * frames[1][lit], rtol=1e-4)


def test_flake_scale_changes_the_pattern_not_the_level(scene, tmp_path, metallic_dataset):
    obj, mat = _coated_plane(scene, metallic_dataset, resolution=32)
    # Point lookups: at the physical scale a pixel covers hundreds of tiles, and
    # filtered it shows their mean, which the flake scale does not change.
    mat.ecoat.filter_lookups = False
    a = read_exr(render.render_still(scene, tmp_path / "a.exr"))
    mat.ecoat.flake_scale = 2.0
    b = read_exr(render.render_still(scene, tmp_path / "b.exr"))
    assert psnr(b, a) < 30.0
    assert np.median(b) == pytest.approx(np.median(a), rel=0.5)  # glints move, the base stays


def test_save_reload_renders_the_same(scene, tmp_path, metallic_dataset):
    _coated_plane(scene, metallic_dataset, resolution=24)
    before = read_exr(render.render_still(scene, tmp_path / "before.exr"))
    blend = tmp_path / "coated.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    after = read_exr(render.render_still(bpy.context.scene, tmp_path / "after.exr"))
    assert np.array_equal(before, after)


def test_deleted_and_added_lights_are_picked_up(scene, tmp_path, lambert_dataset):
    obj, mat = _coated_plane(scene, lambert_dataset)
    second = render.add_point_light(scene, "second", (-0.5, 0.2, 1.5), 50.0)
    both = read_exr(render.render_still(scene, tmp_path / "both.exr"))  # picked up without a refresh
    bpy.data.objects.remove(second)
    one = read_exr(render.render_still(scene, tmp_path / "one.exr"))
    # The reference: Cycles' Diffuse BSDF.
    scenes.diffuse_white(obj)
    obj.material_slots[0].material = obj.data.materials[-1]
    reference = read_exr(render.render_still(scene, tmp_path / "reference.exr"))
    assert psnr(one, reference) >= 40.0
    assert both.sum() > 1.5 * one.sum()


def test_furnace(scene, tmp_path, lambert_dataset):
    """A white Lambertian in a uniform white world renders as 1.0 within 1%:
    its fitted Diffuse BSDF carries it, the emission adds nothing."""
    render.configure_cycles(scene, (16, 16), 16, point_samples=True)
    world = bpy.data.worlds.new("white")
    background = render.node_tree(world).nodes["Background"]
    background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    background.inputs["Strength"].default_value = 1.0
    scene.world = world
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0)
    sphere = bpy.context.active_object
    select_only(sphere)
    render.add_camera(scene, (0.0, 0.0, 5.0), ortho_scale=1.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    image = read_exr(render.render_still(scene, tmp_path / "furnace.exr"))
    assert np.allclose(image, 1.0, atol=0.01), (image.min(), image.max())


def test_refresh_after_a_light_changes_type(scene, lambert_dataset):
    obj, mat = _coated_plane(scene, lambert_dataset)
    light = bpy.data.objects["key"]
    light.data.type = "SUN"
    bpy.ops.ecoat.refresh_lights()
    script = mat.node_tree.nodes["ecoat_coating"]
    assert script.inputs["light0_type"].default_value == lights.light_type_codes()["SUN"]


def test_a_blend_opened_before_the_add_on_still_renders(scene, tmp_path, metallic_dataset):
    """Drivers that read the add-on's settings fail while it is not registered;
    registering it afterwards revives them."""
    import ecoat

    _coated_plane(scene, metallic_dataset, resolution=16)
    before = read_exr(render.render_still(scene, tmp_path / "before.exr"))
    blend = tmp_path / "early.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    ecoat.unregister()
    try:
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        bpy.context.view_layer.update()  # the drivers fail here, unregistered
    finally:
        ecoat.register()
    after = read_exr(render.render_still(bpy.context.scene, tmp_path / "after.exr"))
    assert np.array_equal(before, after)


def test_missing_textures_show_an_error_colour(scene, tmp_path, lambert_dataset):
    obj, mat = _coated_plane(scene, lambert_dataset)
    script = mat.node_tree.nodes["ecoat_coating"]
    for i in range(16):
        script.inputs[f"atlas{i}"].default_value = str(tmp_path / "moved-away.exr")
    image = read_exr(render.render_still(scene, tmp_path / "error.exr"))
    assert np.allclose(image.reshape(-1, 3), [1.0, 0.0, 1.0], atol=1e-4)


def test_a_blend_on_a_machine_without_the_pack_packs_again(scene, tmp_path, monkeypatch, metallic_dataset):
    _coated_plane(scene, metallic_dataset, resolution=16)
    before = read_exr(render.render_still(scene, tmp_path / "before.exr"))
    blend = tmp_path / "moved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    # The other machine has neither this pack nor this cache.
    old_pack = Path(
        bpy.data.materials["ecoat: metallic"].node_tree.nodes["ecoat_coating"].inputs["atlas0"].default_value
    ).parent
    shutil.move(str(old_pack), str(tmp_path / "pack-gone"))
    fresh_cache = tmp_path / "other-machine-cache"
    monkeypatch.setenv("ECOAT_CACHE_DIR", str(fresh_cache))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    # Packed in the background; the render waits for it.
    after = read_exr(render.render_still(bpy.context.scene, tmp_path / "after.exr"))
    script = bpy.data.materials["ecoat: metallic"].node_tree.nodes["ecoat_coating"]
    assert script.inputs["atlas0"].default_value.startswith(str(fresh_cache))
    assert np.array_equal(before, after)


def _plane_without_uvs(scene, resolution=48):
    render.configure_cycles(scene, (resolution, resolution), 1, point_samples=True)
    render.black_world(scene)
    obj = scenes.plane(scene)
    while obj.data.uv_layers:
        obj.data.uv_layers.remove(obj.data.uv_layers[0])
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=scenes.PLANE_SIZE)
    render.add_point_light(scene, "key", (0.3, 0.2, 1.2), 30.0)
    return obj


def test_triplanar_on_a_mesh_without_uvs_calibrates(scene, tmp_path, lambert_dataset):
    obj = _plane_without_uvs(scene)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), mapping="TRIPLANAR") == {"FINISHED"}
    coating = read_exr(render.render_still(scene, tmp_path / "coating.exr"))
    assert psnr(coating, reference) >= 40.0


def test_triplanar_tiles_join_without_seams(scene, tmp_path, metallic_dataset):
    """Across a tile border the coating continues as inside a tile: the step
    between the two pixel columns on either side is like any other step."""
    obj = _plane_without_uvs(scene, resolution=64)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), mapping="TRIPLANAR") == {"FINISHED"}
    mat = obj.material_slots[0].material
    # 2 m across 64 px and tiles of 250 mm: borders every 8 px, at x = -1 m + 8 k px.
    mat.ecoat.tile_mm = 250.0
    image = read_exr(render.render_still(scene, tmp_path / "tiles.exr"))
    steps = np.abs(np.diff(image.mean(axis=2), axis=1)).mean(axis=0)  # per column boundary
    border = steps[7::8]
    inside = np.delete(steps, np.s_[7::8])
    assert border.mean() < 2.0 * inside.mean(), (border.mean(), inside.mean())
    assert psnr(image, np.roll(image, 1, axis=0)) < 40  # there is a pattern to compare


def test_triplanar_blends_projections_on_a_sphere(scene, tmp_path, lambert_dataset):
    """Three projections weighted by the normal still sum to the data: the
    white Lambertian matches the Diffuse BSDF all around a sphere."""
    render.configure_cycles(scene, (32, 32), 1, point_samples=True)
    render.black_world(scene)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.9, rotation=(0.4, 0.3, 0.2))
    obj = bpy.context.active_object
    select_only(obj)
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=2.0)
    render.add_point_light(scene, "key", (0.8, 0.6, 2.0), 40.0)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), mapping="TRIPLANAR") == {"FINISHED"}
    coating = read_exr(render.render_still(scene, tmp_path / "coating.exr"))
    assert psnr(coating, reference) >= 40.0


def _tiled_plane_under_a_sun(scene, dataset, resolution=64, tiles=4.0):
    render.configure_cycles(scene, (resolution, resolution), 1, point_samples=True)
    render.black_world(scene)
    obj = scenes.plane(scene)
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=scenes.PLANE_SIZE)
    render.add_sun(scene, (0.5, 0.3, 0.0), 3.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=tiles) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.stochastic_lookups = False  # one sample: every pixel the whole interpolation
    return mat


def test_randomized_tiles_hide_repetition_without_seams(scene, tmp_path, metallic_dataset):
    mat = _tiled_plane_under_a_sun(scene, metallic_dataset)
    mat.ecoat.randomize = False
    plain = read_exr(render.render_still(scene, tmp_path / "plain.exr"))
    period = 16  # px per tile: 64 px over 4 tiles
    assert psnr(np.roll(plain, period, axis=1), plain) > 60.0  # every tile the same
    mat.ecoat.randomize = True
    mixed = read_exr(render.render_still(scene, tmp_path / "random.exr"))
    assert psnr(np.roll(mixed, period, axis=1), mixed) < 30.0  # neighbours differ now
    # No seams: steps across cell borders are like steps inside cells.
    steps = np.abs(np.diff(mixed.mean(axis=2), axis=1)).mean(axis=0)
    border, inside = steps[period - 1 :: period], np.delete(steps, np.s_[period - 1 :: period])
    assert border.mean() < 2.0 * inside.mean(), (border.mean(), inside.mean())


def test_randomized_tiles_keep_the_calibration(scene, tmp_path, lambert_dataset):
    obj = scenes.oblique_scene(scene, resolution=24, samples=1)
    render.add_point_light(scene, "key", (0.5, 0.2, 1.5), 50.0)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=8.0) == {"FINISHED"}
    obj.material_slots[0].material.ecoat.randomize = True
    coating = read_exr(render.render_still(scene, tmp_path / "coating.exr"))
    assert psnr(coating, reference) >= 40.0


def test_world_light_reaches_the_coat_and_the_base(scene, tmp_path, metallic_dataset):
    """Under a sky with a sun disc (no scene lights) the fitted clear coat
    mirrors the sun and the base takes world light too."""
    render.configure_cycles(scene, (32, 32), 16, point_samples=True)
    scene.render.film_transparent = True  # the sky itself stays out of the pixels
    world = bpy.data.worlds.new("sky")
    tree = render.node_tree(world)
    sky = tree.nodes.new("ShaderNodeTexSky")
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    scene.world = world
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.9, segments=64, ring_count=32)
    sphere = bpy.context.active_object
    for poly in sphere.data.polygons:
        poly.use_smooth = True
    select_only(sphere)
    render.add_camera(scene, (0.0, -4.0, 0.0), rotation=(math.pi / 2, 0.0, 0.0), ortho_scale=2.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    script = sphere.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    # The data show a clear coat (0.41 fitted to the lower envelope; 0.49 to the mean).
    assert script.inputs["coat_weight"].default_value > 0.3
    assert script.inputs["world_table"].default_value, "the sky was not baked"
    coated = read_exr(render.render_still(scene, tmp_path / "sky.exr")).mean(axis=2)
    on_sphere = coated[coated > 0]
    assert coated.max() > 5.0 * np.median(on_sphere)  # the sun mirrored in the coat
    assert np.percentile(on_sphere, 10) > 0.0  # the base takes world light everywhere
