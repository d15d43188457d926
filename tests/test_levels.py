import numpy as np
import pytest

from pyramid.core.config import DEFAULT, PAPER
from pyramid.core.levels import build_levels, check_size


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT])
@pytest.mark.parametrize(("w", "h"), [(1, 1), (1, 7), (13, 11), (1024, 768), (1025, 3)])
def test_level_sizes_cover_the_output(cfg, w, h):
    levels = build_levels(w, h, cfg)
    assert [lv.spacing for lv in levels] == [4.0, 2.0, 1.0]
    assert levels[-1].shape == (h, w)
    for lv in levels:
        assert lv.height == -(-h // int(lv.spacing)) and lv.width == -(-w // int(lv.spacing))
        x, y = lv.grid_positions()
        # every level pixel's position lies within half a level pixel of the image
        assert x.min() >= 0 and x.max() <= w + lv.spacing / 2
        assert y.min() >= 0 and y.max() <= h + lv.spacing / 2


def test_nested_positions_are_output_pixel_centres():
    lv = build_levels(1024, 768, DEFAULT)[0]
    x, y = lv.positions(np.array([0, 1]), np.array([0, 3]))
    assert x.tolist() == [0.5, 12.5] and y.tolist() == [0.5, 4.5]
    centre = build_levels(1024, 768, PAPER)[0]
    x, y = centre.positions(np.array([0]), np.array([1]))
    assert x.tolist() == [6.0] and y.tolist() == [2.0]


def test_supersampling_levels():
    levels = build_levels(5, 3, DEFAULT.replace(supersample=2))
    assert [lv.spacing for lv in levels] == [4.0, 2.0, 1.0, 0.5, 0.25]
    assert levels[-1].shape == (12, 20)


@pytest.mark.parametrize("bad", [0, -3, 1.5, "8", True, 70000])
def test_bad_sizes_raise(bad):
    with pytest.raises(ValueError):
        check_size(bad, 4)
