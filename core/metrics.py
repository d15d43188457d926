"""Error metrics of the pyramid (numpy reference), evaluated per pixel of a coarse level.

The metric decides where a finer level samples (paper section "Interpolation Error Metric"): a polynomial
P with 1, 3, 5 or 9 terms is fitted to the 3x3 neighbourhood of a coarse pixel (exactly as the authors'
released shader does: A = C, B = (R-L)/2, D = (T-B)/2, ...), and its distance to each neighbour of a stencil
is summed (or maxed). The GLSL in ``gpu_shaders/metric.glsl`` performs the same float32 operations in the
same order, so both implementations agree except where a value sits within rounding of the threshold.

Non-finite values (NaN, Inf) anywhere in the neighbourhood give +Inf: they always force refinement.
"""

from __future__ import annotations

import numpy as np

from .config import POLY_TERMS, PyramidConfig

F32 = np.float32


def stencil_offsets(stencil: int) -> list[tuple[int, int]]:
    """Neighbour offsets (dx, dy) of a stencil, in the released code's loop order (dy outer, dx inner).

    The stencil is the box of half-size ``nbor`` cut at Manhattan distance ``nbormax``, as in the authors'
    shader: 4 (1, 1), 8 (1, 2), 12 (2, 2), 20 (2, 3), 24 (3, 3) and "46" (3, 4), which has 36 taps.
    """
    index = {4: 0, 8: 1, 12: 2, 20: 3, 24: 4, 46: 5}[stencil]
    nbormax = 1 + index - index // 2
    nbor = 1 + index // 2
    offsets = []
    for dy in range(-nbor, nbor + 1):
        for dx in range(-nbor, nbor + 1):
            if 1 <= abs(dx) + abs(dy) <= nbormax:
                offsets.append((dx, dy))
    return offsets


def stencil_radius(config: PyramidConfig) -> int:
    if config.metric in POLY_TERMS:
        return max(1, *(abs(d) for off in stencil_offsets(config.stencil) for d in off))
    return 1


FLT_MIN = F32(np.finfo(np.float32).tiny)


def to_value_space(values: np.ndarray, value_space: str) -> np.ndarray:
    """What the metric sees: the values, or sign(v)·log2(1+|v|) (HDR-safe, judges ratios).

    Denormals are read as zero, as GPUs do (and so numpy never takes the slow denormal path).
    """
    values = np.where(np.abs(values) < FLT_MIN, F32(0), values).astype(F32, copy=False)
    if value_space == "linear":
        return values
    with np.errstate(invalid="ignore", over="ignore"):
        return (np.sign(values) * np.log2(F32(1.0) + np.abs(values))).astype(F32)


def pad_level(values: np.ndarray, radius: int, border: str, storage: str = "f32") -> np.ndarray:
    """Pad a (h, w, ...) level by ``radius`` pixels: clamp-to-edge, or linear extrapolation.

    Extrapolation goes along x (columns) first, then along y (rows): value(-k) = (1+k)·v(0) + (-k)·v(1).
    An axis of one pixel is clamped (there is no slope to extrapolate). The padding is stored like the level
    (the GPU keeps it in the level texture's apron), so 8-bit levels clamp it to [0, 1].
    """
    if border == "clamp":
        width = [(radius, radius), (radius, radius)] + [(0, 0)] * (values.ndim - 2)
        return np.pad(values, width, mode="edge")
    out = _extrapolate_axis(values, radius, axis=1)
    out = _extrapolate_axis(out, radius, axis=0)
    if storage == "u8":
        out = np.clip(out, F32(0), F32(1))
    return out


def _extrapolate_axis(a: np.ndarray, r: int, axis: int) -> np.ndarray:
    n = a.shape[axis]
    a = np.moveaxis(a, axis, 0)
    out = np.empty((n + 2 * r,) + a.shape[1:], dtype=a.dtype)
    out[r : r + n] = a
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(1, r + 1):
            if n == 1:
                out[r - k] = a[0]
                out[r + n - 1 + k] = a[0]
            else:
                out[r - k] = F32(1 + k) * a[0] + F32(-k) * a[1]
                out[r + n - 1 + k] = F32(1 + k) * a[n - 1] + F32(-k) * a[n - 2]
    return np.moveaxis(out, 0, axis)


def pad_bad(bad: np.ndarray, radius: int, border: str) -> np.ndarray:
    """Pad a non-finite mask the way :func:`pad_level` pads values (an extrapolated tap is bad when
    either of the two pixels it is made of is bad)."""
    if border == "clamp":
        return np.pad(bad, radius, mode="edge")
    out = bad
    for axis in (1, 0):
        n = out.shape[axis]
        a = np.moveaxis(out, axis, 0)
        o = np.empty((n + 2 * radius,) + a.shape[1:], dtype=bool)
        o[radius : radius + n] = a
        lo = a[0] | a[min(1, n - 1)]
        hi = a[n - 1] | a[max(n - 2, 0)]
        o[:radius] = lo
        o[radius + n :] = hi
        out = np.moveaxis(o, 0, axis)
    return out


def random_metric(level_index: int, height: int, width: int) -> np.ndarray:
    """Deterministic pseudo-random values in [0, 1) per coarse pixel (the "random refinement" baseline)."""
    i, j = np.mgrid[0:height, 0:width].astype(np.uint32)
    h = hash_u32(j ^ hash_u32(i ^ hash_u32(np.uint32(level_index) + np.uint32(0x9E3779B9))))
    return ((h >> np.uint32(8)).astype(np.float64) / float(1 << 24)).astype(F32)


def hash_u32(x):
    """Chris Wellons' lowbias32 integer hash (also in ``gpu_shaders/common.glsl``)."""
    x = np.asarray(x, dtype=np.uint32)
    with np.errstate(over="ignore"):
        x = x ^ (x >> np.uint32(16))
        x = (x * np.uint32(0x7FEB352D)).astype(np.uint32)
        x = x ^ (x >> np.uint32(15))
        x = (x * np.uint32(0x846CA68B)).astype(np.uint32)
        x = x ^ (x >> np.uint32(16))
    return x


def level_metric(values: np.ndarray, bad: np.ndarray, config: PyramidConfig, level_index: int,
                 guide: np.ndarray | None = None) -> np.ndarray:
    """Metric of every pixel of a coarse level, before the area weight; +Inf where refinement is forced.

    Parameters
    ----------
    values : (h, w, n) float32
        The coarse level as stored (8-bit rounded or float).
    bad : (h, w) bool
        Pixels whose value is not finite.
    config : PyramidConfig
    level_index : int
        Index of the coarse level (seeds the random metric).
    guide : (h, w, 4) uint32, optional
        The geometry guide at the level's pixels (:mod:`pyramid.core.guide`): a neighbour on another surface
        than the pixel's is seen as the pixel's own value, so each surface is judged by itself.

    Returns
    -------
    (h, w) float32
    """
    h, w = values.shape[:2]
    r = stencil_radius(config)
    badp = pad_bad(bad, r, config.border)
    forced = np.zeros((h, w), dtype=bool)
    taps = [(0, 0), (-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
    if config.metric in POLY_TERMS:
        taps += stencil_offsets(config.stencil)
    for dx, dy in taps:
        forced |= badp[r + dy : r + dy + h, r + dx : r + dx + w]

    if config.metric == "random":
        m = random_metric(level_index, h, w)
    else:
        # Pad the level, then look at it in the metric's value space (what the GPU's apron gives).
        vp = to_value_space(pad_level(values.astype(F32, copy=False), r, config.border, config.storage),
                            config.value_space)
        g = _guided_taps(vp, r, h, w, guide)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            if config.metric == "contrast":
                m = _contrast(g)
            else:
                m = _polynomial(g, config)
    m = np.where(forced | ~np.isfinite(m), F32(np.inf), m).astype(F32)
    return m


def _tap(vp, r, h, w, dx, dy):
    return vp[r + dy : r + dy + h, r + dx : r + dx + w]


def _guided_taps(vp, r, h, w, guide):
    """The accessor g(dx, dy) of the padded level. Guided: a tap on another surface than the pixel's is
    the pixel's own surface continued through it (the opposite tap mirrored, 2·C - g(-dx, -dy)) where the
    opposite tap is on the surface; where neither is (a surface one coarse pixel wide along that line: its
    own samples cannot tell), the tap as it is. The guide is padded by repeating its edges, as guide.glsl
    clamps."""
    if guide is None:
        return lambda dx, dy: _tap(vp, r, h, w, dx, dy)
    from .guide import same_surface

    gp = np.pad(guide, ((r, r), (r, r), (0, 0)), mode="edge")
    centre = _tap(vp, r, h, w, 0, 0)
    gc = _tap(gp, r, h, w, 0, 0)
    same: dict = {}  # offset -> whether the tap there is on the pixel's surface (each decoded once)
    taps: dict = {(0, 0): centre}  # offset -> the guided tap (the fits ask for some taps several times)

    def on_surface(dx, dy):
        if (dx, dy) not in same:
            same[dx, dy] = same_surface(gc, _tap(gp, r, h, w, dx, dy))[..., None]
        return same[dx, dy]

    def g(dx, dy):
        if (dx, dy) not in taps:
            tap = _tap(vp, r, h, w, dx, dy)
            mirrored = F32(2) * centre - _tap(vp, r, h, w, -dx, -dy)
            taps[dx, dy] = np.where(on_surface(dx, dy), tap, np.where(on_surface(-dx, -dy), mirrored, tap))
        return taps[dx, dy]

    return g


def _contrast(g):
    cmax = g(0, 0)
    cmin = cmax
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx or dy:
                t = g(dx, dy)
                cmax = np.maximum(cmax, t)
                cmin = np.minimum(cmin, t)
    den = cmax + cmin
    c = np.where(den != 0, (cmax - cmin) / np.where(den != 0, den, F32(1)), F32(0)).astype(F32)
    return c.max(axis=-1)


def _polynomial(g, config):
    mc = g(0, 0)
    a = mc
    b = (g(1, 0) - g(-1, 0)) * F32(0.5)
    d = (g(0, 1) - g(0, -1)) * F32(0.5)
    terms = POLY_TERMS[config.metric]
    if terms >= 5:
        c = (g(1, 0) + g(-1, 0)) * F32(0.5) - mc
        gq = (g(0, 1) + g(0, -1)) * F32(0.5) - mc
    if terms == 9:
        tl, tr, bl, br = g(-1, 1), g(1, 1), g(-1, -1), g(1, -1)
        e = (((-tl) + tr) + bl - br) * F32(0.25)
        f = ((tl + tr) - bl - br) * F32(0.25) - d
        hh = (((-tl) + tr) - bl + br) * F32(0.25) - b
        ii = ((tl + tr) + bl + br) * F32(0.25) - c - gq - mc
    total = None
    for dx, dy in stencil_offsets(config.stencil):
        x, y = F32(dx), F32(dy)
        if terms == 1:
            pv = a
        elif terms == 3:
            pv = (a + x * b) + y * d
        elif terms == 5:
            pv = (a + x * (b + x * c)) + y * (d + y * gq)
        else:
            pv = (a + x * (b + x * c)) + y * ((d + x * (e + x * f)) + y * (gq + x * (hh + x * ii)))
        diff = pv - g(dx, dy)
        err = _distance(diff, config.distance)
        if total is None:
            total = err
        elif config.combine == "sum":
            total = total + err
        else:
            total = np.maximum(total, err)
    return total


def _distance(diff, distance):
    n = diff.shape[-1]
    if distance == "L1":
        s = np.abs(diff[..., 0])
        for k in range(1, n):
            s = s + np.abs(diff[..., k])
        return s
    s = diff[..., 0] * diff[..., 0]
    for k in range(1, n):
        s = s + diff[..., k] * diff[..., k]
    return np.sqrt(s)


def area_weight(fine_spacing: float, config: PyramidConfig) -> np.float32:
    """Weight of a level's metric: (output pixels one new sample stands for)^area_power."""
    return F32((fine_spacing * fine_spacing) ** float(config.area_power))
