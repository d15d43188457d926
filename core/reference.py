"""The numpy reference implementation of adaptive pyramidal rendering (paper section "Pyramidal Rendering").

Coarse to fine, one level at a time: the coarsest level samples every pixel; each finer level evaluates the
error metric over the coarser level and, per pixel, either takes a new sample (asks the sampler) or
interpolates from the coarser level. ``gpu/pyramid.py`` runs the same algorithm as GLSL compute passes; the
two are tested against each other (same sample masks, same colours within 8-bit rounding).
"""

from __future__ import annotations

import numpy as np

from .config import PyramidConfig
from .denoise import denoise, filter_steps, level_filter_steps
from .guide import at_level_pixels, check_guide, same_surface
from .levels import Level, build_levels, output_level_index
from .metrics import F32, area_weight, level_metric, pad_bad, pad_level
from .result import LevelState, PyramidResult
from .sampler import apply_final, call_sampler

BOX_WEIGHT = F32(1.0 / 6.0)  # see PyramidConfig.box_correction


def quantize(values: np.ndarray, storage: str) -> np.ndarray:
    """Round to what a level stores: 8-bit unorm (floor(clamp(v)·255 + 0.5)/255) or float32 as is."""
    if storage == "f32":
        return values.astype(F32, copy=False)
    with np.errstate(invalid="ignore"):
        q = np.floor(np.clip(values, F32(0), F32(1)) * F32(255) + F32(0.5)) / F32(255)
    return np.nan_to_num(q, nan=0.0).astype(F32)


def render_reference(sampler, width: int, height: int, config: PyramidConfig, threshold: float,
                     *, keep_levels: bool = False) -> PyramidResult:
    """Render ``sampler`` at ``width`` x ``height`` with the pyramid described by ``config``.

    Parameters
    ----------
    sampler
        Object with ``channels`` (int >= 1) and ``sample(x, y) -> (N, channels)`` for float32 position
        arrays in output-pixel units (see :mod:`pyramid.core.sampler`).
    width, height : int
        Output size in pixels (1x1 upwards).
    config : PyramidConfig
    threshold : float
        A finer pixel is sampled where the (area-weighted) metric exceeds it; 0 refines everything that
        differs at all, ``inf`` refines nothing (non-finite values still force samples).
    keep_levels : bool
        Keep every level's values, masks and metric in the result (for tests and figures).

    Returns
    -------
    PyramidResult
    """
    threshold = _check_threshold(threshold)
    levels = build_levels(width, height, config)
    steps = filter_steps(sampler, config.supersample, hasattr(sampler, "guide"))
    filter_guide = sampler_guide(sampler, width, height, config.guide or bool(steps))  # asked for once
    guide = filter_guide if config.guide else None
    filter_base = sampler_light_base(sampler, width, height) if steps else None
    states = []
    counts = []
    state = _sample_all(sampler, levels[0], config, threshold)
    if len(levels) > 1:
        _filter_level(state, filter_guide, filter_base, steps, config)
    counts.append(levels[0].size)
    states.append(state)
    for fine in levels[1:]:
        coarse = state
        weight = area_weight(fine.spacing, config)
        cl = coarse.level
        guided = guide is not None and fine.spacing >= 1  # finer than 1:1 has no guide of its own
        coarse_guide = at_level_pixels(guide, cl.spacing, cl.height, cl.width) if guided else None
        metric = level_metric(coarse.values, coarse.bad, config, cl.index, coarse_guide) * weight
        refine = (metric > F32(threshold)) | np.isinf(metric)
        if config.placement == "centre":
            state = _refine_centre(sampler, coarse, fine, refine, config)
        else:
            state = _refine_nested(sampler, coarse, fine, metric, threshold, config, guide if guided else None)
        state.metric = metric
        if fine is not levels[-1]:
            _filter_level(state, filter_guide, filter_base, steps, config)
        counts.append(int(state.sampled.sum()))
        if not keep_levels and len(states) - 1 != output_level_index(config):
            states[-1] = None  # only the 1:1 level is needed again (for the sample mask when supersampling)
        states.append(state)
    image, level_map, mask = _to_output(states, levels, config, width, height)
    bad = ~np.isfinite(image).all(axis=-1)
    image = apply_final(sampler, denoised(sampler, image, config.supersample, filter_guide, filter_base))
    return PyramidResult(
        image=image,
        level_map=level_map,
        sample_mask=mask,
        samples_per_level=counts,
        width=width,
        height=height,
        threshold=threshold,
        config=config,
        nonfinite=int(bad.sum()),
        levels=[s for s in states if s is not None] if keep_levels else None,
        implementation="numpy",
    )


def render_naive(sampler, width: int, height: int) -> np.ndarray:
    """One sample at every output pixel centre: the renderer the pyramid is measured against."""
    lv = Level(index=0, spacing=1.0, height=height, width=width, placement="centre")
    x, y = lv.grid_positions()
    values = call_sampler(sampler, x.ravel(), y.ravel()).reshape(height, width, -1)
    return apply_final(sampler, denoised(sampler, values))


def denoised(sampler, values: np.ndarray, supersample: int = 0, guide: np.ndarray | None = None,
             base: np.ndarray | None = None) -> np.ndarray:
    """The 1:1 values through the light filter the sampler asks for (``denoise_steps``, core/denoise.py;
    it reads the sampler's guide and light base, ``guide`` and ``base`` where the caller has them already),
    or as they are: no filter asked for, no guide, or a supersampled output (gpu/pyramid.py:
    GPUPyramid.denoise_steps)."""
    steps = filter_steps(sampler, supersample, hasattr(sampler, "guide"))
    if not steps:
        return values
    h, w = values.shape[:2]
    return denoise(values, sampler_guide(sampler, w, h) if guide is None else guide, steps,
                   base=sampler_light_base(sampler, w, h) if base is None else base)


def sampler_guide(sampler, width: int, height: int, wanted: bool = True) -> np.ndarray | None:
    """The sampler's geometry guide where ``wanted`` and the sampler has geometry (``guide(width,
    height)``; :mod:`pyramid.core.guide`), else None."""
    if not wanted or not hasattr(sampler, "guide"):
        return None
    return check_guide(sampler.guide(width, height), width, height)


def sampler_light_base(sampler, width: int, height: int) -> np.ndarray | None:
    """The base the sampler's values are a light less, at every output pixel (``light_base(width,
    height)``: samplers/scene.py), or None for a sampler without one."""
    if not hasattr(sampler, "light_base"):
        return None
    return sampler.light_base(width, height)


def _filter_level(state: LevelState, guide, base, steps: tuple, config: PyramidConfig) -> None:
    """A finished level that is not the finest through the light filter's level steps, in place, before the
    next level reads it (core/denoise.py: level_filter_steps; gpu/pyramid.py: GPUPyramid._filter_level);
    ``base``: the sampler's light base at output size, or None."""
    lv = state.level
    level_steps = level_filter_steps(steps, lv.spacing, config.filter_levels)
    if level_steps:
        g = at_level_pixels(guide, lv.spacing, lv.height, lv.width)
        b = None if base is None else at_level_pixels(base, lv.spacing, lv.height, lv.width)
        state.values = quantize(denoise(state.values, g, level_steps, lv.spacing, base=b), config.storage)


def _check_threshold(threshold) -> float:
    t = float(threshold)
    if np.isnan(t) or t < 0:
        raise ValueError(f"threshold must be >= 0 (inf allowed), got {threshold!r}")
    return t


def _sample_all(sampler, level: Level, config: PyramidConfig, threshold: float = 0.0) -> LevelState:
    x, y = level.grid_positions()
    nested = level if config.placement == "nested" else None
    raw = call_sampler(sampler, x.ravel(), y.ravel(), nested, True, threshold)
    raw = raw.reshape(level.height, level.width, -1)
    bad = ~np.isfinite(raw).all(axis=-1)
    values = _store(raw, bad, config.storage)
    sampled = np.ones(level.shape, dtype=bool)
    return LevelState(level=level, values=values, bad=bad, sampled=sampled, own=sampled.copy(),
                      origin=np.zeros(level.shape, dtype=np.uint8))


def _store(raw, bad, storage):
    """Level storage; 8-bit levels cannot hold NaN, so the ``bad`` mask carries it (as the GPU's flags do)."""
    values = quantize(raw, storage)
    if storage == "u8":
        values[bad] = 0
    return values


def _axis_weights(n_fine: int, n_coarse: int):
    """Bilinear taps of fine pixels on the coarse axis for the centre placement: u = i/2 - 0.25."""
    i = np.arange(n_fine)
    i0 = (i - 1) // 2  # floor(i/2 - 0.25)
    w1 = np.where(i % 2 == 0, F32(0.75), F32(0.25)).astype(F32)
    w0 = (F32(1) - w1).astype(F32)
    return i0, w0, w1


def _refine_centre(sampler, coarse: LevelState, fine: Level, refine: np.ndarray, config) -> LevelState:
    hc, wc = coarse.level.shape
    hf, wf = fine.shape
    # Pad by one so index -1 and wc address the border (clamp or extrapolate).
    vp = pad_level(coarse.values, 1, config.border, config.storage)
    bp = pad_bad(coarse.bad, 1, config.border)
    yi0, wy0, wy1 = _axis_weights(hf, hc)
    xi0, wx0, wx1 = _axis_weights(wf, wc)
    ya, yb = yi0 + 1, yi0 + 2  # padded indices
    xa, xb = xi0 + 1, xi0 + 2
    with np.errstate(invalid="ignore", over="ignore"):
        wx0b, wx1b = wx0[None, :, None], wx1[None, :, None]
        row0 = wx0b * vp[ya][:, xa] + wx1b * vp[ya][:, xb]
        row1 = wx0b * vp[yb][:, xa] + wx1b * vp[yb][:, xb]
        interp = wy0[:, None, None] * row0 + wy1[:, None, None] * row1
    forced = bp[ya][:, xa] | bp[ya][:, xb] | bp[yb][:, xa] | bp[yb][:, xb]
    parent_i = np.arange(hf) // 2
    parent_j = np.arange(wf) // 2
    if config.footprint:
        rp = np.pad(refine, 1, mode="edge")
        decide = rp[ya][:, xa] | rp[ya][:, xb] | rp[yb][:, xa] | rp[yb][:, xb]
    else:
        decide = refine[parent_i][:, parent_j]
    sample = decide | forced
    origin = coarse.origin[parent_i][:, parent_j].copy()
    return _fill(sampler, fine, interp, sample, origin, config)


def _fill(sampler, fine: Level, interp, sample, origin, config) -> LevelState:
    """Take the samples a level asks for and store the level."""
    values = quantize(interp, config.storage)
    bad = np.zeros(fine.shape, dtype=bool)
    _take_samples(sampler, fine, sample, values, bad, origin, config.storage)
    return LevelState(level=fine, values=values, bad=bad, sampled=sample, own=sample.copy(), origin=origin)


def _take_samples(sampler, fine: Level, sample, values, bad, origin, storage, *, nested: bool = False,
                  threshold: float = 0.0):
    """Ask the sampler for the pixels in ``sample`` and store them in place (value, bad, origin); ``nested``:
    a level of a nested pyramid at ``threshold`` (core/sampler.py: sample_level)."""
    ii, jj = np.nonzero(sample)
    if ii.size:
        x, y = fine.positions(ii, jj)
        raw = call_sampler(sampler, x, y, fine if nested else None, threshold=threshold)
        sbad = ~np.isfinite(raw).all(axis=-1)
        values[ii, jj] = _store(raw, sbad, storage)
        bad[ii, jj] = sbad
        origin[ii, jj] = fine.index


def _refine_nested(sampler, coarse: LevelState, fine: Level, metric, threshold, config, guide=None) -> LevelState:
    hc, wc = coarse.level.shape
    hf, wf = fine.shape
    n = coarse.values.shape[2]
    # The coarse level with one virtual row and column past its far edges (the border rule), so every
    # cell has four corners; virtual points are interpolated, never sampled.
    vp = pad_level(coarse.values, 1, config.border, config.storage)  # index -1 .. wc (the virtual points)
    cv = vp[1:, 1:]
    cb = pad_bad(coarse.bad, 1, config.border)[1:, 1:]
    co = np.pad(coarse.origin, ((0, 1), (0, 1)), mode="edge")
    mp = np.pad(metric, ((0, 1), (0, 1)), mode="edge")
    with np.errstate(invalid="ignore", over="ignore"):
        cell = F32(0.25) * (((mp[:-1, :-1] + mp[:-1, 1:]) + mp[1:, :-1]) + mp[1:, 1:])
    refine = (cell > F32(threshold)) | ~np.isfinite(cell)  # (hc, wc): cell (a, b) spans a..a+1, b..b+1

    he, we = 2 * hc + 1, 2 * wc + 1  # the fine lattice extended to the virtual points
    values = np.zeros((he, we, n), dtype=F32)
    bad = np.zeros((he, we), dtype=bool)
    want = np.zeros((he, we), dtype=bool)
    origin = np.zeros((he, we), dtype=np.uint8)
    own = np.zeros((he, we), dtype=bool)
    values[0::2, 0::2] = cv
    bad[0::2, 0::2] = cb
    # A carried coarse pixel shows the refinement around it: the fine level when any of its four cells
    # refined (else the level map of a refined region would be a checkerboard of old corners).
    rp = np.zeros((hc + 2, wc + 2), dtype=bool)  # the cells that refine, with a ring of cells that do not
    rp[1:-1, 1:-1] = refine
    around = rp[:-1, :-1] | rp[:-1, 1:] | rp[1:, :-1] | rp[1:, 1:]  # cells (a-1|a, b-1|b) of pixel (a, b)
    origin[0::2, 0::2] = np.where(around, np.uint8(fine.index), co)
    own[:-1:2, :-1:2] = coarse.own
    with np.errstate(invalid="ignore", over="ignore"):
        # Horizontal edge midpoints (2a, 2b+1), between coarse (a, b) and (a, b+1); cells (a-1, b), (a, b).
        values[0::2, 1::2] = F32(0.5) * (cv[:, :-1] + cv[:, 1:])
        bad[0::2, 1::2] = cb[:, :-1] | cb[:, 1:]  # an interpolated (virtual) edge of a bad pair is bad
        want[0::2, 1::2] = rp[:-1, 1:-1] | rp[1:, 1:-1] | bad[0::2, 1::2]
        origin[0::2, 1::2] = np.maximum(co[:, :-1], co[:, 1:])
        # Vertical edge midpoints (2a+1, 2b), between coarse (a, b) and (a+1, b); cells (a, b-1), (a, b).
        values[1::2, 0::2] = F32(0.5) * (cv[:-1] + cv[1:])
        bad[1::2, 0::2] = cb[:-1] | cb[1:]
        want[1::2, 0::2] = rp[1:-1, :-1] | rp[1:-1, 1:] | bad[1::2, 0::2]
        origin[1::2, 0::2] = np.maximum(co[:-1], co[1:])
        # Cell centres (2a+1, 2b+1): sampled where the cell refines, else filled after sampling.
        want[1::2, 1::2] = refine
    used = None
    if guide is not None:
        used = _guide_nested(guide, coarse.level, fine, vp, values, want)
    sample = want.copy()
    sample[hf:, :] = False
    sample[:, wf:] = False
    values = quantize(values, config.storage)
    _take_samples(sampler, fine, sample, values, bad, origin, config.storage, nested=True,
                  threshold=float(threshold))
    own |= sample
    _fill_centres(values, bad, origin, sample, config.storage, used)
    return LevelState(level=fine, values=values[:hf, :wf].copy(), bad=bad[:hf, :wf].copy(),
                      sampled=sample[:hf, :wf].copy(), own=own[:hf, :wf].copy(),
                      origin=origin[:hf, :wf].copy())


def _guide_nested(guide, cl: Level, fine: Level, vp, values, want):
    """The guided rule on an extended nested lattice, in place: an edge midpoint is the mean of its two
    coarse neighbours on its own surface, or the one of them that is (continued linearly from the coarse
    pixel behind it where that one is on the surface too, never across zero), or a sample where neither
    is; a cell centre is sampled where none of its four edge midpoints is on its surface. ``vp``: the
    coarse level padded by one. Returns which edges each centre's fill may use (up, down, left, right), for
    :func:`_fill_centres`."""
    hc, wc = cl.shape
    hf, wf = fine.shape
    gc = at_level_pixels(guide, cl.spacing, hc, wc, extra=1)  # (hc+1, wc+1): the virtual points repeat the edge
    gf = at_level_pixels(guide, fine.spacing, hf, wf, extra=max(2 * hc + 1 - hf, 2 * wc + 1 - wf))
    gf = gf[: 2 * hc + 1, : 2 * wc + 1]  # the extended lattice; its points past the level repeat the edge
    rows_all, cols_all = np.arange(hc + 1), np.arange(wc + 1)
    for axis in (1, 0):  # horizontal edges (between columns b and b+1), then vertical ones (rows a, a+1)
        if axis == 1:
            a, b = np.meshgrid(rows_all, np.arange(wc), indexing="ij")
            e = (0, 1)
            sel = (slice(0, None, 2), slice(1, None, 2))
        else:
            a, b = np.meshgrid(np.arange(hc), cols_all, indexing="ij")
            e = (1, 0)
            sel = (slice(1, None, 2), slice(0, None, 2))
        a1, b1 = a + e[0], b + e[1]
        ab_, bb_ = a - e[0], b - e[1]  # behind the first
        aa_, ba_ = a1 + e[0], b1 + e[1]  # beyond the second

        def value(i, j):  # coarse values clamped to -1 .. size (the padding), as the apron
            return vp[np.clip(i, -1, hc) + 1, np.clip(j, -1, wc) + 1]

        def g_at(i, j):  # the guide clamped to the level, as guide.glsl
            return gc[np.clip(i, 0, hc - 1), np.clip(j, 0, wc - 1)]

        ge = gf[sel]
        s0, s1 = same_surface(ge, g_at(a, b)), same_surface(ge, g_at(a1, b1))
        sb, sa = same_surface(ge, g_at(ab_, bb_)), same_surface(ge, g_at(aa_, ba_))
        v0, v1 = value(a, b), value(a1, b1)
        with np.errstate(invalid="ignore", over="ignore"):
            ext0 = F32(1.5) * v0 - F32(0.5) * value(ab_, bb_)
            ext1 = F32(1.5) * v1 - F32(0.5) * value(aa_, ba_)
        # Never across zero from the value continued (light does not go negative for a steep falloff).
        ext0 = np.where(v0 >= 0, np.maximum(ext0, F32(0)), np.minimum(ext0, F32(0)))
        ext1 = np.where(v1 >= 0, np.maximum(ext1, F32(0)), np.minimum(ext1, F32(0)))
        one0 = np.where(sb[..., None], ext0, v0)
        one1 = np.where(sa[..., None], ext1, v1)
        mid = values[sel]
        values[sel] = np.where((s0 & s1)[..., None], mid,
                               np.where(s0[..., None], one0, np.where(s1[..., None], one1, mid)))
        want[sel] |= ~(s0 | s1)
    centre = gf[1::2, 1::2]
    used = (same_surface(centre, gf[0:-1:2, 1::2]), same_surface(centre, gf[2::2, 1::2]),
            same_surface(centre, gf[1::2, 0:-1:2]), same_surface(centre, gf[1::2, 2::2]))
    want[1::2, 1::2] |= ~(used[0] | used[1] | used[2] | used[3])
    return used


def _fill_centres(v, bad, origin, sample, storage: str, used=None):
    """Unsampled cell centres of an extended nested lattice: the mean of the cell's four edge midpoints
    (sampled or interpolated), so a sample taken for a neighbouring cell informs this one; the corners
    stand in where an edge is not finite. Guided (``used``: which of the edges up, down, left, right lie
    on the centre's surface), the mean of those edges only."""
    up, down = v[0:-1:2, 1::2], v[2::2, 1::2]
    left, right = v[1::2, 0:-1:2], v[1::2, 2::2]
    b_edges = bad[0:-1:2, 1::2] | bad[2::2, 1::2] | bad[1::2, 0:-1:2] | bad[1::2, 2::2]
    with np.errstate(invalid="ignore", over="ignore"):
        if used is None:
            centre = F32(0.25) * (((up + down) + left) + right)
        else:
            zero = F32(0)
            uu, ud, ul, ur = (u[..., None] for u in used)
            total = ((np.where(uu, up, zero) + np.where(ud, down, zero)) + np.where(ul, left, zero)) \
                + np.where(ur, right, zero)
            n = (uu.astype(F32) + ud) + ul + ur
            centre = total / np.maximum(n, F32(1))
            b_edges = (bad[0:-1:2, 1::2] & used[0]) | (bad[2::2, 1::2] & used[1]) \
                | (bad[1::2, 0:-1:2] & used[2]) | (bad[1::2, 2::2] & used[3])
        corners = F32(0.25) * (((v[0:-1:2, 0:-1:2] + v[0:-1:2, 2::2]) + v[2::2, 0:-1:2]) + v[2::2, 2::2])
    centre = np.where(b_edges[..., None], corners, centre)
    keep = sample[1::2, 1::2]
    v[1::2, 1::2] = np.where(keep[..., None], v[1::2, 1::2], quantize(centre, storage))
    o = np.maximum(np.maximum(origin[0:-1:2, 1::2], origin[2::2, 1::2]),
                   np.maximum(origin[1::2, 0:-1:2], origin[1::2, 2::2]))
    origin[1::2, 1::2] = np.where(keep, origin[1::2, 1::2], o)


def _to_output(states, levels, config, width, height):
    """The output image, level map and sample mask from the 1:1 level (and finer levels, box-filtered)."""
    k1 = output_level_index(config)
    base = states[k1]
    if config.supersample == 0:
        image = base.values[:height, :width].copy()
        image[base.bad[:height, :width]] = np.nan
        level_map = base.origin[:height, :width].copy()
        mask = base.own[:height, :width].copy()
        if config.box_correction:
            image = box_correction(image)
        return image, level_map, mask
    finest = states[-1]
    image, level_map, own = downsample(finest, width, height)
    mask = own | base.own[:height, :width]
    return image, level_map, mask


def box_correction(image: np.ndarray) -> np.ndarray:
    """Blend every pixel 1/6 towards the mean of its 4 neighbours (clamped at the border); non-finite
    pixels stay as they are and do not leak into their neighbours."""
    h, w = image.shape[:2]
    bad = ~np.isfinite(image).all(axis=-1)
    safe = np.where(bad[..., None], F32(0), image)

    def nb(di, dj):
        ii = np.clip(np.arange(h) + di, 0, h - 1)
        jj = np.clip(np.arange(w) + dj, 0, w - 1)
        v = safe[ii][:, jj]
        b = bad[ii][:, jj]
        return np.where(b[..., None], safe, v)

    with np.errstate(invalid="ignore", over="ignore"):
        mean4 = F32(0.25) * (((nb(0, -1) + nb(0, 1)) + nb(-1, 0)) + nb(1, 0))
        out = (F32(1) - BOX_WEIGHT) * safe + BOX_WEIGHT * mean4
    return np.where(bad[..., None], image, out).astype(F32)


def footprint_weights(n_out: int, n_lat: int, spacing: float, placement: str):
    """Per-axis box-filter weights from a supersampled level to output pixels: (index, weight) lists.

    ``centre``: the mean of the 1/spacing sub-pixels inside the pixel (midpoint rule). ``nested``: the
    trapezoid rule over the lattice points on the pixel's footprint [x, x+1], renormalised where the
    footprint passes the lattice's edge (half a pixel outside the image).
    """
    k = int(round(1.0 / spacing))
    if placement == "centre":
        idx = np.arange(n_out)[:, None] * k + np.arange(k)[None, :]
        wts = np.full(idx.shape, 1.0 / k)
        return idx, wts
    offs = np.arange(-(k // 2), k // 2 + 1)
    idx = np.arange(n_out)[:, None] * k + offs[None, :]
    base = np.where(np.abs(offs) == k // 2, 0.5, 1.0)[None, :].repeat(n_out, 0)
    inside = (idx >= 0) & (idx < n_lat)
    wts = np.where(inside, base, 0.0)
    wts /= wts.sum(axis=1, keepdims=True)
    return np.clip(idx, 0, n_lat - 1), wts


def downsample(finest: LevelState, width: int, height: int):
    """Box-filter the finest (supersampled) level to the output; also the level map (finest origin in the
    footprint) and which pixels hold a sample of that level."""
    lv = finest.level
    yi, yw = footprint_weights(height, lv.height, lv.spacing, lv.placement)
    xi, xw = footprint_weights(width, lv.width, lv.spacing, lv.placement)
    v = np.where(finest.bad[..., None], F32(np.nan), finest.values)
    out = np.zeros((height, width, v.shape[2]), dtype=np.float64)
    level_map = np.zeros((height, width), dtype=np.uint8)
    own = np.zeros((height, width), dtype=bool)
    for a in range(yi.shape[1]):
        for b in range(xi.shape[1]):
            w = (yw[:, a][:, None] * xw[:, b][None, :])[..., None]
            tap = v[yi[:, a]][:, xi[:, b]]
            out += np.where(w > 0, w * tap, 0.0)
            inside = (w[..., 0] > 0)
            level_map = np.where(inside, np.maximum(level_map, finest.origin[yi[:, a]][:, xi[:, b]]), level_map)
            own |= inside & finest.own[yi[:, a]][:, xi[:, b]]
    return out.astype(F32), level_map, own
