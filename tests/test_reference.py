"""Behaviour of the numpy reference pyramid on the hard cases (the GPU path is held to the same in
test_gpu_pyramid.py)."""

import numpy as np
import pytest

from pyramid.core.config import DEFAULT, PAPER, PyramidConfig
from pyramid.core.errors import error_e
from pyramid.core.reference import render_naive, render_reference
from pyramid.samplers.image import ImageSampler
from pyramid.samplers.pattern import PatternSampler

CONFIGS = {"paper": PAPER, "default": DEFAULT, "paper_f32": PAPER.replace(storage="f32")}


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("threshold", [0.0, 0.5, np.inf])
def test_constant_image_takes_exactly_one_sixteenth_and_is_exact(name, threshold):
    cfg = CONFIGS[name]
    colour = (128 / 255, 64 / 255, 1.0)  # exact in 8 bits
    s = PatternSampler("constant", a=colour)
    r = render_reference(s, 64, 48, cfg, threshold)
    assert r.spp == 1 / 16
    assert r.samples_per_level == [192, 0, 0]
    np.testing.assert_array_equal(r.image, np.broadcast_to(np.float32(colour), r.image.shape))


def exact_ramp():
    # dyadic coefficients: every value and every interpolation is exact in float32
    return PatternSampler("ramp", a=(0.25, 0.5, 0.125), b=(1 / 512, -1 / 1024, 1 / 2048), c=(1 / 1024, 1 / 2048, 0))


@pytest.mark.parametrize("metric", ["P3", "P5", "P9"])
@pytest.mark.parametrize("placement", ["nested", "centre"])
def test_linear_ramps_are_never_refined(metric, placement):
    cfg = DEFAULT.replace(metric=metric, stencil=12, placement=placement, box_correction=False)
    s = exact_ramp()
    r = render_reference(s, 96, 64, cfg, 0.0)
    assert r.spp == 1 / 16, r.samples_per_level
    np.testing.assert_allclose(r.image, render_naive(s, 96, 64), atol=2e-7)


def test_clamped_borders_refine_ramps_only_at_the_edge():
    r = render_reference(exact_ramp(), 96, 64, PAPER.replace(storage="f32"), 0.0)
    assert 1 / 16 < r.spp < 0.3
    assert not r.sample_mask[8:-8, 8:-8].any() and r.sample_mask[:, -1].all()


def test_threshold_zero_refines_everything_that_differs_and_only_that():
    s = PatternSampler("disc", a=(1, 1, 1), b=(40.5, 30.5, 3.0), c=(0.2, 0.2, 0.2))
    r = render_reference(s, 96, 64, DEFAULT.replace(box_correction=False), 0.0)
    truth = render_naive(s, 96, 64)
    # the disc and its surroundings were sampled at full resolution; the flat field took only the coarse
    # samples (which, nested, are output pixels at every fourth row and column) and interpolates exactly
    assert r.sample_mask[28:33, 38:43].all()
    coarse_only = np.zeros((64, 96), bool)
    coarse_only[::4, ::4] = True
    assert np.array_equal(r.sample_mask[4:24, 60:92], coarse_only[4:24, 60:92])
    np.testing.assert_array_equal(r.image, truth)


def test_threshold_infinity_refines_nothing():
    s = PatternSampler("zoneplate", b=(48, 32, 0), k=0.05)
    for cfg in (PAPER, DEFAULT):
        r = render_reference(s, 96, 64, cfg, np.inf)
        assert r.samples_per_level[1:] == [0, 0]


def nan_source():
    # blocks large enough for the coarsest level to see (a smaller one it misses is never found: the
    # paper's limit for small isolated features, and then nothing non-finite reaches the output either)
    src = np.full((40, 60, 3), 0.4, np.float32)
    src[10:16, 20:26] = np.nan
    src[28:33, 44:49] = np.inf
    src[:, :30] += np.linspace(0, 0.3, 30, dtype=np.float32)[None, :, None]
    return src


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
@pytest.mark.parametrize("threshold", [0.5, np.inf])
def test_nan_and_inf_samples_are_counted_never_smeared(cfg, threshold):
    s = ImageSampler(nan_source(), 60, 40)
    r = render_reference(s, 60, 40, cfg, threshold)
    naive = render_naive(s, 60, 40)
    bad = ~np.isfinite(r.image).all(-1)
    assert r.nonfinite == bad.sum() > 0
    # every non-finite output pixel is a pixel whose own sample is non-finite: nothing was interpolated
    # from one, and box correction did not spread one
    assert r.sample_mask[bad].all()
    assert (~np.isfinite(naive).all(-1))[bad].all()
    # the neighbourhood was forced to full resolution even with nothing else refined
    naive_bad = ~np.isfinite(naive).all(-1)
    ii, jj = np.nonzero(naive_bad)
    assert r.sample_mask[ii, jj].all()


@pytest.mark.parametrize("cfg", [DEFAULT, DEFAULT.replace(value_space="log")], ids=["linear", "log"])
def test_hdr_values_up_to_1e4(cfg):
    sky = np.exp(np.linspace(0, np.log(1e4), 64, dtype=np.float32))[None, :, None].repeat(48, 0).repeat(3, 2)
    sky[20:24, 30:34] = 0.01  # a dark object in front of the sun
    s = ImageSampler(sky, 64, 48)
    r = render_reference(s, 64, 48, cfg, 2.0)
    assert np.isfinite(r.image).all()
    assert r.sample_mask[20:24, 30:34].all()  # the dark object's edge is found
    if cfg.value_space == "log":
        # the smooth exponential is left to interpolation (the borders refine: their linear extrapolation of
        # an exponential is poor)
        assert r.spp < 0.2
    else:
        assert r.spp > 0.8  # linear distances grow with the values: the bright sky looks busy everywhere


def test_denormal_and_tiny_values():
    src = (np.random.default_rng(1).random((32, 32, 3)) * 1e-39).astype(np.float32)
    r = render_reference(ImageSampler(src, 32, 32), 32, 32, DEFAULT, 0.0)
    assert np.isfinite(r.image).all() and r.spp == 1 / 16  # all denormal: read as zero, nothing differs


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT, DEFAULT.replace(supersample=1)], ids=["paper", "default", "ss"])
@pytest.mark.parametrize(("w", "h"), [(1, 1), (1, 9), (9, 1), (13, 11), (37, 3)])
def test_any_output_size(cfg, w, h):
    s = PatternSampler("zoneplate", b=(w / 2, h / 2, 0), k=0.3)
    r = render_reference(s, w, h, cfg, 0.05)
    assert r.image.shape == (h, w, 3) and r.level_map.shape == (h, w) and r.sample_mask.shape == (h, w)
    assert np.isfinite(r.image).all()
    assert r.samples_per_level[0] == (-(-w // 4)) * (-(-h // 4))
    if (w, h) == (1, 1):
        assert r.samples_per_level == [1, 0, 0] if cfg.supersample == 0 else r.samples_per_level[0] == 1


def test_results_are_deterministic():
    s = PatternSampler("zoneplate", b=(30, 20, 0), k=0.02)
    a = render_reference(s, 64, 40, DEFAULT, 0.1)
    b = render_reference(s, 64, 40, DEFAULT, 0.1)
    assert a.image.tobytes() == b.image.tobytes() and np.array_equal(a.sample_mask, b.sample_mask)


def test_level_map_and_sample_mask_agree():
    s = PatternSampler("disc", a=(1, 0, 0), b=(32.5, 20.5, 8.0), c=(0, 0, 1))
    for cfg in (PAPER, DEFAULT):
        r = render_reference(s, 64, 40, cfg, 0.1)
        finest = cfg.levels - 1
        assert r.level_map.max() == finest and r.level_map.min() == 0
        if cfg.placement == "centre":
            assert np.array_equal(r.sample_mask, r.level_map == finest)
        else:
            assert np.all(r.level_map[r.sample_mask & (r.level_map < finest)] >= 0)
            assert r.sample_mask[::4, ::4].all()  # coarse samples are output pixels


def test_supersampling_converges_to_the_box_filtered_truth():
    s = PatternSampler("zoneplate", channels=3, b=(48, 32, 0), k=0.012)
    # the box-filtered truth: 16x16 point samples per pixel
    sub = (np.arange(16) + 0.5) / 16
    yy, xx = np.mgrid[0:64, 0:96].astype(np.float32)
    acc = np.zeros((64, 96, 3))
    for oy in sub:
        for ox in sub:
            acc += s.sample((xx + ox).ravel(), (yy + oy).ravel()).reshape(64, 96, 3)
    truth = acc / 256
    errors = []
    for ss in (0, 1, 2):
        cfg = DEFAULT.replace(supersample=ss, box_correction=False)
        r = render_reference(s, 96, 64, cfg, 0.0)
        errors.append(error_e(r.image, truth))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.5 * errors[0]


def test_uniform_cost_of_refining_everything():
    s = PatternSampler("zoneplate", b=(48, 32, 0), k=2.0)  # aliased noise: everything differs
    paper = render_reference(s, 96, 64, PAPER, 0.0)
    default = render_reference(s, 96, 64, DEFAULT, 0.0)
    assert paper.spp == pytest.approx(1 + 1 / 4 + 1 / 16)  # the paper's 1 1/3 worst case (3 levels)
    assert default.spp == pytest.approx(1.0)  # nested: every sample is an output pixel


def test_sampler_shape_is_checked():
    from pyramid.core.sampler import FunctionSampler

    bad = FunctionSampler(lambda x, y: np.zeros((len(x), 2), np.float32), channels=3)
    with pytest.raises(ValueError, match="expected"):
        render_reference(bad, 8, 8, DEFAULT, 0.1)


def test_threshold_is_validated():
    with pytest.raises(ValueError):
        render_reference(exact_ramp(), 8, 8, DEFAULT, -1)
    with pytest.raises(ValueError):
        render_reference(exact_ramp(), 8, 8, PyramidConfig(), float("nan"))
