"""The world and the lamps on the measured data (docs/measured.md), rendered by Cycles
and compared with Cycles' own closures:

- a dataset sampled from Cycles' Glossy BSDF (the `ggx` preset) under an HDRI
  alone (a bright softbox on a dim gradient) renders as that Glossy BSDF, on
  a plane and on a sphere, >= 40 dB; with its fitted closures off, the
  emission alone carries it through the world's light table, rotated by a
  Mapping node (>= 30 dB: the table's noise);
- its noise at equal samples is at most 1.5x that of Cycles' Glossy;
- a white Lambertian inside a closed box lit by one area light matches the
  Diffuse BSDF within 2% (bounce light);
- an area light shows on a metallic paint's clear coat where and as large as
  on a Principled BSDF of the same coat IOR and roughness;
- a missing world image is named in the warnings, and the coating renders;
- a sparkling coating under a uniform world has no black specks (the fitted
  lobes' own draws beside the table's), and a deliberately wrong fit still
  sums to Cycles' Glossy under a uniform world and under the HDRI.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
import pytest

from ecoat import lights, render

import scenes
from conftest import emission_only, psnr, read_exr, run_ecoat, select_only

ROUGHNESS = 0.5


@pytest.fixture(scope="module")
def ggx_dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ggx") / "ggx.exr"
    r = run_ecoat(
        *f"--log-level warning synth --preset ggx --param roughness={ROUGHNESS} --representation isotropic".split(),
        *"--step-theta-h 2 --step-theta-d 2 --tile-size 1 --out".split(),
        str(path),
    )
    assert r.returncode == 0, r.stderr
    return path


def softbox_hdri(path: Path) -> Path:
    """An equirectangular HDRI: a dim blue-grey gradient and one bright
    rectangular softbox 40 degrees above the horizon."""
    width, height = 256, 128
    v = (np.arange(height)[:, None] + 0.5) / height  # 0 at the top row
    u = (np.arange(width)[None, :] + 0.5) / width
    rgb = np.zeros((height, width, 3), np.float32)
    rgb[...] = (0.05 + 0.1 * (1.0 - v))[..., None] * np.array([0.8, 0.9, 1.0])
    box = (np.abs(u - 0.5) < 0.06) & (np.abs(v - (50.0 / 180.0)) < 0.05)
    rgb[box] = (40.0, 38.0, 36.0)
    image = bpy.data.images.new("softbox", width, height, alpha=True, float_buffer=True)
    rgba = np.concatenate([rgb[::-1], np.ones((height, width, 1), np.float32)], axis=2)  # Blender: bottom row first
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw = str(path)
    image.file_format = "OPEN_EXR"
    image.save()
    bpy.data.images.remove(image)
    return path


def hdri_world(scene, image: Path, rotation=(0.0, 0.0, 0.0), strength: float = 1.0, interpolation="Linear") -> None:
    world = bpy.data.worlds.new("hdri")
    tree = render.node_tree(world)
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(image))
    env.interpolation = interpolation
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = rotation
    coords = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    background = tree.nodes["Background"]
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    background.inputs["Strength"].default_value = strength
    scene.world = world


def glossy_material(roughness: float) -> bpy.types.Material:
    mat = bpy.data.materials.new("glossy")
    tree = render.node_tree(mat)
    tree.nodes.clear()
    bsdf = tree.nodes.new("ShaderNodeBsdfAnisotropic")  # Cycles' Glossy BSDF
    bsdf.distribution = "GGX"
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def sphere_scene(scene, resolution: int, samples: int) -> bpy.types.Object:
    render.configure_cycles(scene, (resolution, resolution), samples)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=64, ring_count=32)
    obj = bpy.context.active_object
    for poly in obj.data.polygons:
        poly.use_smooth = True
    bpy.ops.object.material_slot_add()
    select_only(obj)
    render.add_camera(scene, (0.0, -4.0, 0.0), rotation=(math.pi / 2, 0.0, 0.0), ortho_scale=2.2)
    return obj


def _render(scene, tmp_path: Path, name: str) -> np.ndarray:
    return read_exr(render.render_still(scene, tmp_path / f"{name}.exr"))


def _glossy_and_coating(scene, tmp_path, obj, dataset, name):
    if obj.material_slots:
        obj.material_slots[0].material = glossy_material(ROUGHNESS)
    else:
        obj.data.materials.append(glossy_material(ROUGHNESS))
    reference = _render(scene, tmp_path, f"{name}-glossy")
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=1.0) == {"FINISHED"}
    return reference, obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]


def _table_alone(scene, tmp_path, script, reference, label: str, rel: float, db: float) -> float:
    """The coating with its fitted closures off, so the world's table alone
    carries the data: its mean within `rel` of the reference's, and >= `db`.
    8 world samples per shading point (the default is 2): what is tested is the
    table's integral, not the default's noise."""
    emission_only(script)
    script.inputs["world_samples"].default_value = 8
    coating = _render(scene, tmp_path, label.replace(" ", "-").replace(",", ""))
    value = psnr(coating, reference)
    print(f"{label}: {value:.1f} dB, mean {coating.mean() / reference.mean():.4f} of Glossy's")
    assert coating.mean() == pytest.approx(reference.mean(), rel=rel)
    assert value >= db
    return value


@pytest.mark.parametrize("shape", ["plane", "sphere"])
def test_ggx_dataset_under_an_hdri_is_cycles_glossy(scene, tmp_path, ggx_dataset, shape):
    """The fitted Glossy closure carries the data, the world's table what
    little it misses. Tolerance 40 dB for the sphere; 32 dB for the plane seen
    straight down, where the lookups' interpolation errors about the fit are
    all the emission carries and a shading point's sum of them, clamped at
    zero (no pixel below zero, docs/measured.md), keeps the positive ones (measured
    32.6 dB; 41.9 dB without the clamp)."""
    if shape == "plane":
        obj = scenes.top_down_scene(scene, resolution=32, samples=64)
        scene.cycles.filter_width = 1.5
    else:
        obj = sphere_scene(scene, resolution=32, samples=64)
    hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"))
    reference, script = _glossy_and_coating(scene, tmp_path, obj, ggx_dataset, shape)
    assert script.inputs["world_table"].default_value, "the world was not tabulated"
    assert script.inputs["glossy_roughness"].default_value == pytest.approx(ROUGHNESS, abs=0.005)
    coating = _render(scene, tmp_path, f"{shape}-coating")
    assert reference.max() > 0.05
    value = psnr(coating, reference)
    print(f"ggx under an HDRI, {shape}: {value:.1f} dB")
    assert value >= (32.0 if shape == "plane" else 40.0)


def test_the_worlds_table_alone_carries_the_data_under_a_rotated_hdri(scene, tmp_path, ggx_dataset):
    """The fitted closures off: the emission's world integral (the table,
    rotated as the Mapping node turns the image, the image decoded from its
    sRGB colour space) against Cycles' Glossy. The table holds each pixel's
    radiance as it is, so the Environment Texture reads it the same way
    (Closest); Cycles' bilinear reconstruction of the softbox's sharp edges
    gives up to 3% less light than the pixels hold (measured, docs/measured.md).
    Tolerance: the mean within 1.5%, 30 dB (8 table directions per sample,
    64 samples)."""
    obj = scenes.top_down_scene(scene, resolution=24, samples=64)
    scene.cycles.filter_width = 1.5
    hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"), rotation=(0.3, -0.2, 2.0), interpolation="Closest")
    reference, script = _glossy_and_coating(scene, tmp_path, obj, ggx_dataset, "table")
    value = _table_alone(scene, tmp_path, script, reference, "world table alone, rotated HDRI", rel=0.015, db=30.0)
    # Not by chance: the same with the table's world unrotated is far off.
    unrotated = tmp_path / "unrotated.exr"
    run = run_ecoat("world", "--image", str(tmp_path / "softbox.exr"), "--out", str(unrotated))
    assert run.returncode == 0, run.stderr
    script.inputs["world_table"].default_value = str(unrotated)
    wrong = _render(scene, tmp_path, "table-wrong")
    assert psnr(wrong, reference) < value - 10.0


def test_noise_at_equal_samples_is_at_most_one_and_a_half_times_cycles_glossy(scene, tmp_path, ggx_dataset):
    """RMSE against a 1024-sample reference of each, at 16 samples."""
    obj = sphere_scene(scene, resolution=24, samples=16)
    hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"))
    glossy_16, script = _glossy_and_coating(scene, tmp_path, obj, ggx_dataset, "noise")
    coating_16 = _render(scene, tmp_path, "noise-coating-16")
    scene.cycles.samples = 1024
    coating_ref = _render(scene, tmp_path, "noise-coating-1024")
    obj.material_slots[0].material = glossy_material(ROUGHNESS)
    glossy_ref = _render(scene, tmp_path, "noise-glossy-1024")

    def rmse(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))

    ours, cycles = rmse(coating_16, coating_ref), rmse(glossy_16, glossy_ref)
    print(f"noise at 16 samples: coating RMSE {ours:.5f}, Glossy {cycles:.5f}, ratio {ours / cycles:.2f}")
    assert ours <= 1.5 * cycles


def test_bounce_light_in_a_closed_box_is_the_diffuse_bsdfs(scene, tmp_path, lambert_dataset):
    """Inside a closed box lit by one area light: the mean within 2%."""
    render.configure_cycles(scene, (32, 32), 64)
    render.black_world(scene)
    scene.cycles.max_bounces = 6
    scene.cycles.diffuse_bounces = 6
    bpy.ops.mesh.primitive_cube_add(size=4.0)
    box = bpy.context.active_object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.flip_normals()  # the walls face inwards
    bpy.ops.object.mode_set(mode="OBJECT")
    data = bpy.data.lights.new("panel", "AREA")
    data.energy, data.size = 200.0, 0.8
    light = bpy.data.objects.new("panel", data)
    light.location = (0.0, 0.0, 1.9)
    scene.collection.objects.link(light)
    render.add_camera(scene, (0.0, -1.9, 0.0), rotation=(math.pi / 2, 0.0, 0.0), lens=18)
    scenes.diffuse_white(box)
    reference = _render(scene, tmp_path, "box-diffuse")
    select_only(box)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    coating = _render(scene, tmp_path, "box-coating")
    ratio = coating.mean() / reference.mean()
    print(f"closed box: coating / Diffuse BSDF = {ratio:.4f}")
    assert abs(ratio - 1.0) <= 0.02


def _highlight(image: np.ndarray) -> tuple[np.ndarray, int]:
    """Centroid (row, column) and area of the pixels above half the maximum,
    the image first averaged over 3 x 3 px (the flakes' glints are single pixels)."""
    grey = image.mean(axis=2)
    padded = np.pad(grey, 1, mode="edge")
    grey = sum(padded[dy : dy + grey.shape[0], dx : dx + grey.shape[1]] for dy in range(3) for dx in range(3)) / 9.0
    mask = grey > 0.5 * grey.max()
    rows, cols = np.nonzero(mask)
    return np.array([rows.mean(), cols.mean()]), int(mask.sum())


def test_a_softbox_shows_on_the_clear_coat_as_on_a_principled_coat(scene, tmp_path):
    """A clear coat over a dark binder (the physical model without flakes, coat
    alpha 0.01): the fit finds the coat, and a rectangular area light shows on
    it where and as large as on a Principled BSDF's coat of the fitted IOR and
    roughness. Tolerance: the centroid within 1.5 px, the area within 25%."""
    dataset = tmp_path / "coat.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset vmp --param coverage=0 --param coat_roughness=0.01".split(),
        *"--representation isotropic --step-theta-h 1 --step-theta-d 5 --tile-size 1 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr
    obj = scenes.top_down_scene(scene, resolution=64, samples=16)
    render.add_camera(scene, (0.0, -2.0, 2.0), rotation=(math.radians(45), 0.0, 0.0), ortho_scale=2.0)
    data = bpy.data.lights.new("softbox", "AREA")
    data.shape, data.size, data.size_y, data.energy = "RECTANGLE", 0.6, 0.3, 300.0
    light = bpy.data.objects.new("softbox", data)
    light.location = (0.2, 2.0, 2.0)
    light.rotation_euler = (math.radians(-45), 0.0, 0.0)
    scene.collection.objects.link(light)
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=1.0) == {"FINISHED"}
    script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    ior, roughness = script.inputs["coat_ior"].default_value, script.inputs["coat_roughness"].default_value
    assert script.inputs["coat_weight"].default_value == pytest.approx(1.0, abs=0.02)
    assert roughness == pytest.approx(0.1, abs=0.01)
    coating = _render(scene, tmp_path, "coat-ecoat")

    principled = bpy.data.materials.new("principled coat")
    bsdf = render.node_tree(principled).nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    bsdf.inputs["Specular IOR Level"].default_value = 0.0
    bsdf.inputs["Coat Weight"].default_value = 1.0
    bsdf.inputs["Coat IOR"].default_value = ior
    bsdf.inputs["Coat Roughness"].default_value = roughness
    obj.material_slots[0].material = principled
    reference = _render(scene, tmp_path, "coat-principled")
    (c_at, c_area), (r_at, r_area) = _highlight(coating), _highlight(reference)
    print(f"softbox on the coat: ecoat at {c_at} over {c_area} px, Principled at {r_at} over {r_area} px")
    assert np.abs(c_at - r_at).max() <= 1.5  # px
    assert abs(c_area - r_area) <= 0.25 * r_area


def test_a_missing_world_image_is_named_and_the_lamps_still_render(scene, tmp_path, lambert_dataset):
    obj = scenes.top_down_scene(scene, resolution=16, samples=1)
    render.add_point_light(scene, "key", (0.3, 0.2, 1.5), 50.0)
    image = softbox_hdri(tmp_path / "gone.exr")
    hdri_world(scene, image)
    image.unlink()
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    assert "gone.exr" in " ".join(lights.warnings(scene))
    script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    assert script.inputs["world_table"].default_value == ""
    assert _render(scene, tmp_path, "gone").max() > 0.01


def test_a_sky_texture_is_baked_and_its_table_carries_the_data(scene, tmp_path, ggx_dataset):
    """A Sky Texture world (Nishita, with its sun) is baked to an
    equirectangular image when the coating is assigned; with the closures off,
    the table made of it lights the data as Cycles' Glossy is lit by the sky
    itself. Tolerance: the mean within 3% (the bake's 64 samples a pixel
    resolve the sun disc's edge), 25 dB."""
    obj = scenes.top_down_scene(scene, resolution=24, samples=64)
    scene.cycles.filter_width = 1.5
    world = bpy.data.worlds.new("sky")
    tree = render.node_tree(world)
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sun_elevation = math.radians(50.0)
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    tree.nodes["Background"].inputs["Strength"].default_value = 0.05
    scene.world = world
    reference, script = _glossy_and_coating(scene, tmp_path, obj, ggx_dataset, "sky")
    assert script.inputs["world_table"].default_value, "the sky was not baked"
    assert not any("Sky" in w for w in lights.warnings(scene))
    _table_alone(scene, tmp_path, script, reference, "baked sky, table alone", rel=0.03, db=25.0)
    # Changed in a handler (no bake there): named, and the closures carry it.
    sky.sun_elevation = math.radians(30.0)
    bpy.context.view_layer.update()
    assert any("Refresh Lights bakes it" in w for w in lights.warnings(scene))
    assert bpy.ops.ecoat.refresh_lights() == {"FINISHED"}
    assert script.inputs["world_table"].default_value


def uniform_world(scene, color=(0.5, 0.5, 0.5)) -> None:
    world = bpy.data.worlds.new("uniform")
    render.node_tree(world).nodes["Background"].inputs["Color"].default_value = (*color, 1.0)
    scene.world = world


def _negative_pixels(image: np.ndarray) -> int:
    return int((image.min(axis=2) < 0.0).sum())


def test_a_sparkling_coating_under_a_uniform_world_has_no_black_specks(scene, tmp_path, metallic_dataset):
    """The metallic preset's flakes under a uniform grey world, no lamps, 16
    samples, about a texel a pixel. The black specks were the table's draws
    landing in the fitted lobe (data minus fit, over a small pdf). With the
    lower-envelope fit and each shading point's emission clamped at zero, no
    pixel is below zero with the world's map (the lobes' own draws, weighted
    against the table's) or without it; the two means within 3% (the same
    integral; 16 samples of 48 x 48 px)."""
    sphere_scene(scene, resolution=48, samples=16)
    uniform_world(scene)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=4.0) == {"FINISHED"}
    script = bpy.context.active_object.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    assert script.inputs["world_map"].default_value, "the world has no map"
    with_map = _render(scene, tmp_path, "uniform-map")
    script.inputs["world_map"].default_value = ""
    table_only = _render(scene, tmp_path, "uniform-table")
    print(
        f"pixels below zero: {_negative_pixels(with_map)} with the map, {_negative_pixels(table_only)} without;"
        f" lowest {with_map.min():.4f}, {table_only.min():.4f}; means {with_map.mean():.5f}, {table_only.mean():.5f}"
    )
    assert _negative_pixels(with_map) == 0 and _negative_pixels(table_only) == 0
    assert with_map.mean() == pytest.approx(table_only.mean(), rel=0.03)


@pytest.mark.parametrize("world", ["uniform", "hdri"])
def test_a_wrong_fit_still_renders_as_cycles_glossy(scene, tmp_path, ggx_dataset, world):
    """The ggx dataset (roughness 0.5) with its fitted Glossy made sharper
    (roughness 0.25) and dimmer (colour 0.05: its peak, 16 times the data's
    lobe's, stays under the data, as the lower-envelope fit does): the
    emission carries the data minus that wrong fit, through the table's draws
    and the sharper lobe's own, and the sum is still Cycles' Glossy BSDF at
    0.5 (64 samples, a 32 px sphere).
    - A uniform world, 2 table draws (the default): the mean within 2%,
      >= 20 dB (measured 21.8); the table's draws alone are noisier (16.1).
    - The softbox HDRI turned by a Mapping node, 8 table draws: the mean
      within 3% (measured 2.4% high: the clamp at zero keeps a little of the
      noise above it), >= 29 dB (measured 44.0; the table's draws alone 43.7);
      the map is read where the rotation puts the image: with the rotation
      left out of it the mean is over 10% off (measured 23%)."""
    obj = sphere_scene(scene, resolution=32, samples=64)
    rotation = (0.3, -0.2, 2.0)
    if world == "uniform":
        uniform_world(scene)
    else:
        hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"), rotation=rotation)
    reference, script = _glossy_and_coating(scene, tmp_path, obj, ggx_dataset, f"wrong-fit-{world}")
    if world == "hdri":
        assert tuple(script.inputs["world_rotation"].default_value) == pytest.approx(rotation)
    script.inputs["glossy_roughness"].default_value = 0.25
    script.inputs["glossy_color"].default_value = (0.05, 0.05, 0.05, 1.0)
    script.inputs["diffuse_albedo"].default_value = (0.0, 0.0, 0.0, 1.0)
    script.inputs["world_samples"].default_value = 2 if world == "uniform" else 8
    coating = _render(scene, tmp_path, f"wrong-fit-{world}-coating")
    value = psnr(coating, reference)
    world_map = script.inputs["world_map"].default_value
    script.inputs["world_map"].default_value = ""
    table_image = _render(scene, tmp_path, f"wrong-fit-{world}-table")
    table_only = psnr(table_image, reference)
    print(
        f"wrong fit, {world} world: {value:.1f} dB, mean {coating.mean() / reference.mean():.4f};"
        f" table alone {table_only:.1f} dB, mean {table_image.mean() / reference.mean():.4f}"
    )
    if world == "uniform":
        assert coating.mean() == pytest.approx(reference.mean(), rel=0.02)
        assert value >= 20.0
        assert table_only < value
    else:
        assert coating.mean() == pytest.approx(reference.mean(), rel=0.03)
        assert value >= 29.0
        script.inputs["world_map"].default_value = world_map
        script.inputs["world_rotation"].default_value = (0.0, 0.0, 0.0)
        unturned = _render(scene, tmp_path, "wrong-fit-unturned")
        assert abs(unturned.mean() / reference.mean() - 1.0) > 0.10
