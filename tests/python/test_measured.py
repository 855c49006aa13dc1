"""Measured quality (the OSL shader: the fitted closures plus the data above
them as emission, docs/measured.md) keeps its defects away: no pixel below zero and
none NaN, the denoising albedo pass carries the flakes, and the coating's
emission is no light source (emission sampling None).

Renders are tiny (at most 96 px wide, at most 32 samples) on Cycles' CPU with
OSL and the real bpy; nothing is mocked."""

from __future__ import annotations

import importlib.util
import struct
from pathlib import Path

import bpy
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ecoat import material, render

import scenes
from conftest import ROOT, read_exr

SAMPLES = 32


def _sample(name: str):
    """A scene script of samples/ as a module (they are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"ecoat_sample_{name}", ROOT / "samples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _measured(scene) -> None:
    """Every coating in Measured quality (the default; set so that a change of
    default cannot turn these tests into tests of Native), no denoiser."""
    for mat in material.coating_materials():
        mat.ecoat.quality = "MEASURED"
    scene.cycles.use_denoising = False
    scene.cycles.samples = SAMPLES


def _assert_no_negative_or_nan(image: np.ndarray, what: str) -> None:
    nan = int(np.isnan(image).sum())
    assert nan == 0, f"{what}: {nan} NaN values"
    low = float(image.min())
    assert low >= 0.0, f"{what}: a pixel at {low:.4g} (below zero)"


def test_demo_scene_in_measured_has_no_negative_or_nan_pixel(tmp_path, metallic_dataset):
    """The demo scene (curved panel, two point lamps, dim world, grey floor) at
    96 x 54 px, 32 samples, no denoiser: every channel of every pixel of the
    EXR >= 0 exactly (tolerance 0: the shader clamps each residual sample at
    zero) and none NaN; the panel is lit (the brightest pixel > 0.1)."""
    scene = _sample("demo_scene").build_scene(str(metallic_dataset), "coating", (96, 54), SAMPLES)
    _measured(scene)
    image = read_exr(render.render_still(scene, tmp_path / "demo.exr"))
    _assert_no_negative_or_nan(image, "demo scene")
    assert image.max() > 0.1


def test_product_shot_in_measured_has_no_negative_or_nan_pixel(tmp_path, metallic_dataset):
    """The product shot (rounded box under an HDRI softbox and two area
    lights, beside a Principled box) at 96 x 54 px, 32 samples, its denoiser
    turned off: every channel >= 0 exactly (tolerance 0) and none NaN; the
    shot is lit (the brightest pixel > 0.1)."""
    scene = _sample("product_shot").build_scene(str(metallic_dataset), tmp_path / "studio.exr", (96, 54), SAMPLES)
    _measured(scene)
    image = read_exr(render.render_still(scene, tmp_path / "product.exr"))
    _assert_no_negative_or_nan(image, "product shot")
    assert image.max() > 0.1


def test_a_fit_above_the_data_renders_no_negative_pixel(scene, tmp_path, metallic_dataset):
    """The clamp itself, where it bites: the fitted closures raised far above
    the data (diffuse 0.9, glossy 0.5: the data minus the fit is negative
    almost everywhere) on a metallic panel under a point lamp and a grey
    world, 8 samples. Every channel of every pixel >= 0 exactly (tolerance 0)
    and none NaN: each residual sample is clamped at zero, so the pixel is
    the closures' light, never less."""
    scenes.top_down_scene(scene, resolution=32, samples=8)
    render.add_point_light(scene, "light", (0.4, 0.25, 1.2), 50.0)
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.3
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    _measured(scene)
    scene.cycles.samples = 8
    script = material.coating_materials()[0].node_tree.nodes[material.SCRIPT_NODE]
    script.inputs["diffuse_albedo"].default_value = (0.9, 0.9, 0.9, 1.0)
    script.inputs["glossy_color"].default_value = (0.5, 0.5, 0.5, 1.0)
    image = read_exr(render.render_still(scene, tmp_path / "above.exr"))
    _assert_no_negative_or_nan(image, "fit above the data")
    assert image.max() > 0.05


def _exr_channels(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an uncompressed scanline OpenEXR, single- or multi-part
    (what Blender writes for a multilayer EXR with codec None), as
    {name: (rows, columns) float32}, rows as stored."""
    data = path.read_bytes()
    assert data[:4] == b"\x76\x2f\x31\x01", "not an OpenEXR file"
    multipart = bool(struct.unpack_from("<I", data, 4)[0] & 0x1000)
    pos, headers = 8, []
    while True:
        attrs = {}
        while data[pos] != 0:
            name_end = data.index(b"\0", pos)
            type_end = data.index(b"\0", name_end + 1)
            (size,) = struct.unpack_from("<i", data, type_end + 1)
            attrs[data[pos:name_end].decode()] = data[type_end + 5 : type_end + 5 + size]
            pos = type_end + 5 + size
        pos += 1
        headers.append(attrs)
        if not multipart or data[pos] == 0:
            break
    pos += 1 if multipart else 0
    out = {}
    for attrs in headers:
        assert attrs["compression"][0] == 0, "compressed: write the EXR with codec None"
        xmin, ymin, xmax, ymax = struct.unpack("<4i", attrs["dataWindow"])
        width, height = xmax - xmin + 1, ymax - ymin + 1
        channels, chlist, k = [], attrs["channels"], 0
        while chlist[k] != 0:
            end = chlist.index(b"\0", k)
            kind = struct.unpack_from("<i", chlist, end + 1)[0]
            channels.append((chlist[k:end].decode(), np.dtype(np.float16 if kind == 1 else np.float32)))
            k = end + 17  # name, NUL, pixel type, linear, 3 reserved, x and y sampling
        offsets = struct.unpack_from(f"<{height}Q", data, pos)
        pos += 8 * height
        for name, _ in channels:
            out[name] = np.empty((height, width), np.float32)
        for offset in offsets:
            offset += 4 if multipart else 0  # a multi-part chunk starts with its part number
            (y,) = struct.unpack_from("<i", data, offset)
            at = offset + 8
            for name, dtype in channels:
                out[name][y - ymin] = np.frombuffer(data, dtype, width, at)
                at += width * dtype.itemsize
    return out


def _render_passes(scene, path: Path) -> dict[str, np.ndarray]:
    """The combined pass and the denoising albedo of one render, (rows, columns, 3)."""
    scene.view_layers[0].cycles.denoising_store_passes = True
    settings = scene.render.image_settings
    settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "32"
    settings.exr_codec = "NONE"
    scene.render.filepath = str(path)
    scene.render.use_file_extension = False
    bpy.ops.render.render(write_still=True)
    channels = _exr_channels(path)
    layer = scene.view_layers[0].name
    return {
        name: np.stack([channels[f"{layer}.{name}.{c}"] for c in "RGB"], axis=2).astype(np.float64)
        for name in ("Combined", "Denoising Albedo")
    }


def _contrast(image: np.ndarray) -> float:
    """The flakes' local contrast: the standard deviation of each pixel's
    luminance over its 9 x 9 mean, inside the frame (as test_denoise)."""
    grey = image.mean(axis=2)
    local = sliding_window_view(np.pad(grey, 4, mode="edge"), (9, 9)).mean(axis=(2, 3))
    return float((grey / np.maximum(local, 1e-6))[8:-8, 8:-8].std())


def test_albedo_pass_carries_the_flakes(scene, tmp_path, metallic_dataset):
    """A metallic panel seen from above (64 px over two 32-texel tiles: a
    texel a pixel) under a point lamp, 16 samples: its denoising albedo pass
    keeps at least half the beauty's local flake contrast (ratio >= 0.5), and
    is never negative nor NaN (tolerance 0; the unclamped residual used to
    write values down to -4.8 into it, since Cycles adds the emission a camera
    ray sees to the albedo pass). The beauty has flakes to keep (contrast > 0.2)."""
    scenes.top_down_scene(scene, resolution=64, samples=16)
    render.add_point_light(scene, "light", (0.4, 0.25, 1.2), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=2.0) == {"FINISHED"}
    _measured(scene)
    scene.cycles.samples = 16
    passes = _render_passes(scene, tmp_path / "passes.exr")
    beauty, albedo = passes["Combined"], passes["Denoising Albedo"]
    _assert_no_negative_or_nan(albedo, "albedo pass")
    _assert_no_negative_or_nan(beauty, "beauty")
    kept = _contrast(albedo) / _contrast(beauty)
    print(f"flake contrast: beauty {_contrast(beauty):.3f}, albedo {_contrast(albedo):.3f} ({kept:.0%})")
    assert _contrast(beauty) > 0.2, "no flakes in the beauty"
    assert kept >= 0.5


def test_coating_material_has_emission_sampling_none(scene, metallic_dataset):
    """Every coating material an assignment makes has Emission Sampling None
    (exact): its emission is the data above the fit, not a light Cycles should
    sample; with Auto the coated mesh would join the light tree. Holds for a
    second object's own material too."""
    obj = scenes.top_down_scene(scene, resolution=8, samples=1)
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(3.0, 0.0, 0.0))
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset)) == {"FINISHED"}
    mats = material.coating_materials()
    assert len(mats) == 2 and obj.material_slots[0].material in mats
    assert [m.cycles.emission_sampling for m in mats] == ["NONE", "NONE"]
    # A coating saved by an older add-on, with Auto: set to None when the
    # .blend's coatings are restored (what the load handler runs).
    mats[0].cycles.emission_sampling = "AUTO"
    assert material.relink_packs() == []
    assert mats[0].cycles.emission_sampling == "NONE"
