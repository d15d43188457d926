"""The GPU pyramid: the algorithm of ``core/reference.py`` as GLSL passes through moderngl.

Per finer level (paper section "Pyramidal Rendering": one pass over the finer grid, as in the paper's
shader, split so that pixels that interpolate cost nothing):

1. ``pass_metric`` (fragment, coarse grid): the area-weighted error metric of every coarse pixel;
   ``pass_cells`` (nested placement): which cells refine;
2. ``pass_select`` (fragment, fine grid): interpolate now, or mark the pixel for sampling; ``pass_compact``
   (compute, one invocation per 4x4 block): the marked pixels as a compacted sample list, in block order;
3. ``pass_args`` + ``pass_sample`` (compute): an indirect dispatch running the sampler only on the listed
   pixels (on a CPU rasterizer such as llvmpipe a pixel that interpolates would otherwise still pay for a
   neighbour in its SIMD lane that samples); the list is an r32ui image (an SSBO caps at 128 MiB there);
4. ``pass_fill`` (compute, nested placement): cell centres from their edge midpoints, in place;
   ``pass_apron``: the level's apron, filled with the border rule.

``pass_grid`` samples the coarsest level; ``pass_output`` box-corrects or box-filters to the output and runs
the sampler's final pass; ``pass_naive`` is the one-sample-per-pixel renderer it is measured against.
Full-grid passes are fragment shaders because llvmpipe shades and stores a full grid several times faster
that way than through compute image stores; the same float32 operations run either way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time

import numpy as np

from ..core import denoise
from ..core import guide as guide_rule
from ..core.config import POLY_TERMS, PyramidConfig
from ..core.guide import check_guide
from ..core.levels import Level, build_levels, output_level_index
from ..core.metrics import area_weight, stencil_offsets, stencil_radius
from ..core.reference import BOX_WEIGHT, _check_threshold
from ..core.result import LevelState, PyramidResult
from .context import check_error, get_context, parking_framebuffer, renderer_name
from .sampler import GLSampler
from .shaders import cached_compute, cached_render

FLAG_ORIGIN, FLAG_OWN, FLAG_SAMPLED, FLAG_BAD = 31, 32, 64, 128
COMPACT_TILE = 4  # pixels per side of the blocks pass_compact lists in order (define COMPACT_TILE)
COMPACT_GROUP = 8  # pass_compact's work groups: COMPACT_GROUP x COMPACT_GROUP blocks
LIST_WIDTH_LOG2 = 12  # the sample-list image is 1 << LIST_WIDTH_LOG2 texels wide (common.glsl: list_texel)
LIST_WIDTH = 1 << LIST_WIDTH_LOG2
MIN_SAMPLE_CHUNK = 64  # the smallest adapted chunk (one work group of pass_sample)
GUIDE_DEFERRED_COUNTER = 31  # the counter (of the 32) that counts the guide's deferred pixels (pass_guide.glsl)
GUIDE_IMAGE_UNIT = 4  # where pass_guide_deferred.glsl writes the guide
OUTLINE_COUNTER = 30  # the counter that counts the output's outline pixels (pass_outline_list.glsl)
OUTLINE_IMAGE_UNIT = 4  # where pass_outline.glsl rewrites the output image (a pass of its own, not the guide's)
OUTLINE_COLOURS_UNIT = 6  # and where it keeps the new colours between its two dispatches
INFO_BAD = 64  # pass_output's info byte: origin | own << 5 | non-finite << 6
MAX_CHANNELS = 4
# Texture units of the pyramid's own inputs; samplers use units 0-7 for theirs. Image units: 0-3 levels
# written, 4 the guide's deferred pixels, 5 the sample list (the scene tracer takes 8, the scene sampler
# 9-13), and IMAGE_UNIT the inputs where they are read as images (read_images; common.glsl: PYRAMID_INPUT).
UNIT = {"coarse_values": 8, "coarse_flags": 9, "metric_in": 10, "cells_in": 11, "level_values": 12,
        "level_flags": 13, "base_flags": 14, "guide_in": 15}
IMAGE_UNIT = {name: 16 + i for i, name in enumerate(UNIT)}
VALUE_INPUTS = ("coarse_values", "level_values")  # textures where the levels are 8-bit (common.glsl: VALUES_INPUT)


def reads_images(ctx) -> bool:
    """Whether the passes read their inputs as images on this GL: on a CPU rasterizer, where an imageLoad
    costs well under half of a texelFetch (llvmpipe: 4 loads per pixel of a 1024x768 pass 3.0 ms against
    7.5 ms over the pass's own cost); a GPU keeps its texture cache."""
    name = renderer_name(ctx).lower()
    return "llvmpipe" in name or "softpipe" in name


class Pace:
    """Bounds how long one GL call may take, for a caller whose other threads must keep running.

    moderngl holds Python's GIL for the whole of each call, and on a CPU rasterizer (llvmpipe) a call that
    waits for a large fragment pass (a compute dispatch reading its target, a readback) holds it for as long
    as that pass takes: hundreds of milliseconds at 1920x1080, during which Blender's UI thread, which needs
    the GIL for every Python callback and panel, is frozen. With ``slice_ms`` set, the large passes are drawn
    in horizontal bands (a scissor rectangle: every pixel is shaded exactly as in one draw), each finished
    before the next and followed by a yield of the GIL, with the band height adapted so a band takes about
    ``slice_ms``; readbacks go in bands too. Without it (``None``, for benchmarks and batch work) every pass
    is one draw.

    ``test_break`` (set by a render for its duration) is checked after every band: a final render's one
    pass can take minutes (a naive render with hundreds of diffuse rays per pixel), and Esc must stop it
    within a band, not after it. It raises :class:`Cancelled`.
    """

    FIRST_BAND_PIXELS = 256  # the first piece of a pass's first paced draw (a traced sample with a 32-ray
    # diffuse bounce costs about 0.15 ms on llvmpipe: 256 of them about 40 ms); each next piece at most twice
    # the last, since the cost per pixel changes across the image (a row of sky costs nothing, a row of
    # floor a lot). A later draw of the same pass starts from half the rate its last piece showed.
    BLOCK = 4  # llvmpipe shades blocks of 4x4 pixels: a piece that cuts through one still shades all of it,
    # so pieces end on multiples of 4 rows and columns (tiny pieces of part of a row made the geometry guide
    # at 960x540 cost 60% more than one draw)

    def __init__(self, ctx, slice_ms: float | None = None):
        if slice_ms is not None and not slice_ms > 0:
            raise ValueError(f"slice_ms must be positive or None, got {slice_ms!r}")
        self.ctx = ctx
        self.slice_ms = slice_ms
        self.test_break = None
        self._dispatch_rates = {}  # id(program) -> work-group rows per ms of its last paced band (a hint)

    def draw(self, pass_, fbo, rect):
        """``pass_.vao`` over ``rect`` (x, y, w, h) of ``fbo`` (viewport and target already set)."""
        x, y, w, h = rect
        if self.slice_ms is None or w * h <= self.FIRST_BAND_PIXELS:
            pass_.vao.render(vertices=3)
            return
        self.ctx.finish()  # the work queued before this pass is not this pass's cost
        b = self.BLOCK
        row, col = y, x
        rate = pass_.pace_rate
        pixels = self.FIRST_BAND_PIXELS if rate is None else max(self.FIRST_BAND_PIXELS, 0.5 * rate * self.slice_ms)
        try:
            while row < y + h:
                block_end = min(y + h, (row // b + 1) * b)  # the end of the block row that `row` is in
                if col == x and pixels >= w * (block_end - row):  # whole rows, to a block row's end
                    end = max(block_end, (row + int(pixels // w)) // b * b)
                    rect = (x, row, w, min(end, y + h) - row)
                else:  # part of one block row: the rows of an expensive pass are longer than a slice
                    end = max((col // b + 1) * b, (col + int(pixels // (block_end - row))) // b * b)
                    rect = (col, row, min(end, x + w) - col, block_end - row)
                fbo.scissor = rect
                t0 = time.perf_counter()
                pass_.vao.render(vertices=3)
                self.ctx.finish()
                done = rect[2] * rect[3]
                ms = (time.perf_counter() - t0) * 1000.0
                pass_.pace_rate = done / max(ms, 1e-3)
                pixels = max(1, min(2 * pixels, self.slice_ms * pass_.pace_rate))
                if col + rect[2] >= x + w:
                    row, col = row + rect[3], x
                else:
                    col += rect[2]
                self._between_bands()
        finally:
            fbo.scissor = None

    def dispatch(self, program, groups_x: int, groups_y: int, *, row_uniform: str = "group_row0"):
        """``program.run(groups_x, groups_y, 1)``; when pacing, in bands of work-group rows (the program
        offsets its rows by the uniform ``row_uniform``), each finished before the next and followed by a
        yield of the GIL, sized as :meth:`draw` sizes its pieces. A compute dispatch on llvmpipe runs
        before the call returns, so one over a large level holds the GIL throughout."""
        if self.slice_ms is None or groups_y <= 1:
            _set(program, row_uniform, 0)
            program.run(groups_x, groups_y, 1)
            return
        self.ctx.finish()
        rate = self._dispatch_rates.get(id(program))
        rows = 1 if rate is None else max(1, int(0.5 * rate * self.slice_ms))
        row = 0
        try:
            while row < groups_y:
                n = min(rows, groups_y - row)
                _set(program, row_uniform, row)
                t0 = time.perf_counter()
                program.run(groups_x, n, 1)
                self.ctx.finish()
                rate = n / max((time.perf_counter() - t0) * 1000.0, 1e-3)
                self._dispatch_rates[id(program)] = rate
                row += n
                rows = max(1, min(2 * n, int(self.slice_ms * rate)))
                self._between_bands()
        finally:
            _set(program, row_uniform, 0)

    @contextlib.contextmanager
    def cancelled_by(self, test_break):
        """Check ``test_break`` after every band while the block runs."""
        self.test_break = test_break
        try:
            yield
        finally:
            self.test_break = None

    def _between_bands(self):
        time.sleep(0)  # let the other threads take the GIL
        if self.test_break is not None and self.test_break():
            raise Cancelled("render cancelled")

    def read_into(self, fbo, out: np.ndarray, *, attachment: int = 0, dtype: str = "f4"):
        """``out`` ((h, w, c), rows bottom to top) from ``fbo``'s colour attachment (moderngl ``dtype``: "f4"
        float, "u1" an 8-bit integer texture), in bands of about 256K texels (a copy of a few ms each; 1M
        texels took up to 38 ms at 1920x1080) when pacing."""
        h, w = out.shape[:2]
        c = out.shape[2] if out.ndim == 3 else 1
        if self.slice_ms is None:
            fbo.read_into(out, viewport=(0, 0, w, h), components=c, attachment=attachment, dtype=dtype)
            return
        rows = max(1, (1 << 18) // max(w, 1))
        for y0 in range(0, h, rows):
            n = min(rows, h - y0)
            fbo.read_into(out[y0:y0 + n], viewport=(0, y0, w, n), components=c, attachment=attachment,
                          dtype=dtype)
            time.sleep(0)


class _Pass:
    """A fragment pass: its program and an attribute-less vertex array drawing one covering triangle."""

    def __init__(self, ctx, name, defines, virtual, units):
        self.program = cached_render(ctx, "fullscreen_vertex.glsl", name, defines, virtual)
        self.vao = ctx.vertex_array(self.program, [])
        self.pace_rate = None  # pixels per ms of its last paced piece (Pace.draw), None before one
        for name_, unit in units.items():  # (the inputs read as textures; images have their binding)
            _set(self.program, name_, unit)

    def get(self, name, default=None):
        return self.program.get(name, default)

    def draw(self, fbo, viewport=None, pace: Pace | None = None):
        rect = viewport or (0, 0, *fbo.size)
        fbo.viewport = rect
        fbo.use()
        if pace is None:
            self.vao.render(vertices=3)
        else:
            pace.draw(self, fbo, rect)


class _Units:
    """Which texture is bound to which of the pyramid's units. A texture that is drawn into must not stay
    bound to a unit at the same time (a rendering feedback loop, which Mesa handles on a slow path even when
    the program never samples that unit), so drawing first unbinds the targets."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.bound = {}
        self.dummy = ctx.texture((1, 1), 1, dtype="u1")

    def use(self, tex, unit):
        tex.use(unit)
        self.bound[unit] = tex

    def release_targets(self, targets):
        for unit, tex in list(self.bound.items()):
            if any(tex is t for t in targets):
                self.dummy.use(unit)
                del self.bound[unit]


def _set(prog, name, value):
    """Set a uniform if the compiler kept it (unused uniforms are optimised away)."""
    u = prog.get(name, None)
    if u is not None:
        u.value = value


def _groups(n, size):
    return (n + size - 1) // size


class GPUPyramid:
    """Compiled passes of one (sampler, config) pair; ``render`` may be called many times.

    Parameters
    ----------
    sampler
        A sampler with GLSL (see :mod:`pyramid.gpu.sampler`); at most 4 channels on the GPU.
    config : PyramidConfig
    ctx
        A moderngl context; the process's headless context by default.
    slice_ms : float, optional
        Draw the large passes in pieces of about this many milliseconds, yielding Python's GIL between them
        (:class:`Pace`), for a caller whose other threads must stay responsive (Blender's UI thread); None
        (the default) draws each pass at once.
    read_images : bool, optional
        Read the passes' inputs as images rather than textures (the same results); None (the default):
        :func:`reads_images` of the context.
    """

    def __init__(self, sampler, config: PyramidConfig, ctx=None, *, slice_ms: float | None = None,
                 read_images: bool | None = None):
        self.ctx = ctx or get_context()
        self.read_images = reads_images(self.ctx) if read_images is None else bool(read_images)
        # Which inputs are bound as images, and the texture units of the others.
        self._images = {n: IMAGE_UNIT[n] for n in IMAGE_UNIT
                        if self.read_images and not (n in VALUE_INPUTS and config.storage == "u8")}
        self._texture_units = {n: u for n, u in UNIT.items() if n not in self._images}
        self.pace = Pace(self.ctx, slice_ms)
        self.sampler = GLSampler(sampler)
        self.config = config
        ch = self.sampler.channels
        if not 1 <= ch <= MAX_CHANNELS:
            raise ValueError(f"the GPU pyramid takes 1 to {MAX_CHANNELS} channels; this sampler has {ch} "
                             "(use the numpy reference, core.reference.render_reference, for more)")
        self._textures = {}
        self._buffers = {}
        self._fbos = {}
        self._units = _Units(self.ctx)
        # Formats sized to the channels (llvmpipe's image stores cost per byte).
        self._components = {1: 1, 2: 2, 3: 4, 4: 4}[ch]
        suffix = {1: "r", 2: "rg", 4: "rgba"}[self._components]
        # Level textures carry an apron as wide as the furthest tap past the edge (see coarse_fetch.glsl).
        self.apron = stencil_radius(config)
        # The light filter the sampler asks for (core/denoise.py: its a-trous steps; none: no filter). It
        # reads the geometry guide, and runs where the finest level is the output (no supersampling).
        glsl_guide = bool(self.sampler.defines.get("PYRAMID_HAS_GUIDE"))
        self.denoise_steps = denoise.filter_steps(sampler, config.supersample, glsl_guide or hasattr(sampler, "guide"))
        # Outline antialiasing after the output pass, where the sampler has it (with a GLSL guide) and the
        # output is the 1:1 level's (a supersampled one is area-filtered already).
        antialias = bool(self.sampler.defines.get("PYRAMID_HAS_ANTIALIAS")) and glsl_guide and config.supersample == 0
        # The geometry guide (core/guide.py): drawn by the sampler's GLSL (pyramid_guide), or its numpy guide;
        # for the guided pyramid, the light filter and the outlines.
        self.guide_source = None
        self._guide_view = None  # (sampler's guide_key(), width, height) of the guide texture
        if config.guide or self.denoise_steps or antialias:
            if glsl_guide:
                self.guide_source = "glsl"
            elif hasattr(sampler, "guide"):
                self.guide_source = "numpy"
        self.guided = config.guide and self.guide_source is not None
        common = {
            "APRON": self.apron,
            "LIST_WIDTH_LOG2": LIST_WIDTH_LOG2,
            "GUIDE_DEFERRED_COUNTER": GUIDE_DEFERRED_COUNTER,
            "OUTLINE_COUNTER": OUTLINE_COUNTER,
            "OUTLINE_IMAGE_UNIT": OUTLINE_IMAGE_UNIT,
            "OUTLINE_COLOURS_UNIT": OUTLINE_COLOURS_UNIT,
            "COMPACT_TILE": COMPACT_TILE,
            "COMPACT_GROUP": COMPACT_GROUP,
            "PYRAMID_CHANNELS": ch,
            "STORAGE_FORMAT": f"{suffix}8" if config.storage == "u8" else f"{suffix}32f",
            "STORAGE_U8": config.storage == "u8",
            "VALUE_SPACE_LOG": config.value_space == "log",
            "BORDER_EXTRAPOLATE": config.border == "extrapolate",
            "PLACEMENT_NESTED": config.placement == "nested",
            "GUIDED": self.guided,
            **guide_rule.GLSL_DEFINES,
            "PYRAMID_FINAL_STORED": 0,
            "PYRAMID_READ_IMAGES": self.read_images,
            **{f"UNIT_{n.upper()}": (IMAGE_UNIT if n in self._images else UNIT)[n] for n in UNIT},
            **self.sampler.defines,
        }
        virtual = {"sampler.glsl": self.sampler.source}
        taps = stencil_offsets(config.stencil)
        metric_defs = {
            "METRIC_POLY": POLY_TERMS.get(config.metric, 0),
            "METRIC_CONTRAST": config.metric == "contrast",
            "METRIC_RANDOM": config.metric == "random",
            "DISTANCE_L1": config.distance == "L1",
            "COMBINE_MAX": config.combine == "max",
            "STENCIL_COUNT": len(taps),
            "STENCIL_TAPS": ", ".join(f"ivec2({dx}, {dy})" for dx, dy in taps),
        }
        out_defs = {
            "SUPERSAMPLE_FACTOR": 2**config.supersample,
            "BOX_CORRECTION": config.box_correction and config.supersample == 0,
            "BOX_WEIGHT": repr(float(BOX_WEIGHT)),
        }
        ctx = self.ctx
        nested = config.placement == "nested"

        def render_pass(name, defines, files=None):
            return _Pass(ctx, name, defines, files or {}, self._texture_units)

        self.p_grid = render_pass("pass_grid.glsl", common, virtual)
        self.p_metric = render_pass("pass_metric.glsl", {**common, **metric_defs})
        self.p_cells = render_pass("pass_cells.glsl", common) if nested else None
        self.p_select = render_pass("pass_select.glsl", {**common, "FOOTPRINT": config.footprint})
        self.p_compact = cached_compute(ctx, "pass_compact.glsl", common, {})
        self.p_args = cached_compute(ctx, "pass_args.glsl", {}, {})
        self.p_sample = cached_compute(ctx, "pass_sample.glsl", common, virtual)
        self.p_fill = cached_compute(ctx, "pass_fill.glsl", common, {}) if nested else None
        self.p_apron = cached_compute(ctx, "pass_apron.glsl", common, {})
        self.p_output = render_pass("pass_output.glsl", {**common, **out_defs}, virtual)
        self.p_naive = render_pass("pass_naive.glsl", {**common, "STORAGE_U8": False}, virtual)
        self.p_preview = render_pass("pass_preview.glsl", common, virtual)
        # The output and the previews again, compiled to composite from what an earlier final pass of the
        # render stored, for a sampler that may allow it (gl_before_final; see _final_pass).
        stored = {"PYRAMID_FINAL_STORED": 1}
        self.p_output_stored = self.p_preview_stored = None
        if self.sampler.stores_final:
            self.p_output_stored = render_pass("pass_output.glsl", {**common, **out_defs, **stored}, virtual)
            self.p_preview_stored = render_pass("pass_preview.glsl", {**common, **stored}, virtual)
        self.p_guide = render_pass("pass_guide.glsl", common, virtual) if self.guide_source == "glsl" else None
        # Where the sampler draws the guide without rays at most pixels, the pixels that trace one are listed
        # and drawn by a compute pass over the list (see _guide).
        self.p_guide_deferred = None
        if self.p_guide is not None and self.sampler.defines.get("PYRAMID_GUIDE_UNTRACED"):
            self.p_guide_deferred = cached_compute(ctx, "pass_guide_deferred.glsl", common, virtual)
        # The outlines' antialiasing: their pixels listed, then shaded again (see _antialias).
        self.p_outline_list = self.p_outline = self.p_outline_apply = None
        self.outline_pixels = 0  # how many the last output antialiased
        if antialias:
            self.p_outline_list = cached_compute(ctx, "pass_outline_list.glsl", common, {})
            self.p_outline = cached_compute(ctx, "pass_outline.glsl", {**common, "OUTLINE_APPLY": 0}, virtual)
            self.p_outline_apply = cached_compute(ctx, "pass_outline.glsl", {**common, "OUTLINE_APPLY": 1}, virtual)
            if "guide_in" in self._texture_units:
                for prog in (self.p_outline_list, self.p_outline):
                    _set(prog, "guide_in", UNIT["guide_in"])
            if "level_values" in self._texture_units:
                _set(self.p_outline, "level_values", UNIT["level_values"])
        # The light filter (core/denoise.py), and the naive render's samples alone for it (or for the outlines).
        self.p_denoise = self.p_denoise_first = self.p_despeckle = self.p_naive_light = None
        if self.denoise_steps:
            atrous = {**common, "LIGHT_FLOOR": repr(float(denoise.LIGHT_FLOOR)),
                      "NORMAL_SQUARINGS": denoise.NORMAL_SQUARINGS}
            self.p_denoise = render_pass("pass_denoise.glsl", {**atrous, "DESPECKLED_LIGHT": 0})
            self.p_denoise_first = render_pass("pass_denoise.glsl", {**atrous, "DESPECKLED_LIGHT": 1})
            self.p_despeckle = render_pass("pass_denoise.glsl", {
                **common, "DESPECKLE": 1, "DESPECKLED_LIGHT": 0, "DESPECKLE_RANK": denoise.DESPECKLE_RANK,
                "DESPECKLE_MIN": denoise.DESPECKLE_MIN})
        if self.denoise_steps or self.p_outline is not None:
            self.p_naive_light = render_pass("pass_naive.glsl", {**common, "STORAGE_U8": False, "NAIVE_LIGHT": 1},
                                             virtual)
        if self.p_fill is not None and "guide_in" in self._texture_units:
            _set(self.p_fill, "guide_in", UNIT["guide_in"])
        check_error(ctx, "compiling the pyramid passes")

    # -- resources ---------------------------------------------------------------------------------
    def _texture(self, key, size, components, dtype):
        tex = self._textures.get(key)
        if tex is None or tex.size != size:
            if tex is not None:
                parking_framebuffer(self.ctx).use()
                tex.release()
                for k in [k for k in self._fbos if key in k]:
                    self._fbos.pop(k).release()
            import moderngl

            tex = self.ctx.texture(size, components, dtype=dtype)
            tex.repeat_x = tex.repeat_y = False
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._textures[key] = tex
        return tex

    def _fbo(self, *keys):
        """The framebuffer drawing into the textures ``keys`` (unbound from every sampling unit first)."""
        targets = [self._textures[k] for k in keys]
        self._units.release_targets(targets)
        fbo = self._fbos.get(keys)
        if fbo is None:
            fbo = self._fbos[keys] = self.ctx.framebuffer(color_attachments=targets)
        return fbo

    def _use(self, key, unit_name):
        """Bind texture ``key`` as the passes' input ``unit_name``: to its image unit where it is read as
        an image (read-only), else to its texture unit."""
        tex = self._textures[key]
        if unit_name in self._images:
            tex.bind_to_image(self._images[unit_name], read=True, write=False)
        else:
            self._units.use(tex, UNIT[unit_name])

    def _buffer(self, key, nbytes):
        buf = self._buffers.get(key)
        if buf is None or buf.size < nbytes:
            if buf is not None:
                buf.release()
            buf = self.ctx.buffer(reserve=max(nbytes, 16))
            self._buffers[key] = buf
        return buf

    def _level_textures(self, lv: Level, prefix="level"):
        size = (lv.width + 2 * self.apron, lv.height + 2 * self.apron)
        dtype = "f1" if self.config.storage == "u8" else "f4"
        vk, fk = (prefix, "values", lv.index), (prefix, "flags", lv.index)
        self._texture(vk, size, self._components, dtype)
        self._texture(fk, size, 1, "u1")
        return vk, fk

    def _tex(self, key):
        return self._textures[key]

    def release(self):
        """Free the textures, framebuffers and buffers (the compiled programs stay cached per context)."""
        parking_framebuffer(self.ctx).use()  # never leave a released framebuffer current
        for f in self._fbos.values():
            f.release()
        for t in self._textures.values():
            t.release()
        for b in self._buffers.values():
            b.release()
        self._fbos.clear()
        self._textures.clear()
        self._guide_view = None
        self._buffers.clear()
        self._units.bound.clear()

    # -- rendering ---------------------------------------------------------------------------------
    def render(self, width: int, height: int, threshold: float, *, keep_levels: bool = False,
               test_break=None) -> PyramidResult:
        """Render like :func:`pyramid.core.reference.render_reference`, on the GPU.

        ``test_break``: optional callable checked between levels; when it returns True the render stops
        and :class:`Cancelled` is raised (nothing partial is returned).
        """
        self.ctx.finish()
        t0 = time.perf_counter()
        st = self.stepper(width, height, threshold, test_break=test_break)
        with self.pace.cancelled_by(test_break):
            while st.step():
                pass
        result = st.result(keep_levels=keep_levels)
        result.timings_ms["total"] = (time.perf_counter() - t0) * 1000.0
        return result

    def count_samples(self, width: int, height: int, threshold: float) -> list[int]:
        """Samples each level would take at ``threshold``, without the output pass or any image readback
        (what the target-spp solver needs)."""
        st = self.stepper(width, height, threshold, reuse_frames=False)
        st.reuse_guide = True  # the solver's renders share one view: its guide is drawn once
        while st.step():
            pass
        return st.counts()

    def stepper(self, width: int, height: int, threshold: float, *, sample_chunk: int | None = None,
                test_break=None, first_look: int = 1, chunk_ms: float | None = None,
                reuse_frames: bool = True) -> PyramidStepper:
        """A render done one piece at a time (the viewport draws between pieces); see :class:`PyramidStepper`."""
        return PyramidStepper(self, width, height, _check_threshold(threshold), sample_chunk, test_break,
                              first_look, chunk_ms, reuse_frames)

    def _apron(self, keys, lv: Level):
        """Fill the level's apron with the border rule (pass_apron.glsl)."""
        a = self.apron
        n = 2 * a * (lv.width + 2 * a) + 2 * a * lv.height
        self._units.release_targets([self._tex(keys[0]), self._tex(keys[1])])
        self._tex(keys[0]).bind_to_image(0, read=True, write=True)
        self._tex(keys[1]).bind_to_image(1, read=True, write=True)
        _set(self.p_apron, "level_size", (lv.width, lv.height))
        self.p_apron.run(_groups(n, 64), 1, 1)
        self.ctx.memory_barrier()

    def _guide(self, width, height, rows: int | None = None, band_ms: float | None = None):
        """Draw the geometry guide of this render's view (rgba32ui, output size) and bind it to its unit; a
        generator that yields after each band of ``rows`` rows but the last (None: all at once), so a
        viewport within a time budget can draw between them. With ``band_ms`` the bands after the first are
        sized from the first ones' time to take about that long (a guide pixel costs a small fraction of a
        sample), and a yield follows the sampler's ``gl_before_guide`` where that drew a long pass."""
        self._guide_view = None
        tex = self._texture("guide", (width, height), 4, "u4")
        if self.guide_source == "numpy":
            g = check_guide(self.sampler.sampler.guide(width, height), width, height)
            tex.write(np.ascontiguousarray(g).tobytes())
        else:
            sampler = self.sampler.sampler
            block = Pace.BLOCK  # bands of whole blocks (see Pace)
            rows = height if rows is None else _groups(max(1, int(rows)), block) * block
            deferred = self.p_guide_deferred
            if deferred is not None:
                counters = self._buffer("counters", 4 * 32)
                counters.write(np.zeros(1, np.uint32).tobytes(), offset=4 * GUIDE_DEFERRED_COUNTER)
                listed = self._list_texture(width * height)
            y0 = 0
            paused = band_ms is None  # (a paced pass yields once, after a long pass of gl_before_guide)
            before = getattr(sampler, "gl_before_guide", None)
            while y0 < height:
                # (again after a yield: a preview may have bound other things)
                if before is not None and before(self.ctx, self.sampler.frame, pace=self.pace) and not paused:
                    paused = True
                    yield  # (it drew a pass about a redraw long: see gpu/sampler.py)
                    continue  # (its next call binds what it drew)
                if deferred is not None:  # (again after a yield, too)
                    counters.bind_to_storage_buffer(0)
                    listed.bind_to_image(5, read=False, write=True)
                self.sampler.bind(self.ctx, self.p_guide.program)
                n = min(rows, height - y0)
                t0 = time.perf_counter()
                self.p_guide.draw(self._fbo("guide"), (0, y0, width, n), pace=self.pace)
                y0 += n
                if y0 < height:
                    if band_ms is not None:
                        self.ctx.finish()
                        ms = (time.perf_counter() - t0) * 1000.0
                        rows = int(min(max(1, rows * band_ms / max(ms, 1e-3)), 4 * rows))
                        rows = _groups(rows, block) * block
                    yield
            if deferred is not None:
                self._guide_deferred(counters, listed)
            after = getattr(sampler, "gl_after_guide", None)
            if after is not None:
                after(self.ctx, self.sampler.frame)
        self._use("guide", "guide_in")
        check_error(self.ctx, "the geometry guide")
        self._guide_view = self._view_key(width, height)

    def _guide_deferred(self, counters, listed):
        """The guide at the pixels the guide pass listed in ``listed`` (``p_guide_deferred``; paced in bands of
        the list)."""
        self.ctx.memory_barrier()
        count = int(np.frombuffer(counters.read(4, offset=4 * GUIDE_DEFERRED_COUNTER), np.uint32)[0])
        if count == 0:
            return
        prog = self.p_guide_deferred
        self.sampler.bind(self.ctx, prog)
        counters.bind_to_storage_buffer(0)
        listed.bind_to_image(5, read=True, write=False)
        self._tex("guide").bind_to_image(GUIDE_IMAGE_UNIT, read=False, write=True)
        self.pace.dispatch(prog, 1, _groups(count, 64))  # (64: pass_guide_deferred.glsl's local_size_x)
        self.ctx.memory_barrier()

    def _list_texture(self, entries: int, key="sample_list", components=1, dtype="u4"):
        """The sample list's image (or another laid out as it, ``key``), with room for at least ``entries``
        (kept where it already has)."""
        rows = max(1, -(-entries // LIST_WIDTH))
        tex = self._textures.get(key)
        if tex is not None and tex.size[1] >= rows:
            return tex
        return self._texture(key, (LIST_WIDTH, rows), components, dtype)

    def _final_pass(self, name, *, every_pixel: bool = True) -> _Pass:
        """Pass ``p_<name>``, which runs the sampler's final pass, ready to draw: the sampler's own work for it
        done (``gl_before_final``), bound, and its variant ``p_<name>_stored`` where the sampler says that
        what an earlier pass of the render stored suffices (the naive render has none: it is a render of
        its own)."""
        stored = self.sampler.before_final(self.ctx, every_pixel=every_pixel, pace=self.pace)
        p = (getattr(self, f"p_{name}_stored", None) if stored else None) or getattr(self, f"p_{name}")
        self.sampler.bind(self.ctx, p.program)
        return p

    def _view_key(self, width, height):
        """What the guide depends on, where the sampler tells (``guide_key()``, an object compared by
        identity), else None (never reused)."""
        key = getattr(self.sampler.sampler, "guide_key", None)
        return None if key is None else (key(), width, height)

    def _guide_drawn_for(self, width, height) -> bool:
        """Whether the guide texture holds this view's guide (a sampler without ``guide_key``: never)."""
        view, held = self._view_key(width, height), self._guide_view
        return view is not None and held is not None and held[0] is view[0] and held[1:] == view[1:]

    def _denoised(self, values_key, lv: Level, width, height):
        """The key of the 1:1 level's values after the light filter (``denoise_steps``; a texture laid out
        as the level, apron included), or ``values_key`` itself where there is no filter."""
        if not self.denoise_steps:  # (with steps the finest level is the output: filter_steps)
            return values_key
        if self._guide_drawn_for(width, height):
            self._use("guide", "guide_in")
        else:  # a render that drew none (a single level), or another view's
            for _ in self._guide(width, height):
                pass
        return self._filtered(values_key, lv, self.denoise_steps, "f4", "denoised")

    def _filtered(self, values_key, lv: Level, steps, dtype, name):
        """The key of a texture laid out as ``lv``'s ``values_key`` (apron included, but for the apron's
        values) holding its values after the light filter's a-trous ``steps`` (in level pixels; the guide
        bound and drawn), in textures of ``dtype`` keyed (``name``, 0 or 1), one size per name; (``name``, 2)
        holds the despeckled values that the first step's light weight reads."""
        size = self._tex(values_key).size
        before = getattr(self.sampler.sampler, "gl_before_filter", None)
        if before is not None:  # (a sampler whose values are its light less a base: pass_denoise.glsl)
            before(self.ctx)
        for p in (self.p_despeckle, self.p_denoise_first, self.p_denoise):
            _set(p, "out_size", (lv.width, lv.height))
            _set(p, "guide_stride", max(1, int(lv.spacing)))
        rect = (self.apron, self.apron, lv.width, lv.height)
        # the first step's light weight reads the despeckled values (core/denoise.py: denoise)
        despeckled = (name, 2)
        self._texture(despeckled, size, self._components, dtype)
        self._use(values_key, "level_values")
        self.p_despeckle.draw(self._fbo(despeckled), rect, pace=self.pace)
        src = values_key
        for i, step in enumerate(steps):
            dst = (name, i % 2)
            self._texture(dst, size, self._components, dtype)
            fbo = self._fbo(dst)
            self._use(src, "level_values")
            if i == 0:
                self._use(despeckled, "coarse_values")
            p = self.p_denoise_first if i == 0 else self.p_denoise
            _set(p, "denoise_step", int(step))
            _set(p, "light_sigma", float(denoise.light_sigma(i, lv.spacing)))
            p.draw(fbo, rect, pace=self.pace)
            src = dst
        check_error(self.ctx, "the light filter")
        return src

    def _filter_level(self, keys, lv: Level):
        """Level ``lv`` (its textures ``keys``; the guide drawn), finished, through the light filter's level
        steps in place, before a finer level reads it (core/denoise.py: level_filter_steps)."""
        steps = denoise.level_filter_steps(self.denoise_steps, lv.spacing, self.config.filter_levels)
        if not steps:
            return
        self._use("guide", "guide_in")
        dtype = "f1" if self.config.storage == "u8" else "f4"
        key = self._filtered(keys[0], lv, steps, dtype, ("level filter", lv.index))  # (swapped in: no new ones)
        t = self._textures
        t[keys[0]], t[key] = t[key], t[keys[0]]
        parking_framebuffer(self.ctx).use()  # never leave a released framebuffer current
        for k in [k for k in self._fbos if keys[0] in k or key in k]:
            self._fbos.pop(k).release()
        self._apron(keys, lv)
        check_error(self.ctx, "the light filter of a level")

    def _output(self, finest_keys, base_flags_key, finest: Level, width, height):
        values_key = self._denoised(finest_keys[0], finest, width, height)
        self._use(values_key, "level_values")
        self._use(finest_keys[1], "level_flags")
        self._use(base_flags_key, "base_flags")
        self._texture("out_image", (width, height), 4, "f4")
        self._texture("out_info", (width, height), 1, "u1")
        p = self._final_pass("output")
        _set(p, "out_size", (width, height))
        _set(p, "level_size", (finest.width, finest.height))
        fbo = self._fbo("out_image", "out_info")
        p.draw(fbo, pace=self.pace)
        if self.p_outline is not None:
            self._antialias(width, height, values_key)
        image = np.empty((height, width, 4), np.float32)  # fresh each time: results never alias
        self.pace.read_into(fbo, image, attachment=0)
        info = np.empty((height, width, 1), np.uint8)
        self.pace.read_into(fbo, info, attachment=1, dtype="u1")
        return image, info[:, :, 0]

    def _antialias(self, width, height, values_key):
        """Outline antialiasing of the output image just drawn from the 1:1 level's values ``values_key``: the
        pixels that are not on the same surface as a neighbour (the geometry guide, drawn here if this view
        has none) listed (pass_outline_list.glsl), then each one's colour from more camera rays, the colours
        around it and its values (pass_outline.glsl). ``outline_pixels`` counts them."""
        ctx = self.ctx
        if not self._guide_drawn_for(width, height):
            for _ in self._guide(width, height):
                pass
        self._use("guide", "guide_in")
        counters = self._buffer("counters", 4 * 32)
        counters.write(np.zeros(1, np.uint32).tobytes(), offset=4 * OUTLINE_COUNTER)
        counters.bind_to_storage_buffer(0)
        listed = self._list_texture(width * height)
        listed.bind_to_image(5, read=False, write=True)
        prog = self.p_outline_list
        _set(prog, "out_size", (width, height))
        self.pace.dispatch(prog, _groups(width, 8), _groups(height, 8))
        ctx.memory_barrier()
        count = int(np.frombuffer(counters.read(4, offset=4 * OUTLINE_COUNTER), np.uint32)[0])
        self.outline_pixels = count
        if count == 0:
            return
        colours = self._list_texture(count, "outline_colours", 4, "f4")
        out = self._tex("out_image")
        for prog, read_out in ((self.p_outline, True), (self.p_outline_apply, False)):
            if read_out:
                self.sampler.bind(ctx, prog)
                self._use(values_key, "level_values")
            _set(prog, "out_size", (width, height))
            counters.bind_to_storage_buffer(0)
            listed.bind_to_image(5, read=True, write=False)
            out.bind_to_image(OUTLINE_IMAGE_UNIT, read=read_out, write=not read_out)
            colours.bind_to_image(OUTLINE_COLOURS_UNIT, read=not read_out, write=read_out)
            self.pace.dispatch(prog, 1, _groups(count, 64))  # (64: pass_outline.glsl's local_size_x)
            ctx.memory_barrier()
        check_error(ctx, "the outlines' antialiasing")

    def _read_level(self, lv: Level, keys, metric_key) -> LevelState:
        values_tex, flags_tex = self._tex(keys[0]), self._tex(keys[1])
        h, w = lv.shape
        nc = self._components
        a = self.apron
        th, tw = h + 2 * a, w + 2 * a
        if self.config.storage == "u8":
            values = np.frombuffer(values_tex.read(), np.uint8).reshape(th, tw, nc).astype(np.float32) / 255.0
        else:
            values = np.frombuffer(values_tex.read(), np.float32).reshape(th, tw, nc)
        flags = np.frombuffer(flags_tex.read(), np.uint8).reshape(th, tw)
        values, flags = values[a : a + h, a : a + w], flags[a : a + h, a : a + w]
        metric = None
        if metric_key is not None:
            mt = self._tex(metric_key)
            metric = np.frombuffer(mt.read(), np.float32).reshape(mt.size[1], mt.size[0])
        return LevelState(
            level=lv,
            values=values[:, :, : self.sampler.channels].astype(np.float32),
            bad=(flags & FLAG_BAD) != 0,
            sampled=(flags & FLAG_SAMPLED) != 0,
            own=(flags & FLAG_OWN) != 0,
            origin=(flags & FLAG_ORIGIN).astype(np.uint8),
            metric=metric,
        )

    def render_naive(self, width: int, height: int, *, test_break=None) -> tuple[np.ndarray, float]:
        """One sample per output pixel (plus the sampler's final pass): (image, milliseconds).

        ``test_break``: checked between the bands of a paced render (``slice_ms``); :class:`Cancelled`."""
        ctx = self.ctx
        self._texture("naive_image", (width, height), 4, "f4")
        ctx.finish()
        t0 = time.perf_counter()
        self.sampler.begin_frame()
        with self.pace.cancelled_by(test_break):
            if self.p_naive_light is not None:  # (the light filter or the outlines read the light)
                image = self._naive_through_output(width, height)
            else:
                p = self._final_pass("naive")
                fbo = self._fbo("naive_image")
                p.draw(fbo, pace=self.pace)
                image = np.empty((height, width, 4), np.float32)
                self.pace.read_into(fbo, image)
        ms = (time.perf_counter() - t0) * 1000.0
        check_error(ctx, "the naive pass")
        return image[:, :, : self.sampler.output_channels], ms

    def _naive_through_output(self, width, height) -> np.ndarray:
        """The naive render through the output pass, as the pyramid's finest level: every pixel's sample into a
        texture laid out as a 1:1 level, through the light filter (if any), then the output pass and its
        outline antialiasing (if any)."""
        a = self.apron
        size = (width + 2 * a, height + 2 * a)
        self._texture("naive_light", size, self._components, "f4")
        held = self._textures.get("naive_flags")
        flags = self._texture("naive_flags", size, 1, "u1")
        if flags is not held:  # a new texture: no pixel is bad, none has a level (nothing draws into it)
            flags.write(bytes(size[0] * size[1]))
        self.sampler.bind(self.ctx, self.p_naive_light.program)
        self.p_naive_light.draw(self._fbo("naive_light"), (a, a, width, height), pace=self.pace)
        finest = Level(index=0, spacing=1.0, height=height, width=width, placement=self.config.placement)
        image, _ = self._output(("naive_light", "naive_flags"), "naive_flags", finest, width, height)
        return image


class PyramidStepper:
    """One pyramid render done in pieces, for a viewport that must stay responsive.

    ``step()`` does the next piece: the coarsest level; then, per finer level, the selection, its samples
    (in chunks of at most ``sample_chunk`` when given, else all in one indirect dispatch), and finishing the
    level. It returns False once everything is done. ``preview()`` shows the current state at any point;
    ``result()`` gives the :class:`PyramidResult` at the end. ``test_break`` is checked at every step and
    raises :class:`Cancelled`.

    ``chunk_ms`` (with ``sample_chunk``, its first value) adapts the chunk size so that one sampling call
    takes about that long (see :meth:`_timed`).

    :attr:`heavy_next` is true while the next piece is one whose time the pieces before it do not tell: the
    sampler's per-view passes before the geometry guide's first band (the scene's primary visibility and
    reflection grid, 100 to 240 ms at 960x540 on llvmpipe, where the sampling chunks before them took 15;
    the guide pass yields after them). A caller within a time slice starts such a piece on a
    slice of its own.

    ``first_look`` > 1 splits the coarsest level in two steps: first its pixels on a lattice of that stride
    (both coordinates multiples of it), then the others, so that a preview exists after a fraction of the
    coarsest level's samples (while :attr:`looking`, ``preview()`` shows that lattice in a smaller
    image: one pixel per quarter of the lattice's spacing in output pixels). The samples, and so
    the render, are the same as in one step.
    """

    def __init__(self, pyramid: GPUPyramid, width, height, threshold, sample_chunk=None, test_break=None,
                 first_look: int = 1, chunk_ms: float | None = None, reuse_frames: bool = True):
        if sample_chunk is not None and sample_chunk < 1:
            raise ValueError(f"sample_chunk must be at least 1, got {sample_chunk}")
        if int(first_look) < 1:
            raise ValueError(f"first_look must be at least 1, got {first_look}")
        self.p = pyramid
        # The previews and the output of this render share its per-view work; with reuse_frames it takes part
        # in the sampler's reuse across frames (samplers/reuse.py), if it has one.
        pyramid.sampler.begin_frame(reuse=reuse_frames)
        self.frame = pyramid.sampler.frame  # (another render may begin between its steps: resume_frame)
        self.width, self.height = width, height
        self.threshold = threshold
        self.sample_chunk = sample_chunk
        self.chunk_ms = chunk_ms
        self.ms_per_sample = None  # measured on this render's sampling calls (with chunk_ms)
        self.test_break = test_break
        self.levels = build_levels(width, height, pyramid.config)
        self.keys = [pyramid._level_textures(lv) for lv in self.levels]
        self.metrics = [None] * len(self.levels)
        p = pyramid
        self.counters = p._buffer("counters", 4 * 32)
        self.counters.write(np.zeros(32, np.uint32).tobytes())
        self.args = p._buffer("args", 12 * 32)
        p._list_texture(max(lv.size for lv in self.levels))
        self.level = -1  # the finest level with any samples so far
        self.first_look = k = int(first_look)
        self.looking = False  # the first look's lattice is sampled, the rest of the coarsest level not yet
        self.look = self.look_keys = None  # the lattice as a level of its own (spacing k times the coarsest's)
        top = self.levels[0]
        if k > 1:
            self.look = dataclasses.replace(top, width=-(-top.width // k), height=-(-top.height // k),
                                            spacing=top.spacing * k)
            self.look_keys = pyramid._level_textures(self.look, prefix="look")
        # Take the guide of the pyramid's previous render when it was drawn for the same view (the sampler's
        # guide_key): the target-spp solver's counting renders. Other renders draw their own, which also
        # stores the surfaces their final passes composite from.
        self.reuse_guide = False
        self.done = False
        self.heavy_next = False
        self._work_done = 0
        self._work_known = self.levels[0].size
        self._result = None
        self._gen = self._work()

    @property
    def progress(self) -> float:
        """Fraction of the work done, counted in samples (levels not yet selected count as unknown)."""
        if self.done:
            return 1.0
        return self._work_done / max(self._work_known, 1) * (self.level + 1) / len(self.levels)

    def step(self) -> bool:
        if self.done:
            return False
        if self.test_break is not None and self.test_break():
            raise Cancelled("render cancelled")
        self.p.sampler.resume_frame(self.frame)
        try:
            next(self._gen)
        except StopIteration:
            self.done = True
        return not self.done

    def _work(self):
        p, ctx = self.p, self.p.ctx
        cfg = p.config
        a = p.apron
        levels, keys = self.levels, self.keys
        list_tex = p._tex("sample_list")
        g = p.p_grid  # the coarsest level: every pixel
        if cfg.placement == "nested":  # (its pixels are output pixels that the finer levels keep)
            p.sampler.before_coarsest(ctx, levels[0], self.threshold)
        _set(g, "spacing", float(levels[0].spacing))
        _set(g, "level_index", 0)
        k = self.first_look
        _set(g, "grid_stride", k)
        if self.look is not None:
            look = self.look
            _set(g, "grid_part", 1)
            # Part 1 reads no coarse texture, but llvmpipe compiles a variant of a program per set of bound
            # texture formats (about a second for a scene sampler): bound as in part 2, it compiles once.
            p._use(keys[0][0], "coarse_values")
            p._use(keys[0][1], "coarse_flags")
            p.sampler.bind(ctx, g.program)
            self._timed(look.size, lambda: g.draw(p._fbo(*self.look_keys), (a, a, look.width, look.height), p.pace))
            self.looking = True
            self._work_done = look.size
            yield
        # After a first look and with sample_chunk: in strips of about that many pixels with a yield between
        # them, as the levels' samples are dispatched (the coarsest level of a large view takes seconds on
        # llvmpipe), while the first look is what a preview shows.
        top = levels[0]
        strips = self.sample_chunk is not None and self.look is not None
        y0 = 0
        while y0 < top.height:
            rows = max(1, self.sample_chunk // top.width) if strips else top.height
            rect = (a, a + y0, top.width, min(rows, top.height - y0))
            _set(g, "grid_stride", k)
            _set(g, "grid_part", 0 if self.look is None else 2)
            if self.look is not None:
                p._use(self.look_keys[0], "coarse_values")
                p._use(self.look_keys[1], "coarse_flags")
            p.sampler.bind(ctx, g.program)  # again after a yield: a preview may have bound other things
            self._timed(rect[2] * rect[3], lambda rect=rect: g.draw(p._fbo(*keys[0]), rect, p.pace))
            y0 += rows
            self._work_done = max(self._work_done, min(y0, top.height) * top.width)
            if y0 < top.height:
                yield
        p._apron(keys[0], levels[0])
        reuse = self.reuse_guide and p._guide_drawn_for(self.width, self.height)
        if reuse:
            p._use("guide", "guide_in")
        if not reuse and (p.guided or p.denoise_steps) and len(levels) > 1:
            # Before the coarsest level shows (the guided metric and the light filter of the levels read
            # it): the scene's guide pass also stores the surfaces that the level's preview would otherwise
            # find (and the output's after it). In bands of about a sample chunk's pixels when stepping in
            # chunks, sized from their own time (a guide pixel costs a small fraction of a sample). When the
            # chunks are timed, the sampler's passes before the first band make a piece of their own
            # (heavy_next).
            rows = max(1, self.sample_chunk // self.width) if self.sample_chunk is not None else None
            if self.chunk_ms is not None:
                self.heavy_next = True
                yield  # (the piece that finished the level ends here: see heavy_next)
                self.heavy_next = False
            yield from p._guide(self.width, self.height, rows, self.chunk_ms)
        self.looking = False  # (the first look's preview holds until the whole level is sampled)
        if len(levels) > 1:
            p._filter_level(keys[0], levels[0])
        self.level = 0
        yield
        for k in range(1, len(levels)):
            coarse, fine = levels[k - 1], levels[k]
            csize = (coarse.width, coarse.height)
            if p.guided:
                guided = fine.spacing >= 1  # finer than 1:1 has no guide of its own
                p._use("guide", "guide_in")  # again: a preview may have bound other things since a yield
                for prog in (p.p_metric, p.p_select, p.p_fill):
                    if prog is not None:
                        _set(prog, "guide_coarse_stride", int(coarse.spacing) if guided else 0)
                        _set(prog, "guide_fine_stride", int(fine.spacing) if guided else 0)
            p._use(keys[k - 1][0], "coarse_values")
            p._use(keys[k - 1][1], "coarse_flags")
            mkey = ("metric", k)
            p._texture(mkey, csize, 1, "f4")
            self.metrics[k] = mkey
            m = p.p_metric
            _set(m, "coarse_size", csize)
            _set(m, "area_weight", float(area_weight(fine.spacing, cfg)))
            _set(m, "level_index", coarse.index)
            m.draw(p._fbo(mkey), pace=p.pace)
            p._use(mkey, "metric_in")
            if p.p_cells is not None:
                ckey = ("cells", k)
                p._texture(ckey, (csize[0] + 1, csize[1] + 1), 1, "u1")  # fine pixels reach one past
                c = p.p_cells
                _set(c, "coarse_size", csize)
                _set(c, "threshold", float(self.threshold))
                c.draw(p._fbo(ckey), pace=p.pace)
                p._use(ckey, "cells_in")
            sel = p.p_select
            _set(sel, "coarse_size", csize)
            _set(sel, "fine_size", (fine.width, fine.height))
            _set(sel, "threshold", float(self.threshold))
            _set(sel, "level_index", fine.index)
            extra = 1 if p.p_fill is not None else 0  # nested: the virtual row and column too
            sel.draw(p._fbo(*keys[k]), (a, a, fine.width + extra, fine.height + extra), pace=p.pace)
            ctx.memory_barrier()
            self.counters.bind_to_storage_buffer(0)
            list_tex.bind_to_image(5, read=False, write=True)
            p._tex(keys[k][1]).bind_to_image(3, read=True, write=False)
            _set(p.p_compact, "fine_size", (fine.width, fine.height))
            _set(p.p_compact, "level_index", fine.index)
            side = COMPACT_GROUP * COMPACT_TILE
            p.p_compact.run(_groups(fine.width, side), _groups(fine.height, side), 1)
            ctx.memory_barrier()
            self.level = k
            prog = p.p_sample

            def bind_sample(k=k, prog=prog):
                # before every dispatch: a viewport may have drawn (and bound other things) since a yield
                p._tex(keys[k][0]).bind_to_image(2, read=False, write=True)
                p._tex(keys[k][1]).bind_to_image(3, read=False, write=True)
                list_tex.bind_to_image(5, read=True, write=False)
                self.counters.bind_to_storage_buffer(0)
                p.sampler.bind(ctx, prog)

            _set(prog, "spacing", float(fine.spacing))
            _set(prog, "level_index", fine.index)
            if self.sample_chunk is None:
                bind_sample()
                self.args.bind_to_storage_buffer(2)
                _set(p.p_args, "level_index", fine.index)
                p.p_args.run(1, 1, 1)
                ctx.memory_barrier()
                _set(prog, "list_offset", 0)
                _set(prog, "list_end", 0xFFFFFFFF)
                prog.run_indirect(self.args, 12 * fine.index)
                ctx.memory_barrier()
            else:
                count = int(np.frombuffer(self.counters.read(4, offset=4 * fine.index), np.uint32)[0])
                self._work_done, self._work_known = 0, count
                start = 0
                while start < count:
                    end = min(count, start + self.sample_chunk)
                    bind_sample()
                    _set(prog, "list_offset", start)
                    _set(prog, "list_end", end)
                    self._timed(end - start, lambda n=end - start, prog=prog: prog.run(_groups(n, 64), 1, 1))
                    ctx.memory_barrier()
                    self._work_done = start = end
                    if end < count:
                        yield
            if p.p_fill is not None:
                p._tex(keys[k][0]).bind_to_image(0, read=True, write=True)
                p._tex(keys[k][1]).bind_to_image(1, read=True, write=True)
                _set(p.p_fill, "fine_size", (fine.width, fine.height))
                if p.guided:
                    p._use("guide", "guide_in")
                p.pace.dispatch(p.p_fill, _groups(fine.width // 2, 8), _groups(fine.height // 2, 8))
                ctx.memory_barrier()
            p._apron(keys[k], fine)
            if k < len(levels) - 1:
                p._filter_level(keys[k], fine)
                yield

    def _timed(self, samples: int, call):
        """``call()``, a sampling GL call; with ``chunk_ms``, the chunk size that follows is adapted so one
        such call takes about ``chunk_ms``, from what this one took per sample. (On llvmpipe a dispatch runs
        before the call returns, holding Python's GIL; on a GPU it returns at once and the chunks grow.)"""
        t0 = time.perf_counter()
        call()
        if self.chunk_ms is None or self.sample_chunk is None or samples < 1:
            return
        rate = (time.perf_counter() - t0) * 1000.0 / samples
        self.ms_per_sample = rate if self.ms_per_sample is None else 0.5 * (self.ms_per_sample + rate)
        self.sample_chunk = int(min(1 << 24, max(MIN_SAMPLE_CHUNK, self.chunk_ms / max(self.ms_per_sample, 1e-9))))

    def counts(self) -> list[int]:
        """Samples taken per level so far (the coarsest level counts all its pixels)."""
        counts = np.frombuffer(self.counters.read(4 * len(self.levels)), np.uint32).astype(int).tolist()
        counts[0] = self.levels[0].size if self.level >= 0 else (self._work_done if self.looking else 0)
        return counts

    def preview(self) -> np.ndarray:
        """(H, W, output_channels) float32: the finest level so far, upsampled, after the final pass; the
        finished output once done. While :attr:`looking`, a smaller image of the first look (see the class);
        before any sample, zeros."""
        if self.done:
            return self.result().image
        p = self.p
        if self.level < 0 and not self.looking:
            return np.zeros((self.height, self.width, p.sampler.output_channels), np.float32)
        p.sampler.resume_frame(self.frame)
        lv = self.look if self.looking else self.levels[self.level]
        scale = max(1, int(min(lv.spacing // 4, self.width, self.height))) if self.looking else 1
        size = (-(-self.width // scale), -(-self.height // scale))
        p._use(self.look_keys[0] if self.looking else self.keys[self.level][0], "level_values")
        key = "preview" if scale == 1 else "first_look"
        p._texture(key, size, 4, "f4")
        pv = p._final_pass("preview", every_pixel=scale == 1)
        _set(pv, "level_size", (lv.width, lv.height))
        _set(pv, "spacing", float(lv.spacing))
        _set(pv, "out_scale", scale)
        _set(pv, "out_size", (self.width, self.height))
        fbo = p._fbo(key)
        pv.draw(fbo, pace=p.pace)
        image = np.empty((size[1], size[0], 4), np.float32)
        p.pace.read_into(fbo, image)
        return image[:, :, : p.sampler.output_channels]

    def result(self, keep_levels: bool = False) -> PyramidResult:
        """The finished render (runs the output pass once)."""
        if not self.done:
            raise RuntimeError("the pyramid has not finished: call step() until it returns False")
        if self._result is None:
            p = self.p
            p.sampler.resume_frame(self.frame)
            cfg = p.config
            image, info = p._output(self.keys[-1], self.keys[output_level_index(cfg)][1], self.levels[-1],
                                    self.width, self.height)
            check_error(p.ctx, "the pyramid passes")
            self._result = PyramidResult(
                image=image[:, :, : p.sampler.output_channels],
                level_map=(info & FLAG_ORIGIN).astype(np.uint8),
                sample_mask=(info & FLAG_OWN) != 0,
                samples_per_level=self.counts(),
                width=self.width,
                height=self.height,
                threshold=self.threshold,
                config=cfg,
                nonfinite=int(np.count_nonzero(info & INFO_BAD)),
                implementation="glsl",
                timings_ms={},
            )
        if keep_levels and self._result.levels is None:
            self._result.levels = [self.p._read_level(lv, self.keys[lv.index], self.metrics[lv.index])
                                   for lv in self.levels]
        return self._result


class Cancelled(RuntimeError):
    """A render stopped by its ``test_break`` callback (Esc in Blender)."""
