"""The viewport preview of the PYRAMID engine (3D viewport, Rendered shading).

:class:`ViewportSession` holds the logic and imports no ``bpy``: it is driven with plain values (a
:class:`ViewState` per redraw, :class:`SceneChanges` per depsgraph update, an export callable), so tests
run it as Blender would. Per redraw it does one time slice of pyramid work and returns a
:class:`ViewportFrame` (image, overlay, legend, statistics, whether to redraw again):

- a new view (navigation: another view or window matrix) restarts from the coarsest level, which is shown
  at once; finer levels follow on later redraws (paper section "Pyramidal Rendering": each level refines
  the previous one, so every intermediate state is a usable image);
- a new region size waits until the size has held for ``debounce_s`` (a resize sends a burst of sizes),
  drawing the old image stretched meanwhile;
- depsgraph updates re-export only the objects reported as changed in geometry (the others come from the
  export cache), keep the BVH's BLASes when only transforms changed, and restart;
- Time Budget mode holds the target time per redraw: while a whole frame fits in it, every redraw renders a
  whole frame and the threshold adapts frame to frame (:class:`~pyramid.core.budget.BudgetController`) so a
  frame takes the target time; where it does not (the last view's render cost more than twice the target,
  or nothing is known yet), the view is refined over several redraws of at most the target time each, as in
  the other modes;
- overlays (paper Figure 8): level map, sample mask, and error x10 against a full-sample reference that
  is rendered only when that overlay is asked for.

:class:`ViewportDriver` runs the session in the GL thread (``engine/glthread.py``) job by job, so Blender's
UI thread never waits for a level. The Blender glue at the end (:func:`view_update`, :func:`view_draw`,
:func:`free`) reads the context into those plain values, hands them to the driver, and draws the newest
finished frame with ``ui/draw.py``.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from ..core.budget import BudgetController
from ..core.bvh import BVHCache
from ..core.solve import TARGET_TOLERANCE
from ..samplers.reuse import FrameReuse, changed_boxes
from .options import RenderOptions

DEBOUNCE_S = 0.2  # a region size must hold this long before the render restarts at it
PREVIEW_INTERVAL_S = 2.0  # within a level that takes longer than this, show its progress this often (a
# preview runs the final pass over the whole output: about 0.45 s at 1920x1080 on llvmpipe)
SETTLE_FRAMES = 4  # Time Budget: frames rendered for a view that holds still while the threshold settles
FIRST_CHUNK = 1 << 14  # samples per piece before the sample rate is known
MIN_CHUNK = 1 << 10
# The longest one GL call of the viewport should take: moderngl holds Python's GIL for a whole call, and
# Blender's UI thread needs the GIL for every Python callback (gpu/pyramid.py: Pace), so the large passes
# are drawn in bands and the samples dispatched in chunks of about this long. (A redraw of Blender's UI
# takes the GIL once per panel and callback, and may wait this long each time; 30 ms made the window
# benchmark's UI timer late by 200 ms at its 95th percentile in one run of two, 15 ms by 10 to 23 ms.)
GL_SLICE_MS = 15.0
PIXEL_SIZES = {"1": 1, "2": 2, "4": 4, "8": 8}
# The first look: the first redraw after a restart samples the coarsest level only on a lattice of at most
# this many points (PyramidStepper's first_look: the smallest power-of-two stride that fits) and shows it,
# so a new view appears after a time that does not grow with the viewport's size (about 30x17 blocks at
# 16:9, as Cycles' viewport starts with blocks of 64 pixels); the rest of the coarsest level follows, and
# the render is the same as without it.
FIRST_LOOK_SAMPLES = 1024


def first_look_stride(width: int, height: int, config) -> int:
    """The smallest power-of-two stride whose lattice over the coarsest level has at most
    ``FIRST_LOOK_SAMPLES`` points (1: the coarsest level is that small already)."""
    from ..core.levels import build_levels

    top = build_levels(width, height, config)[0]
    k = 1
    while -(-top.width // k) * -(-top.height // k) > FIRST_LOOK_SAMPLES:
        k *= 2
    return k


# ------------------------------------------------------------------------------------------------------
# Plain inputs
# ------------------------------------------------------------------------------------------------------


def _matrix(m) -> tuple:
    a = np.asarray(m, dtype=np.float64)
    if a.shape != (4, 4):
        raise ValueError(f"a view matrix is 4x4, not {a.shape}")
    return tuple(float(v) for v in a.ravel())


@dataclass(frozen=True)
class ViewState:
    """What ``view_draw`` sees of the viewport: region size, view and window matrices, pixel size."""

    region_size: tuple
    view_matrix: tuple  # 16 floats, row-major: RegionView3D.view_matrix (world to view)
    window_matrix: tuple  # RegionView3D.window_matrix (view to clip)
    pixel_size: int = 1

    @classmethod
    def make(cls, region_size, view_matrix, window_matrix, pixel_size: int = 1) -> ViewState:
        w, h = (int(v) for v in region_size)
        if w < 1 or h < 1:
            raise ValueError(f"the viewport region is {w}x{h} pixels; it needs at least 1x1")
        if int(pixel_size) < 1:
            raise ValueError(f"the viewport pixel size must be at least 1, not {pixel_size!r}")
        return cls((w, h), _matrix(view_matrix), _matrix(window_matrix), int(pixel_size))

    @property
    def render_size(self) -> tuple:
        """Pixels rendered: the region divided by the pixel size (at least 1x1)."""
        w, h = self.region_size
        return max(1, w // self.pixel_size), max(1, h // self.pixel_size)

    def same_view(self, other: ViewState | None) -> bool:
        return (other is not None and self.view_matrix == other.view_matrix
                and self.window_matrix == other.window_matrix)

    def camera(self):
        from ..scene.camera import viewport_camera

        return viewport_camera(np.reshape(self.view_matrix, (4, 4)), np.reshape(self.window_matrix, (4, 4)),
                               *self.render_size)


@dataclass(frozen=True)
class ViewportSettings:
    """The settings the viewport uses (from ``scene.pyramid``); see ``ui/properties.py``."""

    options: RenderOptions = field(default_factory=RenderOptions)
    target_ms: float = 50.0
    overlay: str = "none"
    overlay_mode: str = "over"
    overlay_opacity: float = 0.6
    show_legend: bool = True
    show_stats: bool = True
    film_transparent: bool = False

    @classmethod
    def from_scene(cls, scene) -> ViewportSettings:
        s = scene.pyramid
        return cls(RenderOptions.from_settings(s, viewport=True), float(s.target_ms), s.overlay, s.overlay_mode,
                   float(s.overlay_opacity), bool(s.show_legend), bool(s.show_stats),
                   bool(scene.render.film_transparent))

    def render_key(self) -> tuple:
        """What changes the rendered image (overlays and the final-render Error pass do not)."""
        # every render option but the Error pass, so an option added later restarts the view too
        return (dataclasses.replace(self.options, error_pass=False),
                self.target_ms if self.options.mode == "time_budget" else None)

    def sampler_key(self) -> tuple:
        return (*sorted(self.options.sampler_options().items()), self.options.reuse_frames)


@dataclass(frozen=True)
class SceneChanges:
    """What a depsgraph update changed, as far as the export cares."""

    full: bool = False  # re-read everything (first update, or something not tracked)
    geometry: frozenset = frozenset()  # objects whose evaluated geometry changed
    transform: bool = False  # some object moved (instance matrices are read again)
    shading: bool = False  # materials, world, lights, images
    settings: bool = False  # the scene datablock (settings, frame)

    @property
    def scene_content(self) -> bool:
        return self.full or bool(self.geometry) or self.transform or self.shading


_SHADING_TYPES = {"MATERIAL", "WORLD", "LIGHT", "NODETREE", "IMAGE", "TEXTURE"}


def changes_from_updates(updates) -> SceneChanges:
    """Read ``depsgraph.updates`` (objects with ``id``, ``is_updated_geometry``, ``is_updated_transform``,
    ``is_updated_shading``) into :class:`SceneChanges`."""
    geometry, transform, shading, settings = set(), False, False, False
    for u in updates:
        ident = u.id
        kind = getattr(ident, "id_type", None)
        if kind == "OBJECT":
            otype = getattr(getattr(ident, "original", None) or ident, "type", None)
            if otype == "LIGHT":
                shading = shading or u.is_updated_transform or u.is_updated_geometry or u.is_updated_shading
                continue
            if u.is_updated_geometry:
                original = getattr(ident, "original", None) or ident
                geometry.add(original.name)
            if u.is_updated_transform:
                transform = True
            if u.is_updated_shading:
                shading = True
        elif kind in _SHADING_TYPES:
            shading = True
        elif kind == "SCENE":
            settings = True
        elif kind == "COLLECTION":
            transform = True  # objects added, removed or hidden: the instance list is read again
    return SceneChanges(False, frozenset(geometry), transform, shading, settings)


@dataclass
class ViewportFrame:
    """What one redraw draws: the image (scene-linear, premultiplied, rows bottom to top, at the render
    size), an overlay (display-referred, straight alpha) with its legend, and the statistics."""

    image: np.ndarray | None
    overlay: np.ndarray | None = None
    overlay_mode: str = "over"
    overlay_opacity: float = 0.6
    legend: list | None = None
    legend_title: str = ""
    stats: dict = field(default_factory=dict)
    redraw: bool = False
    message: str = ""  # an error to show instead of the image

    @property
    def stats_text(self) -> str:
        return format_stats(self.stats)


def format_stats(st: dict) -> str:
    """One line for the viewport header and the status bar: level, spp, ms per frame, threshold."""
    if not st:
        return "Pyramid"
    if st.get("naive"):
        parts = ["Pyramid", "naive (1 spp)", f"{st.get('frame_ms', 0):.0f} ms"]
        return " | ".join(parts)
    parts = ["Pyramid", f"level {st['level'] + 1}/{st['levels']}", f"{st['spp']:.3f} spp",
             f"{st['frame_ms']:.0f} ms/frame", f"threshold {st['threshold']:.4g}"]
    if st.get("mode") == "time_budget":
        parts.append(f"target {st['target_ms']:.0f} ms")
    if st.get("state") == "refining":
        parts.append(f"refining {100 * st.get('progress', 0):.0f}%")
    elif st.get("state") == "resizing":
        parts.append("resizing")
    elif st.get("state") == "reference":
        parts.append("rendering the full-sample reference for the error overlay")
    elif st.get("total_ms") is not None:
        parts.append(f"done in {st['total_ms']:.0f} ms")
    if st.get("error_e") is not None:
        parts.append(f"E {st['error_e']:.2f}%")
    return " | ".join(parts)


# ------------------------------------------------------------------------------------------------------
# The session
# ------------------------------------------------------------------------------------------------------


class ViewportSession:
    """The viewport's render state between redraws (see the module docstring).

    Parameters
    ----------
    clock : callable
        Seconds (``time.perf_counter`` by default; tests pass their own to step through debouncing).
    debounce_s : float
        How long a new region size must hold before rendering restarts at it.
    frame_time : callable, optional
        ``frame_time(result, measured_ms) -> ms``: the frame time Time Budget mode adapts to (default the
        measured one; tests and benchmarks script it).
    ctx
        moderngl context (the process's headless one by default).
    bvh_cache : BVHCache, optional
        The scene BVH of an earlier session on the same scene (:attr:`bvh_cache` of a freed session): its
        meshes' BVHs are taken over where the export hands back the same meshes.
    yield_to : callable, optional
        True while other work waits for the GL thread (``glthread.others_waiting``: a final render). The
        session's one-pass renders (Naive mode, the error overlay's reference), which can take minutes with
        many diffuse rays, stop between their bands then, and start again in a later redraw.
    """

    def __init__(self, *, clock=time.perf_counter, debounce_s: float = DEBOUNCE_S, frame_time=None, ctx=None,
                 bvh_cache: BVHCache | None = None, yield_to=None):
        self.clock = clock
        self.yield_to = yield_to
        self.debounce_s = float(debounce_s)
        self.frame_time = frame_time
        self.ctx = ctx
        self.scene = None  # SceneData (its camera is replaced by the view's)
        self.settings: ViewportSettings | None = None
        self.scene_version = 0
        self.exports: list = []  # what each export re-read: None (everything) or the changed objects
        self.restarts: list = []  # why each render restarted ("scene", "settings", "view", "size")
        self.bvh_updates: list = []  # how each new scene's BVH came about ("tlas", "partial", "full")
        self._bvh = bvh_cache if bvh_cache is not None else BVHCache()
        self._sampler = None
        self._sampler_key = None
        self._reuse = None  # FrameReuse (samplers/reuse.py): the last redraws' samples, for the next view's
        self._pyramid = None
        self._pyramid_key = None
        self._view: ViewState | None = None
        self._pending: ViewState | None = None
        self._pending_since = 0.0
        self._dirty = "scene"
        self._stepper = None
        self._threshold = 0.5
        self._image = None
        self._result = None
        self._reference = None
        self._overlay_cache = (None, None, None, None, None)  # result, reference, kind, RGBA, E
        self._budget: BudgetController | None = None
        self._spp_key = None
        self._settle = 0
        self._ms_per_sample = None
        self._chunk = FIRST_CHUNK
        self._render_t0 = 0.0
        self._render_ms = 0.0
        self._frame_ms = 0.0
        self._last_preview = -1.0
        self._previewed = None
        self._naive_pending = False
        self._reference_announced = False
        self._budget_steady = False
        self._budget_whole = False  # Time Budget: this view renders whole frames (else it is refined)
        self._budget_work_ms = None  # Time Budget: the work of the last finished view, summed over its redraws
        self._work_ms = 0.0
        self._final_ms = 0.0  # the last whole final pass (a preview or the output): what the next may take
        self._respun = None
        self.message = ""

    # -- view_update ------------------------------------------------------------------------------
    def plan(self, changes: SceneChanges, settings: ViewportSettings) -> tuple:
        """What a depsgraph update needs: ``("full", None)`` (export everything), ``("partial", names)``
        (export; re-read only the objects ``names``), ``("settings", None)`` (restart without export) or
        ``("none", None)`` (overlay or other display settings: nothing to render again)."""
        if self.scene is None or changes.full:
            return "full", None
        old = self.settings
        if changes.scene_content or (old is not None and old.film_transparent != settings.film_transparent):
            return "partial", frozenset(changes.geometry)
        if old is None or old.render_key() != settings.render_key():
            return "settings", None
        return "none", None

    def apply(self, kind: str, settings: ViewportSettings, data=None, changed=None):
        """Carry out a :meth:`plan`: ``data`` is the export it asked for (a
        :class:`~pyramid.scene.data.SceneData`)."""
        self.settings = settings
        if kind in ("full", "partial"):
            if data is None:
                raise ValueError(f"a {kind} update needs the exported scene")
            self.exports.append(None if changed is None else sorted(changed))
            if self._reuse is not None:  # what moved is traced afresh; what else changed may drop every record
                opts = settings.options
                boxes = changed_boxes(self.scene, data, indirect=opts.indirect, ao_distance=opts.ao_distance)
                self._reuse.changed(boxes if kind == "partial" else None)
            self.scene = data
            self.scene_version += 1
            self._release_sampler()
            if self._budget is not None:
                self._budget.reset()  # frame times of the old scene say little about the new one
            self._spp_key = None
            self._restart_later("scene")
        elif kind == "settings":
            self._restart_later("settings")
        elif kind != "none":
            raise ValueError(f"unknown update kind {kind!r}")

    def sync(self, changes: SceneChanges, settings: ViewportSettings, export) -> str:
        """:meth:`plan` and :meth:`apply` in one: ``export(changed)`` returns the new scene (``changed`` None
        re-reads every object, a set only those). Returns the kind of update done."""
        kind, changed = self.plan(changes, settings)
        data = export(changed) if kind in ("full", "partial") else None
        self.apply(kind, settings, data, changed)
        return kind

    def _restart_later(self, reason):
        self._dirty = reason
        self._stepper = None

    # -- view_draw --------------------------------------------------------------------------------
    def draw(self, view: ViewState) -> ViewportFrame:
        """One redraw: restart if the view changed, do one slice of work, return what to draw."""
        if self.scene is None or self.settings is None:
            return ViewportFrame(None, message="Pyramid: waiting for the scene")
        now = self.clock()
        frame = None
        try:
            frame = self._draw(view, now)
        except Exception as exc:  # noqa: BLE001 - shown in the viewport; Blender's redraw loop must go on
            from ..gpu.context import GLUnavailable

            if not isinstance(exc, (ValueError, RuntimeError, GLUnavailable, MemoryError)):
                traceback.print_exc()
            self._stepper = None
            self._dirty = "error"
            self.message = f"Pyramid: {exc}"
            return ViewportFrame(None, message=self.message)
        self.message = ""
        return frame

    def _draw(self, view: ViewState, now: float) -> ViewportFrame:
        if self._view is not None and view.render_size != self._view.render_size:
            if self._pending is None or self._pending.render_size != view.render_size:
                self._pending, self._pending_since = view, now
            if now - self._pending_since < self.debounce_s and self._image is not None:
                return self._frame(state="resizing", redraw=True)
            self._pending = None
            self._restart(view, "size")
        else:
            self._pending = None
            if self._dirty is not None or self._view is None:
                self._restart(view, self._dirty or "view")
            elif not view.same_view(self._view):
                self._restart(view, "view")
        redraw = self._advance()
        return self._frame(state=None, redraw=redraw)

    # -- rendering --------------------------------------------------------------------------------
    def _restart(self, view: ViewState, reason: str):
        self.restarts.append(reason)
        self._dirty = None
        if reason in ("size", "scene", "settings", "error"):
            self._spp_key = None
            if self._budget is not None:
                self._budget.reset()
        self._view = view
        self._result = None
        self._reference = None
        self._settle = 0
        self._budget_steady = False
        self._stepper = None
        self._previewed = None
        self._reference_announced = False
        self._prepare(view)
        opts = self.settings.options
        self._render_t0 = self.clock()
        self._render_ms = 0.0
        self._naive_pending = opts.naive
        if opts.naive:
            return
        w, h = view.render_size
        self._threshold = self._threshold_for(w, h)
        self._work_ms = 0.0
        self._budget_whole = (opts.mode == "time_budget" and self._budget_work_ms is not None
                              and self._budget_work_ms <= 2.0 * self.settings.target_ms)
        if not self._budget_whole:
            self._stepper = self._pyramid.stepper(w, h, self._threshold, sample_chunk=self._chunk,
                                                  first_look=first_look_stride(w, h, opts.config),
                                                  chunk_ms=GL_SLICE_MS)

    def _prepare(self, view: ViewState):
        """The BVH, sampler and compiled pyramid for this view (kept while they still apply)."""
        from ..gpu.pyramid import GPUPyramid
        from ..samplers.scene import SceneSampler

        cam = view.camera()
        self.scene.camera = cam
        if self._sampler is None:
            # A new sampler takes the BVH's origin; put it at the camera (float32 precision near the rays).
            bvh, how = self._bvh.get(self.scene, cam.position)
            self.bvh_updates.append(how)
            self._sampler = SceneSampler(self.scene, bvh=bvh, ctx=self.ctx, reuse=self._frame_reuse(),
                                         **self.settings.options.sampler_options())
            self._sampler_key = (self.scene_version, self.settings.sampler_key())
        elif self._sampler_key != (self.scene_version, self.settings.sampler_key()):
            if self._sampler_key[1] != self.settings.sampler_key() and self._reuse is not None:
                self._reuse.drop()  # the records hold light that other sampler settings would not give
            self._release_sampler()
            return self._prepare(view)
        else:
            self._sampler.update_camera(cam)
        key = (id(self._sampler), self.settings.options.config)
        if self._pyramid is None or self._pyramid_key != key:
            if self._pyramid is not None:
                self._pyramid.release()
            self._pyramid = GPUPyramid(self._sampler, self.settings.options.config, ctx=self.ctx,
                                       slice_ms=GL_SLICE_MS)
            self._pyramid_key = key
        return None

    def _frame_reuse(self):
        """The reuse across views (with Reuse Across Frames), made on first use; None without."""
        if not self.settings.options.reuse_frames:
            self._release_reuse()
            return None
        if self._reuse is None:
            from ..gpu.context import get_context

            self._reuse = FrameReuse(self.ctx or get_context())
        return self._reuse

    def _release_reuse(self):
        if self._reuse is not None:
            self._reuse.release()
            self._reuse = None

    def _threshold_for(self, w, h) -> float:
        opts = self.settings.options
        if opts.mode == "time_budget":
            target = self.settings.target_ms
            if self._budget is None or self._budget.target_ms != target:
                self._budget = BudgetController(target_ms=target, threshold=min(max(opts.threshold, 1e-3), 1e3),
                                                min_threshold=1e-3, max_threshold=1e3)
            return self._budget.threshold
        if opts.mode == "target_spp":
            key = (self.scene_version, w, h, opts.target_spp, opts.config)
            if self._spp_key != key:
                self._spp_key = key
                self._threshold = self._solve(w, h)
            return self._threshold
        return opts.threshold

    def _solve(self, w, h) -> float:
        from ..core.solve import solve_for_counts

        pyr = self._pyramid
        return solve_for_counts(lambda t: pyr.count_samples(w, h, t), w * h, self.settings.options.target_spp,
                                guess=self._threshold, max_evaluations=16).threshold

    def _advance(self) -> bool:
        """Do this redraw's work; True when another redraw should follow."""
        opts = self.settings.options
        if opts.naive:
            if self._naive_pending:
                rendered = self._naive_unless_others_wait()
                if rendered is None:
                    return True
                self._image, ms = rendered
                self._frame_ms = self._render_ms = ms
                self._naive_pending = False
            return False
        if self._budget_whole:
            return self._budget_frame()
        st = self._stepper
        if st is None:
            return False
        if st.done and self._result is not None:
            return self._finish_extras()
        t0 = self.clock()
        slice_s = self.settings.target_ms / 1000.0
        # The previews and the output run the sampler's final pass over the whole image (tens of ms at
        # 960x540 on llvmpipe), so each gets a redraw's slice of its own when it would not fit in what is
        # left of this one: every redraw stays within the slice where its pieces allow.
        deferred = st.done  # the output was left for this redraw
        if not st.done and self._preview_due(st, t0):
            self._preview(st)
        first = st.level < 0 and not st.looking
        # The first piece that can show, alone on the first redraw after a restart (the first look; or, when
        # the coarsest level is small, that level and the guide pass after it): it shows at once. Otherwise
        # pieces until the next one, expected to take as long as the last, would end past the slice, leaving
        # room for the preview when one is due (a preview shows only at the end of a redraw, so none is made
        # between pieces); one whose time the last does not tell (heavy_next) starts the next redraw.
        while not st.done:
            ts = self.clock()
            more = st.step()
            now = self.clock()
            due = self._final_ms / 1000.0 if self._preview_due(st, now) or st.done else 0.0
            shows = st.level >= 0 or st.looking
            if not more or (first and shows) or (shows and (st.heavy_next
                                                            or (now - t0) + (now - ts) + due >= slice_s)):
                break
        if st.done:
            if not deferred and not self._fits(t0, self._final_ms):
                return self._slice_end(t0)
            tf = self.clock()
            self._result = st.result()
            self._final_ms = (self.clock() - tf) * 1000.0
            self._image = self._result.image
            self._render_ms = (self.clock() - self._render_t0) * 1000.0
            self._chunk = st.sample_chunk  # sized on its own sampling calls: the next view starts there
            self._slice_end(t0)
            if self.settings.options.mode == "time_budget":
                self._tell_budget()
            return self._respin_spp() or self._needs_reference()
        if self._preview_due(st, self.clock()) and (first or self._fits(t0, self._final_ms)):
            self._preview(st)
        return self._slice_end(t0)

    def _preview_due(self, st, now) -> bool:
        """A level (or the first look) was added since the last preview, or a long level has shown nothing
        new for a while."""
        if st.level < 0 and not st.looking:
            return False
        return (st.level, st.looking) != self._previewed or now - self._last_preview >= PREVIEW_INTERVAL_S

    def _preview(self, st):
        tp = self.clock()
        self._image = st.preview()
        self._previewed = (st.level, st.looking)
        self._last_preview = self.clock()
        if not st.looking:  # (the first look's small image says nothing of a whole final pass)
            self._final_ms = (self._last_preview - tp) * 1000.0

    def _fits(self, t0, ms) -> bool:
        """Would ``ms`` more of work end within this redraw's slice?"""
        return (self.clock() - t0) * 1000.0 + ms <= self.settings.target_ms

    def _slice_end(self, t0) -> bool:
        self._frame_ms = (self.clock() - t0) * 1000.0
        self._work_ms += self._frame_ms
        return True

    def _tell_budget(self):
        """Time Budget, a view refined over redraws: its cost tells the controller what a whole frame would,
        unless the coarsest level alone (its share of the samples) exceeds the budget: then no threshold
        makes a whole frame fit, and a coarser one would only lose detail."""
        ms = self._work_ms
        self._budget_work_ms = cost = self.frame_time(self._result, ms) if self.frame_time is not None else ms
        counts = self._result.samples_per_level
        if cost * counts[0] / max(sum(counts), 1) <= self.settings.target_ms:
            self._budget.update(cost)

    def _budget_frame(self) -> bool:
        """Time Budget: one whole frame at the controller's threshold, timed, and the controller told."""
        if self._result is not None and (self._budget_steady or self._settle >= SETTLE_FRAMES):
            return self._finish_extras()
        w, h = self._view.render_size
        threshold = self._budget.threshold
        t0 = self.clock()
        result = self._pyramid.render(w, h, threshold)
        measured = (self.clock() - t0) * 1000.0
        ms = self.frame_time(result, measured) if self.frame_time is not None else measured
        self._threshold = threshold
        self._result = result
        self._image = result.image
        self._frame_ms = self._render_ms = self._budget_work_ms = ms
        self._learn_rate(result, measured)
        nxt = self._budget.update(ms)
        self._settle += 1
        self._budget_steady = nxt == threshold
        # While the view holds still, a few more frames let the threshold settle for the next navigation.
        return not self._budget_steady and self._settle < SETTLE_FRAMES or self._needs_reference()

    def _respin_spp(self) -> bool:
        """Target Samples: the threshold was solved for an earlier view; solve again when this view missed
        the target by more than twice the tolerance (once per view)."""
        opts = self.settings.options
        if opts.mode != "target_spp" or self._result is None or self._respun is self._view:
            return False
        if abs(self._result.spp - opts.target_spp) <= 2 * TARGET_TOLERANCE:
            return False
        self._respun = self._view
        self._spp_key = None
        self._restart(self._view, "target")
        return True

    def _learn_rate(self, result, ms):
        samples = max(result.samples, 1)
        rate = ms / samples
        self._ms_per_sample = rate if self._ms_per_sample is None else 0.5 * (self._ms_per_sample + rate)
        self._chunk = int(max(MIN_CHUNK, GL_SLICE_MS / max(self._ms_per_sample, 1e-9)))

    def _needs_reference(self) -> bool:
        return self.settings.overlay == "error" and self._result is not None and self._reference is None

    def _finish_extras(self) -> bool:
        """After the render: the full-sample reference of the error overlay, only when that is shown. The
        redraw that asks for it first says so in the viewport (a naive render can take seconds); the next
        one renders it."""
        if self._needs_reference():
            if not self._reference_announced:
                self._reference_announced = True
                return True
            rendered = self._naive_unless_others_wait()
            if rendered is None:
                return True
            self._reference = rendered[0]
            self._reference_announced = False
        return False

    def _naive_unless_others_wait(self):
        """The view's naive render (image, ms), or None when it stopped for other GL work (:attr:`yield_to`):
        a later redraw redoes it."""
        from ..gpu.pyramid import Cancelled

        w, h = self._view.render_size
        try:
            return self._pyramid.render_naive(w, h, test_break=self.yield_to)
        except Cancelled:
            return None

    # -- frames -----------------------------------------------------------------------------------
    def _frame(self, *, state, redraw) -> ViewportFrame:
        s = self.settings
        st = self._stepper
        opts = s.options
        levels = opts.config.levels
        stats = {"naive": opts.naive, "mode": opts.mode, "target_ms": s.target_ms, "threshold": self._threshold,
                 "levels": levels, "frame_ms": self._frame_ms}
        if opts.naive:
            stats.update(level=levels - 1, spp=1.0, state="done", total_ms=self._render_ms)
        elif self._result is not None:
            stats.update(level=levels - 1, spp=self._result.spp, state="done", total_ms=self._render_ms,
                         samples_per_level=list(self._result.samples_per_level))
        elif st is not None:
            counts = st.counts()
            w, h = st.width, st.height
            stats.update(level=max(st.level, 0), spp=sum(counts) / float(w * h), state="refining",
                         progress=st.progress, total_ms=None)
        else:
            stats.update(level=0, spp=0.0, state="starting", total_ms=None)
        if state is not None:
            stats["state"] = state
        elif self._reference_announced:
            stats["state"] = "reference"
        overlay, legend, title = self._overlay(stats)
        return ViewportFrame(self._image, overlay, s.overlay_mode, s.overlay_opacity,
                             legend if s.show_legend else None, title, stats, redraw)

    def _overlay(self, stats):
        from ..core import overlays
        from ..core.errors import error_e, error_map

        kind = self.settings.overlay
        if kind == "none" or self._result is None:
            return None, None, ""
        levels = self.settings.options.config.levels
        cached_result, cached_reference, cached_kind, rgba, e = self._overlay_cache
        if not (cached_result is self._result and cached_reference is self._reference and cached_kind == kind):
            e = None
            if kind == "levels":
                rgba = overlays.level_map_rgba(self._result.level_map, levels)
            elif kind == "mask":
                rgba = overlays.sample_mask_rgba(self._result.sample_mask)
            elif self._reference is None:
                return None, None, ""
            else:
                rgba = overlays.error_rgba(error_map(self._result.image, self._reference))
                e = error_e(self._result.image, self._reference)
            # by identity (an id() of a freed result may come back); redraws reuse the map and its E
            self._overlay_cache = (self._result, self._reference, kind, rgba, e)
        if e is not None:
            stats["error_e"] = e
        if kind == "levels":
            names = [f"level {k} (1/{2 ** (levels - 1 - k)})" if k < levels - 1 else f"level {k} (1:1)"
                     for k in range(levels)]
            return rgba, overlays.legend("levels", levels, names), "Pyramid level"
        if kind == "mask":
            return rgba, overlays.legend("mask"), f"Samples ({stats['spp']:.3f} spp)"
        return rgba, overlays.legend("error"), "Error x10"

    # -- state for tests and the UI ---------------------------------------------------------------
    @property
    def view(self) -> ViewState | None:
        return self._view

    @property
    def image(self):
        """The newest image a redraw showed (a coarse level, a preview or the finished render), or None."""
        return self._image

    @property
    def result(self):
        """The finished render of the current view (PyramidResult), or None while refining."""
        return self._result

    @property
    def reference(self):
        return self._reference

    @property
    def threshold(self) -> float:
        return self._threshold

    @property
    def budget(self) -> BudgetController | None:
        return self._budget

    @property
    def bvh(self):
        return self._bvh.bvh

    @property
    def reuse(self):
        """The :class:`~pyramid.samplers.reuse.FrameReuse` between this session's views (None without)."""
        return self._reuse

    @property
    def bvh_cache(self) -> BVHCache:
        """The scene BVH kept between this session's renders (CPU only: it outlives :meth:`free`)."""
        return self._bvh

    def _release_sampler(self):
        if self._pyramid is not None:
            self._pyramid.release()
            self._pyramid = None
        if self._sampler is not None:
            self._sampler.release()
            self._sampler = None
        self._pyramid_key = self._sampler_key = None
        self._stepper = None

    def free(self):
        """Release the GL objects (the viewport left Rendered shading)."""
        self._release_sampler()
        self._release_reuse()
        self._image = self._result = self._reference = None


class ViewportDriver:
    """Runs a :class:`ViewportSession` in the GL thread so that Blender's UI thread only draws.

    ``view_draw`` calls :meth:`request` with the region's view, which returns at once, and draws
    :attr:`latest`, the newest frame the session made (the newest finished level while finer ones render).
    The GL thread does one redraw's worth of session work per job, so final renders and operators queued
    meanwhile run between jobs; after each it publishes the frame and, when the frame shows something new
    (or now and then, for the statistics), calls ``tag_redraw`` so Blender draws it. The work stops when
    the session has nothing left to do for the newest view, and starts again on another view or on
    :meth:`poke` (the scene or the settings changed).

    Parameters
    ----------
    session : ViewportSession
    submit : callable
        ``submit(fn)`` queues ``fn()`` in the GL thread and returns at once (``engine/glthread.py``).
    tag_redraw : callable
        Asks Blender for a redraw (``RenderEngine.tag_redraw``); called from the GL thread.
    """

    RESIZE_WAIT_S = 0.02  # between jobs while a new region size settles (nothing to render yet)
    # A job whose frame shows nothing new (the same image, overlay and message: samples were added to a
    # level not yet previewed) asks Blender for a redraw only this often, for the statistics: a redraw of a
    # 1920x1080 viewport costs Blender's UI thread about 250 ms on llvmpipe (a UI timer runs that late once
    # per redraw), so redraws that show nothing new are what keeps the UI from responding.
    STATS_REDRAW_S = 2.0

    def __init__(self, session: ViewportSession, *, submit, tag_redraw):
        import threading

        self.session = session
        self._submit = submit
        self._tag_redraw = tag_redraw
        self._lock = threading.Lock()
        self._wanted: ViewState | None = None
        self._idle: ViewState | None = None  # the view the session finished, with nothing left to do
        self._running = False
        self._poked = False
        self.closed = False
        self.latest: ViewportFrame | None = None
        self.settings_sent: ViewportSettings | None = None  # the newest settings handed to update()
        self.jobs = 0
        self.redraws_asked = 0
        self._tagged_at = -1e9

    def request(self, view: ViewState):
        """The view to render (UI thread); returns at once."""
        with self._lock:
            self._wanted = view
            if self._running or self.closed or view == self._idle:
                return
            self._running = True
        self._submit(self._job)

    def update(self, fn):
        """Run ``fn()`` on the session in the GL thread before its next piece of work (a scene or settings
        change from ``view_update``), then render the newest view again; returns at once. A failure is
        shown as the viewport's message."""
        def job():
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - shown in the viewport; the GL thread goes on
                if not isinstance(exc, (ValueError, RuntimeError, MemoryError)):
                    traceback.print_exc()
                self.latest = ViewportFrame(None, message=f"Pyramid: {exc}")

        self._submit(job)
        self.poke()

    def poke(self):
        """The scene or the settings changed: render the newest view again."""
        with self._lock:
            self._idle = None
            self._poked = True
            if self._running or self.closed or self._wanted is None:
                return
            self._running = True
        self._submit(self._job)

    def close(self):
        """No more work (the viewport left Rendered shading); a job already queued does nothing."""
        with self._lock:
            self.closed = True

    def _job(self):
        with self._lock:
            view, self._poked = self._wanted, False
            if self.closed:
                self._running = False
                return
        frame = self.session.draw(view)  # failures come back as the frame's message
        shown, self.latest = self.latest, frame
        self.jobs += 1
        with self._lock:
            more = (frame.redraw or self._poked or self._wanted != view) and not self.closed
            if not more:
                self._running = False
                self._idle = view if not self._poked else None
        new = (shown is None or frame.image is not shown.image or frame.overlay is not shown.overlay
               or frame.message != shown.message or frame.legend != shown.legend)
        now = time.perf_counter()
        if new or not more or now - self._tagged_at >= self.STATS_REDRAW_S:
            self._tagged_at = now
            self.redraws_asked += 1
            self._tag_redraw()
        if more:
            if frame.stats.get("state") == "resizing":
                time.sleep(self.RESIZE_WAIT_S)
            self._submit(self._job)


# ------------------------------------------------------------------------------------------------------
# Blender glue (thin: reads the context, hands the session to the GL thread, draws)
# ------------------------------------------------------------------------------------------------------


def pixel_size(context) -> int:
    """The viewport's pixel size: Render Properties > Performance > Viewport > Pixel Size (as Cycles)."""
    value = getattr(context.scene.render, "preview_pixel_size", "AUTO")
    if value in PIXEL_SIZES:
        return PIXEL_SIZES[value]
    return max(1, int(round(getattr(context.preferences.system, "pixel_size", 1.0))))


def view_state(context) -> ViewState:
    region, rv3d = context.region, context.region_data
    return ViewState.make((region.width, region.height), rv3d.view_matrix, rv3d.window_matrix, pixel_size(context))


class _EngineState:
    """What one viewport engine instance keeps between callbacks. A new one takes over what the last freed
    one left (:data:`_parked`): Blender makes a new engine each time a viewport switches to Rendered
    shading, and the scene's export and BVH need not start again from nothing."""

    def __init__(self, engine):
        from . import glthread

        global _parked
        export_cache, bvh_cache = _parked if _parked is not None else (None, None)
        _parked = None
        self.session = ViewportSession(bvh_cache=bvh_cache, yield_to=glthread.others_waiting)
        self.driver = ViewportDriver(self.session, submit=glthread.submit, tag_redraw=_redraw_later(engine))
        self.export_cache = export_cache
        self.textures = None
        self.update_error = ""  # the last view_update's failure, shown until an update succeeds


def _redraw_later(engine):
    """``engine.tag_redraw`` for the GL thread: the engine may be gone by the time a job finishes."""
    import contextlib

    def tag():
        with contextlib.suppress(ReferenceError):  # Blender freed the engine (it left Rendered shading)
            engine.tag_redraw()

    return tag


# Per engine instance, by id(): in ``__del__`` Blender has already removed the engine's RNA, so nothing can
# be read from the instance itself any more.
_states: dict = {}
# (ExportCache, BVHCache) of the last viewport engine freed, for the next one (CPU data only: the meshes of
# the last export and their BVHs; the export hands back the meshes that did not change, and the BVH keeps
# theirs). One slot: a second viewport starting while one runs makes its own.
_parked = None


def _state(engine) -> _EngineState:
    state = _states.get(id(engine))
    if state is None:
        state = _states[id(engine)] = _EngineState(engine)
    return state


def view_update(engine, context, depsgraph):
    """``RenderEngine.view_update``: the scene or its settings changed. The export reads Blender data here,
    in Blender's thread; the session's GL work runs in the GL thread."""
    from ..gpu.context import GLUnavailable
    from ..scene.export import ExportCache, export_scene

    state = _state(engine)
    session = state.session
    if state.export_cache is None:
        state.export_cache = ExportCache()
    try:
        settings = ViewportSettings.from_scene(depsgraph.scene_eval)
        kind, changed = session.plan(changes_from_updates(depsgraph.updates), settings)
        data = None
        if kind in ("full", "partial"):
            data = export_scene(depsgraph, cache=state.export_cache, changed=changed, with_camera=False, size=(1, 1))
            for w in data.warnings:
                engine.report({"WARNING"}, f"Pyramid: {w}")
        state.driver.update(lambda: session.apply(kind, settings, data, changed))
        state.update_error = ""
    except (ValueError, RuntimeError, GLUnavailable, MemoryError) as exc:
        state.update_error = f"Pyramid: {exc}"
    except Exception as exc:  # noqa: BLE001 - a bug must reach the user as a message, not break the viewport
        traceback.print_exc()
        state.update_error = f"Pyramid: internal error ({type(exc).__name__}: {exc})"
    engine.tag_redraw()


def view_draw(engine, context, depsgraph):
    """``RenderEngine.view_draw``: ask the GL thread for this view (it returns at once) and draw the newest
    finished frame, its overlay, legend and statistics."""
    from ..ui import draw
    from . import live

    state = _state(engine)
    scene = depsgraph.scene_eval
    try:
        view = view_state(context)
    except ValueError as exc:
        engine.update_stats("", f"Pyramid: {exc}")
        return
    if state.update_error:
        frame = ViewportFrame(None, message=state.update_error)
    else:
        _follow_settings(state.driver, scene)
        state.driver.request(view)  # the GL thread renders it; this thread only draws what is finished
        frame = state.driver.latest or ViewportFrame(None, message="Pyramid: rendering the first level")
    if state.textures is None:
        state.textures = draw.TextureCache()
    text = draw.draw_frame(frame, view.region_size, state.textures, pixel_size=view.pixel_size,
                           scene_linear=True, bind_display=lambda: engine.bind_display_space_shader(scene),
                           unbind_display=engine.unbind_display_space_shader,
                           ui_scale=float(getattr(context.preferences.system, "ui_scale", 1.0)),
                           show_stats=bool(scene.pyramid.show_stats))
    engine.update_stats("", text)
    live.publish(text, context)


def _follow_settings(driver: ViewportDriver, scene):
    """Take settings that changed without a depsgraph update (a property set from a script or a panel
    does not always send one): overlays at once, render settings as a restart. Changes that need an
    export (film transparency) wait for ``view_update``."""
    session = driver.session
    settings = ViewportSettings.from_scene(scene)
    if session.scene is None or settings in (session.settings, driver.settings_sent):
        return
    kind, _changed = session.plan(SceneChanges(), settings)
    if kind in ("settings", "none"):
        driver.settings_sent = settings  # the redraws until the GL thread takes them must not send them again
        driver.update(lambda: session.apply(kind, settings))


def free(engine):
    """The engine instance goes away (the viewport left Rendered shading): release its GL objects."""
    from . import glthread, live

    global _parked
    state = _states.pop(id(engine), None)
    if state is not None:
        state.driver.close()
        if not glthread.stopped():
            glthread.run_gl(state.session.free)
        if state.export_cache is not None:
            _parked = (state.export_cache, state.session.bvh_cache)
    if not _states:
        live.clear()


def free_all():
    """Release every viewport session and what the last one left (on unregister)."""
    from . import glthread

    global _parked
    _parked = None
    while _states:
        _id, state = _states.popitem()
        state.driver.close()
        if not glthread.stopped():
            glthread.run_gl(state.session.free)
