"""Geometry of pyramid levels: their sizes and where their pixels sit in output-pixel units.

Positions are in output-pixel units: output pixel (x, y) covers [x, x+1) x [y, y+1) and its centre is
(x+0.5, y+0.5). Array index [i, j] of a level is row i (y) and column j (x); whether row 0 is the top or the
bottom of the picture is the sampler's business, the pyramid never flips.

- ``centre`` placement (the paper, Figure 1): a level of spacing s (s output pixels per level pixel) has
  ceil(W/s) x ceil(H/s) pixels centred at ((j+0.5)s, (i+0.5)s). Border pixels of odd sizes may centre past
  the image edge; samplers answer any position.
- ``nested`` placement: level pixels sit on output pixel centres, (j·s + 0.5, i·s + 0.5), with the same
  ceil(W/s) x ceil(H/s) sizes, so every level pixel is an output pixel and nothing is sampled outside the
  image. A finer level keeps every coarse pixel (the fine pixel at twice its index) and adds the cell
  centres and edge midpoints. The cells along the right and bottom edges have a virtual far corner, one
  coarse pixel past the edge, whose value comes from the border rule (clamp or linear extrapolation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import PyramidConfig


@dataclass(frozen=True)
class Level:
    """One level: ``index`` 0 is the coarsest; ``spacing`` is output pixels per level pixel."""

    index: int
    spacing: float
    height: int
    width: int
    placement: str

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    @property
    def size(self) -> int:
        return self.height * self.width

    def positions(self, i, j):
        """Output-pixel positions (x, y) of level pixels at rows ``i``, columns ``j`` (float32 arrays)."""
        s = np.float32(self.spacing)
        i = np.asarray(i, dtype=np.float32)
        j = np.asarray(j, dtype=np.float32)
        if self.placement == "centre":
            return (j + np.float32(0.5)) * s, (i + np.float32(0.5)) * s
        return j * s + np.float32(0.5), i * s + np.float32(0.5)

    def grid_positions(self):
        """Positions of every pixel of the level, as two (height, width) float32 arrays."""
        i, j = np.mgrid[0 : self.height, 0 : self.width]
        return self.positions(i, j)


def level_extent(n: int, level_index: int, config: PyramidConfig) -> int:
    """Pixels along one axis of level ``level_index`` for an output of ``n`` pixels."""
    spacing = config.start / (2.0**level_index)
    return max(1, math.ceil(n / spacing - 1e-9))


def build_levels(width: int, height: int, config: PyramidConfig) -> list[Level]:
    """All levels of a pyramid for a ``width`` x ``height`` output, coarsest first."""
    check_size(width, height)
    levels = []
    for k in range(config.levels):
        spacing = config.start / (2.0**k)
        levels.append(
            Level(
                index=k,
                spacing=spacing,
                height=level_extent(height, k, config),
                width=level_extent(width, k, config),
                placement=config.placement,
            )
        )
    return levels


def output_level_index(config: PyramidConfig) -> int:
    """Index of the 1:1 level (the one whose spacing is one output pixel)."""
    return config.levels - 1 - config.supersample


MAX_SIDE = 65535  # sample lists pack (x, y) into 16 bits each


def check_size(width, height):
    """Raise ValueError unless width and height are positive integers the pyramid can address."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
            raise ValueError(f"{name} must be an integer, got {v!r}")
        if v < 1:
            raise ValueError(f"{name} must be at least 1 pixel, got {v}")
        if v > MAX_SIDE:
            raise ValueError(f"{name} {v} is larger than the {MAX_SIDE} pixels a level can address")
