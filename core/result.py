"""What a pyramid render returns, for both implementations (numpy reference and GPU)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import PyramidConfig
from .levels import Level


@dataclass
class LevelState:
    """One finished level: values as stored, and per pixel whether it is non-finite (``bad``), whether it
    took a sample at this level (``sampled``), whether its value is a sample at all (``own``: for nested
    grids a coarse sample carried over), and the level its value came from (``origin``). ``metric`` is the
    area-weighted metric of the coarser level that decided this one (None for the coarsest)."""

    level: Level
    values: np.ndarray
    bad: np.ndarray
    sampled: np.ndarray
    own: np.ndarray
    origin: np.ndarray
    metric: np.ndarray | None = None


@dataclass
class PyramidResult:
    """Output of one pyramid render.

    ``image`` (H, W, channels) float32 (non-finite where a sample returned NaN/Inf: never interpolated);
    ``level_map`` (H, W) uint8, the index of the level each output pixel's value came from (0 = coarsest);
    ``sample_mask`` (H, W) bool, pixels whose value is their own sample (not interpolated);
    ``samples_per_level`` samples taken at each level, coarsest first.
    """

    image: np.ndarray
    level_map: np.ndarray
    sample_mask: np.ndarray
    samples_per_level: list[int]
    width: int
    height: int
    threshold: float
    config: PyramidConfig
    nonfinite: int = 0
    levels: list[LevelState] | None = None
    implementation: str = "numpy"
    timings_ms: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(sum(self.samples_per_level))

    @property
    def spp(self) -> float:
        """Samples taken at all levels per output pixel (benchmarks.md)."""
        return self.samples / float(self.width * self.height)

    def summary(self) -> dict:
        return {
            "implementation": self.implementation,
            "width": self.width,
            "height": self.height,
            "threshold": self.threshold,
            "spp": self.spp,
            "samples_per_level": list(self.samples_per_level),
            "nonfinite": self.nonfinite,
            "config": self.config.spec(),
            **({"timings_ms": self.timings_ms} if self.timings_ms else {}),
        }


def spp_text(spp: float) -> str:
    """The samples per pixel as image metadata records them ("Pyramid spp"): six decimals, so that the
    sample mask's mean (at most the spp) can be checked against the file."""
    return f"{spp:.6f}"
