"""Where the OSL shader cannot run (OSL off, a GPU device) and in EEVEE, the
coating renders Native (plain nodes), never black; checked with Cycles' SVM
on the CPU against the fit's own formula."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from ecoat import lights, material, render

import scenes
from conftest import psnr, read_exr, run_ecoat, select_only

LIGHT = (0.5, 0.3, 1.2)
POWER = 50.0


def _ggx(alpha: float, wi: np.ndarray, wv: np.ndarray) -> np.ndarray:
    """Cycles' Glossy BSDF (GGX, no Fresnel) for unit directions (n = +z)."""
    a2 = alpha * alpha
    h = wi + wv
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    d = a2 / (math.pi * (1 + (a2 - 1) * h[..., 2] ** 2) ** 2)

    def lam(c):
        return 0.5 * (np.sqrt(1 + a2 * (1 - c * c) / (c * c)) - 1)

    return d / (1 + lam(wi[..., 2]) + lam(wv[..., 2])) / (4 * wi[..., 2] * wv[..., 2])


def test_without_osl_native_renders_as_the_fits_formula(scene, tmp_path):
    """A `ggx` dataset with Cycles' OSL off: Cycles (SVM) renders Native, whose
    Glossy BSDF must be the fit's formula under a point light,
    >= 40 dB; the report says so, and the device and engine stay."""
    dataset = tmp_path / "ggx.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset ggx --param roughness=0.4 --param color=0.9,0.7,0.5".split(),
        *"--representation isotropic --step-theta-h 2 --step-theta-d 2 --tile-size 1 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr
    obj = scenes.top_down_scene(scene, resolution=32, samples=1)
    render.add_point_light(scene, "light", LIGHT, POWER)
    scene.cycles.shading_system = False
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=1.0) == {"FINISHED"}
    assert scene.cycles.shading_system is False and scene.cycles.device == "CPU"
    assert any("renders Native" in p for p in material.osl_problems(scene))
    mat = obj.material_slots[0].material
    output = mat.node_tree.nodes[material.OUTPUT_NODE]
    assert output.inputs["Surface"].links[0].from_node.name == material.NATIVE_SUM
    image = read_exr(render.render_still(scene, tmp_path / "svm.exr"))

    nodes = mat.node_tree.nodes
    colour = np.array(nodes[material.NATIVE_BASE["glossy_color"]].outputs[0].default_value[:3])
    alpha = nodes[material.NATIVE_BASE["glossy_roughness"]].outputs[0].default_value ** 2
    assert colour == pytest.approx([0.9, 0.7, 0.5], abs=0.01)
    assert alpha == pytest.approx(0.16, abs=0.002)
    centres = np.array([(x, y, 0.0) for x, y in scenes.pixel_centres(32)])
    to_light = np.array(LIGHT) - centres
    d2 = (to_light**2).sum(axis=1)
    wi = to_light / np.sqrt(d2)[:, None]
    wv = np.tile([0.0, 0.0, 1.0], (len(centres), 1))
    f = _ggx(alpha, wi, wv)
    expected = (f * POWER / (4 * math.pi * d2) * wi[:, 2])[:, None] * colour
    value = psnr(image, expected.reshape(32, 32, 3))
    print(f"Native without OSL against the fit's formula: {value:.1f} dB")
    assert value >= 40.0

    # OSL on again: the shader is back on Cycles' output at the next sync.
    scene.cycles.shading_system = True
    bpy.context.view_layer.update()
    lights.sync_if_changed(scene)
    assert output.inputs["Surface"].links[0].from_node.name == material.SCRIPT_NODE


def test_a_gpu_device_gets_native_and_eevee_its_own_output(scene, lambert_dataset):
    obj = scenes.top_down_scene(scene, resolution=16, samples=1)
    scene.cycles.device = "GPU"
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    assert scene.cycles.device == "GPU"  # never switched
    tree = obj.material_slots[0].material.node_tree
    assert tree.nodes[material.OUTPUT_NODE].inputs["Surface"].links[0].from_node.name == material.NATIVE_SUM
    eevee = tree.nodes[material.EEVEE_OUTPUT_NODE]
    assert eevee.target == "EEVEE" and eevee.inputs["Surface"].links[0].from_node.name == material.NATIVE_SUM
    albedo = tree.nodes[material.NATIVE_BASE["diffuse_albedo"]].outputs[0].default_value
    assert albedo[0] == pytest.approx(1.0, abs=1e-3)
    scene.cycles.device = "CPU"
    bpy.context.view_layer.update()
    lights.sync_if_changed(scene)
    assert tree.nodes[material.OUTPUT_NODE].inputs["Surface"].links[0].from_node.name == material.SCRIPT_NODE


def test_eevee_renders_native(scene, tmp_path, lambert_dataset):
    """EEVEE (the viewport's Material Preview too) shows Native's Diffuse
    BSDF of a white Lambertian: its mean within 10% of Cycles' own Diffuse
    BSDF under the same point light (EEVEE's shading is its own), not black."""
    obj = scenes.top_down_scene(scene, resolution=32, samples=16)
    render.add_point_light(scene, "light", LIGHT, POWER)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    scene.render.engine = "BLENDER_EEVEE"
    image = read_exr(render.render_still(scene, tmp_path / "eevee.exr"))
    print(f"EEVEE: mean {image.mean():.4f}, Cycles' Diffuse BSDF {reference.mean():.4f}")
    assert image.mean() == pytest.approx(reference.mean(), rel=0.10)


@pytest.mark.parametrize(
    "lamp, low, high",
    [((0.0, -3.5, 2.5), 0.7, 1.35), ((0.0, 1.0, 1.5), 0.4, 1.35)],
    ids=["off-highlight", "highlight"],
)
def test_without_osl_a_metallic_paint_looks_as_its_data_does(scene, tmp_path, metallic_dataset, lamp, low, high):
    """The metallic preset on a plane at 45 degrees under a point light, the
    world black: without OSL (a GPU, or EEVEE) the Native nodes alone must
    look as the data does with OSL. The ratio of their means (48 px, 32
    samples):
    - the lamp behind the camera, every pixel off the highlight: 0.7-1.35
      (measured 0.96). Native's base is fitted to each image's lower
      envelope and each texel's flake keeps its excess over it, summed over
      the captured pairs with the weight cos_i cos_v; the flakes' lobes
      spread that excess a little wider than the data off the highlight;
    - the lamp's highlight in view: 0.4-1.35 (measured 1.04). A flake of
      isotropic data lights at one azimuth where the data light a ring, and
      its lobe cannot follow the highlight's shoulder at this 45 degree
      view (docs/native.md)."""
    scenes.oblique_scene(scene, resolution=48, samples=32)
    render.add_point_light(scene, "light", lamp, POWER)
    # 40 tiles per UV (half a metre a tile): a few hundred cells in view, so
    # the mean is the coating's and not that of the few flakes that glint in
    # a handful of 5 m cells (at 4 tiles per UV the ratio went from 0.6 to
    # 3.3 with the random seed); the tiles in place, as Native and Measured
    # randomize them differently (docs/native.md).
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=40.0) == {"FINISHED"}
    bpy.context.active_object.material_slots[0].material.ecoat.randomize = False
    with_osl = read_exr(render.render_still(scene, tmp_path / "osl.exr"))
    scene.cycles.shading_system = False
    without = read_exr(render.render_still(scene, tmp_path / "svm.exr"))
    ratio = without.mean() / with_osl.mean()
    print(f"metallic: mean with OSL {with_osl.mean():.5f}, without {without.mean():.5f}, ratio {ratio:.3f}")
    assert low <= ratio <= high
