"""Viewport sessions on the demo scenes: where the time of every redraw goes, from the edit to the image.

A scripted session per scene and viewport size (``engine/viewport.py``'s :class:`ViewportSession`, driven as
the GL thread drives it, with the viewport's paced GL calls): the scene camera's view, then

1. **first switch**: Rendered shading for the first time in the process (shader compilation included);
2. **switch**: Rendered shading again on the exported scene (a new session, which takes over the scene BVH
   of the first as the engine's next viewport does; compiled shaders are cached);
3. **orbit 5 deg**: the view turned 5 degrees about the vertical through the point at the image centre;
4. **move object**: the mesh object under the image centre moved sideways by 2% of its distance, through
   Blender's depsgraph (``changes_from_updates``, the partial export and the BVH refit, as ``view_update``);
5. **time budget 150 ms**: Time Budget mode at 150 ms per redraw, each redraw a whole frame.

Per redraw: its milliseconds, and per stage (``--stages``, on by default: every GL pass timed alone with
``ctx.finish()`` around it, so the GL work is serialised while measured) the coarse grid and the level
samples (the samples' own shading), each selection pass, the final pass of a preview or of the output,
the readback, the session's preparation (BVH, sampler) and the export; the step's **fixed cost** is its
time less the samples' shading. Per step: time to the first image, to the first image within E <= 1%
(each full-size image's E computed after the step), to the finished render, spp, and E of the finished
image against the naive render of the same view (and, in Time Budget mode, per redraw). The orbit, the
move and the Time Budget step reuse the samples of the view before (Reuse Across Frames,
``samplers/reuse.py``; ``--no-reuse`` renders each view from scratch). The
upload into Blender's ``gpu`` texture and the draw happen in Blender's UI thread; ``bin/pyramid bench
window`` measures those in a real window.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .common import (
    DEMO_SCENES,
    Progress,
    add_output_arguments,
    atomic_write,
    centre_point,
    gl_renderer,
    markdown_table,
    pyplot,
    registered_extension,
    save_figure,
    scene_names,
    time_passes,
    write_csv,
    write_json,
)

BENCH_NAME = "viewport"
SAMPLE_STAGES = ("grid", "sample")  # the samples' own shading; every other stage is fixed cost
STEPS = ("first switch", "switch", "orbit 5 deg", "move object", "time budget 150 ms")
BUDGET_MS = 150.0
ORBIT_DEG = 5.0
MOVE_FRACTION = 0.02
REDRAW_LIMIT = 400


def add_arguments(parser):
    parser.add_argument("--scene", default="interior", help=f"one of {', '.join(DEMO_SCENES)}, or all")
    parser.add_argument("--sizes", default="960x540,1920x1080", help="comma-separated viewport sizes WxH")
    parser.add_argument("--no-stages", dest="stages", action="store_false",
                        help="time only whole redraws (no ctx.finish() around each pass)")
    parser.add_argument("--no-reuse", dest="reuse", action="store_false",
                        help="without reuse across frames (samplers/reuse.py): each view from scratch")
    add_output_arguments(parser)


class _Stages:
    """Times the GL passes of a session's pyramid (wrapped again whenever the session makes a new one), its
    readbacks and its preparation, into ``acc`` (reset per redraw by the caller)."""

    def __init__(self, session, enabled: bool):
        self.acc: dict = {}
        self.session = session
        if not enabled:
            return
        prepare = session._prepare

        def timed_prepare(view):
            t0 = time.perf_counter()
            out = prepare(view)
            self._add("prepare", t0)
            self._wrap(session._pyramid)
            return out

        session._prepare = timed_prepare

    def _add(self, name, t0):
        self.acc[name] = self.acc.get(name, 0.0) + (time.perf_counter() - t0) * 1000.0

    def _wrap(self, pyr):
        if getattr(pyr, "_bench_wrapped", False):
            return
        time_passes(pyr, self.acc)
        read_into = pyr.pace.read_into

        def timed_read(*a, **k):
            pyr.ctx.finish()
            t0 = time.perf_counter()
            read_into(*a, **k)
            self._add("readback", t0)

        pyr.pace.read_into = timed_read
        pyr._bench_wrapped = True


def _view_of_camera(scene, depsgraph, w, h):
    from ..engine.viewport import ViewState

    cam = scene.camera
    view = np.array(cam.matrix_world.inverted())
    window = np.array(cam.calc_matrix_camera(depsgraph, x=w, y=h))
    return ViewState.make((w, h), view, window)


def _orbit(view, pivot, degrees):
    """``view`` turned about the world's vertical axis through ``pivot``."""
    from ..engine.viewport import ViewState

    a = math.radians(degrees)
    rot = np.eye(4)
    rot[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    to, back = np.eye(4), np.eye(4)
    to[:3, 3], back[:3, 3] = -pivot, pivot
    world_from_view = back @ rot @ to @ np.linalg.inv(np.reshape(view.view_matrix, (4, 4)))
    return ViewState.make(view.region_size, np.linalg.inv(world_from_view), np.reshape(view.window_matrix, (4, 4)))


def _centre_point(session, view):
    """The world point at the image centre of the finished render (its depth from the Albedo/Depth pass)."""
    _albedo, depth = session._sampler.read_aux()
    world_from_view = np.linalg.inv(np.reshape(view.view_matrix, (4, 4)))
    return centre_point(depth, world_from_view[:3, 3], -world_from_view[:3, 2])


def _object_at(scene, point):
    """The visible mesh object whose bounding box holds ``point`` (the smallest such), else the nearest."""
    from mathutils import Vector

    best, best_key = None, None
    for obj in scene.objects:
        if obj.type != "MESH" or not obj.visible_get():
            continue
        corners = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
        lo, hi = corners.min(0), corners.max(0)
        inside = bool(np.all(point >= lo - 1e-3) and np.all(point <= hi + 1e-3))
        key = (not inside, float(np.prod(np.maximum(hi - lo, 1e-3))) if inside
               else float(np.linalg.norm(np.clip(point, lo, hi) - point)))
        if best_key is None or key < best_key:
            best, best_key = obj, key
    return best


class _Run:
    """One scene at one size: the steps, their redraws and their summaries."""

    def __init__(self, name, w, h, args, progress):
        self.name, self.w, self.h = name, w, h
        self.args, self.progress = args, progress
        self.redraws: list[dict] = []
        self.steps: list[dict] = []

    def redraw_loop(self, step, session, stages, view, t_edit, extra=None, *, per_redraw_error=False):
        """Redraws until the session asks for no more: one row per redraw (with ``per_redraw_error``, the E
        of each redraw's image against the naive render of the view); the step's summary."""
        from ..core.errors import error_e

        first_ms, stage_sum, rows, naive = None, dict(extra or {}), [], None
        shown = []  # (row, image) of the redraws that showed a full-size image: their E, after the step
        for n in range(1, REDRAW_LIMIT + 1):
            stages.acc.clear()
            t0 = time.perf_counter()
            frame = session.draw(view)
            ms = (time.perf_counter() - t0) * 1000.0
            if frame.message:
                raise RuntimeError(frame.message)
            since = (time.perf_counter() - t_edit) * 1000.0
            if first_ms is None and frame.image is not None:
                first_ms = since
            st = frame.stats
            row = {"scene": self.name, "size": f"{self.w}x{self.h}", "step": step, "redraw": n, "ms": ms,
                   "since_edit_ms": since, "state": st.get("state"), "level": st.get("level"),
                   "spp": st.get("spp"), "threshold": st.get("threshold"),
                   "image": "x".join(str(v) for v in frame.image.shape[1::-1]) if frame.image is not None else ""}
            row.update({f"stage_{k}": v for k, v in stages.acc.items()})
            for k, v in stages.acc.items():
                stage_sum[k] = stage_sum.get(k, 0.0) + v
            if per_redraw_error:
                tn = time.perf_counter()
                if naive is None:
                    naive, _ = session._pyramid.render_naive(*view.render_size)
                row["error"] = _error_of(frame.image, naive)
                t_edit += time.perf_counter() - tn  # (the measurement is not the step's time)
            elif frame.image is not None:
                tn = time.perf_counter()
                shown.append((row, frame.image[..., :3].astype(np.float16)))
                t_edit += time.perf_counter() - tn  # (kept for the E after the step: not the step's time)
            rows.append(row)
            if not frame.redraw:
                break
        self.redraws += rows
        total = (time.perf_counter() - t_edit) * 1000.0
        result = session.result
        if naive is None:
            naive, _ = session._pyramid.render_naive(*view.render_size)
        e = error_e(result.image[..., :3], naive[..., :3])
        for row, image in shown:
            row["error"] = _error_of(image.astype(np.float32), naive)
        within = [r["since_edit_ms"] for r in rows if r.get("error") is not None and r["error"] <= 1.0]
        samples_ms = sum(stage_sum.get(k, 0.0) for k in SAMPLE_STAGES)
        summary = {"scene": self.name, "size": f"{self.w}x{self.h}", "step": step, "first_image_ms": first_ms,
                   "done_ms": total, "redraws": len(rows), "spp": result.spp, "error": e,
                   "to_e1_ms": within[0] if within else None,
                   "samples_ms": samples_ms if self.args.stages else None,
                   "fixed_ms": total - samples_ms if self.args.stages else None,
                   "longest_redraw_ms": max(r["ms"] for r in rows), "stages": stage_sum}
        if per_redraw_error:
            summary.update(budget_ms=[r["ms"] for r in rows], budget_error=[r["error"] for r in rows])
        self.steps.append(summary)
        self.progress.step(f"{self.name} {self.w}x{self.h} {step}: first {first_ms:.0f} ms, done {total:.0f} ms, "
                           f"{len(rows)} redraws, longest {summary['longest_redraw_ms']:.0f} ms, E {e:.2f}%")
        return summary


def _error_of(image, naive):
    """E of a redraw's image against the naive render (None for a first look, which is smaller)."""
    from ..core.errors import error_e

    if image is None or image.shape[:2] != naive.shape[:2]:
        return None
    return error_e(image[..., :3], naive[..., :3])


def measure(name, w, h, args, progress) -> _Run:
    import dataclasses

    import bpy

    from ..engine.viewport import SceneChanges, ViewportSession, ViewportSettings, changes_from_updates
    from ..scene import demo
    from ..scene.export import ExportCache, export_scene

    run = _Run(name, w, h, args, progress)
    scene = demo.build(name, w, h)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for inst in depsgraph.object_instances:  # Blender evaluates everything before the export is timed
        _ = inst.object.data
    cache = ExportCache()
    settings = ViewportSettings.from_scene(scene)
    if not args.reuse:
        settings = dataclasses.replace(settings, options=dataclasses.replace(settings.options, reuse_frames=False))
    view = _view_of_camera(scene, depsgraph, w, h)

    def export(changed):
        return export_scene(depsgraph, cache=cache, changed=changed, with_camera=False, size=(1, 1))

    t0 = time.perf_counter()
    data = export(None)
    export_ms = (time.perf_counter() - t0) * 1000.0
    carried = None
    for step in STEPS[:2]:
        # The second session takes over the first one's BVH, as a new viewport engine takes the last freed
        # one's (engine/viewport.py: _parked; the export cache that hands back the same meshes is `cache`).
        session = ViewportSession(bvh_cache=carried)
        stages = _Stages(session, args.stages)
        session.apply("full", settings, data, None)
        run.redraw_loop(step, session, stages, view, time.perf_counter(), {"export": export_ms})
        if step == STEPS[0]:
            session.free()
            carried = session.bvh_cache
    pivot, dist = _centre_point(session, view)
    orbited = _orbit(view, pivot, ORBIT_DEG)
    run.redraw_loop(STEPS[2], session, stages, orbited, time.perf_counter())

    obj = _object_at(scene, pivot)
    updates = []
    handler = lambda _scene, dg: updates.append(changes_from_updates(dg.updates))  # noqa: E731
    bpy.app.handlers.depsgraph_update_post.append(handler)
    try:
        right = np.linalg.inv(np.reshape(orbited.view_matrix, (4, 4)))[:3, 0]
        t_edit = time.perf_counter()
        obj.location = tuple(np.array(obj.location) + MOVE_FRACTION * dist * right)
        bpy.context.view_layer.update()
        changes = updates[-1] if updates else SceneChanges(transform=True)
        t0 = time.perf_counter()
        kind = session.sync(changes, settings, export)
        sync_ms = (time.perf_counter() - t0) * 1000.0
        summary = run.redraw_loop(STEPS[3], session, stages, orbited, t_edit, {"export": sync_ms})
        summary.update(moved=obj.name, update=kind, exports=session.exports[-1], bvh=session.bvh_updates[-1])
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(handler)

    budget = dataclasses.replace(settings, options=dataclasses.replace(settings.options, mode="time_budget"),
                                 target_ms=BUDGET_MS)
    session.sync(SceneChanges(), budget, export)
    run.redraw_loop(STEPS[4], session, stages, orbited, time.perf_counter(), per_redraw_error=True)
    session.free()
    return run


def _sizes(text):
    out = []
    for part in text.split(","):
        try:
            w, h = (int(v) for v in part.lower().split("x"))
        except ValueError:
            raise SystemExit(f"--sizes takes WxH,WxH...; {part!r} is not a size") from None
        if w < 1 or h < 1:
            raise SystemExit(f"a viewport size is at least 1x1, not {part!r}")
        out.append((w, h))
    return out


def run(args) -> int:
    names = scene_names(args.scene)
    sizes = _sizes(args.sizes)
    progress = Progress(len(names) * len(sizes) * len(STEPS), "bench viewport")
    runs = []
    with registered_extension():
        for n in names:
            for w, h in sizes:
                runs.append(measure(n, w, h, args, progress))
    payload = {"bench": BENCH_NAME, "gl_renderer": gl_renderer(), "stages_timed": args.stages,
               "steps": [s for r in runs for s in r.steps], "redraws": [x for r in runs for x in r.redraws]}
    print(markdown_table(payload["steps"], _STEP_COLUMNS))
    if args.json:
        write_json(args.json, payload)
    if args.report:
        _report(Path(args.report), payload)
    return 0


_STEP_COLUMNS = [("scene", "scene", ""), ("size", "viewport", ""), ("step", "step", ""),
                 ("first_image_ms", "first image ms", ".0f"), ("to_e1_ms", "to E <= 1% ms", ".0f"),
                 ("done_ms", "finished ms", ".0f"),
                 ("redraws", "redraws", ""), ("longest_redraw_ms", "longest redraw ms", ".0f"),
                 ("spp", "spp", ".3f"), ("error", "E (%)", ".2f"), ("samples_ms", "samples ms", ".0f"),
                 ("fixed_ms", "fixed cost ms", ".0f")]


def _stage_names(steps):
    names = []
    for s in steps:
        names += [k for k in s["stages"] if k not in names]
    order = ["export", "prepare", "grid", "sample", "metric", "cells", "select", "compact", "args", "fill",
             "apron", "preview", "output", "readback"]
    return [k for k in order if k in names] + [k for k in names if k not in order]


def _report(folder: Path, payload: dict):
    folder.mkdir(parents=True, exist_ok=True)
    steps = payload["steps"]
    write_csv(folder / "viewport_redraws.csv", payload["redraws"])
    write_csv(folder / "viewport_steps.csv", [{k: v for k, v in s.items() if not isinstance(v, (dict, list))}
                                              for s in steps])
    staged = [s for s in steps if s["stages"]]
    names = _stage_names(staged)
    lines = [f"# Viewport sessions ({payload['gl_renderer']})", "",
             "Each step from the edit (or the switch to Rendered shading) to the finished render, redraw by "
             "redraw as the engine's GL thread runs them (paced GL calls). `fixed cost` is the step's time "
             "less the samples' own shading (the coarse grid and the level samples); E is the finished image "
             "against the naive render of the same view.", "",
             markdown_table(steps, _STEP_COLUMNS), ""]
    if staged:
        rows = [{"scene": s["scene"], "size": s["size"], "step": s["step"],
                 **{k: s["stages"].get(k, 0.0) for k in names}} for s in staged]
        cols = [("scene", "scene", ""), ("size", "viewport", ""), ("step", "step", "")] + [
            (k, f"{k} ms", ".0f") for k in names]
        lines += ["## Stages (ms summed over the step's redraws; each pass timed alone)", "",
                  markdown_table(rows, cols), "", "![stages](viewport_stages.png)", ""]
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(8, 0.45 * len(staged) + 1.5))
        left = np.zeros(len(staged))
        labels = [f"{s['scene']} {s['size']} {s['step']}" for s in staged]
        cmap = plt.get_cmap("tab20")
        for i, k in enumerate(names):
            vals = np.array([s["stages"].get(k, 0.0) for s in staged])
            ax.barh(labels, vals, left=left, color=cmap(i % 20), label=k, hatch="//" if k in SAMPLE_STAGES else None)
            left += vals
        ax.invert_yaxis()
        ax.set_xlabel("ms (hatched: the samples' own shading)")
        ax.legend(fontsize=7, ncol=4, loc="lower right")
        ax.set_title("Where a viewport step's time goes")
        save_figure(fig, folder / "viewport_stages.png")
        plt.close(fig)
    budget = [s for s in steps if s.get("budget_ms")]
    if budget:
        lines += [f"## Time Budget mode, {BUDGET_MS:.0f} ms per redraw", ""]
        for s in budget:
            pairs = zip(s["budget_ms"], s["budget_error"], strict=True)
            per = ", ".join(f"{ms:.0f} ms" + (f" (E {e:.2f}%)" if e is not None else " (first look)")
                            for ms, e in pairs)
            lines.append(f"- {s['scene']} {s['size']}: {per}")
        lines.append("")
    atomic_write(folder / "viewport.md", "\n".join(lines))
