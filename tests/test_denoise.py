"""The light filter (core/denoise.py) on hard cases, the GLSL pass against it, and the scene sampler's
decorrelated pattern through it.

Tolerances: the numpy filter and pass_denoise.glsl perform the same float32 operations but for exp, whose
last bits differ between numpy and llvmpipe, so they agree to 1e-5 (relative to light of order 1). A light
that is constant on a surface stays so to float32 rounding (1e-6)."""

from __future__ import annotations

import numpy as np
import pytest
from test_guide import GUIDED, PLAIN, GuidedImage, H, W, flat_guide, grid
from test_scene_sampler import scene as demo_scene

from pyramid.core.denoise import STEPS, denoise, despeckle
from pyramid.core.guide import NONE
from pyramid.core.reference import render_naive, render_reference
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import LIGHT_BASE_UNIT, SceneSampler


class NoisyImage(GuidedImage):
    """A guided image that asks for the light filter."""

    denoise_steps = STEPS


class BasedImage(NoisyImage):
    """A noisy guided image whose values are a light less a base known at every pixel, as a scene's light
    base (samplers/scene.py): the base for the numpy filter (``light_base``) and the GLSL one (bound before
    the filter, ``gl_before_filter``). Without a final pass the output is the filtered values."""

    def __init__(self, image, guide, base):
        super().__init__(image, guide)
        self.base = np.ascontiguousarray(base, np.float32)
        self.gl_defines = {"PYRAMID_LIGHT_BASE": 1, "PYRAMID_LIGHT_BASE_UNIT": LIGHT_BASE_UNIT}
        self._base_texture = None

    def light_base(self, width, height):
        return self.base

    def gl_before_filter(self, ctx):
        if self._base_texture is None:
            h, w = self.base.shape[:2]
            self._base_texture = ctx.texture((w, h), 4, self.base.tobytes(), dtype="f4")
        self._base_texture.use(LIGHT_BASE_UNIT)


def noisy_case(seed=1, noise=0.1):
    """Two objects side by side (columns from 50 on are the second), each lit by its own smooth light with
    ``noise`` (relative; 10%); a hard shadow edge (light 1 to 0.25) across the first at row 30; a column
    of background."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    sid[:, 50:] = 2
    sid[:, 20] = NONE
    smooth = np.where(sid == 2, 0.2 + 0.002 * y, np.where(y >= 30, 0.25, 1.0)).astype(np.float32)
    rng = np.random.default_rng(seed)
    v = (smooth * (1.0 + noise * rng.standard_normal((H, W)).astype(np.float32))).astype(np.float32)
    image = np.stack([v, 0.8 * v, 0.6 * v, 0.5 * v], -1).astype(np.float32)
    return NoisyImage(image, flat_guide(sid)), image, smooth, sid


def test_constant_light_stays_constant_and_surfaces_do_not_mix():
    x, y = grid()
    sid = np.where(x < 40, 1, 2).astype(np.uint32)
    v = np.where(sid == 1, 0.3, 0.9).astype(np.float32)
    image = np.stack([v, v, v], -1)
    out = denoise(image, flat_guide(sid))
    np.testing.assert_allclose(out, image, rtol=1e-6)


def test_noise_is_removed_and_edges_kept():
    _, image, smooth, sid = noisy_case()
    out = denoise(image, flat_guide(sid))
    lit = (sid == 1) & (np.abs(grid()[1] - 30) > 3)  # the first object, away from the shadow edge
    before = np.abs(image[..., 0] - smooth)[lit].mean()
    after = np.abs(out[..., 0] - smooth)[lit].mean()
    assert after < 0.35 * before, (before, after)
    # The second object's light does not leak into the first (or back) at their shared border.
    np.testing.assert_allclose(out[:, 49, 0].mean(), smooth[:, 49].mean(), rtol=0.05)
    np.testing.assert_allclose(out[:, 50, 0].mean(), smooth[:, 50].mean(), rtol=0.05)
    # The shadow edge (light 1 to 0.25 between rows 29 and 30) stays a step of at least 0.9 of its height
    # (measured 0.96); the dark side is lifted near it (measured 7%, 3%, 2% on its first three rows), and
    # from its second row on it keeps within 5% of its light (measured 3%), the lit side everywhere
    # (measured 1%).
    cols = sid[0] == 1
    row = out[:, cols, 0].mean(1)
    assert row[29] - row[30] > 0.9 * 0.75
    assert np.all(np.abs(row[31:45] / 0.25 - 1) < 0.05) and np.all(np.abs(row[10:30] - 1) < 0.05)
    # The background column is untouched; the fourth channel (the specular light) passes through.
    np.testing.assert_array_equal(out[:, 20], image[:, 20])
    np.testing.assert_allclose(out[..., 2], 0.6 * out[..., 0], rtol=1e-5)
    np.testing.assert_array_equal(out[..., 3], image[..., 3])


def test_non_finite_values_stay_put_and_do_not_spread():
    _, image, _, sid = noisy_case()
    image = image.copy()
    image[10, 10] = np.nan
    image[40, 60, 1] = np.inf
    out = denoise(image, flat_guide(sid))
    assert np.isnan(out[10, 10]).all() and np.isinf(out[40, 60, 1])
    bad = ~np.isfinite(out).all(-1)
    assert bad.sum() == 2


def test_normals_apart_weigh_less():
    """A ridge of two planes 16 degrees apart (one surface by the guide's rule): the filter keeps the two
    lights (0.2 and 0.8, no noise) apart where a plain mean over the same taps would blend them."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    angle = np.radians(np.where(x < 50, -8.0, 8.0))
    n = np.stack([np.sin(angle), np.zeros_like(angle), np.cos(angle)], -1).astype(np.float32)
    from pyramid.core.guide import encode_guide

    g = encode_guide(sid, np.full((H, W), 5.0, np.float32), np.full((H, W), -5.0, np.float32), n)
    v = np.where(x < 50, 0.45, 0.55).astype(np.float32)  # close lights: only the normals tell them apart
    out = denoise(np.stack([v, v, v], -1), g)
    assert abs(out[30, 49, 0] - 0.45) < 0.02 and abs(out[30, 50, 0] - 0.55) < 0.02


def test_levels_are_filtered_before_the_finer_ones_read_them():
    """The noisy case with 3% noise: its coarsest level (spacing 4, so a light weight 4 times stricter than
    the output's) keeps under 0.6 of its noise against the smooth light (the unfiltered samples' mean error;
    measured 0.52), so the metric refines the smooth light less for its noise: at thresholds 0.2 and 0.5
    the finer levels take at most 0.6 of the samples that the same pyramid without any filter takes
    (measured 0.54 and 0.50). The finest level is not filtered before the output is, and the second
    object's light (0.2 + 0.002 y) takes no tap of the first's beside it (1 or 0.25, which would lift it
    several times): its level pixels keep within 10% of it (measured 6.8%, the unfiltered samples 11.8%)."""
    s, image, smooth, sid = noisy_case(noise=0.03)
    unfiltered = GuidedImage(image, s.guide(W, H))
    for threshold in (0.2, 0.5):
        ref = render_reference(s, W, H, GUIDED, threshold, keep_levels=True)
        raw = render_reference(unfiltered, W, H, GUIDED, threshold)
        assert sum(ref.samples_per_level[1:]) <= 0.6 * sum(raw.samples_per_level[1:]), (
            ref.samples_per_level, raw.samples_per_level)
    top = ref.levels[0]
    step = int(top.level.spacing)
    at = (slice(0, top.level.height * step, step), slice(0, top.level.width * step, step))
    err = np.abs(top.values[..., 0] - smooth[at]).mean()
    assert err < 0.6 * np.abs(image[at][..., 0] - smooth[at]).mean()
    second = sid[at] == 2
    assert np.all(np.abs(top.values[..., 0][second] / smooth[at][second] - 1) < 0.1)
    finest = ref.levels[-1]
    carried = finest.sampled
    np.testing.assert_array_equal(finest.values[carried], image[carried])


def dotted_case():
    """One surface lit at 1 (rows 50 on: 0.25) with 2% noise, and on it a black dot of one pixel, one of two
    pixels side by side, a line one pixel wide (light 0.3) along row 35, a bright spot of 2 x 2 (light 3)."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    rng = np.random.default_rng(5)
    v = np.where(y >= 50, 0.25, 1.0) * (1 + 0.02 * rng.standard_normal((H, W)))
    v[10, 30] = 0.0
    v[10, 60:62] = 0.0
    v[35, 10:90] = 0.3
    v[30:32, 70:72] = 3.0
    return np.stack([v, 0.9 * v, 0.8 * v], -1).astype(np.float32), flat_guide(sid)


def test_despeckle_replaces_outliers_and_keeps_lines_and_spots():
    image, guide = dotted_case()
    out = despeckle(image, guide)
    assert out[10, 30, 0] > 0.9 and np.all(out[10, 60:62, 0] > 0.9)  # the dots take a neighbour's light
    np.testing.assert_array_equal(out[35, 11:89], image[35, 11:89])  # the line stays (its ends are eroded)
    np.testing.assert_array_equal(out[30:32, 70:72], image[30:32, 70:72])  # so does the spot
    # what it puts there is a neighbour's light, all three channels of it
    nbrs = image[9:12, 29:32].reshape(-1, 3)
    assert any(np.array_equal(out[10, 30], q) for q in nbrs)
    # Another surface beside a pixel is not its neighbour: a pixel alone on its surface (fewer than 5
    # neighbours on it) stays, however dark.
    sid = np.ones((H, W), np.uint32)
    sid[10, 30] = 2
    np.testing.assert_array_equal(despeckle(image, flat_guide(sid))[10, 30], image[10, 30])


def test_filter_spreads_a_dark_dot_instead_of_keeping_or_losing_it():
    """The light weight, which keeps the shadow edge at row 50 and the line, kept a black dot black (it is
    far from all its neighbours' light); the first step's weight compares the despeckled light, so the dot
    takes its neighbours' taps and gives them its own: it comes out within 10% of the surface's light
    (measured 0.99 of it), and the light it lacked is spread, not lost: the pixels up to 15 away (as far as
    the filter's taps reach) miss between 0.7 and 1.1 of the light the dot lacks, against the same image
    without it (measured 0.87)."""
    image, guide = dotted_case()
    out = denoise(image, guide)
    lit = out[2:18, 2:18, 0].mean()  # (away from the dots and the line)
    assert abs(out[10, 30, 0] / lit - 1) < 0.1, out[10, 30, 0] / lit
    clean = image.copy()
    clean[10, 30] = image[10, 29]  # the same image without the dot
    missing = (denoise(clean, guide) - out)[0:26, 15:46, 0].sum() / clean[10, 30, 0]
    assert 0.7 < missing < 1.1, missing
    # the line keeps most of its darkness (measured 0.40 against 0.3), and the spot stays bright (2.48)
    assert out[35, 20:80, 0].mean() < 0.45 and out[30:32, 70:72, 0].min() > 2.0


@pytest.mark.parametrize("threshold", [0.0, 0.05])
def test_gpu_filter_matches_numpy(gl, threshold):
    sampler, *_ = noisy_case()
    for cfg in (GUIDED, PLAIN):  # the filter reads the guide with or without the guided pyramid
        ref = render_reference(sampler, W, H, cfg, threshold)
        pyr = GPUPyramid(sampler, cfg)
        gpu = pyr.render(W, H, threshold)
        assert gpu.samples_per_level == ref.samples_per_level
        np.testing.assert_allclose(gpu.image, ref.image, atol=1e-5)
        naive, _ = pyr.render_naive(W, H)
        np.testing.assert_allclose(naive, render_naive(sampler, W, H), atol=1e-5)
        pyr.release()
    # And the filter did run: the naive render is not the image.
    assert np.abs(naive - sampler.source).mean() > 0.01
    # Dots and lines, where the despeckled light decides the first step's weights.
    image, guide = dotted_case()
    sampler = NoisyImage(np.concatenate([image, image[..., :1]], -1), guide)
    pyr = GPUPyramid(sampler, GUIDED)
    naive, _ = pyr.render_naive(W, H)
    pyr.release()
    np.testing.assert_allclose(naive, render_naive(sampler, W, H), atol=1e-5)
    assert naive[10, 30, 0] > 0.85


def test_filter_weighs_the_light_and_averages_what_lies_over_its_base(gl):
    """Values that are a light less a known base (a scene's light base: the lights' shading at every pixel)
    are averaged as they are, their light weight comparing them and scaling by the light itself (values
    plus base), so the base keeps its detail however strong the filter. The noisy case's light over a base
    of stripes two pixels wide (0 and 0.6, as a bumped surface's shading): the filtered values plus the
    base are within 0.2 of the unfiltered error of the true light (measured 0.12), where filtering the light
    itself blurs the stripes into an error larger than the noise (measured 2.0 times it). The GLSL filter
    computes the same as the numpy one (1e-5), in the levels' filter and the output's, and in the naive
    render (where it weighed without the base: 0.04 apart)."""
    _, image, smooth, sid = noisy_case()
    x, _ = grid()
    stripes = np.where((x // 2) % 2 == 0, 0.0, 0.6).astype(np.float32)
    base = np.stack([stripes, 0.8 * stripes, 0.6 * stripes, 0.0 * stripes], -1).astype(np.float32)
    light = image + base
    truth = smooth + stripes
    values = (light - base).astype(np.float32)
    sampler = BasedImage(values, flat_guide(sid), base)
    on = sid == 1
    noise = np.abs(light[..., 0] - truth)[on].mean()
    with_base = denoise(values, flat_guide(sid), base=base)[..., 0] + stripes
    plain = denoise(light, flat_guide(sid))[..., 0]
    assert np.abs(with_base - truth)[on].mean() < 0.2 * noise
    assert np.abs(plain - truth)[on].mean() > noise
    for cfg in (GUIDED, PLAIN):
        ref = render_reference(sampler, W, H, cfg, 0.05)
        pyr = GPUPyramid(sampler, cfg)
        try:
            gpu = pyr.render(W, H, 0.05)
            assert gpu.samples_per_level == ref.samples_per_level
            np.testing.assert_allclose(gpu.image, ref.image, atol=1e-5)
            naive, _ = pyr.render_naive(W, H)
            np.testing.assert_allclose(naive, render_naive(sampler, W, H), atol=1e-5)
            np.testing.assert_allclose(naive[..., 0] + stripes, with_base, atol=1e-5)
        finally:
            pyr.release()


def test_filter_reads_images_or_textures_alike(gl):
    # The guide, the levels and the filter's textures read as images (llvmpipe's default) or as textures
    # (a GPU's): the same bits, in the levels' filter, the output's filter and the filtered naive render.
    sampler, *_ = noisy_case()
    out = []
    for read_images in (True, False):
        pyr = GPUPyramid(sampler, GUIDED, read_images=read_images)
        out.append((pyr.render(W, H, 0.05).image, pyr.render_naive(W, H)[0]))
        pyr.release()
    (a, na), (b, nb) = out
    assert np.array_equal(a, b) and np.array_equal(na, nb)


def test_supersampled_output_is_not_filtered(gl):
    sampler, image, *_ = noisy_case()
    cfg = GUIDED.replace(supersample=1)
    pyr = GPUPyramid(sampler, cfg)
    assert pyr.denoise_steps == ()
    ref = render_reference(sampler, W, H, cfg, 0.0)
    np.testing.assert_allclose(pyr.render(W, H, 0.0).image, ref.image, atol=1e-5)
    pyr.release()


def test_decorrelated_scene_loses_its_noise(gl):
    """The demo scene at 240x180, its ambient occlusion with 8 rays a sample and 2 shadow rays a soft light,
    per-pixel directions, against 256 and 64 shared rays (converged within about 1%). Through the filter
    the error where the converged light is smooth (nothing changes by 0.02 within 2 pixels) is under 0.6
    of the unfiltered render's (measured 0.40), and over the whole image under 0.8 (measured 0.63): the
    light weights keep most of the contact shadows, which a filter by the geometry alone blurs into an
    error larger than the noise (measured 1.6 of the unfiltered render's over the whole image)."""
    sc = demo_scene(240, 180)
    truth_s = SceneSampler(sc, indirect="ao", indirect_samples=256, light_samples=64, ao_distance=1.5)
    truth, _ = GPUPyramid(truth_s, GUIDED).render_naive(240, 180)
    s = SceneSampler(sc, indirect="ao", indirect_samples=8, light_samples=2, ao_distance=1.5, pattern="per_pixel",
                     bvh=truth_s.bvh)
    pyr = GPUPyramid(s, GUIDED)
    assert pyr.denoise_steps == STEPS
    filtered, _ = pyr.render_naive(240, 180)
    pyr.denoise_steps = ()
    raw, _ = pyr.render_naive(240, 180)
    pyr.release()
    s.release()
    truth_s.release()
    t = truth[..., :3].mean(-1)
    pad = np.pad(t, 2, mode="edge")
    window = np.stack([pad[2 + a : 182 + a, 2 + b : 242 + b] for a in range(-2, 3) for b in range(-2, 3)])
    smooth = (window.max(0) - window.min(0)) < 0.02
    assert smooth.mean() > 0.3
    err_f = np.abs(filtered[..., :3] - truth[..., :3]).mean(-1)
    err_r = np.abs(raw[..., :3] - truth[..., :3]).mean(-1)
    assert err_f[smooth].mean() < 0.6 * err_r[smooth].mean(), (err_f[smooth].mean(), err_r[smooth].mean())
    assert err_f.mean() < 0.8 * err_r.mean(), (err_f.mean(), err_r.mean())
