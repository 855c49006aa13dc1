"""Calibration for every light type: the white Lambertian dataset through the
add-on renders as Cycles' own Diffuse BSDF (white) under the same light,
PSNR >= 40 dB. The reference is path traced by Cycles (many samples); the
coating, its fitted closures off so that the shader's emission carries all of
the data, integrates lights with extent over a stratified set of points,
jittered anew each camera sample."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from ecoat import render

import scenes
from conftest import ALL_REPRESENTATIONS, emission_only, psnr, read_exr, synth_all

REFERENCE_SAMPLES = 256
STRATA = 8
REPRESENTATIONS = ALL_REPRESENTATIONS


@pytest.fixture(scope="module")
def lambert_datasets(tmp_path_factory):
    """The white Lambertian in every representation (tiny tiles: it is uniform)."""
    return synth_all(tmp_path_factory.mktemp("lambert"), "lambert", tile=2)


def _light(scene, kind: str, **settings):
    data = bpy.data.lights.new(kind.lower(), kind)
    obj = bpy.data.objects.new(kind.lower(), data)
    for key, value in settings.items():
        target = obj if key in ("location", "rotation_euler", "scale") else data
        setattr(target, key, value)
    scene.collection.objects.link(obj)
    return obj


DOWN_TILTED = (math.radians(20), 0.0, math.radians(10))
LIGHTS = {
    "point": ("POINT", {"location": (0.7, 0.4, 1.5), "energy": 50.0, "shadow_soft_size": 0.0}),
    "point-soft-radius": ("POINT", {"location": (0.7, 0.4, 1.2), "energy": 50.0, "shadow_soft_size": 0.3}),
    "point-sphere": (
        "POINT",
        {"location": (0.7, 0.4, 1.2), "energy": 50.0, "shadow_soft_size": 0.3, "use_soft_falloff": False},
    ),
    "sun": (
        "SUN",
        {"rotation_euler": (math.radians(30), 0.0, math.radians(40)), "energy": 2.0, "angle": math.radians(8)},
    ),
    "spot": (
        "SPOT",
        {
            "location": (0.0, 0.3, 1.6),
            "rotation_euler": DOWN_TILTED,
            "energy": 150.0,
            "shadow_soft_size": 0.0,
            "spot_size": math.radians(50),
            "spot_blend": 0.4,
        },
    ),
    "area-square": (
        "AREA",
        {"location": (0.3, 0.2, 1.3), "rotation_euler": DOWN_TILTED, "energy": 60.0, "shape": "SQUARE", "size": 0.6},
    ),
    "area-rectangle": (
        "AREA",
        {
            "location": (0.3, 0.2, 1.3),
            "rotation_euler": DOWN_TILTED,
            "energy": 60.0,
            "shape": "RECTANGLE",
            "size": 0.9,
            "size_y": 0.3,
        },
    ),
    "area-disk": (
        "AREA",
        {"location": (0.3, 0.2, 1.3), "rotation_euler": DOWN_TILTED, "energy": 60.0, "shape": "DISK", "size": 0.6},
    ),
    "area-ellipse": (
        "AREA",
        {
            "location": (0.3, 0.2, 1.3),
            "rotation_euler": DOWN_TILTED,
            "energy": 60.0,
            "shape": "ELLIPSE",
            "size": 0.9,
            "size_y": 0.4,
            "scale": (1.0, 1.5, 1.0),
        },
    ),
}


@pytest.mark.parametrize("name", list(LIGHTS))
def test_lambert_matches_diffuse_bsdf(scene, tmp_path, lambert_datasets, name):
    """Each light type, each representation."""
    obj = scenes.oblique_scene(scene, resolution=32, samples=REFERENCE_SAMPLES)
    kind, settings = LIGHTS[name]
    _light(scene, kind, **settings)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    assert reference.max() > 0.02, "the light does not reach the plane"

    scene.cycles.samples = 1  # the coating integrates each light over STRATA x STRATA jittered points
    for rep in REPRESENTATIONS:
        assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_datasets[rep])) == {"FINISHED"}
        script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
        script.inputs["light_strata"].default_value = STRATA
        emission_only(script)
        coating = read_exr(render.render_still(scene, tmp_path / f"coating-{rep}.exr"))
        value = psnr(coating, reference)
        print(f"calibration {name} {rep}: {value:.1f} dB")
        assert value >= 40.0, f"{name}, {rep}: PSNR {value:.1f} dB against Cycles' Diffuse BSDF"


def test_animated_light_and_object_frame_by_frame(scene, tmp_path, lambert_dataset):
    """Keyframed light and plane: every frame still matches the Diffuse BSDF,
    and the frames differ (the drivers follow the animation)."""
    obj = scenes.oblique_scene(scene, resolution=24, samples=1)
    light = render.add_point_light(scene, "moving", (0.8, 0.0, 1.2), 40.0)
    for frame, light_x, plane_z in ((1, 0.8, 0.0), (8, -0.6, -0.3)):
        light.location = (light_x, 0.2, 1.4)
        light.keyframe_insert("location", frame=frame)
        obj.location = (0.0, 0.0, plane_z)
        obj.keyframe_insert("location", frame=frame)
    scenes.diffuse_white(obj)
    references = {}
    for frame in (1, 8):
        scene.frame_set(frame)
        references[frame] = read_exr(render.render_still(scene, tmp_path / f"diffuse-{frame}.exr"))
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    emission_only(obj.material_slots[0].material.node_tree.nodes["ecoat_coating"])
    for frame in (1, 8):
        scene.frame_set(frame)
        coating = read_exr(render.render_still(scene, tmp_path / f"coating-{frame}.exr"))
        value = psnr(coating, references[frame])
        print(f"animated frame {frame}: {value:.1f} dB")
        assert value >= 40.0, f"frame {frame}: {value:.1f} dB"
    assert psnr(references[8], references[1]) < 30.0


def test_eight_lights_of_every_type_at_once(scene, tmp_path, lambert_datasets):
    obj = scenes.oblique_scene(scene, resolution=32, samples=REFERENCE_SAMPLES)
    names = ["point", "point-soft-radius", "sun", "spot", "area-square", "area-rectangle", "area-disk", "area-ellipse"]
    for k, name in enumerate(names):
        kind, settings = LIGHTS[name]
        settings = dict(settings, energy=settings["energy"] / 4)
        # Apart from one another: Cycles' lights with extent block each
        # other's shadow rays where they overlap, the coating's do not.
        a = 2 * math.pi * k / len(names)
        if "location" in settings:
            settings["location"] = (1.1 * math.cos(a), 1.1 * math.sin(a), 1.4 + 0.1 * k)
        light = _light(scene, kind, **settings)
        light.name = f"{k}-{name}"
    scenes.diffuse_white(obj)
    # Eight lights share Cycles' samples: four times as many keep its noise
    # (about 41 dB at 256 samples) well below the tolerance.
    scene.cycles.samples = 4 * REFERENCE_SAMPLES
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    scene.cycles.samples = 1
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_datasets["bivariate-isotropic"])) == {"FINISHED"}
    script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    script.inputs["light_strata"].default_value = STRATA
    emission_only(script)
    assert all(script.inputs[f"light{i}_type"].default_value > 0 for i in range(8))
    coating = read_exr(render.render_still(scene, tmp_path / "coating.exr"))
    value = psnr(coating, reference)
    print(f"eight lights: {value:.1f} dB")
    assert value >= 40.0, f"eight lights: {value:.1f} dB"


def test_one_jittered_light_sample_per_camera_sample_converges(scene, tmp_path, lambert_dataset):
    """The default: one sample per light with extent per camera sample, its
    stratum jittered anew each time. At 256 camera samples an area light
    converges to Cycles' Diffuse BSDF (PSNR >= 40 dB), and at 4 samples it is
    noisier by about the square root of the sample ratio (RMSE more than 4x
    the 256-sample one's), so the jitter changes from sample to sample."""
    obj = scenes.oblique_scene(scene, resolution=32, samples=REFERENCE_SAMPLES)
    kind, settings = LIGHTS["area-square"]
    _light(scene, kind, **settings)
    scenes.diffuse_white(obj)
    reference = read_exr(render.render_still(scene, tmp_path / "diffuse.exr"))
    assert bpy.ops.ecoat.assign_coating(filepath=str(lambert_dataset)) == {"FINISHED"}
    script = obj.material_slots[0].material.node_tree.nodes["ecoat_coating"]
    assert script.inputs["light_strata"].default_value == 1
    emission_only(script)
    converged = read_exr(render.render_still(scene, tmp_path / "coating-256.exr"))
    scene.cycles.samples = 4
    noisy = read_exr(render.render_still(scene, tmp_path / "coating-4.exr"))
    assert psnr(converged, reference) >= 40.0, psnr(converged, reference)

    def rmse(a):
        return float(np.sqrt(((a - reference) ** 2).mean()))

    assert rmse(noisy) > 4.0 * rmse(converged), (rmse(noisy), rmse(converged))
