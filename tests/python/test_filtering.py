"""Footprint-filtered lookups (issue 11): a tile smaller than a pixel blends
into its mean instead of aliasing, close up the texels stay as they are, and
the smooth magnification has no texel grid.

A distant tile is checked against its mean from the C++ lookup; close-up
renders against the same scene with point lookups (`filter_lookups` off)."""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Vector

from ecoat import render

import scenes
from conftest import emission_only, read_exr, run_ecoat


def _distant_plane(scene, dataset, tiles: float, resolution: int = 32):
    """The top-down plane, lit by a sun, `tiles` tiles across its width."""
    obj = scenes.top_down_scene(scene, resolution=resolution, samples=1)
    scene.cycles.filter_width = 1.5  # Cycles' default pixel filter: each sample its own point
    render.add_sun(scene, (0.5, 0.3, 0.0), 3.0)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=tiles) == {"FINISHED"}
    mat = obj.material_slots[0].material
    mat.ecoat.randomize = False
    mat.ecoat.stochastic_lookups = False  # the spatial filter alone, every sample
    return mat


def _render(scene, mat, path, samples: int, filtered: bool) -> np.ndarray:
    scene.cycles.samples = samples
    mat.ecoat.filter_lookups = filtered
    return read_exr(render.render_still(scene, path))


def _tile_mean_under_the_sun(dataset, sun, strength: float) -> np.ndarray:
    """What a pixel covering whole tiles shows, computed by the C++ lookup:
    the tile's mean BRDF (64 x 64 points) at the sun's and the top-down
    camera's directions, times cos(theta_i) and the sun's strength."""
    to_sun = np.array(sun.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))
    theta_i = math.degrees(math.acos(to_sun[2]))
    phi_i = math.degrees(math.atan2(to_sun[1], to_sun[0])) % 360.0
    n = 64
    queries = "".join(f"{theta_i} {phi_i} 0 0 {(x + 0.5) / n} {(y + 0.5) / n}\n" for y in range(n) for x in range(n))
    r = run_ecoat("lookup", "--dataset", str(dataset), stdin=queries)
    assert r.returncode == 0, r.stderr
    brdf = np.array([[float(t) for t in line.split()] for line in r.stdout.splitlines()])
    return brdf.mean(axis=0) * to_sun[2] * strength


def test_tiles_smaller_than_a_pixel_converge_in_a_few_samples(scene, tmp_path, metallic_dataset):
    """metallic's 32 px tiles, 2 tiles per pixel (64 texels per pixel), the
    measured part alone (emission only), 4 samples: with filtering every
    inner pixel is within 1% of the tile's mean from the C++ lookup; point
    lookups alias (every pixel centre falls on the same texel) and their RMSE
    is more than 10 times the filtered one's."""
    mat = _distant_plane(scene, metallic_dataset, tiles=64.0)
    emission_only(mat.node_tree.nodes["ecoat_coating"])
    want = _tile_mean_under_the_sun(metallic_dataset, bpy.data.objects["sun"], 3.0)
    inner = np.s_[2:-2, 2:-2]  # the plane's border pixels also see the black world
    filtered = _render(scene, mat, tmp_path / "filtered.exr", 4, filtered=True)[inner]
    point = _render(scene, mat, tmp_path / "point.exr", 4, filtered=False)[inner]
    assert np.abs(filtered / want - 1.0).max() < 0.01, np.abs(filtered / want - 1.0).max()

    def rmse(a):
        return float(np.sqrt(((a - want) ** 2).mean()))

    assert rmse(point) > 10.0 * rmse(filtered), (rmse(point), rmse(filtered))


def test_stochastic_lookups_average_to_the_interpolation(scene, tmp_path, metallic_dataset):
    """Stochastic Lookups read one image of the interpolation per sample,
    picked with the probability of its weight. On the distant plane (every
    pixel the filtered tile means of the same four images, emission only), 16
    samples: the pixels' mean is within 1% of the interpolated tile mean from
    the C++ lookup, while single pixels scatter around it (a relative standard
    deviation over 1%; reading every image, under 0.2%)."""
    mat = _distant_plane(scene, metallic_dataset, tiles=64.0)
    emission_only(mat.node_tree.nodes["ecoat_coating"])
    want = _tile_mean_under_the_sun(metallic_dataset, bpy.data.objects["sun"], 3.0)
    inner = np.s_[2:-2, 2:-2]
    scene.cycles.samples = 16
    mat.ecoat.stochastic_lookups = True
    picked = read_exr(render.render_still(scene, tmp_path / "stochastic.exr"))[inner].reshape(-1, 3)
    mat.ecoat.stochastic_lookups = False
    every = read_exr(render.render_still(scene, tmp_path / "every.exr"))[inner].reshape(-1, 3)
    assert np.abs(picked.mean(axis=0) / want - 1.0).max() < 0.01, (picked.mean(axis=0), want)
    spread = (picked.std(axis=0) / picked.mean(axis=0)).max()
    print(f"stochastic: mean {picked.mean(axis=0)} against {want}, spread {spread:.4f}")
    assert spread > 0.01, spread
    assert (every.std(axis=0) / every.mean(axis=0)).max() < 0.002


def test_close_up_texels_are_unchanged_by_the_filter(scene, tmp_path, metallic_dataset):
    """Two pixels per texel (a magnified tile): the filtered and point renders
    agree within 45 dB PSNR (the filter reads level 0 there), and Stochastic
    Lookups change nothing there (within 1e-6)."""
    from conftest import psnr

    mat = _distant_plane(scene, metallic_dataset, tiles=0.25, resolution=64)
    point = _render(scene, mat, tmp_path / "point.exr", 1, filtered=False)
    filtered = _render(scene, mat, tmp_path / "filtered.exr", 1, filtered=True)
    assert psnr(filtered, point) >= 45.0
    # Close up Stochastic Lookups read every image too (neighbouring images'
    # flakes differ, and one picked image would be noise): the same render.
    mat.ecoat.stochastic_lookups = True
    stochastic = _render(scene, mat, tmp_path / "stochastic.exr", 1, filtered=True)
    assert np.abs(stochastic - filtered).max() < 1e-6


def test_smooth_magnification_has_no_texel_grid(scene, tmp_path, metallic_dataset):
    """One whole tile over 128 px, 4 px per texel: bilinear has kinks at the
    texel edges, the smooth (bicubic) reconstruction does not. Its summed
    second differences are below 80% of bilinear's, and over the whole
    (periodic) tile the mean stays within 2%."""
    mat = _distant_plane(scene, metallic_dataset, tiles=1.0, resolution=128)
    scene.cycles.filter_width = 0.01
    linear = _render(scene, mat, tmp_path / "linear.exr", 1, filtered=True)
    mat.ecoat.magnification = "SMOOTH"
    smooth = _render(scene, mat, tmp_path / "smooth.exr", 1, filtered=True)

    def kinks(a):
        g = a.mean(axis=2)
        return float(np.abs(np.diff(g, n=2, axis=0)).sum() + np.abs(np.diff(g, n=2, axis=1)).sum())

    assert kinks(smooth) < 0.8 * kinks(linear), (kinks(smooth), kinks(linear))
    assert abs(smooth.mean() / linear.mean() - 1.0) < 0.02
