import numpy as np
import pytest

from pyramid.core.overlays import composite, error_rgba, legend, level_colours, level_map_rgba, sample_mask_rgba


def test_levels_are_white_coarsest_to_black_finest():
    c = level_colours(3)
    assert c[0].tolist() == [1, 1, 1] and c[2].tolist() == [0, 0, 0] and c[1].tolist() == [0.5, 0.5, 0.5]
    img = level_map_rgba(np.array([[0, 2]]), 3)
    assert img.shape == (1, 2, 4) and img[0, 0].tolist() == [1, 1, 1, 1] and img[0, 1].tolist() == [0, 0, 0, 1]
    with pytest.raises(ValueError):
        level_map_rgba(np.array([[3]]), 3)


def test_mask_and_error_maps():
    m = sample_mask_rgba(np.array([[True, False]]))
    assert m[0, 0, 3] == 1 and m[0, 1, 3] == 0
    e = error_rgba(np.array([[0.0, 0.03, 1.0, np.nan]], np.float32))
    assert e[0, 0, 0] == 0 and e[0, 1, 0] == pytest.approx(0.1) and e[0, 2, 0] == 1  # x10, clipped
    assert e[0, 3].tolist() == [1, 0, 1, 1]  # NaN is magenta, never hidden


def test_composite_over_and_instead():
    img = np.zeros((1, 2, 4), np.float32)
    img[..., 3] = 1
    ov = sample_mask_rgba(np.array([[True, False]]), colour=(1, 1, 1))
    over = composite(img, ov, "over", opacity=0.5)
    assert over[0, 0, :3].tolist() == [0.5, 0.5, 0.5] and over[0, 1, :3].tolist() == [0, 0, 0]
    inst = composite(img, ov, "instead")
    assert inst[0, 0, 3] == 1 and inst[0, 1, 3] == 0
    with pytest.raises(ValueError):
        composite(img, ov, "sideways")


def test_legends():
    assert [e[0] for e in legend("levels", 3)] == ["level 0", "level 1", "level 2"]
    assert legend("error")[1][0].startswith("10%")
    with pytest.raises(ValueError):
        legend("bogus")
