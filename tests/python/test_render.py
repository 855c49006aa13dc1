"""Cycles renders with OSL, compared with values computed another way:
Cycles' own Diffuse BSDF and the C++ lookup (`ecoat lookup`)."""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

from ecoat import render

import scenes
from conftest import ROOT, as_looked_up, psnr, read_exr, run_ecoat

LIGHT_POWER = 50.0  # W


def render_to_array(scene, tmp_path: Path, name: str) -> np.ndarray:
    return read_exr(render.render_still(scene, tmp_path / f"{name}.exr"))


def test_constant_colour_osl_shader_renders_its_colour(scene, tmp_path):
    obj = scenes.top_down_scene(scene, resolution=16, samples=4)
    mat = bpy.data.materials.new("constant")
    tree = render.node_tree(mat)
    tree.nodes.clear()
    script = tree.nodes.new("ShaderNodeScript")
    script.mode = "EXTERNAL"
    script.filepath = str(ROOT / "tests" / "python" / "shaders" / "constant_colour.osl")
    assert "BSDF" in script.outputs, "the Script node got no sockets: oslquery is not on sys.path"
    script.inputs["value"].default_value = (0.2, 0.4, 0.9, 1.0)
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(script.outputs["BSDF"], out.inputs["Surface"])
    obj.data.materials.append(mat)
    image = render_to_array(scene, tmp_path, "constant")
    assert np.allclose(image, [0.2, 0.4, 0.9], atol=1e-5), image.reshape(-1, 3)[:3]


def test_lambert_coating_matches_cycles_diffuse_bsdf(scene, tmp_path, lambert_dataset):
    obj = scenes.oblique_scene(scene)
    render.add_point_light(scene, "light", (0.7, 0.4, 1.5), LIGHT_POWER)
    scenes.diffuse_white(obj)
    reference = render_to_array(scene, tmp_path, "diffuse")

    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    coating = render_to_array(scene, tmp_path, "lambert")
    assert reference.max() > 0.05
    value = psnr(coating, reference)
    print(f"calibration {value:.1f} dB")
    assert value >= 40.0, f"PSNR {value:.1f} dB against Cycles' Diffuse BSDF"


def _expected_from_lookup(dataset: Path, light: tuple, power: float, resolution: int, tiles_per_uv: float):
    """Each pixel: `ecoat lookup` at its directions and tile position, times the
    point light's irradiance in Cycles' units, P / (4 pi d^2) cos(theta_i)."""
    lines, irradiance = [], []
    for x, y in scenes.pixel_centres(resolution):
        to_light = np.array(light) - np.array([x, y, 0.0])
        d2 = float(to_light @ to_light)
        wi = to_light / math.sqrt(d2)
        theta_i = math.degrees(math.acos(wi[2]))
        phi_i = math.degrees(math.atan2(wi[1], wi[0]))
        u = (x + scenes.PLANE_SIZE / 2) / scenes.PLANE_SIZE * tiles_per_uv
        v = (y + scenes.PLANE_SIZE / 2) / scenes.PLANE_SIZE * tiles_per_uv
        lines.append(f"{theta_i:.9f} {phi_i:.9f} 0 0 {u:.9f} {v:.9f}")
        irradiance.append(power / (4 * math.pi * d2) * wi[2])
    r = run_ecoat("lookup", "--dataset", str(dataset), stdin="\n".join(lines) + "\n")
    assert r.returncode == 0, r.stderr
    brdf = np.loadtxt(r.stdout.splitlines())
    return (brdf * np.array(irradiance)[:, None]).reshape(resolution, resolution, 3)


def test_metallic_coating_matches_the_cpp_lookup(scene, tmp_path, metallic_dataset):
    resolution, tiles_per_uv = 64, 2.0
    scenes.top_down_scene(scene, resolution=resolution)
    light = render.add_point_light(scene, "light", (0.4, 0.25, 1.2), LIGHT_POWER)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=tiles_per_uv) == {"FINISHED"}
    as_looked_up(bpy.context.active_object.material_slots[0].material)

    first = render_to_array(scene, tmp_path, "metallic-a")
    expected = _expected_from_lookup(metallic_dataset, tuple(light.location), LIGHT_POWER, resolution, tiles_per_uv)
    value = psnr(first, expected)
    assert value >= 40.0, f"PSNR {value:.1f} dB against ecoat lookup"
    assert expected.max() > 5 * np.median(expected)  # the data does glint

    # Moving the light moves the glints: the drivers follow the light object.
    light.location = (-0.5, -0.3, 1.0)
    second = render_to_array(scene, tmp_path, "metallic-b")
    print(f"parity {value:.1f} dB; second vs first {psnr(second, first):.1f} dB")
    assert np.mean(np.abs(second - first)) > 0.2 * np.mean(first)
    moved = _expected_from_lookup(metallic_dataset, tuple(light.location), LIGHT_POWER, resolution, tiles_per_uv)
    value = psnr(second, moved)
    print(f"parity after the move {value:.1f} dB")
    assert value >= 40.0, f"PSNR {value:.1f} dB against ecoat lookup after moving the light"


def test_a_pack_of_many_pages_renders_the_same(scene, tmp_path, metallic_dataset):
    """83 tiles of 32 px (34 with their gutters) on pages of 102 px: 10 pages, each addressed by the shader."""
    scenes.top_down_scene(scene, resolution=48)
    render.add_point_light(scene, "light", (0.3, -0.2, 1.1), LIGHT_POWER)
    images = []
    for page_size in (4096, 102):
        assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=3.0, page_size=page_size) == {
            "FINISHED"
        }
        as_looked_up(bpy.context.active_object.material_slots[0].material)  # MIP-filtered and not
        script = bpy.context.active_object.material_slots[0].material.node_tree.nodes["ecoat_coating"]
        pages = {script.inputs[f"atlas{i}"].default_value for i in range(16)}
        assert len(pages) == (1 if page_size == 4096 else 10)
        images.append(render_to_array(scene, tmp_path, f"pages-{page_size}"))
    # The same texels, read at coordinates of another page size: equal but
    # for the float rounding of the linear read's weights (a texel coordinate
    # on a 4096 px page is good to about 1e-4 texel): >= 70 dB.
    value = psnr(images[1], images[0])
    print(f"many pages against one: {value:.1f} dB")
    assert value >= 70.0


def test_ggx_dataset_matches_cycles_glossy_bsdf_under_a_point_light(scene, tmp_path):
    """A dataset sampled from the `ggx` preset (Cycles' Glossy BSDF's formula)
    renders as Cycles' own Glossy BSDF (GGX, roughness 0.5) under a lamp: the
    calibration of the measured path against Cycles itself."""
    dataset = tmp_path / "ggx.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset ggx --param roughness=0.5 --representation isotropic".split(),
        *"--step-theta-h 2 --step-theta-d 2 --tile-size 1 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr
    obj = scenes.top_down_scene(scene, resolution=48, samples=4)
    render.add_point_light(scene, "light", (0.5, 0.3, 1.2), LIGHT_POWER)
    glossy = bpy.data.materials.new("glossy")
    tree = render.node_tree(glossy)
    tree.nodes.clear()
    bsdf = tree.nodes.new("ShaderNodeBsdfAnisotropic")  # Cycles' Glossy BSDF
    bsdf.distribution = "GGX"
    bsdf.inputs["Roughness"].default_value = 0.5
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    obj.data.materials.append(glossy)
    reference = render_to_array(scene, tmp_path, "glossy")
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=1.0) == {"FINISHED"}
    # The interpolation itself, every sample (stochastic picks of its images
    # average to it over many samples: 42.9 dB at these 4).
    obj.material_slots[0].material.ecoat.stochastic_lookups = False
    image = render_to_array(scene, tmp_path, "ggx")
    assert reference.max() > 0.05
    value = psnr(image, reference)
    print(f"ggx dataset against Cycles' Glossy BSDF: {value:.1f} dB")
    assert value >= 60.0, f"PSNR {value:.1f} dB against Cycles' Glossy BSDF"
