"""The GPU pyramid: the algorithm of ``core/reference.py`` as GLSL compute passes through moderngl.

Per finer level (paper section "Pyramidal Rendering", one pass over the finer grid as in the paper's
shader, split so that skipped pixels cost nothing):

1. ``pass_metric``: the error metric of every coarse pixel, area-weighted, into an r32f image;
2. ``pass_select``: per fine pixel, interpolate now, or append the pixel to a compacted sample list;
3. ``pass_args`` + ``pass_sample``: an indirect dispatch that runs the sampler only on the listed pixels
   (on a CPU rasterizer such as llvmpipe a pixel that interpolates would otherwise still pay for a
   neighbour in its SIMD lane that samples);
4. ``pass_fill`` (nested placement): cell centres from their edge midpoints.

``pass_output`` then box-corrects or box-filters to the output and runs the sampler's final pass.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from ..core.config import POLY_TERMS, PyramidConfig
from ..core.levels import Level, build_levels, output_level_index
from ..core.metrics import area_weight, stencil_offsets
from ..core.reference import BOX_WEIGHT
from ..core.result import LevelState, PyramidResult
from .context import check_error, get_context
from .sampler import GLSampler
from .shaders import compute_program

FLAG_ORIGIN, FLAG_OWN, FLAG_SAMPLED, FLAG_BAD = 31, 32, 64, 128
MAX_CHANNELS = 4
_programs = weakref.WeakKeyDictionary()  # ctx -> {key: program}


def _program(ctx, name, defines, virtual):
    cache = _programs.setdefault(ctx, {})
    key = (name, tuple(sorted(defines.items())), tuple(sorted(virtual.items())))
    prog = cache.get(key)
    if prog is None:
        prog = compute_program(ctx, name, defines, virtual)
        cache[key] = prog
    return prog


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
    """

    def __init__(self, sampler, config: PyramidConfig, ctx=None):
        self.ctx = ctx or get_context()
        self.sampler = GLSampler(sampler)
        self.config = config
        ch = self.sampler.channels
        if not 1 <= ch <= MAX_CHANNELS:
            raise ValueError(f"the GPU pyramid takes 1 to {MAX_CHANNELS} channels; this sampler has {ch} "
                             "(use the numpy reference, core.reference.render_reference, for more)")
        self._textures = {}
        self._buffers = {}
        common = {
            "PYRAMID_CHANNELS": ch,
            "STORAGE_FORMAT": "rgba8" if config.storage == "u8" else "rgba32f",
            "STORAGE_U8": config.storage == "u8",
            "VALUE_SPACE_LOG": config.value_space == "log",
            "BORDER_EXTRAPOLATE": config.border == "extrapolate",
            "PLACEMENT_NESTED": config.placement == "nested",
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
        factor = 2**config.supersample
        out_defs = {
            "SUPERSAMPLE_FACTOR": factor,
            "BOX_CORRECTION": config.box_correction and config.supersample == 0,
            "BOX_WEIGHT": repr(float(BOX_WEIGHT)),
        }
        ctx = self.ctx
        self.p_metric = _program(ctx, "pass_metric.glsl", {**common, **metric_defs}, {})
        self.p_select = _program(ctx, "pass_select.glsl", {**common, "FOOTPRINT": config.footprint}, {})
        self.p_args = _program(ctx, "pass_args.glsl", {}, {})
        self.p_sample_list = _program(ctx, "pass_sample.glsl", {**common, "SAMPLE_GRID": 0}, virtual)
        self.p_sample_grid = _program(ctx, "pass_sample.glsl", {**common, "SAMPLE_GRID": 1}, virtual)
        self.p_fill = _program(ctx, "pass_fill.glsl", common, {}) if config.placement == "nested" else None
        self.p_output = _program(ctx, "pass_output.glsl", {**common, **out_defs}, virtual)
        naive = {**common, "STORAGE_FORMAT": "rgba32f", "STORAGE_U8": False, "PLACEMENT_NESTED": False}
        self.p_naive = _program(ctx, "pass_sample.glsl", {**naive, "SAMPLE_GRID": 1}, virtual)
        self.p_naive_out = _program(ctx, "pass_output.glsl",
                                    {**naive, "SUPERSAMPLE_FACTOR": 1, "BOX_CORRECTION": False,
                                     "BOX_WEIGHT": "0.0"}, virtual)
        check_error(ctx, "compiling the pyramid passes")

    # -- resources ---------------------------------------------------------------------------------
    def _texture(self, key, size, components, dtype):
        tex = self._textures.get(key)
        if tex is None or tex.size != size:
            if tex is not None:
                tex.release()
            tex = self.ctx.texture(size, components, dtype=dtype)
            tex.repeat_x = tex.repeat_y = False
            import moderngl

            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._textures[key] = tex
        return tex

    def _buffer(self, key, nbytes):
        buf = self._buffers.get(key)
        if buf is None or buf.size < nbytes:
            if buf is not None:
                buf.release()
            buf = self.ctx.buffer(reserve=max(nbytes, 16))
            self._buffers[key] = buf
        return buf

    def _level_textures(self, lv: Level):
        size = (lv.width, lv.height)
        values = self._texture(("values", lv.index), size, 4, "f1" if self.config.storage == "u8" else "f4")
        flags = self._texture(("flags", lv.index), size, 1, "u1")
        return values, flags

    def release(self):
        """Free the textures and buffers (the compiled programs stay cached per context)."""
        for t in self._textures.values():
            t.release()
        for b in self._buffers.values():
            b.release()
        self._textures.clear()
        self._buffers.clear()

    # -- rendering ---------------------------------------------------------------------------------
    def render(self, width: int, height: int, threshold: float, *, keep_levels: bool = False,
               test_break=None) -> PyramidResult:
        """Render like :func:`pyramid.core.reference.render_reference`, on the GPU.

        ``test_break``: optional callable checked between levels; when it returns True the render stops
        and :class:`Cancelled` is raised (nothing partial is returned).
        """
        from ..core.reference import _check_threshold

        threshold = _check_threshold(threshold)
        cfg = self.config
        ctx = self.ctx
        levels = build_levels(width, height, cfg)
        n_levels = len(levels)
        counters = self._buffer("counters", 4 * 32)
        counters.write(np.zeros(32, np.uint32).tobytes())
        args = self._buffer("args", 12 * 32)
        biggest = max(lv.size for lv in levels)
        sample_list = self._buffer("list", 4 * biggest)
        ctx.finish()
        t0 = time.perf_counter()

        tex = [self._level_textures(lv) for lv in levels]
        metrics = [None] * n_levels
        # Coarsest level: every pixel.
        v0, f0 = tex[0]
        prog = self.p_sample_grid
        v0.bind_to_image(2, read=False, write=True)
        f0.bind_to_image(3, read=False, write=True)
        _set(prog, "fine_size", (levels[0].width, levels[0].height))
        _set(prog, "spacing", float(levels[0].spacing))
        _set(prog, "level_index", 0)
        self.sampler.bind(ctx, prog)
        prog.run(_groups(levels[0].width, 8), _groups(levels[0].height, 8), 1)
        ctx.memory_barrier()

        for k in range(1, n_levels):
            if test_break is not None and test_break():
                raise Cancelled("render cancelled")
            coarse, fine = levels[k - 1], levels[k]
            cv, cf = tex[k - 1]
            fv, ff = tex[k]
            mt = self._texture(("metric", k), (coarse.width, coarse.height), 1, "f4")
            metrics[k] = mt
            prog = self.p_metric
            cv.bind_to_image(0, read=True, write=False)
            cf.bind_to_image(1, read=True, write=False)
            mt.bind_to_image(4, read=False, write=True)
            _set(prog, "coarse_size", (coarse.width, coarse.height))
            _set(prog, "area_weight", float(area_weight(fine.spacing, cfg)))
            _set(prog, "level_index", coarse.index)
            prog.run(_groups(coarse.width, 8), _groups(coarse.height, 8), 1)
            ctx.memory_barrier()

            prog = self.p_select
            fv.bind_to_image(2, read=False, write=True)
            ff.bind_to_image(3, read=False, write=True)
            mt.bind_to_image(4, read=True, write=False)
            counters.bind_to_storage_buffer(0)
            sample_list.bind_to_storage_buffer(1)
            _set(prog, "coarse_size", (coarse.width, coarse.height))
            _set(prog, "fine_size", (fine.width, fine.height))
            _set(prog, "threshold", float(threshold))
            _set(prog, "level_index", fine.index)
            prog.run(_groups(fine.width, 8), _groups(fine.height, 8), 1)
            ctx.memory_barrier()

            args.bind_to_storage_buffer(2)
            _set(self.p_args, "level_index", fine.index)
            self.p_args.run(1, 1, 1)
            ctx.memory_barrier()

            prog = self.p_sample_list
            fv.bind_to_image(2, read=False, write=True)
            ff.bind_to_image(3, read=False, write=True)
            _set(prog, "fine_size", (fine.width, fine.height))
            _set(prog, "spacing", float(fine.spacing))
            _set(prog, "level_index", fine.index)
            self.sampler.bind(ctx, prog)
            prog.run_indirect(args, 12 * fine.index)
            ctx.memory_barrier()

            if self.p_fill is not None:
                prog = self.p_fill
                cv.bind_to_image(0, read=True, write=False)
                cf.bind_to_image(1, read=True, write=False)
                fv.bind_to_image(2, read=True, write=True)
                ff.bind_to_image(3, read=True, write=True)
                _set(prog, "coarse_size", (coarse.width, coarse.height))
                _set(prog, "fine_size", (fine.width, fine.height))
                prog.run(_groups(fine.width // 2, 8), _groups(fine.height // 2, 8), 1)
                ctx.memory_barrier()

        image, info = self._output(tex[-1], tex[output_level_index(cfg)][1], levels[-1], width, height,
                                   self.p_output)
        raw = counters.read(4 * n_levels)
        ctx.finish()
        ms = (time.perf_counter() - t0) * 1000.0
        check_error(ctx, "the pyramid passes")
        counts = np.frombuffer(raw, np.uint32).astype(int).tolist()
        counts[0] = levels[0].size
        ch = self.sampler.channels
        bad = ~np.isfinite(image[:, :, :ch]).all(axis=-1)
        image = image[:, :, : self.sampler.output_channels].copy()
        result = PyramidResult(
            image=image,
            level_map=(info & FLAG_ORIGIN).astype(np.uint8),
            sample_mask=(info & FLAG_OWN) != 0,
            samples_per_level=counts,
            width=width,
            height=height,
            threshold=threshold,
            config=cfg,
            nonfinite=int(bad.sum()),
            implementation="glsl",
            timings_ms={"total": ms},
        )
        if keep_levels:
            result.levels = [self._read_level(lv, tex[lv.index], metrics[lv.index]) for lv in levels]
        return result

    def _output(self, finest_tex, base_flags, finest: Level, width, height, prog):
        ctx = self.ctx
        out_img = self._texture("out_image", (width, height), 4, "f4")
        out_info = self._texture("out_info", (width, height), 1, "u1")
        finest_tex[0].bind_to_image(0, read=True, write=False)
        finest_tex[1].bind_to_image(1, read=True, write=False)
        base_flags.bind_to_image(5, read=True, write=False)
        out_img.bind_to_image(6, read=False, write=True)
        out_info.bind_to_image(7, read=False, write=True)
        _set(prog, "out_size", (width, height))
        _set(prog, "level_size", (finest.width, finest.height))
        self.sampler.bind(ctx, prog)
        prog.run(_groups(width, 8), _groups(height, 8), 1)
        ctx.memory_barrier()
        image = np.frombuffer(out_img.read(), np.float32).reshape(height, width, 4)
        info = np.frombuffer(out_info.read(), np.uint8).reshape(height, width)
        return image, info

    def _read_level(self, lv: Level, tex, metric_tex) -> LevelState:
        values_tex, flags_tex = tex
        h, w = lv.shape
        if self.config.storage == "u8":
            values = np.frombuffer(values_tex.read(), np.uint8).reshape(h, w, 4).astype(np.float32) / 255.0
        else:
            values = np.frombuffer(values_tex.read(), np.float32).reshape(h, w, 4)
        flags = np.frombuffer(flags_tex.read(), np.uint8).reshape(h, w)
        metric = None
        if metric_tex is not None:
            mh, mw = metric_tex.size[1], metric_tex.size[0]
            metric = np.frombuffer(metric_tex.read(), np.float32).reshape(mh, mw)
        return LevelState(
            level=lv,
            values=values[:, :, : self.sampler.channels].astype(np.float32),
            bad=(flags & FLAG_BAD) != 0,
            sampled=(flags & FLAG_SAMPLED) != 0,
            own=(flags & FLAG_OWN) != 0,
            origin=(flags & FLAG_ORIGIN).astype(np.uint8),
            metric=metric,
        )

    def render_naive(self, width: int, height: int) -> tuple[np.ndarray, float]:
        """One sample per output pixel (plus the sampler's final pass): (image, milliseconds)."""
        ctx = self.ctx
        lv = Level(index=0, spacing=1.0, height=height, width=width, placement="centre")
        values = self._texture("naive_values", (width, height), 4, "f4")
        flags = self._texture("naive_flags", (width, height), 1, "u1")
        ctx.finish()
        t0 = time.perf_counter()
        prog = self.p_naive
        values.bind_to_image(2, read=False, write=True)
        flags.bind_to_image(3, read=False, write=True)
        _set(prog, "fine_size", (width, height))
        _set(prog, "spacing", 1.0)
        _set(prog, "level_index", 0)
        self.sampler.bind(ctx, prog)
        prog.run(_groups(width, 8), _groups(height, 8), 1)
        ctx.memory_barrier()
        image, _ = self._output((values, flags), flags, lv, width, height, self.p_naive_out)
        ctx.finish()
        ms = (time.perf_counter() - t0) * 1000.0
        check_error(ctx, "the naive pass")
        return image[:, :, : self.sampler.output_channels].copy(), ms


class Cancelled(RuntimeError):
    """A render stopped by its ``test_break`` callback (Esc in Blender)."""
