import numpy as np
import pytest

from pyramid.core.errors import error_e, error_map, flip, measure, psnr, ssim


def test_e_is_the_papers_sum_over_channels_in_percent():
    ref = np.zeros((4, 4, 3), np.float32)
    test = ref.copy()
    test[..., 0] = 0.1
    test[..., 2] = 0.05
    assert error_e(test, ref) == pytest.approx(15.0)  # (0.1 + 0.05) * 100
    assert error_map(test, ref)[0, 0] == pytest.approx(0.15)


def test_identical_images():
    rng = np.random.default_rng(0)
    img = rng.random((32, 32, 3)).astype(np.float32)
    m = measure(img, img)
    assert m["error"] == 0 and m["psnr"] == float("inf") and m["ssim"] == pytest.approx(1.0)
    assert m["flip"] == pytest.approx(0.0, abs=1e-6)


def test_measures_order_a_small_and_a_large_error_consistently():
    rng = np.random.default_rng(1)
    ref = rng.random((48, 48, 3)).astype(np.float32)
    small = np.clip(ref + 0.01 * rng.standard_normal(ref.shape), 0, 1).astype(np.float32)
    large = np.clip(ref + 0.2 * rng.standard_normal(ref.shape), 0, 1).astype(np.float32)
    assert error_e(small, ref) < error_e(large, ref)
    assert psnr(small, ref) > psnr(large, ref) > 0
    assert ssim(small, ref) > ssim(large, ref)
    assert flip(small, ref) < flip(large, ref)


def test_non_finite_pixels_are_left_out_and_counted():
    ref = np.full((8, 8, 3), 0.5, np.float32)
    test = ref.copy()
    test[0, 0] = np.nan
    test[1, 1] = 0.6
    m = measure(test, ref, full=False)
    assert m["nonfinite"] == 1
    assert m["error"] == pytest.approx(0.3 * 100 / 63, rel=1e-4)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="shapes differ"):
        error_e(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
