"""Render Paper Scene from Python in background Blender (tests/blender_scripts/paper_scene_run.py): the paper's
renderers reach an Image datablock with the scene's pyramid settings, the same pixels as rendering them here.

Tolerance: 1e-6 between the operator's image and the same frame rendered in this process (the same GLSL on
the same driver; the only difference is the row order Blender stores).
"""

from __future__ import annotations

import numpy as np
import pytest
from blender_harness import run_script

from pyramid.core.solve import TARGET_TOLERANCE
from pyramid.samplers import procedural

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def ops():
    return run_script("paper_scene_run.py", timeout=240)


def _image(r):
    assert r["ret"] == ["FINISHED"], r["error"]
    assert r["size"] == [96, 64] and r["colorspace"] == "sRGB"
    px = np.array(r["pixels"], np.float32)
    assert np.all(px[..., 3] == 1.0)
    return px[::-1, :, :3]  # Blender stores the bottom row first


def test_mandelbrot_with_the_benchmark_settings_is_the_benchmark_render(ops, gl):
    r = ops["mandelbrot_best"]
    want = procedural.render_frame("mandelbrot", 12, 96, 64)
    assert np.abs(_image(r) - want.image).max() < 1e-6
    p = r["props"]
    assert p["pyramid_precision"] == "ds" and p["pyramid_frame"] == 12
    assert p["pyramid_spp"] == pytest.approx(want.result.spp) and p["pyramid_spp"] < 1
    assert p["pyramid_threshold"] == pytest.approx(procedural.DEFAULT_THRESHOLD["mandelbrot"])
    assert "Pyramid mandelbrot frame 12: 96x64" in ops["output"] and "precision ds" in ops["output"]


def test_the_scene_naive_setting_samples_every_pixel(ops, gl):
    r = ops["mandelbrot_naive"]
    want = procedural.render_frame("mandelbrot", 12, 96, 64, naive=True)
    assert np.abs(_image(r) - want.image).max() < 1e-6
    assert r["props"]["pyramid_spp"] == 1.0 and np.isnan(r["props"]["pyramid_threshold"])


def test_aurora_uses_the_scene_threshold(ops):
    r = ops["aurora_scene"]
    img = _image(r)
    p = r["props"]
    assert p["pyramid_threshold"] == pytest.approx(ops["threshold"]) and 0 < p["pyramid_spp"] < 1
    assert p["pyramid_source"] in ("data", "procedural")
    assert img.std() > 0.01  # curtains and sky, not a blank image


def test_the_scene_target_spp_mode_is_solved(ops):
    r = ops["mandelbrot_target"]
    _image(r)
    assert abs(r["props"]["pyramid_spp"] - ops["target_spp"]) <= TARGET_TOLERANCE


def test_a_one_pixel_output_renders(ops):
    r = ops["one_pixel"]
    assert r["ret"] == ["FINISHED"], r["error"]
    assert r["size"] == [1, 1] and np.isfinite(np.array(r["pixels"])).all()


def test_renderers_are_kept_per_scene_and_freed_on_disable(ops):
    # one renderer per paper scene (the last size and configuration), none after the extension is disabled
    assert ops["kept_before_disable"] == 2 and ops["kept_after_disable"] == 0
    assert "Traceback" not in ops["output"]
