"""One frame of the PYRAMID engine without Blender: exported scene in, image and passes out.

``engine/final.py`` (the Blender glue) and the benchmarks call :class:`FrameRenderer`. It keeps what can be
kept between frames of an animation: when the meshes are the same objects as last frame (the export reused
them), only the top level of the BVH is rebuilt for the new instance matrices and camera; and with Reuse
Across Frames (``samplers/reuse.py``) the samples of the last frame lend their indirect light to the next
frame's where they saw the same surface points (what moved is traced afresh, and a change of lights,
materials, world or sampling settings starts over).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.errors import error_e, error_map
from ..core.solve import solve_for_counts
from ..samplers.reuse import MODE_REUSE, FrameReuse, changed_boxes
from ..scene.camera import margin_window
from .options import RenderOptions


def untraceable_warnings(scene, bvh) -> list[str]:
    """What the BVH left out (core/bvh.py: vertices at infinity or too far, objects too far from the camera to
    trace in float32), as sentences naming the objects, for Blender's report and summary.json."""
    out = []
    far = sorted({scene.meshes[int(scene.instance_mesh[i])].name or "?" for i in bvh.far_instances})
    if far:
        out.append(f"{len(bvh.far_instances)} instance(s) of {', '.join(far[:8])}{' ...' if len(far) > 8 else ''} "
                   "lie too far from the camera to be traced (farther than 1e15) and were left out")
    if bvh.dropped_untraceable:
        blas = [bvh.mesh_blas(i) for i in range(len(scene.meshes))]
        meshes = sorted({m.name or "?" for m, b in zip(scene.meshes, blas, strict=True)
                         if b is not None and b.dropped_untraceable})
        out.append(f"{bvh.dropped_untraceable} triangle(s) of {', '.join(meshes[:8])} have a vertex at infinity or "
                   "not a number (or farther than 1e15 from the rest) and were left out")
    return out


# The large passes of a final render are drawn in pieces of about this long (gpu/pyramid.py Pace): moderngl
# holds Python's GIL during each GL call, and Blender's UI thread needs it to take Esc (and to redraw) while
# a render runs, so one pass of many seconds would make Esc wait for it.
FINAL_SLICE_MS = 100.0


class RenderCancelled(RuntimeError):
    """The user cancelled the render (Esc): nothing is written."""


@dataclass
class FrameResult:
    """Passes of one rendered frame (rows bottom to top, as Blender's render result)."""

    combined: np.ndarray  # (h, w, 4)
    level_map: np.ndarray  # (h, w) uint8, 0 = coarsest
    sample_mask: np.ndarray  # (h, w) bool
    albedo: np.ndarray  # (h, w, 3)
    depth: np.ndarray  # (h, w)
    error: np.ndarray | None = None  # (h, w): |combined - naive| summed over RGB (core.errors.error_map)
    stats: dict = field(default_factory=dict)
    reference: np.ndarray | None = None  # (h, w, 4): the naive (full-sample) image, when it was rendered


class FrameRenderer:
    """Renders exported scenes; keeps the BVH between frames whose meshes did not change."""

    def __init__(self):
        from ..core.bvh import BVHCache

        self._bvh = BVHCache()
        self.last_sampler = None
        self._reuse = None  # FrameReuse, made on the first render that reuses (on the GL thread)
        self._reuse_key = None  # the sampler settings its records were taken with
        self._last_scene = None  # the scene of the last render, to tell what changed since

    def free(self):
        if self.last_sampler is not None:
            self.last_sampler.release()
            self.last_sampler = None
        if self._reuse is not None:
            self._reuse.release()
            self._reuse = None
        self._last_scene = None
        self._bvh.clear()

    def _frame_reuse(self, scene, options: RenderOptions):
        """The reuse across frames for this render (None without Reuse Across Frames or for a naive render),
        told what changed since the last render."""
        from ..gpu.context import get_context

        last, self._last_scene = self._last_scene, scene
        if not options.reuse_frames or options.naive:
            return None
        if self._reuse is None:
            self._reuse = FrameReuse(get_context())
        key = (tuple(sorted(options.sampler_options().items())), options.config)
        if key != self._reuse_key:
            self._reuse.drop()
            self._reuse_key = key
        self._reuse.changed(changed_boxes(last, scene, indirect=options.indirect, ao_distance=options.ao_distance))
        return self._reuse

    def _scene_bvh(self, scene, origin, stats):
        t0 = time.perf_counter()
        bvh, stats["bvh"] = self._bvh.get(scene, origin)
        stats["bvh_ms"] = (time.perf_counter() - t0) * 1000.0
        stats["dropped_triangles"] = int(bvh.dropped_untraceable)
        stats["warnings"] = untraceable_warnings(scene, bvh)
        return bvh

    def render(self, scene, options: RenderOptions, *, test_break=None, progress=None) -> FrameResult:
        """Render ``scene`` (a :class:`~pyramid.scene.data.SceneData` with a camera).

        ``test_break`` is checked between stages and between pyramid levels (:class:`RenderCancelled`);
        ``progress(fraction, text)`` is called as stages finish.
        """
        from ..gpu.pyramid import Cancelled, GPUPyramid
        from ..samplers.scene import SceneSampler

        def check():
            if test_break is not None and test_break():
                raise RenderCancelled("render cancelled")

        def say(fraction, text):
            if progress is not None:
                progress(fraction, text)

        border = tuple(int(v) for v in scene.camera.window)
        window = margin_window(border, scene.camera.full_size, options.config.start)
        if window != border:  # a border render traces a margin around it (scene/camera.py: margin_window)
            scene = replace(scene, camera=replace(scene.camera, window=window))
        stats: dict = {"export_ms": scene.timings_ms.get("export", 0.0), "reused_meshes": scene.reused_meshes,
                       "triangles": scene.triangle_count, "instances": int(len(scene.instance_mesh)),
                       "meshes": len(scene.meshes), "lights": len(scene.lights)}
        if self.last_sampler is not None:
            self.last_sampler.release()
            self.last_sampler = None
        check()
        say(0.05, "building the BVH")
        bvh = self._scene_bvh(scene, scene.camera.position, stats)
        check()
        sampler = SceneSampler(scene, bvh=bvh, reuse=self._frame_reuse(scene, options), **options.sampler_options())
        self.last_sampler = sampler
        stats["primary"] = "raster" if sampler.raster_primary else "trace"  # how the final pass finds surfaces
        w, h = sampler.width, sampler.height
        say(0.15, "compiling shaders")
        t0 = time.perf_counter()
        pyramid = GPUPyramid(sampler, options.config, slice_ms=FINAL_SLICE_MS)
        stats["compile_ms"] = (time.perf_counter() - t0) * 1000.0
        check()
        naive_image = None
        try:
            if options.naive or options.error_pass:
                say(0.2, "naive render")
                naive_image, naive_ms = pyramid.render_naive(w, h, test_break=test_break)
                stats["naive_ms"] = naive_ms
                check()
            if options.naive:
                image = naive_image
                level_map = np.full((h, w), options.config.levels - 1 - options.config.supersample, np.uint8)
                mask = np.ones((h, w), bool)
                stats.update(spp=1.0, ms=stats["naive_ms"], threshold=0.0, mode="naive")
            else:
                say(0.4, "pyramid")
                if options.mode == "target_spp":
                    sol = solve_for_counts(lambda t: pyramid.count_samples(w, h, t), w * h, options.target_spp,
                                           guess=options.threshold, max_evaluations=24, after_count=check)
                    threshold = sol.threshold
                    stats["solver_evaluations"] = sol.evaluations
                    check()
                else:
                    threshold = options.threshold
                result = pyramid.render(w, h, threshold, test_break=test_break)
                image, level_map, mask = result.image, result.level_map, result.sample_mask
                stats.update(spp=result.spp, ms=result.timings_ms["total"], threshold=threshold,
                             mode=options.mode, samples_per_level=result.samples_per_level,
                             nonfinite=result.nonfinite,
                             reused_frame=bool(sampler.reuses and sampler.reuse.mode == MODE_REUSE))
            stats["outline_pixels"] = pyramid.outline_pixels  # (antialiased in the image's output pass)
        except Cancelled:
            raise RenderCancelled("render cancelled") from None
        finally:
            pyramid.release()
        say(0.95, "passes")
        albedo, depth = sampler.read_aux()
        if window != border:  # the border's own pixels (rows bottom to top, as the window's origin)
            x, y = border[0] - window[0], border[1] - window[1]
            w, h = border[2], border[3]
            image, level_map, mask, albedo, depth, naive_image = (
                None if a is None else np.ascontiguousarray(a[y:y + h, x:x + w])
                for a in (image, level_map, mask, albedo, depth, naive_image))
            stats["traced_window"] = list(window)
        error = None
        if options.error_pass:  # the benchmarks' measures: non-finite pixels are NaN and left out of E
            error = error_map(image, naive_image)
            stats["error_e"] = error_e(image, naive_image)
        stats.update(width=w, height=h, frame=list(scene.camera.full_size), window=list(border),
                     config=options.config.spec(), indirect=options.indirect,
                     indirect_samples=options.indirect_samples)
        return FrameResult(np.ascontiguousarray(image, np.float32), level_map.astype(np.uint8), mask, albedo,
                           depth, error, stats, naive_image)
