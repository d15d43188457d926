"""bench scene's measures of the naive image's own noise (bench/scene.py): E between naive renders with
other rays, and the converged render that ``--converged N`` measures against. On the scene sampler's test
scene (tests/test_scene_sampler.py), 64x48, with the engine's default options (decorrelated rays, the
light filter).

Tolerances: a mean of N independent renders keeps about 1/sqrt(N) of one render's noise; the bounds below
leave room for the scene's own spread (measured values in each test)."""

from __future__ import annotations

import numpy as np
import pytest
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


def test_bench_scene_reports_flip_against_cycles(tmp_path):
    """``bin/pyramid bench scene --cycles N`` as a user runs it (a process of its own): every row has FLIP
    against a real Cycles reference (4 samples here, kept in the given cache), the naive image too; a second
    run takes the reference from the cache and measures the same FLIP (to 1e-4: the renders' last bits may
    differ, measured 1e-8)."""
    import json
    import subprocess
    import sys

    def bench():
        out = tmp_path / "scene.json"
        argv = ["bench", "scene", "--scene", "interior", "--width", "64", "--height", "40", "--thresholds", "1,4",
                "--no-ablation", "--repeats", "1", "--bvhtree-rays", "0", "--cycles", "4", "--cache",
                str(tmp_path / "cache"), "--json", str(out)]
        code = f"import sys; from pyramid.cli import main; sys.exit(main({argv!r}))"
        run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        return json.loads(out.read_text()), run.stdout

    d, stdout = bench()
    rows = d["rows"]
    assert [r["threshold"] for r in rows] == [1.0, 4.0]
    assert all(0.0 < r["flip"] < 1.0 and 0.0 < r["naive_flip"] < 1.0 for r in rows)
    assert d["scenes"][0]["naive_flip"] == rows[0]["naive_flip"] and "FLIP vs Cycles" in stdout
    assert len(list((tmp_path / "cache" / "references").glob("demo-interior-*-64x40-4-*.exr"))) == 1
    again, _ = bench()
    assert [r["flip"] for r in again["rows"]] == pytest.approx([r["flip"] for r in rows], rel=1e-4)
