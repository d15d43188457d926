"""The scene sampler's reflection grid: rough surfaces' mirror rays traced at one pixel in 16.

The pass that finds the surface under every output pixel (the guide pass, or a render's first final pass)
also traces, per pixel, the mirror ray of ``surface_reflection`` and the shadow rays of what it hits: 60% of
that pass on the interior demo (960x540: 368 ms, 155 ms without the mirror rays). A rough surface's lobe
blurs what it reflects over several pixels (from roughness ``REFLECTION_SHARP`` 0.1 on, where the hit begins
to give way to the blurred world), so tracing it at every pixel buys little that interpolation loses. The
grid holds, at each anchor (the output pixels whose frame coordinates are multiples of :data:`SPACING`),
what the mirror ray of the rough surface there brings back (and the share of the lobe that the surface
it hit stands for: ``lobe_blocked_share``) and that surface's guide texel (``core/guide.py``). A pixel on a
rough surface takes the bilinear mean of what the anchors around it on its surface brought back (the
guide's same-surface rule, weights renormalised; the share of an anchor's lobe that its hit does not stand
for, all of it where its ray escaped, counts as the pixel's own world), under its own lobe reflectance and world lookup,
so a texture's metallic or roughness edge on one surface stays sharp; it traces its own ray where no anchor
is on its surface (an outline, a thin object), as does every pixel of a sharper surface. The interior's
pass then takes 246 ms (382 without the grid), the grid's own 27 of them; the naive image moves by E 0.38%
(its noise against a naive render with other rays: E 1.06%), and the fidelity corpus's FLIP against Cycles
stays as it was (mean 0.142; worst 0.256 against 0.254). GLSL: ``scene_sampler.glsl``
(``reflection_anchor``, ``pixel_reflection``) and ``pass_reflection_grid.glsl``; the numpy twin:
``samplers/scene_reference.py`` (``_reflection_grid``, ``_pixel_reflections``).

Anchors are counted in frame coordinates, so a border render takes the anchors of the whole frame's render.

One mirror ray shows a sharp image of what it hits, where a rough lobe shows it blurred, the more so the
farther it lies behind the surface; interpolated from the anchors, that sharp image also had the grid's
staircase along its edges (on a normal-mapped metal floor, blocks 4 pixels wide). So the grid is blurred
before the surfaces' pass reads it (:class:`GridBlur`, ``pass_reflection_blur.glsl``; numpy:
:func:`blur_grid`), on each surface, by a Gaussian as wide as the lobe's spread seen from the camera at the
distance of the mirror image (:func:`blur_sigma`), along rows and then along columns (a 17 x 17 window at
every anchor cost 79 ms at 960x540 on the interior; the two passes 9 ms). The fidelity corpus
(``bin/pyramid bench fidelity``): mean FLIP 0.142 -> 0.141; emission 0.090 -> 0.081, the metals under an HDRI
0.188 -> 0.191, the normal-mapped metals 0.256 -> 0.260 (their staircase gone, their reflections of the
bumps blurred where Cycles' keep them).
"""

from __future__ import annotations

import numpy as np

from .context import parking_framebuffer
from .shaders import cached_render

SPACING = 4  # output pixels between anchors (scene_sampler.glsl: REFLECTION_GRID_SPACING)
VALUE_UNIT, GUIDE_UNIT = 0, 1  # texture units of the grid in the passes that read it (samplers own 0-7)
LOBE_UNIT = 2  # (the blur's own)
# The blur (pass_reflection_blur.glsl, blur_grid). A GGX lobe of alpha reflects directions whose density
# falls to half at 1.29 alpha from the mirror direction (twice the half-vector's 0.644 alpha, where
# (alpha^2 + s^2)^-2 halves); a Gaussian of that half width has sigma 1.1 alpha.
LOBE_SIGMA = np.float32(1.1)
BLUR_MIN = np.float32(0.5)  # anchors: a narrower blur is below what the grid's interpolation blurs anyway
BLUR_REACH = 8  # anchors (32 output pixels): the Gaussian is cut at 2 sigma, so sigma at most 4 anchors
BLUR_DEFINES = {"LOBE_SIGMA": repr(float(LOBE_SIGMA)), "BLUR_MIN": repr(float(BLUR_MIN)), "BLUR_REACH": BLUR_REACH,
                "REFLECTION_GRID_SPACING": SPACING}


def window_origin(window) -> np.ndarray:
    """The frame coordinates (int64 x, y) of camera window (x, y, w, h)'s first pixel, as the GLSL floors
    ``window_origin``."""
    return np.floor(np.asarray(window[:2], np.float64)).astype(np.int64)


def grid_range(window, full_size, spacing: int = SPACING, margin: int = BLUR_REACH):
    """The anchors of the grid of camera window (x, y, w, h) in a frame of ``full_size`` (W, H): (the first
    one's (x, y), in anchors from the frame's origin; (columns, rows)). They run from the one at or before
    the window's first pixel to the one at or after its last (frame coordinates), and on by ``margin``
    anchors (the blur's reach) as far as the whole frame's grid goes, so that a border render blurs the
    anchors the whole frame's render blurs (scene_sampler.glsl: reflection_grid_first)."""
    first = window_origin(window)
    last = first + np.asarray(window[2:4], np.int64) - 1
    lo, hi = first // spacing, -(-last // spacing)
    frame_hi = -(-(np.asarray(full_size[:2], np.int64) - 1) // spacing)
    lo = np.minimum(lo, np.maximum(lo - margin, 0))
    hi = np.maximum(hi, np.minimum(hi + margin, frame_hi))
    n = hi - lo + 1
    return (int(lo[0]), int(lo[1])), (int(n[0]), int(n[1]))


class ReflectionGrid:
    """The grid's textures and passes for one scene sampler, drawn once per render and camera: the anchors,
    then their blur (:class:`GridBlur`; ``value`` and ``lobe`` hold it: what the surfaces' pass reads)."""

    def __init__(self, ctx, defines: dict):
        self.ctx = ctx
        self.program = cached_render(ctx, "fullscreen_vertex.glsl", "pass_reflection_grid.glsl", defines)
        self.vao = ctx.vertex_array(self.program, [])
        self.blur = GridBlur(ctx)
        self.pace_rate = None  # (gpu/pyramid.py Pace: pixels per ms of the last paced piece)
        self.value = self.guide = self.lobe = self.fbo = None
        self.drawn_for = None  # (render number, camera) the grid holds
        # What units 0 to 2 hold while the anchors are drawn: the grid's own textures bound there would be a
        # rendering feedback loop (a slow path in Mesa even where the program samples none of them).
        self._spare = (ctx.texture((1, 1), 4, dtype="f4"), ctx.texture((1, 1), 4, dtype="u4"))

    def draw(self, camera, bind, pace=None):
        """Draw the grid of ``camera``'s window (:func:`grid_range`); ``bind(program)`` binds the scene and
        sets its uniforms; ``pace``: the pyramid's :class:`~pyramid.gpu.pyramid.Pace`, or None (one draw)."""
        size = grid_range(camera.window, camera.full_size)[1]
        if self.value is None or self.value.size != size:
            self._release_targets()
            self.value, self.guide, self.lobe = grid_textures(self.ctx, size, ("f4", "u4", "f4"))
            self.fbo = self.ctx.framebuffer(color_attachments=[self.value, self.guide, self.lobe])
        self._spare[0].use(VALUE_UNIT)
        self._spare[1].use(GUIDE_UNIT)
        self._spare[0].use(LOBE_UNIT)
        bind(self.program)
        rect = (0, 0, *size)
        self.fbo.viewport = rect
        self.fbo.use()
        if pace is None:
            self.vao.render(vertices=3)
        else:
            pace.draw(self, self.fbo, rect)
        self.blur.draw(self.value, self.guide, self.lobe)

    def use(self):
        """Bind the grid for the passes that read it."""
        self.value.use(VALUE_UNIT)
        self.guide.use(GUIDE_UNIT)

    def _release_targets(self):
        if self.fbo is not None:
            parking_framebuffer(self.ctx).use()
        for name in ("fbo", "value", "guide", "lobe"):
            obj = getattr(self, name)
            if obj is not None:
                obj.release()
            setattr(self, name, None)
        self.drawn_for = None

    def release(self):
        self._release_targets()
        self.blur.release()
        self.vao.release()
        for tex in self._spare:
            tex.release()


def grid_textures(ctx, size, dtypes):
    """New RGBA textures of ``size``, one per dtype, read texel by texel (an integer texture filtered
    linearly is incomplete)."""
    import moderngl

    out = []
    for dtype in dtypes:
        tex = ctx.texture(size, 4, dtype=dtype)
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        out.append(tex)
    return out


class GridBlur:
    """The blur of a reflection grid (pass_reflection_blur.glsl; :func:`blur_grid`): along rows into textures
    of its own, then along columns back into the grid's value and lobe."""

    def __init__(self, ctx):
        from ..core import guide as guide_rule

        self.ctx = ctx
        self.program = cached_render(ctx, "fullscreen_vertex.glsl", "pass_reflection_blur.glsl",
                                     {**guide_rule.GLSL_DEFINES, **BLUR_DEFINES})
        for name, unit in (("grid_value", VALUE_UNIT), ("grid_guide", GUIDE_UNIT), ("grid_lobe", LOBE_UNIT)):
            if name in self.program:
                self.program[name].value = unit
        self.vao = ctx.vertex_array(self.program, [])
        self.row = self.row_fbo = None  # (value, lobe) after the rows' pass, and their framebuffer
        self.column_fbo = self._column_of = None  # the framebuffer of the grid's value and lobe

    def draw(self, value, guide, lobe):
        """Blur the grid of textures ``value``, ``guide`` and ``lobe`` in place (value and lobe)."""
        size = value.size
        if self.row is None or self.row[0].size != size:
            self._release_targets()
            self.row = grid_textures(self.ctx, size, ("f4", "f4"))
            self.row_fbo = self.ctx.framebuffer(color_attachments=self.row)
        held = self._column_of
        if held is None or held[0] is not value or held[1] is not lobe:
            if self.column_fbo is not None:
                self.column_fbo.release()
            self.column_fbo = self.ctx.framebuffer(color_attachments=[value, lobe])
            self._column_of = (value, lobe)
        guide.use(GUIDE_UNIT)
        rect = (0, 0, *size)
        for axis, (v, lo), fbo in (((1, 0), (value, lobe), self.row_fbo), ((0, 1), self.row, self.column_fbo)):
            v.use(VALUE_UNIT)
            lo.use(LOBE_UNIT)
            if "blur_axis" in self.program:
                self.program["blur_axis"].value = axis
            fbo.viewport = rect
            fbo.use()
            self.vao.render(vertices=3)

    def _release_targets(self):
        if self.row is None:
            return
        parking_framebuffer(self.ctx).use()
        for obj in (self.row_fbo, *self.row):
            obj.release()
        self.row = self.row_fbo = None

    def release(self):
        self._release_targets()
        if self.column_fbo is not None:
            self.column_fbo.release()
        self.column_fbo = self._column_of = None
        self.vao.release()


def blur_grid(value: np.ndarray, guide: np.ndarray, lobe: np.ndarray) -> np.ndarray:
    """The blurred grid (rows, columns, 4) float32 of the anchors' ``value``, ``guide`` and ``lobe`` (each
    (rows, columns, 4): scene_sampler.glsl reflection_anchor): :func:`blur_line` along rows, then along
    columns (gpu: ReflectionGrid.draw)."""
    value, lobe = blur_line(value, guide, lobe, (1, 0))
    return blur_line(value, guide, lobe, (0, 1))[0]


def blur_sigma(alpha, t, d, fo, fd) -> np.ndarray:
    """pass_reflection_blur.glsl blur_sigma: the blur's sigma in anchors (NaN or below BLUR_MIN: none)."""
    f32 = np.float32
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        px = (LOBE_SIGMA * alpha * t) / (fo + fd * (d + t))
        return np.minimum(px / f32(SPACING), f32(0.5 * BLUR_REACH)).astype(f32)


def blur_line(value: np.ndarray, guide: np.ndarray, lobe: np.ndarray, axis) -> tuple[np.ndarray, np.ndarray]:
    """One pass of pass_reflection_blur.glsl along ``axis`` ((1, 0) rows, (0, 1) columns), the same float32
    operations but for exp: (the blurred value, the lobe with each anchor's t)."""
    from ..core.guide import NONE, same_surface

    f32 = np.float32
    value, lobe = np.asarray(value, f32), np.asarray(lobe, f32)
    guide = np.asarray(guide, np.uint32)
    gh, gw = value.shape[:2]
    ax, ay = axis

    def shifted(a, i, fill):
        """a at (x + i ax, y + i ay) per anchor, ``fill`` outside the grid."""
        i, j = i * ax, i * ay
        out = np.full_like(a, fill)
        if abs(i) < gw and abs(j) < gh:
            ys, xs = slice(max(0, -j), gh - max(0, j)), slice(max(0, -i), gw - max(0, i))
            yq, xq = slice(max(0, j), gh - max(0, -j)), slice(max(0, i), gw - max(0, -i))
            out[ys, xs] = a[yq, xq]
        return out

    # per offset along the axis, whether that anchor lies on each anchor's surface (outside the grid: NONE,
    # on no rough anchor's surface), as both loops below ask it
    offsets = range(-BLUR_REACH, BLUR_REACH + 1)
    on_surface = {i: same_surface(guide, shifted(guide, i, NONE)) for i in offsets}
    rough = guide[..., 0] != NONE
    unknown = rough & (lobe[..., 1] == 0)
    total, count = np.zeros((gh, gw), f32), np.zeros((gh, gw), f32)
    for i in offsets:
        lq = shifted(lobe, i, 0)
        sq = blur_sigma(lq[..., 0], lq[..., 1], shifted(guide[..., 1], i, 0).view(f32), lq[..., 2], lq[..., 3])
        with np.errstate(invalid="ignore"):
            reaches = (sq >= BLUR_MIN) & (f32(abs(i)) <= np.ceil(f32(2) * sq))
        ok = unknown & on_surface[i] & (lq[..., 1] != 0) & reaches
        total += np.where(ok, lq[..., 1], f32(0))
        count += ok
    out_lobe = lobe.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(unknown, total / count, lobe[..., 1]).astype(f32)
    found = unknown & (count > 0)
    out_lobe[found, 1] = t[found]
    sigma = blur_sigma(lobe[..., 0], t, guide[..., 1].view(f32), lobe[..., 2], lobe[..., 3])
    with np.errstate(invalid="ignore", divide="ignore"):
        blurs = rough & ~(unknown & (count == 0)) & (sigma >= BLUR_MIN)
        reach = np.where(blurs, np.ceil(f32(2) * sigma), 0).astype(np.int64)
        k = (f32(-0.5) / (sigma * sigma)).astype(f32)
    acc = np.zeros((gh, gw, 4), f32)
    wsum = np.zeros((gh, gw), f32)
    for i in offsets:
        ok = blurs & (abs(i) <= reach) & on_surface[i]
        with np.errstate(invalid="ignore", over="ignore"):
            w = np.where(ok, np.exp(k * f32(i * i)), f32(0)).astype(f32)
        acc += w[..., None] * shifted(value, i, 0)
        wsum += w
    out = value.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        out[blurs] = acc[blurs] / wsum[blurs, None]
    return out, out_lobe
