"""The filter of the expensive channel's light (the numpy side of ``gpu_shaders/pass_denoise.glsl``, which
performs the same float32 operations in the same order).

A sampler whose rays are decorrelated between pixels (the scene sampler's per-pixel pattern: each sample's
directions rotated by a hash of its position) has noise where a shared set of directions had ghosts: faint
copies of every object along each shared direction, and a soft shadow drawn as a few hard ones (issue
"scenes made by others"). The noise is removed before the output by an edge-avoiding a-trous wavelet filter
(Dammertz et al. 2010, "Edge-Avoiding A-Trous Wavelet Transform for fast Global Illumination Filtering")
guided by the geometry guide (:mod:`pyramid.core.guide`). Each step averages the 5 x 5 taps of a B3 spline,
``step`` pixels apart, over the taps that lie on the pixel's own surface (the guide's same-surface rule:
object and material, normal, plane offset), so light never leaks across an outline, a crease or a depth
step. Within a surface each tap also weighs

- by how close its normal is to the pixel's: their cosine to the power :data:`NORMAL_POWER` (SVGF's normal
  weight), so the shading of a curved surface keeps its shape;
- by how close its light is to the pixel's: exp(-|L_p - L_q| / (sigma max(L_p, L_q, 0) + LIGHT_FLOOR))
  of the luminance L (the colour weight of Dammertz et al., relative), sigma = LIGHT_SIGMA / sqrt(2)^i at
  the i-th step (each step leaves less noise, and the wider steps reach farther across an edge), so a hard
  shadow's edge or a spot light's cone, which are not noise, stay sharp. LIGHT_SIGMA was chosen against
  converged renders (the mean of 32 unfiltered naive renders with other rays, 480x300), E of the filtered
  naive render at 0.5 / 0.25 / 0.125: the interior (noisy soft light; unfiltered 3.80) 1.19 / 1.20 / 1.41,
  the high-polygon scene (little noise, sharp shadows; unfiltered 0.74) 1.23 / 0.89 / 0.66, outdoor
  (unfiltered 1.00) 1.04 / 0.83 / 0.74; and FLIP against Cycles on the fidelity corpus 0.143 / 0.142 / -.
  A looser weight removes the interior's noise no better and blurs the other scenes' shadow edges.
  (Halving sigma each step kept edges a little better but left more of the pyramid's interpolated noise.)

The light weight, which keeps a shadow's edge, also keeps a pixel whose light is far from all of its
neighbours': a decorrelated bounce whose one ray toward a bright sun in an environment image was blocked
leaves a black dot on a lit floor, and the dots stay. So the first step compares the light of the
despeckled image (:func:`despeckle`: an outlier replaced by a neighbour's light) and averages the true light: the dot
takes its neighbours' taps and gives them its own, and what it lacked is spread around it, not lost (the
despeckled image itself, as the light, would brighten the soft shadow that the dots are samples of). On the
fidelity corpus's sunny HDRI scene (``bin/pyramid bench fidelity``) FLIP against Cycles went from 0.215 to
0.212 (the despeckled image as the light: 0.218).

The pyramid filters each level but the finest too, by :data:`LEVEL_STEPS` (level pixels apart, over the
guide at the level's pixels), once it is finished and before the next level's metric and interpolation
read it, with a light weight that is the stricter the farther apart its taps lie (:func:`light_sigma`).
Left noisy, a coarse level's noise is what the metric sees, and it refines smooth light for its noise
alone; and what the finer levels interpolate from it is noise a few pixels wide, which the final filter's
taps only partly reach. Measured at 480x300 (``bin/pyramid bench scene``), the fewest samples a pixel for
E <= 1% against the filtered naive render:

- (with LIGHT_SIGMA 0.5) the interior (noisy soft light): 0.079 with it, 0.165 with the final filter
  alone; the high-polygon scene (light with little noise and much detail): 0.082 with it, 0.066 without;
  with the output's sigma at every level it took 0.113, and the interior 0.091;
- two steps a level blurred more than they removed (the interior's E 0.93% became 1.36% at one threshold);
- a sigma of its own for the levels (0.5 over the spacing, with 0.25 at the output) took the same samples
  and was farther from the converged render (the high-polygon scene's E 1.69 against 1.51 at 0.082 spp).

It filters the light, not the colour: albedo and textures are applied per pixel after it (the
demultiplexed final pass), so texture detail stays sharp. Only the first three channels are filtered (the
diffuse light); a fourth, the specular light of the lights, keeps its highlights (a blurred highlight is
a larger error than the noise of its soft lights' shadow rays). Pixels where no surface is, and
non-finite values, are left as they are, and a non-finite neighbour is not a tap.
"""

from __future__ import annotations

import numpy as np

from .guide import NONE, check_guide, decode_normal, same_surface, same_surface_cos

F32 = np.float32
TAPS = (F32(1 / 16), F32(4 / 16), F32(6 / 16), F32(4 / 16), F32(1 / 16))  # B3 spline at offsets -2..2
NORMAL_SQUARINGS = 6  # the normal weight's power is 2**6 = 64 (NORMAL_POWER), taken by squaring
NORMAL_POWER = 2**NORMAL_SQUARINGS  # a tap 10 degrees off weighs 0.38, 20 degrees off 0.02
LIGHT_SIGMA = F32(0.25)  # at the first step a tap whose light is 3/4 of the pixel's weighs exp(-1)
LIGHT_FLOOR = F32(1e-4)  # (where both are black)
LUMA = (F32(0.2126), F32(0.7152), F32(0.0722))  # Rec. 709 (of the first three channels)
CHANNELS = 3  # the channels filtered; the others pass through
STEPS = (1, 2, 4)  # the a-trous steps, in output pixels: taps up to 14 pixels away
LEVEL_STEPS = (1,)  # the steps of a level before the finest, in its pixels
DESPECKLE_RANK = 2  # despeckle: a pixel outside its RANK-th lowest and highest neighbour is an outlier
DESPECKLE_MIN = 5  # of its 8 neighbours, at least this many on its surface


def filter_steps(sampler, supersample: int, has_guide: bool) -> tuple:
    """The a-trous steps a pyramid runs for ``sampler``: those it asks for (``denoise_steps``) where there
    is a guide to read (``has_guide``) and the finest level is the output (no supersampling), else none. The
    rule of both the GPU pyramid and the numpy reference."""
    if supersample != 0 or not has_guide:
        return ()
    return tuple(getattr(sampler, "denoise_steps", ()))


def level_filter_steps(steps: tuple, spacing: float, filter_levels: bool = True) -> tuple:
    """The a-trous steps of a finished level of ``spacing`` output pixels that is not the finest, in a
    pyramid whose output filter runs ``steps`` (:func:`filter_steps`): :data:`LEVEL_STEPS` where there is a
    filter, the configuration filters levels (``PyramidConfig.filter_levels``) and the level has a guide of
    its own (spacing >= 1), else none."""
    return LEVEL_STEPS if steps and filter_levels and spacing >= 1 else ()


def denoise(values: np.ndarray, guide: np.ndarray, steps=STEPS, spacing: float = 1.0,
            base: np.ndarray | None = None) -> np.ndarray:
    """``values`` (H, W, C) float32 filtered over the surfaces of ``guide`` (H, W, 4) uint32, one a-trous
    pass per entry of ``steps`` (in pixels of ``values``, a level of ``spacing`` output pixels: see
    :func:`light_sigma`); a new array.

    ``base`` (H, W, C): where the values are a light less a base known at every pixel (a scene's light
    base, samplers/scene.py), that base. The light weight then compares the values but scales by the light
    itself (values plus base): the base's own detail is exact, neither noise nor an edge to keep, while the
    noise grows with the whole light."""
    v = np.array(values, F32)
    base = None if base is None else np.asarray(base, F32)
    h, w = v.shape[:2]
    check_guide(guide, w, h)
    nc = min(CHANNELS, v.shape[2])
    hit = guide[..., 0] != NONE
    normal = decode_normal(guide[..., 3])
    # the first step's light weight compares the despeckled light: a pixel far from all its neighbours
    # takes their taps and gives them its own (its light is spread, not lost)
    despeckled = despeckle(v, guide, normal) if steps else None
    for i, step in enumerate(steps):
        sigma = light_sigma(i, spacing)
        weighed = despeckled if i == 0 else v
        luma = _luminance(weighed)
        scaled = luma if base is None else _luminance(_with_base(weighed, base))
        centre_ok = hit & np.isfinite(v[..., :nc]).all(-1)
        acc = np.zeros((h, w, nc), F32)
        wsum = np.zeros((h, w), F32)
        for a in range(-2, 3):
            for b in range(-2, 3):
                ys, xs = np.arange(h) + a * step, np.arange(w) + b * step
                iy, ix = np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1)
                inside = ((ys >= 0) & (ys < h))[:, None] & ((xs >= 0) & (xs < w))[None, :]
                nb = v[iy][:, ix, :nc]
                ok = inside & np.isfinite(nb).all(-1) & same_surface(guide, guide[iy][:, ix])
                nq = normal[iy][:, ix]
                c = (normal[..., 0] * nq[..., 0] + normal[..., 1] * nq[..., 1]) + normal[..., 2] * nq[..., 2]
                c = np.maximum(c, F32(0))
                for _ in range(NORMAL_SQUARINGS):
                    c = c * c
                lq = luma[iy][:, ix]
                with np.errstate(invalid="ignore", over="ignore"):
                    scale = sigma * np.maximum(np.maximum(scaled, scaled[iy][:, ix]), F32(0)) + LIGHT_FLOOR
                    wl = np.exp(-np.abs(luma - lq) / scale).astype(F32)
                k = (F32(TAPS[a + 2] * TAPS[b + 2]) * c) * wl
                k = np.where(ok, k, F32(0))
                acc += k[..., None] * np.where(ok[..., None], nb, F32(0))
                wsum += k
        out = v.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            out[..., :nc] = np.where(centre_ok[..., None], acc / wsum[..., None], v[..., :nc])
        v = out
    return v


def _with_base(values: np.ndarray, base: np.ndarray | None) -> np.ndarray:
    """The light of ``values`` whose base is ``base`` (pass_denoise.glsl: scale_luminance's)."""
    if base is None:
        return values
    nc = min(values.shape[2], base.shape[2])
    out = values.copy()
    out[..., :nc] = (values[..., :nc] + base[..., :nc]).astype(F32)
    return out


def despeckle(values: np.ndarray, guide: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """``values`` (H, W, C) float32 with every pixel whose light is an outlier among its own surface's
    neighbours replaced by one of them (a new array): what the first step of :func:`denoise` weighs by.

    Of the 8 neighbours that lie on the pixel's surface (the guide's rule) and are finite, where there are
    at least :data:`DESPECKLE_MIN`, a pixel whose luminance lies below the :data:`DESPECKLE_RANK`-th lowest
    of theirs takes that neighbour's light (its first three channels), one above the RANK-th highest that
    one's. An edge, a line one pixel wide and a spot of two by two have at least RANK neighbours on each
    side of them and stay. Ties keep the first neighbour in scan order (rows, then columns, from -1).
    ``normal``: the guide's decoded normals, where the caller has them."""
    v = np.asarray(values, F32)
    h, w = v.shape[:2]
    nc = min(CHANNELS, v.shape[2])
    luma = _luminance(v)
    ok_p = (guide[..., 0] != NONE) & np.isfinite(v[..., :nc]).all(-1)
    normal = decode_normal(guide[..., 3]) if normal is None else normal
    inf = F32(np.inf)
    low = [np.full((h, w), inf, F32) for _ in range(DESPECKLE_RANK)]  # ascending
    high = [np.full((h, w), -inf, F32) for _ in range(DESPECKLE_RANK)]  # descending
    low_v = [np.zeros((h, w, nc), F32) for _ in range(DESPECKLE_RANK)]
    high_v = [np.zeros((h, w, nc), F32) for _ in range(DESPECKLE_RANK)]
    count = np.zeros((h, w), np.int32)
    for a in range(-1, 2):
        for b in range(-1, 2):
            if a == 0 and b == 0:
                continue
            ys, xs = np.arange(h) + a, np.arange(w) + b
            iy, ix = np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1)
            inside = ((ys >= 0) & (ys < h))[:, None] & ((xs >= 0) & (xs < w))[None, :]
            nb = v[iy][:, ix, :nc]
            nq = normal[iy][:, ix]
            c = (normal[..., 0] * nq[..., 0] + normal[..., 1] * nq[..., 1]) + normal[..., 2] * nq[..., 2]
            ok = inside & np.isfinite(nb).all(-1) & same_surface_cos(guide, guide[iy][:, ix], c)
            lq = luma[iy][:, ix]
            count += ok
            _insert(low, low_v, np.where(ok, lq, inf), nb, np.less)
            _insert(high, high_v, np.where(ok, lq, -inf), nb, np.greater)
    enough = ok_p & (count >= DESPECKLE_MIN)
    out = v.copy()
    k = DESPECKLE_RANK - 1
    below, above = enough & (luma < low[k]), enough & (luma > high[k])
    out[..., :nc] = np.where(below[..., None], low_v[k], np.where(above[..., None], high_v[k], v[..., :nc]))
    return out


def _insert(keys, vals, key, val, before):
    """Inserts (key, val) per pixel into the sorted lists ``keys``/``vals`` (in place, the last falls off)
    where ``before(key, keys[i])``: the GLSL pass's insertion, a strict comparison (a tie stays behind)."""
    for i in range(len(keys)):
        take = before(key, keys[i])
        keys[i], key = np.where(take, key, keys[i]), np.where(take, keys[i], key)
        vals[i], val = np.where(take[..., None], val, vals[i]), np.where(take[..., None], vals[i], val)


def light_sigma(i: int, spacing: float = 1.0) -> np.float32:
    """The light weight's sigma at the i-th step (from 0) of a level of ``spacing`` output pixels:
    LIGHT_SIGMA / sqrt(2)^i / spacing (the output: 0.25, 0.177, 0.125). A coarser level's taps lie farther
    apart, and the light's true differences between them grow with that distance where its noise does not."""
    return F32(F32(LIGHT_SIGMA / F32(np.sqrt(F32(2)) ** i)) / F32(spacing))


def _luminance(v: np.ndarray) -> np.ndarray:
    """The luminance the light weight compares (pass_denoise.glsl: light_luminance): Rec. 709 of the first
    three channels, or the first channel of fewer."""
    if v.shape[2] < 3:
        return v[..., 0].astype(F32)
    return ((v[..., 0] * LUMA[0] + v[..., 1] * LUMA[1]) + v[..., 2] * LUMA[2]).astype(F32)
