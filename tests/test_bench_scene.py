"""bench scene's measures of the naive image's own noise (bench/scene.py): E between naive renders with
other rays, and the converged render that ``--converged N`` measures against. On the scene sampler's test
scene (tests/test_scene_sampler.py), 64x48, with the engine's default options (decorrelated rays, the
light filter).

Tolerances: a mean of N independent renders keeps about 1/sqrt(N) of one render's noise; the bounds below
leave room for the scene's own spread (measured values in each test)."""

from __future__ import annotations

import numpy as np
from test_scene_sampler import scene as demo_scene

from pyramid.bench.scene import _converged, _naive_noise
from pyramid.core.errors import error_e
from pyramid.engine.options import RenderOptions
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import SceneSampler

W, H = 64, 48


def test_converged_render_is_the_mean_of_unfiltered_renders_and_closer_to_the_truth(gl):
    """Against the mean of 32 unfiltered renders, the mean of 8 has under 0.6 of one unfiltered render's E
    (measured 0.36 of E 0.87; 1/sqrt(8) = 0.35 for pure noise), and 0 renders give no converged render."""
    sc = demo_scene(W, H)
    options = RenderOptions()
    sampler = SceneSampler(sc, **options.sampler_options())
    bvh = sampler.bvh
    assert _converged(sc, bvh, options, W, H, 0) is None
    eight = _converged(sc, bvh, options, W, H, 8)
    truth = _converged(sc, bvh, options, W, H, 32)
    assert eight.shape == (H, W, 3) and np.isfinite(eight).all()
    pyr = GPUPyramid(sampler, options.config)
    pyr.denoise_steps = ()
    one, _ = pyr.render_naive(W, H)
    pyr.release()
    sampler.release()
    single = error_e(one[..., :3], truth)
    assert single > 0.5  # the scene is noisy enough to tell (measured 0.87)
    assert error_e(eight, truth) < 0.6 * single, (error_e(eight, truth), single)


def _unfiltered_naive(sc, bvh, options, seed):
    sampler = SceneSampler(sc, bvh=bvh, seed=seed, **options.sampler_options())
    pyr = GPUPyramid(sampler, options.config)
    pyr.denoise_steps = ()
    image, _ = pyr.render_naive(W, H)
    pyr.release()
    sampler.release()
    return image[..., :3]


def test_naive_noise_is_the_error_between_renders_with_other_rays(gl):
    """Decorrelated and filtered, the naive render and one with the next seed differ (E over 0.1%; measured
    0.32%), by under 0.7 of what the same two unfiltered renders differ by (measured 0.29 of 1.11%); the
    same seed renders the same image (E 0)."""
    sc = demo_scene(W, H)
    options = RenderOptions()
    sampler = SceneSampler(sc, **options.sampler_options())
    pyr = GPUPyramid(sampler, options.config)
    noise = _naive_noise(sc, sampler.bvh, options, pyr, W, H)
    same, _ = pyr.render_naive(W, H)
    again, _ = pyr.render_naive(W, H)
    pyr.release()
    assert error_e(same[..., :3], again[..., :3]) == 0.0
    raw = error_e(_unfiltered_naive(sc, sampler.bvh, options, sampler.seed),
                  _unfiltered_naive(sc, sampler.bvh, options, sampler.seed + 1))
    sampler.release()
    assert noise > 0.1 and noise < 0.7 * raw, (noise, raw)
