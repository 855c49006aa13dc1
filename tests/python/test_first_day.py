"""An artist's first day (issue 28), with the real bpy: operator failures as
one-line reports, the advice on a GPU device, opening coated files in any
order, the tint's hue, UV stretch, no specks, the library's thumbnails."""

from __future__ import annotations

import bpy
import pytest

from ecoat import material

import scenes
from conftest import select_only


def _error_of(call) -> str:
    """The message of the ERROR report `call` makes (bpy raises it as a
    RuntimeError); fails when the call succeeds."""
    with pytest.raises(RuntimeError) as err:
        call()
    message = str(err.value)
    assert "Traceback" not in message, f"a traceback reached Blender: {message}"
    assert len(message.strip().splitlines()) == 1, f"not one line: {message!r}"
    return message


def test_import_dataset_on_a_missing_file_is_one_report(scene, tmp_path):
    missing = tmp_path / "nowhere" / "paint.exr"
    message = _error_of(lambda: bpy.ops.ecoat.import_dataset(filepath=str(missing)))
    assert str(missing) in message and "not found" in message


def test_assign_without_a_coating_says_choose_one(scene):
    select_only(scenes.plane(scene))
    message = _error_of(lambda: bpy.ops.ecoat.assign_coating(filepath=""))
    assert "choose a coating first" in message and "'.'" not in message


def test_an_unexpected_failure_is_one_report(scene, monkeypatch, lambert_dataset):
    """Anything else that goes wrong inside an operator is a report naming it."""
    from ecoat import packing

    def broken(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(packing, "ensure_pack", broken)
    select_only(scenes.plane(scene))
    message = _error_of(lambda: bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)))
    assert "No space left on device" in message


@pytest.mark.parametrize("shading_system", [True, False])
def test_gpu_advice_says_native_renders_there(scene, capfd, lambert_dataset, shading_system):
    obj = scenes.top_down_scene(scene, resolution=16, samples=1)
    scene.cycles.device = "GPU"
    scene.cycles.shading_system = shading_system
    select_only(obj)
    capfd.readouterr()
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    said = capfd.readouterr().out
    assert "Use Cycles OSL" not in said, said
    assert "renders Native" in said and "GPU" in said, said
    assert not material.osl_would_help(scene)
    scene.cycles.device = "CPU"
    assert material.osl_would_help(scene) is (not shading_system)


def _coated_plane(scene, dataset, resolution=16):
    from ecoat import render

    obj = scenes.oblique_scene(scene, resolution=resolution, samples=1)
    render.add_point_light(scene, "key", (0.5, 0.2, 1.5), 50.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset)) == {"FINISHED"}
    return obj, obj.material_slots[0].material


@pytest.mark.parametrize("pack", ["present", "missing"])
@pytest.mark.parametrize("enabled", ["before", "after"])
def test_a_coated_file_opens_right_in_any_order(scene, tmp_path, monkeypatch, metallic_dataset, enabled, pack):
    """The extension enabled before the file is opened, or after it as Blender
    enables one (register() inside addon_utils' RestrictBlend, where bpy.data
    is out of reach), with the pack there or gone: the render is the one the
    file was saved with, bit for bit, never magenta; a missing pack is made in
    the background, not while the file opens."""
    import shutil
    from pathlib import Path

    import numpy as np
    from _bpy_restrict_state import RestrictBlend

    import ecoat
    from ecoat import render

    from conftest import read_exr

    _, mat = _coated_plane(scene, metallic_dataset)
    name = mat.name
    before = read_exr(render.render_still(scene, tmp_path / "before.exr"))
    blend = tmp_path / "handed-off.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if pack == "missing":  # the farm or another machine: neither the pack nor the cache
        old_pack = Path(mat.node_tree.nodes["ecoat_coating"].inputs["atlas0"].default_value).parent
        shutil.move(str(old_pack), str(tmp_path / "pack-gone"))
        monkeypatch.setenv("ECOAT_CACHE_DIR", str(tmp_path / "other-machine-cache"))
    if enabled == "after":
        ecoat.unregister()
        try:
            bpy.ops.wm.open_mainfile(filepath=str(blend))
        finally:
            with RestrictBlend():
                ecoat.register()
    else:
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        if pack == "missing":
            assert material.rebuilding(), "the open waited for the pack instead of making it in the background"
    after = read_exr(render.render_still(bpy.context.scene, tmp_path / "after.exr"))
    assert not material.rebuilding()
    script = bpy.data.materials[name].node_tree.nodes["ecoat_coating"]
    if pack == "missing":
        assert script.inputs["atlas0"].default_value.startswith(str(tmp_path / "other-machine-cache"))
    assert np.array_equal(before, after), "the reopened file renders otherwise (magenta?)"


def test_a_missing_packs_rebuild_shows_its_progress(scene, tmp_path, monkeypatch, metallic_dataset):
    """While a reopened file's missing pack is made in the background, the
    timer puts its progress in the status bar (the dataset's name and a
    percentage) and keeps polling; once it is done it says so and stops. (The
    status bar itself needs a window: the text is caught where it is set.)"""
    import re
    import shutil
    from pathlib import Path

    from ecoat import handlers

    _, mat = _coated_plane(scene, metallic_dataset)
    blend = tmp_path / "handed-off.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    old_pack = Path(mat.node_tree.nodes["ecoat_coating"].inputs["atlas0"].default_value).parent
    shutil.move(str(old_pack), str(tmp_path / "pack-gone"))
    monkeypatch.setenv("ECOAT_CACHE_DIR", str(tmp_path / "other-machine-cache"))
    shown: list[str | None] = []
    monkeypatch.setattr(handlers, "_status", shown.append)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert material.rebuilding()
    assert handlers._poll() == handlers.POLL_SECONDS
    said = rf"ecoat: packing the coatings again: {re.escape(metallic_dataset.name)} \d+%"
    assert shown and re.fullmatch(said, shown[-1]), shown
    material.finish_rebuilds(wait=True)
    assert handlers._poll() is None  # nothing left: the timer stops
    assert shown[-1] is None and not material.rebuilding()  # and the status bar is cleared


@pytest.mark.parametrize(
    ("shape", "warned"),
    [("square plane", False), ("plane scaled 2:1", True), ("uv sphere", True), ("default cube", False)],
)
def test_uv_stretch_is_measured_at_assignment(scene, capfd, lambert_dataset, shape, warned):
    """The ratio of the UV map's two axes' densities (area-weighted over the
    faces), said with the fix when above 1.5:1; Triplanar mapping says nothing."""
    if shape == "uv sphere":
        bpy.ops.mesh.primitive_uv_sphere_add()
    elif shape == "default cube":
        bpy.ops.mesh.primitive_cube_add()
    else:
        bpy.ops.mesh.primitive_plane_add()
    obj = bpy.context.active_object
    if shape == "plane scaled 2:1":
        obj.scale = (2.0, 1.0, 1.0)
        bpy.context.view_layer.update()
    select_only(obj)
    expected = {"square plane": 1.0, "plane scaled 2:1": 2.0, "default cube": 1.0}
    if shape in expected:
        assert material.uv_stretch(obj) == pytest.approx(expected[shape], abs=1e-6)
    capfd.readouterr()
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=1.0) == {"FINISHED"}
    said = capfd.readouterr().out
    assert ("stretches the flakes" in said) is warned, said
    if warned:
        assert "Triplanar" in said and f"'{obj.name}'" in said
    capfd.readouterr()
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), mapping="TRIPLANAR") == {"FINISHED"}
    assert "stretches the flakes" not in capfd.readouterr().out


def _grey_world(scene, strength=1.0):
    from ecoat import render

    world = bpy.data.worlds.new("grey studio")
    background = render.node_tree(world).nodes["Background"]
    background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    background.inputs["Strength"].default_value = strength
    scene.world = world


@pytest.mark.render
@pytest.mark.parametrize("quality", ["MEASURED", "NATIVE"])
def test_a_red_tint_makes_every_part_redder(scene, tmp_path, quality):
    """A red tint (1, .35, .35) on a car paint under a white world and a key
    light, a plane seen from 45 degrees out to grazing: the ratio red/green
    rises in every part, the grazing rows (the clear coat's Fresnel there
    dominates) and the key's highlight included, never towards teal-grey.
    Tolerance: per-pixel noise at 8 samples (same seed both renders): 98% of
    the lit pixels, and each region's mean ratios r/g and r/b by at least 3%."""
    import numpy as np

    from ecoat import render

    from conftest import ROOT, read_exr

    obj = scenes.oblique_scene(scene, resolution=48, samples=8)
    _grey_world(scene)
    render.add_point_light(scene, "key", (0.0, 1.0, 1.2), 60.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(ROOT / "build" / "samples" / "utp.exr")) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.quality = quality
    plain = read_exr(render.render_still(scene, tmp_path / "plain.exr"))
    mat.ecoat.tint = (1.0, 0.35, 0.35)
    tinted = read_exr(render.render_still(scene, tmp_path / "tinted.exr"))
    lit = plain[..., 1] > 1e-3
    assert lit.mean() > 0.9
    gain = (tinted[..., 0] / np.maximum(tinted[..., 1], 1e-9)) / (plain[..., 0] / np.maximum(plain[..., 1], 1e-9))
    print(f"{quality}: r/g gain min {gain[lit].min():.3f}, 2nd percentile {np.percentile(gain[lit], 2):.3f}")
    assert np.mean(gain[lit] > 1.0) >= 0.98
    row, column = np.unravel_index(np.argmax(plain.sum(axis=2)), lit.shape)
    regions = {  # rows from the bottom: the top rows look out to the horizon
        "grazing": (slice(40, 48), slice(None)),
        "middle": (slice(8, 40), slice(None)),
        "highlight": (slice(max(row - 2, 0), row + 3), slice(max(column - 2, 0), column + 3)),
    }
    for name, region in regions.items():
        before, after = plain[region].reshape(-1, 3).mean(axis=0), tinted[region].reshape(-1, 3).mean(axis=0)
        print(f"{quality} {name}: {np.round(before, 4)} -> {np.round(after, 4)}")
        assert after[0] / after[1] > 1.03 * before[0] / before[1], name
        assert after[0] / after[2] > 1.03 * before[0] / before[2], name


def _lattice_correlation(image, period: int) -> float:
    """The largest autocorrelation of the image's relative brightness (over a
    31-px box blur, which takes out the light's falloff) at the tile
    lattice's lags: (T, 0), (0, T), (T, T), (T, -T), (2T, 0), (0, 2T). 1 is
    a tile repeated as it is, 0 no trace of the lattice."""
    import numpy as np

    g = image.mean(axis=2)
    k = 15
    c = np.cumsum(np.cumsum(np.pad(g, k, mode="reflect"), axis=0), axis=1)
    blur = (c[2 * k :, 2 * k :] - c[: -2 * k, 2 * k :] - c[2 * k :, : -2 * k] + c[: -2 * k, : -2 * k]) / (4 * k * k)
    h = g / np.maximum(blur[: g.shape[0], : g.shape[1]], 1e-9) - 1.0
    h -= h.mean()
    spectrum = np.fft.fft2(h)
    ac = np.real(np.fft.ifft2(spectrum * np.conj(spectrum)))
    ac /= ac[0, 0]
    t = period
    return max(
        ac[dy % g.shape[0], dx % g.shape[1]] for dy, dx in ((t, 0), (0, t), (t, t), (t, -t), (2 * t, 0), (0, 2 * t))
    )


@pytest.mark.render
@pytest.mark.parametrize("quality", ["MEASURED", "NATIVE"])
def test_randomized_tiles_leave_no_lattice_at_any_tile_size(scene, tmp_path, quality):
    """Renders of the car paint under a sun at 10, 20 and 40 px per tile
    (4 samples): the tiles as they are repeat (at 10 px, lattice
    correlation above 0.3, the control), randomized they leave none (below
    0.08; measured 0.014 to 0.046 at 8 samples)."""
    from ecoat import render

    from conftest import ROOT, read_exr

    obj = scenes.top_down_scene(scene, resolution=120, samples=4)
    scene.cycles.filter_width = 1.5
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy, sun.rotation_euler = 3.0, (0.5, 0.3, 0.0)
    scene.collection.objects.link(sun)
    select_only(obj)
    dataset = ROOT / "build" / "samples" / "utp.exr"
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=12.0) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.quality = quality
    for pixels in (10, 20, 40):
        mat.ecoat.tiles_per_uv = 120 / pixels
        found = {}
        for randomize in (False, True) if pixels == 10 else (True,):
            mat.ecoat.randomize = randomize
            image = read_exr(render.render_still(scene, tmp_path / f"{pixels}-{randomize}.exr"))
            found[randomize] = _lattice_correlation(image, pixels)
        print(f"{quality} at {pixels} px per tile: lattice correlation {found}")
        if False in found:
            assert found[False] > 0.3, "the control: a tile repeated as it is must show"
        assert found[True] < 0.08


def _stripes(path, cycles: int = 2, size: int = 64):
    """An image of `cycles` cosine stripes across u (constant along v), 0 to
    1: a tile of one direction, whose orientation in a render tells how the
    tiles were turned."""
    import math

    import numpy as np

    image = bpy.data.images.new("stripes", size, size, float_buffer=True)
    u = (np.arange(size) + 0.5) / size
    row = 0.5 + 0.5 * np.cos(2.0 * math.pi * cycles * u)
    rgba = np.ones((size, size, 4), dtype=np.float32)
    rgba[..., :3] = row[None, :, None]
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw, image.file_format = str(path), "OPEN_EXR"
    image.save()
    bpy.data.images.remove(image)
    return path


def _orientation_coherence(image) -> float:
    """How much of the image's structure runs one way: |sum P e^(2i theta)| /
    sum P over its power spectrum P at 1/32 to 1/2 cycles per px (theta the
    frequency's direction; a 31-px box blur's relative brightness first, as
    _lattice_correlation). 1: stripes of one direction only, 0: every
    direction alike (a field of N independent patches of random direction
    gives about 1/sqrt(N))."""
    import numpy as np

    g = image.mean(axis=2)
    k = 15
    c = np.cumsum(np.cumsum(np.pad(g, k, mode="reflect"), axis=0), axis=1)
    blur = (c[2 * k :, 2 * k :] - c[: -2 * k, 2 * k :] - c[2 * k :, : -2 * k] + c[: -2 * k, : -2 * k]) / (4 * k * k)
    h = g / np.maximum(blur[: g.shape[0], : g.shape[1]], 1e-9) - 1.0
    power = np.abs(np.fft.fft2(h - h.mean())) ** 2
    fy, fx = np.fft.fftfreq(g.shape[0])[:, None], np.fft.fftfreq(g.shape[1])[None, :]
    band = (np.hypot(fx, fy) >= 1 / 32) & (np.hypot(fx, fy) <= 0.5)
    theta = np.arctan2(fy, fx)
    return float(abs((power * np.exp(2j * theta))[band].sum()) / power[band].sum())


@pytest.mark.render
@pytest.mark.parametrize("quality", ["MEASURED", "NATIVE"])
@pytest.mark.parametrize("representation", ["bivariate-isotropic", "anisotropic"])
def test_randomized_tiles_point_every_way_where_the_data_allow(scene, tmp_path, quality, representation):
    """The tile coordinates each path computes, seen through a tile of
    stripes along v (2 per tile; 16 px per tile, 128 px, ~256 cells): in
    Measured the pack's texel pattern, which the fitted Diffuse follows, lit
    by an emitting plane the shader's own light loop does not see (its
    emission is then 0); in Native the flake colour's Image Texture node as
    an Emission. Half turns kept every cell's stripes upright (orientation
    coherence 0.87 in Measured, 0.83 in Native): the tile's own motifs aligned from
    cell to cell, the twill of issue 28. Data without azimuths (bivariate
    isotropic) now turn by any angle and mirror: below 0.25 (measured 0.03 in
    Measured, 0.05 in Native; about 1/sqrt(256 cells) expected). Data with azimuths (anisotropic)
    keep their grain: above 0.5 (measured 0.63 to 0.71, the irregular
    cells' borders taking the rest)."""
    import numpy as np

    from ecoat import render

    from conftest import read_exr, run_ecoat

    dataset = tmp_path / f"lambert-{representation}.exr"
    made = run_ecoat(
        *f"--log-level warning synth --preset lambert --representation {representation} --tile-size 8".split(),
        *("--out", str(dataset)),
    )
    assert made.returncode == 0, made.stderr
    obj = scenes.top_down_scene(scene, resolution=128, samples=1 if quality == "NATIVE" else 16)
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=8.0) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.quality = quality
    mat.ecoat.randomize = True
    mat.ecoat.filter_lookups = False  # point reads of the pattern: its stripes as they are
    stripes = _stripes(tmp_path / "stripes.exr")
    tree = mat.node_tree
    if quality == "MEASURED":
        tree.nodes[material.SCRIPT_NODE].inputs["pattern"].default_value = str(stripes)
        bpy.ops.mesh.primitive_plane_add(size=20.0, location=(0.0, 0.0, 4.0))  # behind the camera
        lamp = bpy.context.active_object
        lamp.rotation_euler = (np.pi, 0.0, 0.0)  # facing down
        glow = bpy.data.materials.new("glow")
        glow_tree = render.node_tree(glow)
        glow_tree.nodes.clear()
        emission = glow_tree.nodes.new("ShaderNodeEmission")
        emission.inputs["Strength"].default_value = 1.0
        out = glow_tree.nodes.new("ShaderNodeOutputMaterial")
        glow_tree.links.new(emission.outputs[0], out.inputs["Surface"])
        lamp.data.materials.append(glow)
    else:
        texture = tree.nodes[material.NATIVE_TEXTURES["flake_color"]]
        texture.image = bpy.data.images.load(str(stripes))
        texture.image.colorspace_settings.name = "Non-Color"
        emission = tree.nodes.new("ShaderNodeEmission")
        tree.links.new(texture.outputs["Color"], emission.inputs["Color"])
        tree.links.new(emission.outputs[0], tree.nodes[material.OUTPUT_NODE].inputs["Surface"])
    image = read_exr(render.render_still(scene, tmp_path / "cells.exr"))
    assert image.mean() > 0.05, "the stripes must be lit"
    coherence = _orientation_coherence(image)
    print(f"{quality} {representation}: orientation coherence {coherence:.3f}")
    if representation == "anisotropic":
        assert coherence > 0.5, "data with azimuths keep their grain"
    else:
        assert coherence < 0.25, "the tile's stripes must point every way"


def test_native_randomize_draws_turn_and_shift_independently(scene, tmp_path, lambert_dataset):
    """The Native nodes' own draws of each cell, rendered by Cycles (an
    Emission of the cell's White Noise on the material's output: one point
    sample per pixel, ~1000 cells): a cell's turn tells nothing of its shift
    (|correlation| < 0.2; the sampling error of 1000 cells is about 0.03),
    and its draws are uniform in [0, 1) (each mean within 0.05 of 1/2)."""
    import numpy as np

    from ecoat import render

    from conftest import read_exr

    obj = scenes.top_down_scene(scene, resolution=128, samples=1)
    scene.cycles.shading_system = False
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset), tiles_per_uv=16.0) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.quality = "NATIVE"
    tree = mat.node_tree
    noise = next(n for n in tree.nodes if n.type == "TEX_WHITE_NOISE")
    emission = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(noise.outputs["Color"], emission.inputs["Color"])  # (r, r_u, r_v)
    tree.links.new(emission.outputs[0], tree.nodes[material.OUTPUT_NODE].inputs["Surface"])
    values = read_exr(render.render_still(scene, tmp_path / "cells.exr")).reshape(-1, 3)
    cells = np.unique(np.round(values, 6), axis=0)  # one row per cell: its draws
    assert len(cells) > 500, len(cells)
    for name, column in (("u", 1), ("v", 2)):
        r = np.corrcoef(cells[:, 0], cells[:, column])[0, 1]
        print(f"correlation of the turn and the {name} shift over {len(cells)} cells: {r:+.3f}")
        assert abs(r) < 0.2, name
    assert np.all(np.abs(cells.mean(axis=0) - 0.5) < 0.05), cells.mean(axis=0)


@pytest.mark.render
@pytest.mark.parametrize("quality", ["MEASURED", "NATIVE"])
def test_no_specks_without_the_denoiser(tmp_path, metallic_dataset, quality):
    """The demo scene (curved panel, key and rim lamps, dim world, floor) at
    128 x 72 px, 32 samples, no denoiser: no channel below zero (tolerance
    0), none NaN, and along the highlight (where the 5 x 5 neighbourhood's
    median luminance is above a tenth of the brightest median) no pixel
    below 2% of its neighbourhood's median: a zero-energy speck, not a dark
    flake (the base and the coat light every pixel there)."""
    import importlib.util

    import numpy as np
    from numpy.lib.stride_tricks import sliding_window_view

    from ecoat import render

    from conftest import ROOT, read_exr

    spec = importlib.util.spec_from_file_location("ecoat_sample_demo_scene", ROOT / "samples" / "demo_scene.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    scene = demo.build_scene(str(metallic_dataset), "coating", (128, 72), 32, quality)
    scene.cycles.use_denoising = False
    image = read_exr(render.render_still(scene, tmp_path / "demo.exr"))
    assert int(np.isnan(image).sum()) == 0
    assert float(image.min()) >= 0.0, f"a pixel at {image.min():.4g}"
    luminance = image @ np.array([0.2126, 0.7152, 0.0722])
    median = np.median(sliding_window_view(np.pad(luminance, 2, mode="edge"), (5, 5)), axis=(2, 3))
    highlight = median > 0.1 * median.max()
    assert highlight.sum() > 50, "the highlight is too small to judge"
    specks = highlight & (luminance < 0.02 * median)
    print(f"{quality}: {highlight.sum()} highlight pixels, {specks.sum()} specks, lowest {image.min():.4g}")
    assert specks.sum() == 0, f"specks at {np.argwhere(specks)[:5].tolist()}"


def test_library_previews_are_exposed_like_a_product_shot(scene, tmp_path, metallic_dataset):
    """`ecoat thumbnail`'s PNG puts the data's 99th percentile at white (its
    glints), so its sphere is nearly black; the preview the library shows
    has a mean of 0.35 to 0.6 of the 8-bit range over the whole square, and
    the coating's colour kept: the sphere's mean linear r/g and b/g as in the
    thumbnail's unclipped pixels, within 5%."""
    import numpy as np

    from ecoat import library, library_ui

    from conftest import ROOT

    def srgb_pixels(path):
        image = bpy.data.images.load(str(path), check_existing=False)
        try:
            px = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
            image.pixels.foreach_get(px)
        finally:
            bpy.data.images.remove(image)
        return px.reshape(-1, 4)[:, :3].astype(np.float64)

    for dataset in (ROOT / "build" / "samples" / "utp.exr", ROOT / "build" / "samples" / "polychromatic.exr"):
        thumbnail = library.make_thumbnail(dataset, cache=tmp_path / "thumbs")
        preview = library_ui.exposed_thumbnail(thumbnail)
        original, shown = srgb_pixels(thumbnail), srgb_pixels(preview)
        print(f"{dataset.name}: thumbnail mean {255 * original.mean():.0f}/255, preview {255 * shown.mean():.0f}/255")
        assert 0.35 <= shown.mean() <= 0.6
        keep = (original.max(axis=1) > 0.02) & (original.max(axis=1) < 0.99) & (shown.max(axis=1) < 0.99)
        a, b = (
            library_ui._srgb_to_linear(original[keep]).mean(axis=0),
            library_ui._srgb_to_linear(shown[keep]).mean(axis=0),
        )
        assert a[0] / a[1] == pytest.approx(b[0] / b[1], rel=0.05) and a[2] / a[1] == pytest.approx(
            b[2] / b[1], rel=0.05
        )
