"""The Mandelbrot zoom of the paper's "Pyramidal Fractal Renderer" as a sampler (numpy and GLSL).

The pyramid stores one channel, the escape iteration count as ``count / 255`` (integer counts, as the
paper: "storing the iteration count in the pyramid pixels, and applying the color table only at the final
full resolution pass"). Integer counts, not a smooth (fractional) count, because

- flat regions are then *exactly* flat (every point of the set is 255, a band of equal counts is one
  value), so threshold 0 interpolates them and nothing else: the paper's "sample unless binary
  identical"; a smooth count varies everywhere and threshold 0 would sample almost every pixel;
- counts are exact in 8-bit levels (k/255) and float levels alike, so the ``paper`` configuration (8-bit
  levels) and the float ones see the same values;
- correctness is a plain comparison of counts against the float64 reference.

A threshold is therefore in units of the stored value: 0.01 ("1%") is 1% of the iteration range
(2.55 iterations), which is also 1% of the colour table's length. The metric compares it with the sum of
the P3 residuals over the stencil (and, in configurations with ``area_power`` > 0, weighted by the area a
new sample stands for), exactly as for colours.

Precision modes (``precision``):

- ``f32``: float32 throughout; at the zoom's end (a pixel is ~1e-9, float32's spacing near 0.75 is 6e-8)
  dozens of pixels share one complex number and the picture turns into blocks;
- ``ds``: double-single (float-float) arithmetic, ``gpu_shaders/double_single.glsl``, about 48 bits
  [Bail05]; the numpy ``sample`` emulates it bit for bit with float32 arrays;
- ``f64``: native ``double`` where the driver has GL_ARB_gpu_shader_fp64 (llvmpipe does); numpy float64.

The numpy ``sample`` does the arithmetic of the selected mode, so the numpy reference pyramid and the
GLSL agree; ``precision="f64"`` is the float64 reference the other modes are checked against.

The view: complex coordinate of output position (x, y) is ``centre + ((x - W/2) - i (y - H/2)) * fov / W``
(row 0 at the top), ``fov`` being complex units across the width. The benchmark path (benchmarks.md
section 2): centre ``CENTRE``, field of view 1.0 at frame 0 shrinking by 0.8 per frame for 62 frames, with
"field of view" read as the authors' released renderer (the one the benchmark's anchor was measured with)
reads its ``zoom``: the image spans 4·zoom vertically (±2·zoom), so zoom 1.0 shows the whole set and
frame 61 (zoom 1.2e-6) spans 4.9e-6 vertically.
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict

import numpy as np

F32 = np.float32
F64 = np.float64

CENTRE = (-0.7451580638016240, 0.1125749162054177)
ITER_LIMIT = 255
INSIDE = 255  # the count of a point that did not escape within the limit (the colour table's black entry)
FOV_START = 1.0  # the zoom of frame 0
FOV_RATIO = 0.8  # zoom per frame
SPAN_PER_ZOOM = 4.0  # complex units across the image height per unit of zoom (the released renderer's ±2·zoom)
ZOOM_FRAMES = 62
PRECISIONS = {"f32": 0, "ds": 1, "f64": 2}
VALUE_SCALE = F32(1) / F32(255)  # count -> stored value (the GLSL's MANDEL_VALUE_SCALE)
PALETTE_SIZE = 256
FP64_EXTENSION = "GL_ARB_gpu_shader_fp64"


def frame_zoom(frame: int) -> float:
    """The zoom of path frame ``frame``: 1.0 * 0.8^frame."""
    frame = _check_frame(frame)
    return FOV_START * FOV_RATIO**frame


def frame_fov(frame: int, width: int = 1024, height: int = 768) -> float:
    """Complex units across the width of path frame ``frame`` at ``width`` x ``height``: the image spans
    4·zoom vertically (as in the authors' released renderer), so 4·zoom·width/height across."""
    return SPAN_PER_ZOOM * frame_zoom(frame) * width / height


def _check_frame(frame) -> int:
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or frame < 0:
        raise ValueError(f"frame must be a non-negative integer, got {frame!r}")
    return int(frame)


def _check_precision(precision) -> str:
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}; got {precision!r}")
    return precision


def split_ds(value: float) -> tuple[float, float]:
    """A float64 as double-single (hi, lo): hi = float32(value), lo = float32(value - hi)."""
    hi = F32(value)
    lo = F32(F64(value) - F64(hi))
    return float(hi), float(lo)


# -- double-single arithmetic in numpy: the float32 operations of gpu_shaders/double_single.glsl --------
# A ds array is a pair (hi, lo) of float32 arrays. numpy evaluates every float32 operation with one
# rounding and never fuses or reorders, which is what `precise` buys on the GPU.

def ds_two_sum(a, b):
    s = a + b
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    return s, e


def ds_quick_two_sum(a, b):
    s = a + b
    e = b - (s - a)
    return s, e


def ds_two_prod(a, b):
    """The exact product as hi + lo: float64 holds a float32 product exactly (48 <= 53 bits), so this is
    what both the fma form and Dekker's split compute on the GPU."""
    p = np.asarray(a, F64) * np.asarray(b, F64)
    hi = p.astype(F32)
    lo = (p - hi.astype(F64)).astype(F32)
    return hi, lo


def ds_add(a, b):
    s, s_e = ds_two_sum(a[0], b[0])
    t, t_e = ds_two_sum(a[1], b[1])
    s1 = s_e + t
    s, s_e = ds_quick_two_sum(s, s1)
    s2 = s_e + t_e
    return ds_quick_two_sum(s, s2)


def ds_add_fast(a, b):
    s, s_e = ds_two_sum(a[0], b[0])
    lo = a[1] + b[1]
    e = s_e + lo
    return ds_quick_two_sum(s, e)


def ds_sub(a, b):
    return ds_add(a, (-b[0], -b[1]))


def ds_mul(a, b):
    p, p_e = ds_two_prod(a[0], b[0])
    cross = a[0] * b[1] + a[1] * b[0]
    e = p_e + cross
    return ds_quick_two_sum(p, e)


def ds_mul_f(a, b):
    p, p_e = ds_two_prod(a[0], b)
    cross = a[1] * b
    e = p_e + cross
    return ds_quick_two_sum(p, e)


def ds_sqr(a):
    p, p_e = ds_two_prod(a[0], a[0])
    cross = a[0] * a[1]
    e = p_e + (cross + cross)
    return ds_quick_two_sum(p, e)


# -- the colour table ----------------------------------------------------------------------------------

def default_palette(size: int = PALETTE_SIZE) -> np.ndarray:
    """The colour table: (size, 3) float32 in 0..1, entry k for iteration count k; the last entry (the
    iteration limit: points of the set) is black.

    A cyclic deep-blue / white / orange gradient (the control points of the popular "Ultra Fractal"
    gradient), repeating every 64 iterations so the deep frames, whose counts are all large, keep contrast.
    """
    stops = np.array([0.0, 0.16, 0.42, 0.6425, 0.8575, 1.0])
    colours = np.array([[0, 7, 100], [32, 107, 203], [237, 255, 255], [255, 170, 0], [0, 2, 0], [0, 7, 100]],
                       dtype=np.float64) / 255.0
    u = (np.arange(size) / 64.0) % 1.0
    table = np.stack([np.interp(u, stops, colours[:, c]) for c in range(3)], axis=-1)
    table[-1] = 0.0
    return table.astype(F32)


def apply_palette(counts_value: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """Colour of stored values (count / 255, possibly interpolated): the numpy twin of ``pyramid_final``."""
    v = np.asarray(counts_value, F32)
    bad = ~np.isfinite(v)
    with np.errstate(invalid="ignore"):
        t = np.clip(np.where(bad, F32(0), v) * F32(255), F32(0), F32(255)).astype(F32)
    r = np.floor(t + F32(0.5))
    t = np.where(np.abs(t - r) < F32(1.0 / 512.0), r, t).astype(F32)
    i0 = np.floor(t)
    f = (t - i0)[..., None]
    a = i0.astype(np.int64)
    b = np.minimum(a + 1, palette.shape[0] - 1)
    out = (F32(1) - f) * palette[a] + f * palette[b]
    out = out.astype(F32)
    out[bad] = np.nan
    return out


# -- GL capabilities -----------------------------------------------------------------------------------

_fma_cache = weakref.WeakKeyDictionary()


def has_fp64(ctx) -> bool:
    """Whether the GL context offers native double precision in shaders (GL_ARB_gpu_shader_fp64)."""
    return FP64_EXTENSION in ctx.extensions


def require_fp64(ctx):
    """Raise RuntimeError, with a sentence saying what to use instead, when ``ctx`` has no native doubles."""
    if not has_fp64(ctx):
        raise RuntimeError(
            f"precision 'f64' needs native double precision in shaders ({FP64_EXTENSION}), which the GL "
            f"driver {ctx.info.get('GL_RENDERER', '?')!r} does not offer; use precision 'ds' "
            "(double-single emulation) instead")


def fma_is_fused(ctx) -> bool:
    """Whether GLSL ``fma`` rounds once on this driver (tested, not assumed: llvmpipe splits it).

    Runs ``ds_probe.glsl`` with the fma two-product on a product whose low part is known to be non-zero;
    fused means that low part comes back exact.
    """
    cached = _fma_cache.get(ctx)
    if cached is None:
        a = np.array([1.0 + 2.0**-12, 1.1, 0.7451580638016240], F32)
        b = np.array([1.0 - 2.0**-12, 1.3, 0.1125749162054177], F32)
        out = run_ds_probe(ctx, (a, np.zeros_like(a)), (b, np.zeros_like(b)), fma=True)
        hi, lo = ds_two_prod(a, b)
        cached = bool(np.array_equal(out["two_prod"][:, 1], lo) and np.all(lo != 0))
        _fma_cache[ctx] = cached
    return cached


PROBE_OUTPUTS = ("two_prod", "two_sum", "quick_two_sum", "add", "sub", "mul", "mul_f", "sqr", "add_fast")


def run_ds_probe(ctx, a, b, *, fma: bool) -> dict:
    """Evaluate every double-single operation of ``double_single.glsl`` on the GPU.

    Parameters
    ----------
    ctx
        A moderngl context.
    a, b : tuple of float32 arrays
        Operands as ds (hi, lo) arrays of equal length.
    fma : bool
        Compile the fma two-product (True) or Dekker's split (False).

    Returns
    -------
    dict
        ``PROBE_OUTPUTS`` name -> (N, 2) float32 array of (hi, lo) results.
    """
    from ..gpu.context import check_error
    from ..gpu.shaders import compute_program

    ah, al = (np.asarray(v, F32).ravel() for v in a)
    bh, bl = (np.asarray(v, F32).ravel() for v in b)
    n = ah.size
    if not (al.size == bh.size == bl.size == n) or n == 0:
        raise ValueError("run_ds_probe needs non-empty operand arrays of one length")
    prog = compute_program(ctx, "ds_probe.glsl", {"DS_FMA": bool(fma)})
    data = np.stack([ah, al, bh, bl], axis=-1).astype(F32)
    src = ctx.buffer(data.tobytes())
    dst = ctx.buffer(reserve=n * len(PROBE_OUTPUTS) * 8)
    try:
        src.bind_to_storage_buffer(4)
        dst.bind_to_storage_buffer(5)
        prog["probe_count"].value = n
        prog.run((n + 63) // 64)
        ctx.finish()
        check_error(ctx, "the double-single probe")
        out = np.frombuffer(dst.read(), F32).reshape(n, len(PROBE_OUTPUTS), 2).copy()
    finally:
        src.release()
        dst.release()
    return {name: out[:, k] for k, name in enumerate(PROBE_OUTPUTS)}


# -- the sampler ---------------------------------------------------------------------------------------

class MandelbrotSampler:
    """Escape iteration counts of the Mandelbrot set over a ``width`` x ``height`` view.

    Parameters
    ----------
    width, height : int
        Output size in pixels (defines the pixel -> complex mapping; the pyramid renders at this size).
    precision : str
        ``"f32"``, ``"ds"`` (double-single, the paper's) or ``"f64"`` (native double; the numpy side is
        the float64 reference).
    centre : (float, float)
        Complex centre of the view (real, imaginary).
    fov : float
        Complex units across the image width.
    iter_limit : int
        Iterations before a point counts as inside (255 in the paper; at most 255 so counts fit 8 bits).
        Escaped points count 1 .. iter_limit-1; points inside count ``INSIDE`` (255) whatever the limit.
    interior_check : bool
        Return the limit at once for points safely inside the main cardioid or the period-2 bulb. The
        answer is the one the loop gives; only the time changes, in naive and pyramid renders alike.
    palette : ndarray, optional
        (256, 3) colour table (default :func:`default_palette`).
    colour : bool
        Apply the colour table in the final pass (RGB output, the default). False: the output is the
        stored value count/255 itself (1 channel), for comparing counts.
    cost_repeat : int
        Profiling only: the GLSL computes every count this many times (same counts, k times the sampler's
        cost), so ``bench mandelbrot`` can split a render's time into sampling and the pyramid's passes.
    """

    channels = 1
    output_channels = 3
    glsl_file = "mandelbrot_sampler.glsl"

    def __init__(self, width: int, height: int, *, precision: str = "ds", centre=CENTRE, fov: float = FOV_START,
                 iter_limit: int = ITER_LIMIT, interior_check: bool = False, palette=None, colour: bool = True,
                 cost_repeat: int = 1):
        from ..core.levels import check_size

        check_size(width, height)
        self.precision = _check_precision(precision)
        if isinstance(iter_limit, bool) or not isinstance(iter_limit, (int, np.integer)) \
                or not 1 <= iter_limit <= 255:
            raise ValueError(f"iter_limit must be an integer from 1 to 255, got {iter_limit!r}")
        self.iter_limit = int(iter_limit)
        self.interior_check = bool(interior_check)
        palette = default_palette() if palette is None else np.asarray(palette, F32)
        if palette.shape != (PALETTE_SIZE, 3) or not np.isfinite(palette).all():
            raise ValueError(f"palette must be a finite ({PALETTE_SIZE}, 3) array, got shape {palette.shape}")
        self.palette = np.ascontiguousarray(palette, dtype=F32)
        if isinstance(cost_repeat, bool) or not isinstance(cost_repeat, (int, np.integer)) \
                or not 1 <= cost_repeat <= 16:
            raise ValueError(f"cost_repeat must be an integer from 1 to 16, got {cost_repeat!r}")
        self.cost_repeat = int(cost_repeat)
        self.colour = bool(colour)
        if not self.colour:
            self.output_channels = 1
            self.final = None  # core.sampler.apply_final: no final pass
        self.width, self.height = int(width), int(height)
        self.centre = (0.0, 0.0)
        self.fov = 1.0
        self.frame = None
        self.set_view(centre=centre, fov=fov)
        self._gl_palette = None
        self._gl_ctx = None

    # -- the view ------------------------------------------------------------------------------------
    def set_view(self, *, centre=None, fov=None, width=None, height=None) -> MandelbrotSampler:
        """Change the view (any of centre, fov, output size); returns the sampler.

        A GPUPyramid built on this sampler picks the change up at its next render (the view is uniforms).
        """
        from ..core.levels import check_size

        if centre is not None:
            try:
                cr, ci = (float(v) for v in centre)
            except (TypeError, ValueError):
                raise ValueError(f"centre must be a pair of real numbers, got {centre!r}") from None
            if not (math.isfinite(cr) and math.isfinite(ci)):
                raise ValueError(f"centre must be finite, got {centre!r}")
            self.centre = (cr, ci)
        if fov is not None:
            fov = float(fov)
            if not (math.isfinite(fov) and fov > 0):
                raise ValueError(f"fov must be a positive finite number, got {fov!r}")
            self.fov = fov
        if width is not None or height is not None:
            w = self.width if width is None else width
            h = self.height if height is None else height
            check_size(w, h)
            self.width, self.height = int(w), int(h)
        self.frame = None
        return self

    def set_frame(self, frame: int) -> MandelbrotSampler:
        """The view of zoom frame ``frame`` (centre ``CENTRE``, fov 0.8^frame); returns the sampler."""
        self.set_view(centre=CENTRE, fov=frame_fov(frame, self.width, self.height))
        self.frame = int(frame)
        return self

    @classmethod
    def at_frame(cls, frame: int, width: int = 1024, height: int = 768, **options) -> MandelbrotSampler:
        """A sampler showing zoom frame ``frame`` of the benchmark path (options as the constructor's)."""
        return cls(width, height, **options).set_frame(frame)

    def crop(self, x0: int, y0: int, width: int, height: int) -> MandelbrotSampler:
        """A sampler for the window [x0, x0+width) x [y0, y0+height) of this view, at the same pixel size
        (for checking deep frames on small crops). Same precision, limit and palette."""
        for name, v in (("x0", x0), ("y0", y0)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"{name} must be an integer, got {v!r}")
        s = self.pixel_size
        cr = self.centre[0] + ((x0 + width / 2.0) - self.width / 2.0) * s
        ci = self.centre[1] - ((y0 + height / 2.0) - self.height / 2.0) * s
        return MandelbrotSampler(width, height, precision=self.precision, centre=(cr, ci), fov=s * width,
                                 iter_limit=self.iter_limit, interior_check=self.interior_check,
                                 palette=self.palette, colour=self.colour)

    @property
    def pixel_size(self) -> float:
        """Complex units per output pixel."""
        return self.fov / self.width

    def describe(self) -> dict:
        """The view and the precision in use, for reports."""
        return {"precision": self.precision, "centre": list(self.centre), "fov": self.fov,
                "pixel_size": self.pixel_size, "width": self.width, "height": self.height,
                "iter_limit": self.iter_limit, "interior_check": self.interior_check, "frame": self.frame}

    # -- numpy -----------------------------------------------------------------------------------------
    def _offsets(self, x, y):
        """Pixel offsets from the centre (exact in float32, as the GLSL's dx, dy)."""
        x = np.asarray(x, F32).ravel()
        y = np.asarray(y, F32).ravel()
        return x - F32(self.width / 2.0), F32(self.height / 2.0) - y

    def counts(self, x, y) -> np.ndarray:
        """Escape iteration counts (int32, ``INSIDE`` for points that did not escape) at output
        positions ``x``, ``y``, in this sampler's precision."""
        dx, dy = self._offsets(x, y)
        if self.precision == "f64":
            s = F64(self.pixel_size)
            cr = F64(self.centre[0]) + s * dx.astype(F64)
            ci = F64(self.centre[1]) + s * dy.astype(F64)
            return self._iterate(cr, ci, self._step_float, (cr.astype(F32), ci.astype(F32)))
        if self.precision == "f32":
            s = F32(split_ds(self.pixel_size)[0])
            cr = F32(split_ds(self.centre[0])[0]) + s * dx
            ci = F32(split_ds(self.centre[1])[0]) + s * dy
            return self._iterate(cr, ci, self._step_float, (cr, ci))
        scale = tuple(np.full(dx.shape, v, F32) for v in split_ds(self.pixel_size))
        cre = tuple(np.full(dx.shape, v, F32) for v in split_ds(self.centre[0]))
        cim = tuple(np.full(dx.shape, v, F32) for v in split_ds(self.centre[1]))
        cr = ds_add(cre, ds_mul_f(scale, dx))
        ci = ds_add(cim, ds_mul_f(scale, dy))
        return self._iterate_ds(cr, ci)

    def _interior(self, x, y):
        """numpy twin of mandel_interior (float32)."""
        xq = x - F32(0.25)
        y2 = y * y
        q = xq * xq + y2
        card = q * (q + xq) - F32(0.25) * y2
        xb = x + F32(1)
        bulb = xb * xb + y2 - F32(0.0625)
        return (card < F32(-1e-4)) | (bulb < F32(-1e-4))

    @staticmethod
    def _step_float(state, c):
        x, y = state
        x2 = x * x
        y2 = y * y
        escaped = (x2 + y2) > 4
        xy = x * y
        return ((x2 - y2) + c[0], (xy + xy) + c[1]), escaped

    def _iterate(self, cr, ci, step, c32):
        n = cr.shape[0]
        out = np.full(n, INSIDE, np.int32)
        alive = np.arange(n)
        if self.interior_check:
            keep = ~self._interior(*c32)
            alive = alive[keep]
            cr, ci = cr[keep], ci[keep]
        state = (np.zeros_like(cr), np.zeros_like(ci))
        c = (cr, ci)
        with np.errstate(over="ignore", invalid="ignore"):
            for it in range(self.iter_limit):
                if alive.size == 0:
                    break
                new, escaped = step(state, c)
                if escaped.any():
                    out[alive[escaped]] = it
                    keep = ~escaped
                    alive = alive[keep]
                    new = tuple(v[keep] for v in new)
                    c = tuple(v[keep] for v in c)
                state = new
        return out

    def _iterate_ds(self, cr, ci):
        n = cr[0].shape[0]
        out = np.full(n, INSIDE, np.int32)
        alive = np.arange(n)
        if self.interior_check:
            keep = ~self._interior(cr[0], ci[0])
            alive = alive[keep]
            cr = (cr[0][keep], cr[1][keep])
            ci = (ci[0][keep], ci[1][keep])
        zero = np.zeros(alive.size, F32)
        x, y = (zero, zero), (zero, zero)
        with np.errstate(over="ignore", invalid="ignore"):
            for it in range(self.iter_limit):
                if alive.size == 0:
                    break
                x2, y2 = ds_sqr(x), ds_sqr(y)
                escaped = (x2[0] + y2[0]) > F32(4)
                if escaped.any():
                    out[alive[escaped]] = it
                    keep = ~escaped
                    alive = alive[keep]
                    x, y, x2, y2, cr, ci = (tuple(p[keep] for p in v) for v in (x, y, x2, y2, cr, ci))
                xy = ds_mul(x, y)
                x = ds_add_fast(ds_add_fast(x2, (-y2[0], -y2[1])), cr)
                y = ds_add_fast((xy[0] + xy[0], xy[1] + xy[1]), ci)
        return out

    def sample(self, x, y):
        """Stored values ``count / 255`` at output positions (the sampler protocol), (N, 1) float32."""
        return (self.counts(x, y).astype(F32) * VALUE_SCALE)[:, None]

    def final(self, image):
        """The colour table on the finished (H, W, 1) image -> (H, W, 3) (the paper's final pass)."""
        return apply_palette(np.asarray(image, F32)[:, :, 0], self.palette)

    def count_image(self) -> np.ndarray:
        """Iteration counts of every output pixel centre, (height, width) int32 (numpy, this precision)."""
        j, i = np.meshgrid(np.arange(self.width, dtype=F32), np.arange(self.height, dtype=F32))
        return self.counts(j + F32(0.5), i + F32(0.5)).reshape(self.height, self.width)

    def gpu_count_image(self) -> np.ndarray:
        """Iteration counts of every output pixel centre from the GLSL sampler (a naive GPU render of a
        colourless twin of this sampler), (height, width) int32: the GPU counterpart of :meth:`count_image`."""
        from ..core.config import DEFAULT
        from ..gpu.pyramid import GPUPyramid

        twin = MandelbrotSampler(self.width, self.height, precision=self.precision, centre=self.centre,
                                 fov=self.fov, iter_limit=self.iter_limit, interior_check=self.interior_check,
                                 palette=self.palette, colour=False)
        g = GPUPyramid(twin, DEFAULT)
        try:
            value, _ = g.render_naive(self.width, self.height)
        finally:
            g.release()
            twin.gl_release()
        return np.rint(value[:, :, 0].astype(np.float64) * 255.0).astype(np.int32)

    # -- GLSL ------------------------------------------------------------------------------------------
    @property
    def gl_defines(self) -> dict:
        from ..gpu.context import get_context

        ctx = get_context()
        if self.precision == "f64":
            require_fp64(ctx)
        colour = {"PYRAMID_HAS_FINAL": 1} if self.colour else {}
        return {
            **colour,
            "MANDEL_PRECISION": PRECISIONS[self.precision],
            "MANDEL_ITER_LIMIT": self.iter_limit,
            "MANDEL_INTERIOR_CHECK": self.interior_check,
            "DS_FMA": fma_is_fused(ctx) if self.precision == "ds" else True,
            "MANDEL_COST_REPEAT": self.cost_repeat,
        }

    def gl_bind(self, ctx, program):
        """Upload the colour table (once per context) and set the view's uniforms on ``program``."""
        if self._gl_palette is None or self._gl_ctx is not ctx:
            import moderngl

            rgba = np.concatenate([self.palette, np.ones((PALETTE_SIZE, 1), F32)], axis=1)
            tex = ctx.texture((PALETTE_SIZE, 1), 4, data=np.ascontiguousarray(rgba).tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self._gl_palette, self._gl_ctx = tex, ctx
        values = {
            "mandel_centre_re": split_ds(self.centre[0]),
            "mandel_centre_im": split_ds(self.centre[1]),
            "mandel_scale": split_ds(self.pixel_size),
            "mandel_half": (self.width / 2.0, self.height / 2.0),
            "mandel_centre_d": self.centre,
            "mandel_scale_d": self.pixel_size,
            "mandel_zero": 0.0,
        }
        for name, value in values.items():
            u = program.get(name, None)
            if u is not None:
                u.value = value
        u = program.get("mandel_palette", None)
        if u is not None:
            self._gl_palette.use(location=0)
            u.value = 0

    def gl_release(self):
        if self._gl_palette is not None:
            self._gl_palette.release()
            self._gl_palette = None


# -- the small API the Blender extension calls ----------------------------------------------------------

_renderers: OrderedDict = OrderedDict()
_RENDERER_CACHE = 4


def zoom_renderer(width: int, height: int, config, precision: str = "ds", *, interior_check: bool = False):
    """A (sampler, GPUPyramid) pair for the zoom at this size, configuration and precision, compiled once
    and kept (the last few are cached, so a viewport can render frame after frame without recompiling)."""
    from ..gpu.pyramid import GPUPyramid

    key = (int(width), int(height), config, _check_precision(precision), bool(interior_check))
    hit = _renderers.get(key)
    if hit is not None:
        _renderers.move_to_end(key)
        return hit
    sampler = MandelbrotSampler(width, height, precision=precision, interior_check=interior_check)
    pair = (sampler, GPUPyramid(sampler, config))
    _renderers[key] = pair
    while len(_renderers) > _RENDERER_CACHE:
        _, (old_sampler, old_pyramid) = _renderers.popitem(last=False)
        old_pyramid.release()
        old_sampler.gl_release()
    return pair


def render_zoom_frame(frame: int, width: int, height: int, config, threshold: float, precision: str = "ds",
                      *, interior_check: bool = False):
    """Render frame ``frame`` of the benchmark zoom with the GPU pyramid.

    Parameters
    ----------
    frame : int
        Zoom frame (fov 0.8^frame around ``CENTRE``); frames past 61 keep zooming.
    width, height : int
        Output size.
    config : PyramidConfig
        Pyramid configuration (the benchmark uses start 8: four levels from 1/8 resolution).
    threshold : float
        In units of the stored value count/255 (0.01 = 1% of the iteration range); 0 interpolates only
        where the metric is exactly 0.
    precision : str
        ``"f32"``, ``"ds"`` or ``"f64"``.
    interior_check : bool
        See :class:`MandelbrotSampler`.

    Returns
    -------
    (ndarray, PyramidResult)
        The (height, width, 3) float32 RGB image and the full result (its ``image`` is the same RGB).
    """
    sampler, pyramid = zoom_renderer(width, height, config, precision, interior_check=interior_check)
    sampler.set_frame(frame)
    result = pyramid.render(width, height, threshold)
    return result.image, result
