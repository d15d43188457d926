"""Pyramid configurations: which grid, metric, stencil and storage a pyramid uses.

A configuration describes the *method*; the threshold (or a target spp) is the operating point and is passed
separately. Two named configurations exist:

- ``paper``: the authors' released harness (paper section "Pyramidal Rendering", benchmarks.md section 1):
  samples at level-pixel centres (coarse and fine grids offset), P3 against 8 neighbours, Euclidean colour
  distance, distances summed, 8-bit levels, clamp-to-edge borders, one global threshold.
- ``default``: the project's best method. Every sample lands on an output pixel (nested grids, so coarse
  samples are reused), the threshold is weighted by the area a new sample stands for (greedy allocation of
  the budget by predicted error), float levels, linear extrapolation at borders, and a box-filter correction
  of the final point samples. The ablation in ``bench images --report`` says what each change buys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

PLACEMENTS = ("centre", "nested")
METRICS = ("P1", "P3", "P5", "P9", "contrast", "random")
STENCILS = (4, 8, 12, 20, 24, 46)
DISTANCES = ("L2", "L1")
COMBINES = ("sum", "max")
STORAGES = ("u8", "f32")
BORDERS = ("clamp", "extrapolate")
VALUE_SPACES = ("linear", "log")
STARTS = (1, 2, 4, 8, 16)

# Polynomial order each metric fits (number of terms), and the smallest stencil it does not fit exactly
# (paper Table 2 marks the exact fits with '*': the residual there is identically zero).
POLY_TERMS = {"P1": 1, "P3": 3, "P5": 5, "P9": 9}
EXACT_FITS = {("P5", 4), ("P9", 4), ("P9", 8)}


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}; got {value!r}")


@dataclass(frozen=True)
class PyramidConfig:
    """How a pyramid is built. All fields are keyword options; see :data:`PAPER` and :data:`DEFAULT`.

    Parameters
    ----------
    start : int
        The coarsest level has 1/start of the output resolution per axis (1, 2, 4, 8 or 16; 1 means no
        pyramid, one sample per pixel).
    supersample : int
        Levels finer than 1:1 (0, 1 or 2: up to 2x2 or 4x4 samples per pixel), box-filtered to the output.
    placement : str
        ``"centre"``: each level samples its own pixel centres (the paper; coarse samples are not output
        pixels). ``"nested"``: level pixels sit on output pixel centres spaced 2^k apart, so every coarse
        sample is also an output pixel and a finer level only adds the cell centres and edge midpoints.
    metric : str
        ``P1``/``P3``/``P5``/``P9``: residual of a 1/3/5/9-term polynomial fitted to the 3x3 neighbourhood,
        compared against ``stencil`` neighbours (paper section "Interpolation Error Metric").
        ``contrast``: Mitchell's (max-min)/(max+min) over the 3x3 stencil. ``random``: a deterministic hash in
        [0, 1) (refines a random subset; the threshold is then the fraction kept unrefined).
    stencil : int
        Neighbour count of the stencil the fit is compared against: 4, 8, 12, 20, 24 or 46 (the released
        code's ``46`` is a 7x7 box cut at Manhattan distance 4, which has 36 taps; the name is the paper's).
    distance, combine : str
        Colour distance per tap (``L2`` Euclidean or ``L1``), and how taps combine (``sum`` or ``max``).
    storage : str
        ``u8``: levels rounded to 8 bits per channel (reproduces the paper); ``f32``: float levels.
    border : str
        How the metric and the interpolation see past the level's edge: ``clamp`` (the paper's clamp-to-edge)
        or ``extrapolate`` (linear, so ramps stay exact up to the border).
    value_space : str
        ``linear``: the metric sees values as they are. ``log``: it sees sign(v)·log2(1+|v|), so HDR
        radiance (up to 1e4 and beyond) is judged by ratios, not by absolute size. Interpolation always
        works on the values themselves.
    footprint : bool
        ``centre`` placement only: a fine pixel samples when any coarse pixel of its bilinear footprint
        refines (the paper: only the coarse pixel that contains it).
    area_power : float
        The metric is weighted by (area one new sample stands for, in output pixels)^area_power before it is
        compared with the threshold. 0 is the paper's single global threshold; 1 allocates the budget where
        predicted error times affected area is largest.
    box_correction : bool
        Blend each output pixel 1/6 towards its 4 neighbours: for a smooth image the mean over a pixel's area
        is v + (1/24)·Laplacian(v), so this turns point samples into estimates of the pixel's area integral.
        Ignored when ``supersample`` > 0 (the output is already area-filtered).
    guide : bool
        ``nested`` placement only: where the sampler knows the surface under each output pixel (a scene;
        :mod:`pyramid.core.guide`), the metric judges each coarse pixel against the neighbours on its own
        surface, and a finer pixel is interpolated only from coarser samples on its own surface, or sampled
        where there is none. Samplers without geometry (images, fractals) render as without it. Levels finer
        than 1:1 are not guided (the guide has one surface per output pixel).
    filter_levels : bool
        Where the sampler asks for the light filter (a scene with decorrelated rays; :mod:`pyramid.core.denoise`),
        also filter each finished level but the finest, before the next level's metric and interpolation read
        it, so the metric does not refine for noise alone. No effect where there is no filter.
    """

    start: int = 4
    supersample: int = 0
    placement: str = "nested"
    metric: str = "P3"
    stencil: int = 8
    distance: str = "L2"
    combine: str = "sum"
    storage: str = "f32"
    border: str = "extrapolate"
    value_space: str = "linear"
    footprint: bool = False
    area_power: float = 1.0
    box_correction: bool = True
    guide: bool = False
    filter_levels: bool = True

    def __post_init__(self):
        _check_choice("start", self.start, STARTS)
        _check_choice("supersample", self.supersample, (0, 1, 2))
        _check_choice("placement", self.placement, PLACEMENTS)
        _check_choice("metric", self.metric, METRICS)
        _check_choice("stencil", self.stencil, STENCILS)
        _check_choice("distance", self.distance, DISTANCES)
        _check_choice("combine", self.combine, COMBINES)
        _check_choice("storage", self.storage, STORAGES)
        _check_choice("border", self.border, BORDERS)
        _check_choice("value_space", self.value_space, VALUE_SPACES)
        if not (0.0 <= float(self.area_power) <= 4.0):
            raise ValueError(f"area_power must be between 0 and 4, got {self.area_power!r}")
        if self.footprint and self.placement != "centre":
            raise ValueError("footprint selection applies to the 'centre' placement only")
        if self.guide and self.placement != "nested":
            raise ValueError("the geometry guide applies to the 'nested' placement only")

    @property
    def levels(self) -> int:
        """Number of pyramid levels, the coarsest and the supersampling levels included."""
        return self.start.bit_length() + self.supersample

    def replace(self, **changes) -> PyramidConfig:
        return dataclasses.replace(self, **changes)

    def spec(self) -> str:
        """A spec string that :func:`parse_config` turns back into this configuration."""
        fields = [f"{f.name}={_format_value(getattr(self, f.name))}" for f in dataclasses.fields(self)]
        return ",".join(fields)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


PAPER = PyramidConfig(
    placement="centre",
    storage="u8",
    border="clamp",
    area_power=0.0,
    box_correction=False,
)
DEFAULT = PyramidConfig()
NAMED = {"paper": PAPER, "default": DEFAULT}


def parse_config(text: str) -> PyramidConfig:
    """Parse ``paper``, ``default``, or ``[paper|default,]key=value,...`` (changes on top of a base).

    >>> parse_config("paper,metric=P5,stencil=12").metric
    'P5'
    """
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ValueError("empty configuration spec")
    base = DEFAULT
    if "=" not in parts[0]:
        name = parts.pop(0)
        if name not in NAMED:
            raise ValueError(f"unknown configuration {name!r}: use one of {sorted(NAMED)} or key=value pairs")
        base = NAMED[name]
    types = {f.name: f.type for f in dataclasses.fields(PyramidConfig)}
    changes = {}
    for part in parts:
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in types:
            raise ValueError(f"bad config entry {part!r}: expected key=value with key in {sorted(types)}")
        changes[key] = _parse_value(key, value.strip(), getattr(base, key))
    return base.replace(**changes)


def _parse_value(key, value, like):
    if isinstance(like, bool):
        if value.lower() in ("1", "true", "yes", "on"):
            return True
        if value.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"{key} takes true/false, got {value!r}")
    try:
        if isinstance(like, int):
            return int(value)
        if isinstance(like, float):
            return float(value)
    except ValueError:
        raise ValueError(f"{key} takes a number, got {value!r}") from None
    return value


def _format_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)
