"""The denoiser keeps the flakes: OpenImageDenoise at Blender's default
settings, 16 samples, under an HDRI softbox, keeps at least 70% of the
flakes' local contrast (texel-scale standard deviation over the local mean,
a texel about a pixel) of a converged render without denoising."""

from __future__ import annotations

import bpy
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from test_world import hdri_world, softbox_hdri

import ecoat
from ecoat import render

import scenes
from conftest import read_exr, select_only


def _contrast(image: np.ndarray) -> float:
    """Standard deviation of each pixel over its 9 x 9 mean, inside the frame."""
    grey = image.mean(axis=2)
    local = sliding_window_view(np.pad(grey, 4, mode="edge"), (9, 9)).mean(axis=(2, 3))
    return float((grey / np.maximum(local, 1e-6))[8:-8, 8:-8].std())


def _shot(tmp_path, dataset, hdri, samples: int, denoise: bool) -> np.ndarray:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not hasattr(bpy.types, "ECOAT_OT_assign_coating"):
        ecoat.register()
    scene = bpy.context.scene
    obj = scenes.top_down_scene(scene, resolution=64, samples=samples)
    scene.cycles.filter_width = 1.5
    scene.cycles.use_denoising = denoise  # OpenImageDenoise, Blender's default settings
    hdri_world(scene, hdri, rotation=(0.0, 0.9, 0.3))
    select_only(obj)
    assert bpy.ops.ecoat.assign_coating(filepath=str(dataset), tiles_per_uv=1.0) == {"FINISHED"}
    return read_exr(render.render_still(scene, tmp_path / f"shot-{samples}-{denoise}.exr"))


def test_the_denoiser_keeps_the_flakes(tmp_path, metallic_dataset):
    hdri = softbox_hdri(tmp_path / "softbox.exr")
    converged = _contrast(_shot(tmp_path, metallic_dataset, hdri, 256, False))
    denoised = _contrast(_shot(tmp_path, metallic_dataset, hdri, 16, True))
    kept = denoised / converged
    print(f"flake contrast: denoised at 16 samples {denoised:.3f}, converged {converged:.3f}, kept {kept:.0%}")
    assert converged > 0.2, "no flakes to keep"
    assert denoised >= 0.7 * converged
