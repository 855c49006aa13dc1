"""Every representation of the paper through the whole path (synth, pack,
add-on, OSL), compared pixel by pixel with `ecoat lookup` at the geometry that
Cycles itself reports for each pixel: a plane and a sphere, under a point light
and under a sun. PSNR >= 40 dB against the lookup."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from ecoat import render

import geometry
import scenes
from conftest import ALL_REPRESENTATIONS, as_looked_up, emission_only, psnr, read_exr, run_ecoat, select_only, synth_all

REPRESENTATIONS = ALL_REPRESENTATIONS
RESOLUTION = 48
TILES_PER_UV = 2.0
POINT = {"location": (0.45, 0.3, 1.3), "power": 40.0}
SUN = {"rotation": (math.radians(35), 0.0, math.radians(20)), "strength": 3.0}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    return synth_all(tmp_path_factory.mktemp("representations"), "metallic", tile=16, seed=7)


def _sphere(scene):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=0.9)
    obj = bpy.context.active_object
    for poly in obj.data.polygons:
        poly.use_smooth = True
    select_only(obj)
    return obj


def _scene(scene, shape: str):
    render.configure_cycles(scene, (RESOLUTION, RESOLUTION), 1, point_samples=True)
    render.black_world(scene)
    obj = _sphere(scene) if shape == "sphere" else scenes.plane(scene)
    if shape == "turned-plane":  # turned 30 degrees about its normal
        obj.rotation_euler = (0.0, 0.0, math.radians(30))
    render.add_camera(scene, (0.0, 0.0, 3.0), ortho_scale=scenes.PLANE_SIZE)
    return obj


def _add_sun(scene):
    data = bpy.data.lights.new("sun", "SUN")
    data.energy = SUN["strength"]
    data.angle = 0.0
    sun = bpy.data.objects.new("sun", data)
    sun.rotation_euler = SUN["rotation"]
    scene.collection.objects.link(sun)
    return sun


def _frame(geo):
    n = geo["normal"] / np.linalg.norm(geo["normal"], axis=2, keepdims=True).clip(1e-12)
    t = geo["tangent"] - np.sum(geo["tangent"] * n, axis=2, keepdims=True) * n
    t /= np.linalg.norm(t, axis=2, keepdims=True).clip(1e-12)
    return t, np.cross(n, t), n


def expected_image(dataset, geo, wi, irradiance_scale):
    """`ecoat lookup` at each pixel's directions, times the light's irradiance.
    `wi` (rows, cols, 3) towards the light, `irradiance_scale` (rows, cols)
    the irradiance on a surface facing the light."""
    t, b, n = _frame(geo)
    wv = np.zeros_like(wi)
    wv[..., 2] = 1.0  # the orthographic camera looks straight down

    def local(w):
        return np.stack([np.sum(w * t, axis=2), np.sum(w * b, axis=2), np.sum(w * n, axis=2)], axis=2)

    li, lv = local(wi), local(wv)
    cos_i = li[..., 2]
    lit = geo["mask"] & (cos_i > 0) & (lv[..., 2] > 0)
    uv = geo["uv"][..., :2] * TILES_PER_UV

    def angles(w):
        return np.degrees(np.arccos(np.clip(w[..., 2], -1, 1))), np.degrees(np.arctan2(w[..., 1], w[..., 0]))

    ti, pi = angles(li)
    tv, pv = angles(lv)
    rows = [
        f"{ti[k]:.8f} {pi[k]:.8f} {tv[k]:.8f} {pv[k]:.8f} {uv[k][0]:.8f} {uv[k][1]:.8f}"
        for k in zip(*np.nonzero(lit), strict=True)
    ]
    out = np.zeros(wi.shape)
    if rows:
        r = run_ecoat("lookup", "--dataset", str(dataset), stdin="\n".join(rows) + "\n")
        assert r.returncode == 0, r.stderr
        out[lit] = np.loadtxt(r.stdout.splitlines()).reshape(-1, 3) * (irradiance_scale * cos_i)[lit][:, None]
    return out


@pytest.mark.parametrize("shape", ["plane", "turned-plane", "sphere"])
@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_render_matches_lookup(scene, tmp_path, datasets, rep, shape):
    obj = _scene(scene, shape)
    geo = geometry.capture(scene, [obj], tmp_path)
    assert geo["mask"].sum() > RESOLUTION * RESOLUTION / 2

    light = render.add_point_light(scene, "point", POINT["location"], POINT["power"])
    assert bpy.ops.ecoat.assign_coating(filepath=str(datasets[rep]), tiles_per_uv=TILES_PER_UV) == {"FINISHED"}
    as_looked_up(bpy.context.active_object.material_slots[0].material)
    to_light = np.array(POINT["location"]) - geo["position"]
    d2 = np.sum(to_light**2, axis=2)
    wi = to_light / np.sqrt(d2)[..., None]
    expected = expected_image(datasets[rep], geo, wi, POINT["power"] / (4 * math.pi * d2))
    image = read_exr(render.render_still(scene, tmp_path / "point.exr"))
    value = psnr(image, expected)
    print(f"parity {rep} {shape} point: {value:.1f} dB")
    assert value >= 40.0, f"{rep} on a {shape} under a point light: {value:.1f} dB"

    bpy.data.objects.remove(light)
    sun = _add_sun(scene)
    assert bpy.ops.ecoat.refresh_lights() == {"FINISHED"}
    to_sun = np.array(sun.matrix_world.col[2][:3])  # the sun shines along its -Z
    wi = np.broadcast_to(to_sun / np.linalg.norm(to_sun), geo["position"].shape).copy()
    expected = expected_image(datasets[rep], geo, wi, np.full(d2.shape, SUN["strength"]))
    image = read_exr(render.render_still(scene, tmp_path / "sun.exr"))
    value = psnr(image, expected)
    print(f"parity {rep} {shape} sun: {value:.1f} dB")
    assert value >= 40.0, f"{rep} on a {shape} under a sun: {value:.1f} dB"


def test_anisotropic_glitter_turns_with_the_object(scene, tmp_path, datasets):
    """Turning plane, light and camera together by 30 degrees about the normal
    must give the same image: phi_h is measured in the surface's own frame."""
    images = []
    for angle in (0.0, 30.0):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        obj = _scene(scene, "plane")
        a = math.radians(angle)
        obj.rotation_euler = (0.0, 0.0, a)
        scene.camera.rotation_euler = (0.0, 0.0, a)
        x, y, z = POINT["location"]
        render.add_point_light(
            scene, "point", (x * math.cos(a) - y * math.sin(a), x * math.sin(a) + y * math.cos(a), z), POINT["power"]
        )
        assert bpy.ops.ecoat.assign_coating(filepath=str(datasets["anisotropic"]), tiles_per_uv=TILES_PER_UV) == {
            "FINISHED"
        }
        as_looked_up(bpy.context.active_object.material_slots[0].material)
        images.append(read_exr(render.render_still(scene, tmp_path / f"turned-{angle:.0f}.exr")))
    value = psnr(images[1], images[0])
    print(f"anisotropic turned by 30 degrees: {value:.1f} dB")
    assert value >= 40.0, f"turned scene differs: {value:.1f} dB"
    assert images[0].max() > 5 * np.median(images[0])


def test_a_grid_inside_the_clear_coat_renders_like_its_lookup(scene, tmp_path):
    """A dataset whose grid lies inside the coat (--refraction-ior): the shader
    refracts the directions as the C++ lookup does."""
    dataset = tmp_path / "refracted.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset metallic --representation bivariate-isotropic".split(),
        *"--refraction-ior 1.5 --step-theta-h 3 --step-theta-d 10 --tile-size 16 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr
    obj = _scene(scene, "sphere")
    geo = geometry.capture(scene, [obj], tmp_path)
    render.add_point_light(scene, "point", POINT["location"], POINT["power"])
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=TILES_PER_UV) == {"FINISHED"}
    as_looked_up(bpy.context.active_object.material_slots[0].material)
    to_light = np.array(POINT["location"]) - geo["position"]
    d2 = np.sum(to_light**2, axis=2)
    expected = expected_image(dataset, geo, to_light / np.sqrt(d2)[..., None], POINT["power"] / (4 * math.pi * d2))
    image = read_exr(render.render_still(scene, tmp_path / "refracted.exr"))
    value = psnr(image, expected)
    print(f"parity refracted grid: {value:.1f} dB")
    assert value >= 40.0


def test_refraction_is_the_same_for_every_light_of_a_shading_point(scene, tmp_path):
    """The refracting lookup must not change its caller's directions (OSL
    passes arguments by reference): one 200 W light renders as two 100 W
    lights at the same place, and an area light as two of half its power.
    Before the shader treated its inputs as read-only, the second light saw
    already-refracted directions and the means differed by 29%."""
    dataset = tmp_path / "refracted.exr"
    r = run_ecoat(
        *"--log-level warning synth --preset metallic --representation bivariate-isotropic".split(),
        *"--refraction-ior 1.5 --tile-size 8 --seed 2 --out".split(),
        str(dataset),
    )
    assert r.returncode == 0, r.stderr

    def shot(name, powers, kind):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        _scene(bpy.context.scene, "sphere")
        for k, power in enumerate(powers):
            if kind == "POINT":
                render.add_point_light(bpy.context.scene, f"{name}{k}", POINT["location"], power)
            else:
                light = bpy.data.objects.new(f"{name}{k}", bpy.data.lights.new(f"{name}{k}", "AREA"))
                light.data.energy, light.data.size = power, 0.6
                light.location = POINT["location"]
                bpy.context.scene.collection.objects.link(light)
        assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=TILES_PER_UV) == {"FINISHED"}
        as_looked_up(bpy.context.active_object.material_slots[0].material)
        # The emission alone: the shader's own lookups, deterministic (the
        # closures would add Cycles' sampling noise of each light).
        emission_only(bpy.context.active_object.material_slots[0].material.node_tree.nodes["ecoat_coating"])
        return read_exr(render.render_still(bpy.context.scene, tmp_path / f"{name}.exr"))

    for kind in ("POINT", "AREA"):
        one, two = shot(f"one-{kind}", [200.0], kind), shot(f"two-{kind}", [100.0, 100.0], kind)
        assert one.mean() > 1e-3, f"{kind}: nothing rendered"
        # The same strata and shadow rays for both lights: equal to float rounding.
        assert two.mean() == pytest.approx(one.mean(), rel=1e-4), kind
        assert np.abs(two - one).max() <= 1e-4 * max(one.max(), 1.0), kind
