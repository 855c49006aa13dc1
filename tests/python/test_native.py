"""Native rendering (docs/native.md): the pack's per-texel flake textures and its base
lobes in Cycles' own nodes, rendered by Cycles' SVM on the CPU (the kernel
GPUs run) and by EEVEE, against Cycles' own closures:

- a dataset sampled from Cycles' Glossy GGX renders as that Glossy BSDF under
  a point light and under an HDRI, >= 40 dB; a two-lobe dataset (a diffuse
  plus a GGX) as the matching Diffuse + Glossy material, >= 35 dB;
- a GPU device or EEVEE gets Native on its output, the device untouched and a
  note in the panel; a batch coating override keeps each slot's Quality;
- the metallic preset on a close panel (a texel about a pixel) shows its
  flakes in Cycles, in the denoising albedo pass, and in EEVEE.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import bpy
import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view
from test_world import hdri_world, softbox_hdri

from ecoat import lights, material, packing, render

import scenes
from conftest import psnr, read_exr, run_ecoat, select_only

ROUGHNESS = 0.4
COLOUR = (0.9, 0.7, 0.5)
LIGHT = (0.5, 0.3, 1.2)
POWER = 50.0
GGX = ("--preset", "ggx", "--param", f"roughness={ROUGHNESS}", "--param", "color=" + ",".join(map(str, COLOUR)))
GRID = "--representation isotropic --step-theta-h 2 --step-theta-d 2 --tile-size 1 --out".split()


def _synth(path: Path, *args: str) -> Path:
    r = run_ecoat("--log-level", "warning", "synth", *args, *GRID, str(path))
    assert r.returncode == 0, r.stderr
    return path


@pytest.fixture(scope="module")
def ggx_dataset(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("native-ggx")
    return _synth(folder / "ggx.exr", *GGX)


@pytest.fixture(scope="module")
def two_lobe_dataset(tmp_path_factory) -> Path:
    """Half a white Lambertian plus the `ggx` preset, summed texel by texel by
    OpenImageIO's oiiotool (no preset holds both lobes alone); the first
    image's header, the dataset's layout, is kept."""
    oiiotool = shutil.which("oiiotool")
    if oiiotool is None:
        pytest.skip("oiiotool (OpenImageIO) is needed to sum two datasets")
    folder = tmp_path_factory.mktemp("native-two-lobe")
    lambert = _synth(folder / "lambert.exr", "--preset", "lambert")
    ggx = _synth(folder / "ggx.exr", *GGX)
    out = folder / "two-lobe.exr"
    command = [oiiotool, str(lambert), "--mulc", "0.5", str(ggx), "--add", "-d", "half", "-o", str(out)]
    subprocess.run(command, check=True, capture_output=True, timeout=120)
    return out


def _reference(obj, diffuse: float | None) -> None:
    """Cycles' own Glossy BSDF (GGX) of the datasets' colour and roughness,
    plus a grey Diffuse BSDF of albedo `diffuse` when given."""
    mat = bpy.data.materials.new("reference")
    tree = render.node_tree(mat)
    tree.nodes.clear()
    glossy = tree.nodes.new("ShaderNodeBsdfAnisotropic")  # Cycles' Glossy BSDF
    glossy.distribution = "GGX"
    glossy.inputs["Roughness"].default_value = ROUGHNESS
    glossy.inputs["Color"].default_value = (*COLOUR, 1.0)
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    shader = glossy.outputs["BSDF"]
    if diffuse is not None:
        lambert = tree.nodes.new("ShaderNodeBsdfDiffuse")
        lambert.inputs["Color"].default_value = (diffuse, diffuse, diffuse, 1.0)
        lambert.inputs["Roughness"].default_value = 0.0
        add = tree.nodes.new("ShaderNodeAddShader")
        tree.links.new(lambert.outputs["BSDF"], add.inputs[0])
        tree.links.new(glossy.outputs["BSDF"], add.inputs[1])
        shader = add.outputs["Shader"]
    tree.links.new(shader, out.inputs["Surface"])
    if obj.material_slots:
        obj.material_slots[0].material = mat
    else:
        obj.data.materials.append(mat)


def _assign(obj, dataset: Path, tiles_per_uv: float = 1.0, **options) -> bpy.types.Material:
    select_only(obj)
    result = bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=tiles_per_uv, **options)
    assert result == {"FINISHED"}
    return obj.material_slots[0].material


def _source(mat, output: str) -> str:
    return mat.node_tree.nodes[output].inputs["Surface"].links[0].from_node.name


def _lit(scene, tmp_path: Path, light: str, samples: int):
    """The top-down plane, 32 px, under a point light (black world, one
    sample: direct light from a point is deterministic) or under the HDRI
    softbox alone."""
    if light == "point":
        obj = scenes.top_down_scene(scene, resolution=32, samples=1)
        render.add_point_light(scene, "light", LIGHT, POWER)
    else:
        obj = scenes.top_down_scene(scene, resolution=32, samples=samples)
        scene.cycles.filter_width = 1.5
        hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"))
    scene.cycles.shading_system = False  # SVM: the kernel GPUs run
    return obj


def _against_reference(scene, tmp_path, dataset, light: str, diffuse: float | None, samples: int) -> float:
    obj = _lit(scene, tmp_path, light, samples)
    _reference(obj, diffuse)
    reference = read_exr(render.render_still(scene, tmp_path / f"reference-{light}.exr"))
    mat = _assign(obj, dataset, quality="NATIVE")
    assert _source(mat, material.OUTPUT_NODE) == material.NATIVE_SUM
    native = read_exr(render.render_still(scene, tmp_path / f"native-{light}.exr"))
    assert reference.max() > 0.05
    return psnr(native, reference)


@pytest.mark.parametrize("light", ["point", "hdri"])
def test_a_ggx_dataset_renders_as_cycles_glossy(scene, tmp_path, ggx_dataset, light):
    """Tolerance 40 dB (the issue's). The dataset is Cycles' Glossy GGX, so
    the pack's Native base must be that lobe (its view colour 1, no flakes,
    no coat); under the point light the only difference is the fit's
    rounding; under the HDRI (64 samples, Cycles' own MIS for both) also the
    noise of sampling a different set of closures."""
    value = _against_reference(scene, tmp_path, ggx_dataset, light, None, samples=64)
    print(f"Native, ggx dataset, {light}: {value:.1f} dB against Cycles' Glossy BSDF")
    assert value >= 40.0


@pytest.mark.parametrize("light", ["point", "hdri"])
def test_a_two_lobe_dataset_renders_as_diffuse_plus_glossy(scene, tmp_path, two_lobe_dataset, light):
    """Tolerance 35 dB (the issue's): half a Lambertian plus Cycles' GGX
    against a Diffuse BSDF (0.5) plus the Glossy BSDF. The fit separates the
    two lobes from their sum, so its error adds to the noise of the HDRI
    case (64 samples)."""
    value = _against_reference(scene, tmp_path, two_lobe_dataset, light, 0.5, samples=64)
    print(f"Native, two-lobe dataset, {light}: {value:.1f} dB against Diffuse + Glossy")
    assert value >= 35.0


def test_a_gpu_device_and_eevee_render_native_with_a_note(scene, lambert_dataset):
    """Measured (the default) where it cannot run: a GPU device routes
    Cycles' output to Native, the device stays GPU and the panel's note and
    the report say so; EEVEE's output is Native always, with a note; Cycles
    on the CPU with OSL takes the shader back. Native chosen: Native on the
    CPU too, and no OSL problem to report."""
    obj = scenes.top_down_scene(scene, resolution=16, samples=1)
    scene.cycles.device = "GPU"
    mat = _assign(obj, lambert_dataset)
    assert mat.ecoat.quality == "MEASURED"
    assert scene.cycles.device == "GPU"  # never switched
    assert _source(mat, material.OUTPUT_NODE) == material.NATIVE_SUM
    assert _source(mat, material.EEVEE_OUTPUT_NODE) == material.NATIVE_SUM
    assert "Native" in material.quality_note(mat, scene) and "GPU" in material.quality_note(mat, scene)
    assert any("renders Native" in p for p in material.osl_problems(scene))

    scene.render.engine = "BLENDER_EEVEE"
    bpy.context.view_layer.update()
    lights.sync_if_changed(scene)
    assert _source(mat, material.EEVEE_OUTPUT_NODE) == material.NATIVE_SUM
    assert "Native" in material.quality_note(mat, scene)

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    bpy.context.view_layer.update()
    lights.sync_if_changed(scene)
    assert _source(mat, material.OUTPUT_NODE) == material.SCRIPT_NODE
    assert material.quality_note(mat, scene) is None

    mat.ecoat.quality = "NATIVE"  # follows at once, no sync needed
    assert _source(mat, material.OUTPUT_NODE) == material.NATIVE_SUM
    assert material.quality_note(mat, scene) is None and material.osl_problems(scene) == []


def test_a_batch_coating_override_keeps_each_slots_quality(scene, tmp_path, lambert_dataset, metallic_dataset):
    """Two meshes, one set to Native, one left at Measured: the batch's
    coating override (as `--coating` runs it) gives each the new dataset with
    its own Quality, and routes each as it says."""
    from ecoat import batch_render

    scenes.oblique_scene(scene, resolution=16, samples=1)
    first = bpy.context.active_object
    native = _assign(first, lambert_dataset, tiles_per_uv=3.0)
    native.ecoat.quality = "NATIVE"
    bpy.ops.mesh.primitive_cube_add(location=(0.0, 0.0, 1.0))
    second = bpy.context.active_object
    _assign(second, lambert_dataset, tiles_per_uv=3.0)
    batch_render.override_coating(scene, str(metallic_dataset), [])
    got = {obj.name: obj.material_slots[0].material for obj in (first, second)}
    assert all(Path(m.ecoat.dataset).name == metallic_dataset.name for m in got.values())
    assert got[first.name].ecoat.quality == "NATIVE" and got[second.name].ecoat.quality == "MEASURED"
    assert _source(got[first.name], material.OUTPUT_NODE) == material.NATIVE_SUM
    assert _source(got[second.name], material.OUTPUT_NODE) == material.SCRIPT_NODE


def _luminance(image: np.ndarray) -> np.ndarray:
    return image[..., :3] @ np.array([0.2126, 0.7152, 0.0722])


def local_contrast(image: np.ndarray) -> float:
    """The flakes' contrast: luminance over its 9 x 9 local mean (the light's
    gradient removed), its standard deviation, inside the frame."""
    grey = _luminance(image)
    local = sliding_window_view(np.pad(grey, 4, mode="edge"), (9, 9)).mean(axis=(2, 3))
    return float((grey / np.maximum(local, 1e-6))[8:-8, 8:-8].std())


def _panel(scene, tmp_path) -> bpy.types.Object:
    """The top-down plane, 64 px, a texel a pixel for a 32-texel tile at 2
    tiles per UV unit, under a point light at an angle and the HDRI softbox
    (so that flakes of many tilts catch light)."""
    obj = scenes.top_down_scene(scene, resolution=64, samples=16)
    scene.cycles.filter_width = 1.5
    scene.cycles.shading_system = False
    hdri_world(scene, softbox_hdri(tmp_path / "softbox.exr"), rotation=(0.0, 0.9, 0.3), strength=0.5)
    render.add_point_light(scene, "light", (0.8, -0.6, 1.5), POWER)
    return obj


def _principled(obj) -> None:
    """A Principled car paint: a grey metal under a clear coat, no flakes."""
    render.add_car_paint(obj, "principled paint", (0.6, 0.6, 0.62), metallic=1.0, roughness=0.4)


def _albedo_pass(scene, tmp_path: Path) -> np.ndarray:
    """Cycles' denoising albedo pass of the scene, composited into the output
    (a Render Layers node to the compositor's output: Blender 5.0 writes only
    the combined pass to a file from here)."""
    bpy.context.view_layer.cycles.denoising_store_passes = True
    tree = bpy.data.node_groups.new("albedo pass", "CompositorNodeTree")
    tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    layers = tree.nodes.new("CompositorNodeRLayers")
    tree.links.new(layers.outputs["Denoising Albedo"], tree.nodes.new("NodeGroupOutput").inputs[0])
    scene.compositing_node_group, scene.render.use_compositing = tree, True
    try:
        return read_exr(render.render_still(scene, tmp_path / "albedo.exr"))
    finally:
        scene.compositing_node_group = None
        bpy.context.view_layer.cycles.denoising_store_passes = False


def test_native_shows_the_metallic_flakes_in_cycles_its_albedo_pass_and_eevee(scene, tmp_path, metallic_dataset):
    """The metallic preset, a texel about a pixel, Cycles SVM at 16 samples.
    Tolerances: its local contrast at least 3x a Principled paint's under the
    same light (what is left of the Principled's is the light's gradient
    and noise; the flakes' is the data's); the denoising albedo pass's local
    contrast at least half the beauty's (the issue's: the flakes are in the
    closures' colours, so the denoiser sees them); EEVEE's at least half of
    Cycles Native's on the same view (the issue's)."""
    obj = _panel(scene, tmp_path)
    _principled(obj)
    principled = local_contrast(read_exr(render.render_still(scene, tmp_path / "principled.exr")))
    mat = _assign(obj, metallic_dataset, tiles_per_uv=2.0, quality="NATIVE")
    mat.ecoat.randomize = False
    beauty = read_exr(render.render_still(scene, tmp_path / "native.exr"))
    albedo = _albedo_pass(scene, tmp_path)
    cycles, albedo_contrast = local_contrast(beauty), local_contrast(albedo)

    scene.render.engine = "BLENDER_EEVEE"
    scene.eevee.taa_render_samples = 16
    eevee_image = read_exr(render.render_still(scene, tmp_path / "eevee.exr"))
    eevee = local_contrast(eevee_image)
    print(
        f"local contrast: Native {cycles:.3f}, Principled {principled:.3f}, albedo pass {albedo_contrast:.3f}, "
        f"EEVEE {eevee:.3f} (EEVEE mean {eevee_image.mean():.4f}, Cycles {beauty.mean():.4f})"
    )
    assert math.isfinite(cycles) and cycles >= 3.0 * principled
    assert albedo_contrast >= 0.5 * cycles
    assert eevee >= 0.5 * cycles


def test_a_pack_without_native_is_made_again(tmp_path, lambert_dataset):
    """A pack whose manifest has no "native" block (made before Native, its
    format version unchanged by hand) is refused with a reason naming it, and
    the cache makes it again, with the block."""
    cache = tmp_path / "cache"
    pack = packing.ensure_pack(lambert_dataset, cache)
    manifest_path = pack.folder / packing.MANIFEST
    manifest = json.loads(manifest_path.read_text())
    assert all(manifest["native"][k] in manifest["files"] for k in packing.NATIVE_FILES)
    del manifest["native"]
    manifest_path.write_text(json.dumps(manifest))
    assert "no Native" in packing.pack_problem(pack.folder)
    assert "native" in packing.ensure_pack(lambert_dataset, cache).manifest


def test_a_material_made_before_native_is_rebuilt(scene, lambert_dataset):
    """A coating without Native nodes (an old .blend: here they are removed)
    gets a note, keeps the shader on Cycles' output (never black on the
    CPU), and is rebuilt, with its drivers, when its packs are relinked (as
    on opening the file)."""
    obj = scenes.top_down_scene(scene, resolution=16, samples=1)
    mat = _assign(obj, lambert_dataset)
    tree = mat.node_tree
    frame = tree.nodes[material.NATIVE_FRAME]
    for node in [n for n in tree.nodes if n.parent == frame] + [frame]:
        tree.nodes.remove(node)
    assert not material.has_native(mat) and "before Native" in material.quality_note(mat, scene)
    scene.cycles.shading_system = False
    material.route(mat, material.osl_runs(scene))
    assert _source(mat, material.OUTPUT_NODE) == material.SCRIPT_NODE
    assert material.relink_packs() == []
    assert material.has_native(mat) and material.quality_note(mat, scene) is not None  # OSL is off
    assert _source(mat, material.OUTPUT_NODE) == material.NATIVE_SUM
    driven = {f.data_path for f in tree.animation_data.drivers}
    assert 'nodes["ecoat native exposure"].outputs[0].default_value' in driven
