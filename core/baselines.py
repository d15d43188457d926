"""Baselines the pyramid is compared with at equal spp (benchmarks.md section 1).

- uniform: a uniform low-resolution grid of point samples, bilinearly upsampled (what a renderer without
  adaptivity does at the same cost). The pyramid's own "random" metric and Mitchell's "contrast" metric are
  configurations of the pyramid (core/config.py), not here.
"""

from __future__ import annotations

import math

import numpy as np

from .sampler import apply_final, call_sampler

F32 = np.float32


def uniform_grid_size(width: int, height: int, spp: float) -> tuple[int, int]:
    """The (w, h) grid with the output's aspect ratio whose sample count is closest to spp·W·H."""
    if not spp > 0:
        raise ValueError(f"spp must be positive, got {spp!r}")
    best = None
    s0 = math.sqrt(spp)
    for w in range(max(1, int(width * s0) - 2), int(width * s0) + 3):
        h = max(1, round(spp * width * height / w))
        err = abs(w * h - spp * width * height)
        if best is None or err < best[0]:
            best = (err, w, h)
    return best[1], best[2]


def render_uniform(sampler, width: int, height: int, spp: float):
    """Point samples on a uniform grid at ~spp, bilinearly upsampled to width x height.

    Returns
    -------
    (image (H, W, channels) float32, spp actually taken)
    """
    gw, gh = uniform_grid_size(width, height, spp)
    sx, sy = width / gw, height / gh
    j, i = np.meshgrid(np.arange(gw), np.arange(gh))
    x = ((j + 0.5) * sx).astype(F32).ravel()
    y = ((i + 0.5) * sy).astype(F32).ravel()
    grid = call_sampler(sampler, x, y).reshape(gh, gw, -1)
    # Bilinear lookup of the grid at every output pixel centre, clamped at the edges (a GL texture).
    u = (np.arange(width) + 0.5) / sx - 0.5
    v = (np.arange(height) + 0.5) / sy - 0.5
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = (u - u0)[None, :, None], (v - v0)[:, None, None]
    ua, ub = np.clip(u0, 0, gw - 1), np.clip(u0 + 1, 0, gw - 1)
    va, vb = np.clip(v0, 0, gh - 1), np.clip(v0 + 1, 0, gh - 1)
    top = (1 - fu) * grid[va][:, ua] + fu * grid[va][:, ub]
    bottom = (1 - fu) * grid[vb][:, ua] + fu * grid[vb][:, ub]
    image = ((1 - fv) * top + fv * bottom).astype(F32)
    return apply_final(sampler, image), gw * gh / float(width * height)
