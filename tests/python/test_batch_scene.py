"""What the batch's Blender side (batch_render.py) does to the scene before a
frame renders, in this process: a coating override keeps the shot's settings
and leaves the selection and the active object alone; a turntable turns in
place at a constant speed. Nothing here renders."""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import pytest

from ecoat import batch_render
from ecoat.batch_job import OptionError

import scenes
from conftest import select_only


@pytest.fixture
def shot(scene, lambert_dataset):
    """A shot whose coating has settings of its own: randomized tiles, an
    exposure of +1 stop, a tint, 7 tiles per UV unit."""
    scenes.coated_shot(scene, lambert_dataset, tiles_per_uv=7.0)
    mat = bpy.data.objects["Plane"].active_material
    mat.ecoat.randomize, mat.ecoat.exposure, mat.ecoat.tint = True, 1.0, (1.0, 0.5, 0.25)
    return scene


def test_a_coating_override_keeps_the_shots_settings_and_the_selection(shot, metallic_dataset):
    plane, key = bpy.data.objects["Plane"], bpy.data.objects["key"]
    select_only(key)  # the artist's selection: the light, not the coated plane
    old = plane.active_material
    batch_render.override_coating(shot, str(metallic_dataset), [])
    mat = plane.active_material
    assert mat != old and Path(mat.ecoat.dataset).name == metallic_dataset.name
    assert mat.ecoat.randomize and mat.ecoat.exposure == pytest.approx(1.0)
    assert tuple(mat.ecoat.tint) == pytest.approx((1.0, 0.5, 0.25))
    assert mat.ecoat.tiles_per_uv == pytest.approx(7.0) and mat.ecoat.mapping == "UV"
    # Before: the override selected each mesh and made it active to run the operator.
    assert [o.name for o in bpy.context.selected_objects] == ["key"]
    assert bpy.context.view_layer.objects.active == key


def test_an_override_by_an_unknown_material_or_mesh_is_refused(shot, metallic_dataset):
    with pytest.raises(OptionError, match="--materials: no material named nope"):
        batch_render.override_coating(shot, str(metallic_dataset), [], ["nope"])
    with pytest.raises(OptionError, match="--objects: no mesh named key"):
        batch_render.override_coating(shot, str(metallic_dataset), ["key"])


def test_a_turntable_turns_in_place_at_a_constant_speed(scene):
    """An object off the origin at z = 0.6: 3 frames turn it 0, 120 and 240
    degrees about the vertical through its origin; it never moves."""
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(1.0, 2.0, 0.6))
    cube = bpy.context.active_object
    cube.name = "Car"
    frames = batch_render.add_turntable(scene, "object:Car", 3)
    assert frames == [scene.frame_start + k for k in range(3)]
    for k, frame in enumerate(frames):
        scene.frame_set(frame)
        world = cube.matrix_world
        assert tuple(world.translation) == pytest.approx((1.0, 2.0, 0.6), abs=1e-6)  # before: z 1.2
        x_axis = world.to_3x3().col[0]
        angle = math.degrees(math.atan2(x_axis.y, x_axis.x)) % 360.0
        assert angle == pytest.approx(120.0 * k, abs=1e-3), (frame, angle)  # before: 0 / 93.3 / -93.3
        assert world.to_3x3().col[2].z == pytest.approx(1.0, abs=1e-6)  # about the vertical only
    with pytest.raises(OptionError, match="--turn: no light named 'Car'"):
        batch_render.add_turntable(scene, "light:Car", 3)
