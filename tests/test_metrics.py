import numpy as np
import pytest

from pyramid.core.config import DEFAULT, PAPER
from pyramid.core.metrics import level_metric, pad_level, random_metric, stencil_offsets


@pytest.mark.parametrize(("stencil", "taps"), [(4, 4), (8, 8), (12, 12), (20, 20), (24, 24), (46, 36)])
def test_stencil_tap_counts(stencil, taps):
    offs = stencil_offsets(stencil)
    assert len(offs) == taps == len(set(offs))
    assert (0, 0) not in offs


def ramp(h=12, w=10, n=3):
    i, j = np.mgrid[0:h, 0:w].astype(np.float32)
    g = np.array([0.25, -0.125, 0.0625], np.float32)[:n]
    return (0.5 + j[..., None] * g * 0.125 + i[..., None] * g * 0.0625).astype(np.float32)


@pytest.mark.parametrize("metric", ["P3", "P5", "P9"])
@pytest.mark.parametrize("stencil", [8, 12, 24, 46])
def test_polynomial_metrics_are_zero_on_linear_ramps_with_extrapolated_borders(metric, stencil):
    v = ramp()
    m = level_metric(v, np.zeros(v.shape[:2], bool), DEFAULT.replace(metric=metric, stencil=stencil), 0)
    assert np.abs(m).max() == 0.0


def test_clamped_borders_see_ramps_bend_at_the_edge():
    v = ramp()
    m = level_metric(v, np.zeros(v.shape[:2], bool), PAPER.replace(storage="f32"), 0)
    assert np.all(m[2:-2, 2:-2] == 0) and m[0].min() > 0 and m[:, -1].min() > 0


def test_p5_fits_axis_quadratics_and_p9_fits_biquadratics():
    i, j = np.mgrid[-4:5, -4:5].astype(np.float32)
    quad = (0.01 * j * j + 0.02 * i * i + 0.03 * j)[..., None].astype(np.float32)
    bad = np.zeros(quad.shape[:2], bool)
    inner = slice(2, -2)
    p5 = level_metric(quad, bad, DEFAULT.replace(metric="P5", stencil=4), 0)
    p3 = level_metric(quad, bad, DEFAULT.replace(metric="P3", stencil=4), 0)
    assert np.abs(p5[inner, inner]).max() < 1e-6 < p3[inner, inner].min()
    biq = (0.01 * j * i * i + 0.02 * i * j * j)[..., None].astype(np.float32)
    p9 = level_metric(biq, bad, DEFAULT.replace(metric="P9", stencil=8), 0)
    assert np.abs(p9[inner, inner]).max() < 1e-5


def test_non_finite_values_force_refinement_in_their_neighbourhood():
    v = np.full((9, 9, 3), 0.5, np.float32)
    v[4, 4] = np.nan
    bad = ~np.isfinite(v).all(-1)
    for cfg in (PAPER, DEFAULT, DEFAULT.replace(metric="contrast"), DEFAULT.replace(metric="random")):
        m = level_metric(v, bad, cfg, 0)
        forced = np.isinf(m)
        assert forced[3:6, 3:6].all(), cfg.metric
        assert not forced[0].any() and not forced[:, 0].any()
        assert np.all(np.isfinite(m) | np.isinf(m))  # never NaN


def test_hdr_values_do_not_overflow_and_log_space_judges_ratios():
    base = ramp() + np.float32(0.1) * (np.mgrid[0:12, 0:10][1] % 2)[..., None].astype(np.float32)
    bad = np.zeros(base.shape[:2], bool)
    lin = level_metric(base, bad, DEFAULT, 0)
    lin_hdr = level_metric(base * np.float32(1e4), bad, DEFAULT, 0)
    log_hdr = level_metric(base * np.float32(1e4), bad, DEFAULT.replace(value_space="log"), 0)
    log_hdr2 = level_metric(base * np.float32(2e4), bad, DEFAULT.replace(value_space="log"), 0)
    assert np.isfinite(lin_hdr).all() and np.isfinite(log_hdr).all()
    # linear: the metric grows with the scale of the values (an HDR scene looks busy everywhere)
    np.testing.assert_allclose(lin_hdr, lin * 1e4, rtol=1e-4, atol=1e-6 * lin_hdr.max())
    # log: bounded, and doubling the exposure barely changes it (it judges ratios)
    assert log_hdr.max() < 1e-2 * lin_hdr.max()
    assert np.abs(log_hdr2 - log_hdr).max() < 0.05 * log_hdr.max()


def test_tiny_values_give_finite_metrics():
    v = ramp() * np.float32(1e-30)
    bad = np.zeros(v.shape[:2], bool)
    for cfg in (DEFAULT, DEFAULT.replace(metric="contrast"), DEFAULT.replace(value_space="log")):
        assert np.isfinite(level_metric(v, bad, cfg, 0)).all()


def test_contrast_is_zero_on_flat_and_one_next_to_black():
    v = np.full((5, 5, 3), 0.3, np.float32)
    bad = np.zeros((5, 5), bool)
    assert np.all(level_metric(v, bad, DEFAULT.replace(metric="contrast"), 0) == 0)
    v[2, 2] = 0.0
    m = level_metric(v, bad, DEFAULT.replace(metric="contrast"), 0)
    assert m[2, 2] == pytest.approx(1.0) and m[0, 0] == 0


def test_random_metric_is_uniform_and_deterministic():
    a = random_metric(1, 300, 200)
    assert np.array_equal(a, random_metric(1, 300, 200)) and not np.array_equal(a, random_metric(2, 300, 200))
    assert a.min() >= 0 and a.max() < 1 and abs(a.mean() - 0.5) < 0.01


def test_extrapolation_pads_linearly():
    v = np.arange(4, dtype=np.float32)[None, :, None].repeat(2, 0)
    p = pad_level(v, 2, "extrapolate")
    assert p[2, :, 0].tolist() == [-2, -1, 0, 1, 2, 3, 4, 5]
    assert pad_level(v, 1, "clamp")[1, :, 0].tolist() == [0, 0, 1, 2, 3, 3]
