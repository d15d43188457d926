"""The reflection grid's blur (gpu/reflection_grid.py: blur_grid; pass_reflection_blur.glsl) on synthetic
grids: how far it spreads what a rough lobe reflects, where it must not, and the GLSL pass against numpy
(the same float32 operations but for exp: within 1e-5 of values of order 1)."""

from __future__ import annotations

import numpy as np
import pytest

from pyramid.core.guide import encode_guide
from pyramid.gpu.reflection_grid import BLUR_MIN, LOBE_SIGMA, SPACING, GridBlur, blur_grid, grid_textures

GW, GH = 48, 24
COLOUR = (1.0, 0.5, 0.25)


def grid(alpha=0.09, t=1.0, fo=0.0, fd=0.002, dist=5.0):
    """Two surfaces (1: columns up to 31, 2: from 32 on; none in row 0), seen at ``dist``, whose anchors'
    mirror rays escape but in two blocks on surface 1 (columns 12-19 and 26-31, rows 6-17), where they hit
    something of COLOUR ``t`` away; lobes of GGX ``alpha``, pixels fo + fd z wide."""
    sid = np.where(np.arange(GW) < 32, 1, 2)[None, :].repeat(GH, 0).astype(np.uint32)
    sid[0] = 0xFFFFFFFF
    n = np.zeros((GH, GW, 3), np.float32)
    n[..., 2] = 1
    d = np.full((GH, GW), dist, np.float32)
    guide = encode_guide(sid, d, -d, n)
    guide[0] = (0xFFFFFFFF, 0, 0, 0)
    value = np.zeros((GH, GW, 4), np.float32)
    lobe = np.zeros((GH, GW, 4), np.float32)
    rough = sid != 0xFFFFFFFF
    lobe[rough] = (alpha, 0.0, fo, fd)
    for cols in (slice(12, 20), slice(26, 32)):
        value[6:18, cols] = (*COLOUR, 1.0)
        lobe[6:18, cols, 1] = t
    return value, guide, lobe


def expected_sigma(alpha=0.09, t=1.0, fo=0.0, fd=0.002, dist=5.0):
    return LOBE_SIGMA * alpha * t / (fo + fd * (dist + t)) / SPACING


def edge_width(profile):
    """The distance (anchors, linear between them) from 10% to 90% of a rising profile."""
    x = np.arange(len(profile))
    return np.interp(0.9, profile, x) - np.interp(0.1, profile, x)


def test_blur_spreads_a_reflection_as_far_as_its_lobe():
    value, guide, lobe = grid()
    out = blur_grid(value, guide, lobe)
    sigma = expected_sigma()  # 2.06 anchors
    # The first block's left edge, across row 12: a Gaussian's 10-90% width is 2.56 sigma (measured 5.25
    # against 5.29), on both sides of the edge (the world's anchors beside it take the hits' distance);
    # its hit fraction at the edge is one half (measured 0.50) and the colour goes with it.
    profile = out[12, 4:16, 3]
    assert abs(edge_width(profile) / (2.563 * sigma) - 1) < 0.15, (edge_width(profile), 2.563 * sigma)
    assert abs(0.5 * (out[12, 11, 3] + out[12, 12, 3]) - 0.5) < 0.05
    np.testing.assert_allclose(out[12, 4:16, :3], out[12, 4:16, 3:4] * np.array(COLOUR, np.float32), atol=1e-6)
    # Rows too (the column pass): the block's top edge between rows 5 and 6 (measured 6.04; the first row
    # has no surface).
    assert abs(edge_width(out[0:12, 15, 3][1:]) / (2.563 * sigma) - 1) < 0.15
    # As much light leaves the block as arrives beside it: the row's total stays within 5% (measured 0.1%).
    assert abs(out[12, :32, 3].sum() / value[12, :32, 3].sum() - 1) < 0.05
    # What lies beyond the blur's reach, and the other surface beside the second block, stay the world.
    assert np.all(out[12, 0:3, 3] == 0) and np.all(out[:, 32:] == value[:, 32:])
    assert np.all(out[0] == value[0])  # no surface there


def test_blur_narrows_near_contact_and_stops_below_the_grid_spacing():
    wide = blur_grid(*grid(t=1.0))
    near = blur_grid(*grid(t=0.4))  # sigma 0.92 anchors against 2.06: width measured 2.51 against 5.25
    w_wide, w_near = edge_width(wide[12, 4:16, 3]), edge_width(near[12, 4:16, 3])
    assert abs((w_near / w_wide) / (expected_sigma(t=0.4) / expected_sigma(t=1.0)) - 1) < 0.25, (w_near, w_wide)
    # A lobe whose blur is under BLUR_MIN anchors (roughness 0.2 at this distance) is left as traced.
    value, guide, lobe = grid(alpha=0.04, t=0.3)
    assert expected_sigma(alpha=0.04, t=0.3) < BLUR_MIN
    np.testing.assert_array_equal(blur_grid(value, guide, lobe), value)


def test_orthographic_camera_blurs_by_its_pixel_size():
    # Pixels 0.01 wide at every distance (fd 0): sigma 1.1 alpha t / 0.01 / 4 = 2.5 anchors (width
    # measured 6.36 against 6.34).
    out = blur_grid(*grid(fo=0.01, fd=0.0))
    sigma = expected_sigma(fo=0.01, fd=0.0)
    assert np.isfinite(out).all()
    assert abs(edge_width(out[12, 4:16, 3]) / (2.563 * sigma) - 1) < 0.15


def gpu_blur(gl, value, guide, lobe):
    """The grid's blur on the GPU (GridBlur): the value it leaves."""
    gh, gw = value.shape[:2]
    textures = grid_textures(gl, (gw, gh), ("f4", "u4", "f4"))
    for tex, data in zip(textures, (value, guide, lobe), strict=True):
        tex.write(np.ascontiguousarray(data).tobytes())
    blur = GridBlur(gl)
    try:
        blur.draw(*textures)
        return np.frombuffer(textures[0].read(), np.float32).reshape(gh, gw, 4)
    finally:
        blur.release()
        for tex in textures:
            tex.release()


@pytest.mark.parametrize("case", [{}, {"t": 0.4}, {"fo": 0.01, "fd": 0.0}, {"alpha": 0.5}])
def test_gpu_blur_matches_numpy(gl, case):
    value, guide, lobe = grid(**case)
    ref = blur_grid(value, guide, lobe)
    np.testing.assert_allclose(gpu_blur(gl, value, guide, lobe), ref, atol=1e-5)
    assert np.abs(ref - value).max() > 0.1  # (it blurred)


def test_gpu_blur_matches_numpy_on_a_grid_smaller_than_its_reach(gl):
    # 5 x 3 anchors (a window a few pixels wide) with a hit among them: the reach (up to 8 anchors) runs
    # off every side.
    value, guide, lobe = (np.ascontiguousarray(a[10:13, 9:14]) for a in grid())
    ref = blur_grid(value, guide, lobe)
    np.testing.assert_allclose(gpu_blur(gl, value, guide, lobe), ref, atol=1e-5)
    assert np.abs(ref - value).max() > 0.1


def test_grid_range_reaches_past_a_border_window_as_far_as_the_blur():
    from pyramid.gpu.reflection_grid import BLUR_REACH, grid_range

    # The whole frame: the anchors at or before its first pixel to at or after its last (0..79 -> 0..20).
    assert grid_range((0, 0, 80, 60), (80, 60)) == ((0, 0), (21, 16))
    # A border window well inside a large frame: its own anchors (x 100..199 -> 25..50) and BLUR_REACH more
    # on each side, so that its blur reads the anchors the whole frame's does.
    first, size = grid_range((100, 40, 100, 20), (1000, 800))
    assert first == (25 - BLUR_REACH, 10 - BLUR_REACH) and size == (26 + 2 * BLUR_REACH, 6 + 2 * BLUR_REACH)
    # Near the frame's edges the margin stops where the whole frame's grid does.
    assert grid_range((7, 5, 50, 40), (80, 60)) == ((0, 0), (21, 16))
