"""Native (Cycles' own closures with textures, SVM, the kernel GPUs run)
against Measured (the OSL shader, the reference) on a coated panel whose
texels are about a pixel each, under a point light and a dim world."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from ecoat import render

import scenes
from conftest import psnr, read_exr, select_only

RESOLUTION = 64
TILE = 16
SAMPLES = 64


def local_contrast(image: np.ndarray, radius: int = 4) -> float:
    """The flakes' contrast: the std of luminance after its local mean (a box
    of 2 radius + 1 pixels) is removed, over the mean luminance."""
    lum = image @ np.array([0.2126, 0.7152, 0.0722])
    pad = np.pad(lum, radius, mode="reflect")
    k = 2 * radius + 1
    c = np.cumsum(np.cumsum(np.pad(pad, ((1, 0), (1, 0))), axis=0), axis=1)
    box = (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / (k * k)
    return float(np.std(lum - box) / max(np.mean(lum), 1e-12))


def panel(scene, dataset, quality: str):
    obj = scenes.top_down_scene(scene, resolution=RESOLUTION, samples=SAMPLES)
    world = scene.world
    background = world.node_tree.nodes["Background"]
    background.inputs["Color"].default_value = (0.02, 0.02, 0.02, 1.0)
    background.inputs["Strength"].default_value = 1.0
    render.add_point_light(scene, "light", (0.6, 0.4, 1.6), 60.0)
    select_only(obj)
    # A texel a pixel: RESOLUTION px over TILE-texel tiles.
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=RESOLUTION / TILE) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.randomize = False
    mat.ecoat.quality = quality
    return mat


# Coatings the bound holds for: a flake of data that know azimuths, and an
# isotropic one. docs/native.md lists where it does not yet (the metallic
# preset bivariate isotropic: 29.1 dB; as a BTF: 29.3 dB).
@pytest.mark.parametrize("preset, representation", [("metallic", "anisotropic"), ("utp", "bivariate-isotropic")])
def test_native_keeps_the_measured_look(scene, tmp_path, preset, representation):
    """Native at least 30 dB PSNR against Measured over the panel (64 samples
    each, no denoising), keeping at least 70% of Measured's flake contrast
    (seen: 32.8 dB and 83% for the anisotropic metallic, 34.9 dB and 102% for
    utp)."""
    from conftest import run_ecoat

    dataset = tmp_path / f"{preset}.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset".split(),
        preset,
        "--representation",
        representation,
        *f"--tile-size {TILE} --seed 3 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr
    panel(scene, dataset, "MEASURED")
    measured = read_exr(render.render_still(scene, tmp_path / "measured.exr"))
    scene = bpy.context.scene
    mat = [m for m in bpy.data.materials if m.ecoat.dataset][0]
    mat.ecoat.quality = "NATIVE"
    scene.cycles.shading_system = False  # SVM: what GPUs compile
    native = read_exr(render.render_still(scene, tmp_path / "native.exr"))
    value = psnr(native, measured)
    kept = local_contrast(native) / local_contrast(measured)
    print(
        f"{preset} {representation}: Native against Measured {value:.1f} dB; mean {native.mean():.4f} against "
        f"{measured.mean():.4f}; flake contrast {local_contrast(native):.3f} against {local_contrast(measured):.3f} "
        f"({kept:.0%})"
    )
    assert value >= 30.0
    assert kept >= 0.7


def _ggx(alpha, wi, wv):
    """Cycles' Glossy BSDF D G2 / (4 cos_i cos_o) (GGX, height-correlated
    Smith, no Fresnel) for unit directions in a frame whose normal is +z."""
    a2 = alpha * alpha
    h = wi + wv
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    ci, co = wi[..., 2], wv[..., 2]
    d = a2 / (np.pi * (1 + (a2 - 1) * h[..., 2] ** 2) ** 2)

    def lam(c):
        c = np.clip(c, 1e-9, 1.0)
        return 0.5 * (np.sqrt(1 + a2 * (1 - c * c) / (c * c)) - 1)

    out = d / (1 + lam(ci) + lam(co)) / (4 * np.clip(ci, 1e-9, None) * np.clip(co, 1e-9, None))
    return np.where((ci > 0) & (co > 0), out, 0.0)


def _beckmann(alpha, wi, wv):
    """Cycles' Glossy BSDF D G2 / (4 cos_i cos_o) with the Beckmann
    distribution (height-correlated Smith with Cycles' rational Lambda, no
    Fresnel) for unit directions in a frame whose normal is +z."""
    a2 = alpha * alpha
    h = wi + wv
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    ci, co, c2 = wi[..., 2], wv[..., 2], h[..., 2] ** 2
    d = np.exp(-(1 - c2) / (c2 * a2)) / (np.pi * a2 * c2 * c2)

    def lam(c):
        c = np.clip(c, 1e-9, 1.0)
        a = 1.0 / np.sqrt(np.maximum(a2 * (1 - c * c) / (c * c), 1e-30))
        return np.where(a > 1.6, 0.0, ((0.396 * a - 1.259) * a + 1.0) / ((2.181 * a + 3.535) * a))

    out = d / (1 + lam(ci) + lam(co)) / (4 * np.clip(ci, 1e-9, None) * np.clip(co, 1e-9, None))
    return np.where((ci > 0) & (co > 0), out, 0.0)


def _pixels(image) -> np.ndarray:
    w, h = image.size
    px = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[:, :, :3].astype(np.float64)


def test_native_renders_its_formula(scene, tmp_path, metallic_dataset):
    """Native under a point light, the world black, seen straight down: each
    pixel is what the pack's textures say, worked out here in numpy from the
    texture files (the flake: c D_n G2_n / (4 (n.wv) wi.z), n the texel's
    normal, D and G2 those of the distribution the pack names: Beckmann for
    these bivariate isotropic data; the base lobes times the view table; no coat: its weight is
    zeroed): at least 35 dB PSNR over the panel (seen: 100.8 dB, the same
    numbers in float)."""
    from ecoat import material

    obj = scenes.top_down_scene(scene, resolution=RESOLUTION, samples=4)
    light = np.array((0.6, 0.4, 1.6))
    render.add_point_light(scene, "light", tuple(light), 60.0)
    select_only(obj)
    tile = 32  # the metallic_dataset fixture's
    tiles = RESOLUTION / tile
    assert bpy.ops.ecoat.assign_coating(filepath=str(metallic_dataset), tiles_per_uv=tiles) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.randomize = False
    mat.ecoat.quality = "NATIVE"
    nodes = mat.node_tree.nodes
    nodes[material.NATIVE_COAT].inputs["Coat Weight"].default_value = 0.0
    image = read_exr(render.render_still(scene, tmp_path / "native.exr"))

    tex = {k: _pixels(nodes[name].image) for k, name in material.NATIVE_TEXTURES.items()}
    kd = np.array(nodes[material.NATIVE_BASE["diffuse_albedo"]].outputs[0].default_value[:3])
    ks = np.array(nodes[material.NATIVE_BASE["glossy_color"]].outputs[0].default_value[:3])
    rough = nodes[material.NATIVE_BASE["glossy_roughness"]].outputs[0].default_value
    view = tex["view_color"][0, 0]  # facing 0: the camera on the normal
    centres = np.array([(x, y, 0.0) for x, y in scenes.pixel_centres(RESOLUTION)])
    to_light = light - centres
    d2 = (to_light**2).sum(axis=1)
    wi = to_light / np.sqrt(d2)[:, None]
    wv = np.tile([0.0, 0.0, 1.0], (len(centres), 1))
    uv = (centres[:, :2] + 1.0) / 2.0 * tiles
    texel = np.floor((uv - np.floor(uv)) * tile).astype(int)
    n = tex["flake_normal"][texel[:, 1], texel[:, 0]] * 2 - 1
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = tex["flake_color"][texel[:, 1], texel[:, 0]]
    a = tex["flake_roughness"][texel[:, 1], texel[:, 0], 0] ** 2
    # The flake in its own frame: any tangent, GGX is isotropic.
    t = np.cross(np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]]), n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)

    def local(w):
        return np.stack([(w * t).sum(1), (w * b).sum(1), (w * n).sum(1)], axis=1)

    li, lv = local(wi), local(wv)
    lobe = _beckmann if nodes[material.NATIVE_FLAKES].distribution == "BECKMANN" else _ggx
    flake = np.array([lobe(a[k], li[k], lv[k]) for k in range(len(a))]) * li[:, 2] / wi[:, 2]
    base = kd / np.pi + ks * _ggx(rough * rough, wi, wv)[:, None]
    f = base * view + c * flake[:, None]
    expected = (f * (60.0 / (4 * np.pi * d2) * wi[:, 2])[:, None]).reshape(RESOLUTION, RESOLUTION, 3)
    value = psnr(image, expected)
    print(f"Native against its formula: {value:.1f} dB; mean {image.mean():.4f} against {expected.mean():.4f}")
    assert value >= 35.0


def test_denoiser_keeps_the_native_flakes(scene, tmp_path):
    """OpenImageDenoise at 16 samples (Blender's defaults: albedo and normal
    guides, prefilter Accurate) keeps at least 90% of the flakes' contrast of
    Native at 64 samples undenoised, a texel two pixels wide: Native's
    closures write the flakes into the albedo pass the denoiser is guided by
    (measured 99.6%; at one pixel a texel 65%: the denoiser takes one-pixel
    glints for noise, docs/native.md)."""
    from conftest import run_ecoat

    dataset = tmp_path / "metallic.exr"
    args = f"--log-level warning synth --preset metallic --representation anisotropic --tile-size {TILE} --seed 3"
    assert run_ecoat(*args.split(), "--out", str(dataset)).returncode == 0
    mat = panel(scene, dataset, "NATIVE")
    mat.ecoat.tiles_per_uv = RESOLUTION / (2 * TILE)
    scene.cycles.shading_system = False
    reference = read_exr(render.render_still(scene, tmp_path / "reference.exr"))
    scene.cycles.samples = 16
    scene.cycles.use_denoising = True
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.cycles.denoising_input_passes = "RGB_ALBEDO_NORMAL"
    scene.cycles.denoising_prefilter = "ACCURATE"
    denoised = read_exr(render.render_still(scene, tmp_path / "denoised.exr"))
    kept = local_contrast(denoised) / local_contrast(reference)
    print(
        f"OIDN at 16 samples: flake contrast {local_contrast(denoised):.3f}, "
        f"64 undenoised {local_contrast(reference):.3f} ({kept:.0%})"
    )
    assert kept >= 0.9


GRAZING = (10.0, 30.0, 50.0, 65.0, 75.0)


def _grazing_sweep(scene, mat, light, weights, tmp_path, tag: str) -> list[float]:
    """Native's mean luminance over Measured's with the light at each of GRAZING."""
    import math

    ratios = []
    for theta in GRAZING:
        t = math.radians(theta)
        light.location = (4.0 * math.sin(t), 0.0, 4.0 * math.cos(t))
        means = []
        for quality, osl in (("MEASURED", True), ("NATIVE", False)):
            mat.ecoat.quality = quality
            scene.cycles.shading_system = osl
            image = read_exr(render.render_still(scene, tmp_path / f"{tag}-{quality}-{theta:.0f}.exr"))
            means.append(float((image @ weights).mean()))
        ratios.append(means[1] / means[0])
    print(
        f"grazing sweep utp, {tag}, Native over Measured:",
        ", ".join(f"{t:.0f} deg {r:.2f}" for t, r in zip(GRAZING, ratios, strict=True)),
    )
    return ratios


def test_native_under_grazing_light(scene, tmp_path):
    """utp (bivariate isotropic) under a point light at theta_i (4 m from the
    panel's centre, azimuth 0), Native's mean luminance over Measured's at
    each of 10 to 75 degrees (16 samples, a mean over 64 x 64 px), seen
    straight down and at 60 degrees by an orthographic camera on -y (the
    light's azimuth 90 degrees from the view's): within 0.6 to 1.6 at every
    angle (seen: 0.82 to 0.89 straight down, 0.81 to 1.16 at 60 degrees;
    with GGX flakes, before they were Beckmann for isotropic data, 0.75 to
    0.81 and 0.80 to 7.01: docs/native.md, "Where Native is off"). The C++
    proxy is NativeFit.GrazingLightSweep."""
    import math

    from conftest import run_ecoat

    dataset = tmp_path / "utp.exr"
    args = f"--log-level warning synth --preset utp --representation bivariate-isotropic --tile-size {TILE} --seed 3"
    assert run_ecoat(*args.split(), "--out", str(dataset)).returncode == 0
    obj = scenes.top_down_scene(scene, resolution=RESOLUTION, samples=16)
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=RESOLUTION / TILE) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.randomize = False
    light = render.add_point_light(scene, "light", (0.0, 0.0, 4.0), 400.0)
    weights = np.array([0.2126, 0.7152, 0.0722])
    ratios = _grazing_sweep(scene, mat, light, weights, tmp_path, "straight down")
    t = math.radians(60.0)
    render.add_camera(scene, (0.0, -3.0 * math.sin(t), 3.0 * math.cos(t)), rotation=(t, 0.0, 0.0), ortho_scale=1.0)
    oblique = _grazing_sweep(scene, mat, light, weights, tmp_path, "seen at 60 deg")
    for view, values in (("straight down", ratios), ("at 60 degrees", oblique)):
        for theta, ratio in zip(GRAZING, values, strict=True):
            assert 0.6 <= ratio <= 1.6, f"{view}, theta_i {theta}: {ratio:.2f}"
