"""A camera move rendered frame by frame, with and without reuse across frames (``samplers/reuse.py``).

Per demo scene (``scene/demo.py``, built with ``bpy`` in this process): ``--frames`` frames of a camera that
orbits ``--degrees`` in all about the vertical through the point at the image centre while it moves
``--dolly`` of that point's distance towards it. Each frame is rendered three ways, in the same process on
the same compiled shaders: the naive render (every pixel sampled, the reference of the frame's E), the
pyramid from scratch, and the pyramid that reuses the previous frame's samples (both at the scene's own
threshold, in alternating order), and the pyramid from scratch at ``--match`` multiples of the threshold.
The report gives per frame the pyramids' milliseconds and E, and in all the speedup of reuse over
frame-by-frame renders, at the same threshold and at the same per-frame E (the from-scratch time at the
largest per-frame E that reuse had, interpolated between the thresholds around it).
"""

from __future__ import annotations

import dataclasses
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
    write_csv,
    write_json,
)

BENCH_NAME = "animation"


def add_arguments(parser):
    parser.add_argument("--scene", default="interior", help=f"one of {', '.join(DEMO_SCENES)}, or all")
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=300)
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--degrees", type=float, default=12.0, help="orbit of the whole move")
    parser.add_argument("--dolly", type=float, default=0.1,
                        help="fraction of the distance to the pivot the camera moves towards it")
    parser.add_argument("--threshold", type=float, default=None, help="the pyramid's (default: the scene's own)")
    parser.add_argument("--period", type=int, default=8,
                        help="reuse: each block of pixels traces afresh one frame in this many")
    parser.add_argument("--match", default="1.5,2,3",
                        help="comma-separated multiples of the threshold at which the from-scratch renders are "
                             "also timed, to compare with reuse at the same per-frame E ('' skips them)")
    add_output_arguments(parser)


def camera_path(camera, pivot, frames: int, degrees: float, dolly: float) -> list:
    """``frames`` cameras: ``camera`` orbited about the world's vertical through ``pivot`` by up to
    ``degrees`` and moved towards it by up to ``dolly`` of its distance, in equal steps."""
    m0 = np.asarray(camera.world_from_camera, np.float64)
    out = []
    for f in range(frames):
        k = f / max(frames - 1, 1)
        a = math.radians(degrees * k)
        rot = np.eye(4)
        rot[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
        m = m0.copy()
        m[:3, 3] += dolly * k * (pivot - m0[:3, 3])
        to, back = np.eye(4), np.eye(4)
        to[:3, 3], back[:3, 3] = -pivot, pivot
        out.append(dataclasses.replace(camera, world_from_camera=back @ rot @ to @ m))
    return out


def _pivot(sampler, pyramid, camera):
    """The point at the image centre (its depth from a naive render's Depth pass) and its distance."""
    pyramid.render_naive(sampler.width, sampler.height)
    _albedo, depth = sampler.read_aux()
    return centre_point(depth, camera.position, camera.forward)


def measure_scene(name, args, progress) -> tuple[list[dict], dict]:
    import bpy

    from ..core.bvh import build_scene_bvh
    from ..core.errors import error_e
    from ..engine.options import RenderOptions
    from ..gpu.context import get_context
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.reuse import FrameReuse
    from ..samplers.scene import SceneSampler
    from ..scene import demo
    from ..scene.export import export_scene

    scene = demo.build(name, args.width, args.height)
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    options = RenderOptions.from_settings(scene.pyramid)
    threshold = float(args.threshold if args.threshold is not None else options.threshold)
    bvh = build_scene_bvh(data.geometry(), origin=data.camera.position)
    ctx = get_context()
    reuse = FrameReuse(ctx, period=args.period)
    fresh = SceneSampler(data, bvh=bvh, ctx=ctx, **options.sampler_options())
    reusing = SceneSampler(data, bvh=bvh, ctx=ctx, reuse=reuse, **options.sampler_options())
    p_fresh, p_reuse = GPUPyramid(fresh, options.config), GPUPyramid(reusing, options.config)
    w, h = fresh.width, fresh.height
    pivot, dist = _pivot(fresh, p_fresh, data.camera)
    cameras = camera_path(data.camera, pivot, args.frames, args.degrees, args.dolly)
    # Compile: llvmpipe compiles a program per set of bound texture formats, and the two pyramids (one of
    # them binds the reuse records) alternate.
    for _ in range(2):
        for p in (p_fresh, p_reuse):
            p.render(w, h, threshold)
        p_fresh.render_naive(w, h)
    reuse.drop()  # the move starts without records
    runs = [("fresh", p_fresh, threshold), ("reuse", p_reuse, threshold)]
    runs += [(f"fresh_x{m:g}", p_fresh, threshold * m) for m in multiples(args.match)]
    rows = []
    for f, cam in enumerate(cameras):
        for s in (fresh, reusing):
            s.update_camera(cam)
        naive, naive_ms = p_fresh.render_naive(w, h)
        row = {"scene": name, "frame": f, "naive_ms": naive_ms}
        for label, p, t in runs if f % 2 == 0 else runs[::-1]:
            ctx.finish()
            t0 = time.perf_counter()
            r = p.render(w, h, t)
            ms = (time.perf_counter() - t0) * 1000.0
            if p is p_reuse:
                row["reused"] = reuse.mode == 2
            row.update({f"{label}_ms": ms, f"{label}_spp": r.spp, f"{label}_error": error_e(r.image, naive)})
        rows.append(row)
        progress.step(f"{name} frame {f}: fresh {row['fresh_ms']:.0f} ms E {row['fresh_error']:.2f}%, reuse "
                      f"{row['reuse_ms']:.0f} ms E {row['reuse_error']:.2f}%")
    for p in (p_fresh, p_reuse):
        p.release()
    for s in (fresh, reusing):
        s.release()
    reuse.release()
    info = {"scene": name, "width": w, "height": h, "frames": args.frames, "degrees": args.degrees,
            "dolly": args.dolly, "pivot_distance": dist, "threshold": threshold, "period": args.period,
            **summarise(rows, [label for label, _p, _t in runs], threshold)}
    return rows, info


def multiples(arg: str) -> list[float]:
    out = [float(v) for v in arg.split(",") if v.strip()]
    if any(not m > 1.0 for m in out):
        raise SystemExit(f"bench animation: --match multiples must be above 1, got {arg!r}")
    return out


def summarise(rows: list[dict], labels: list[str], threshold: float) -> dict:
    """Totals of a move: each run's milliseconds and per-frame E, and the speedup of reuse over the
    from-scratch renders at the same threshold and at the same per-frame E: the from-scratch time at the
    largest per-frame E that reuse had, interpolated (in log time) between the two from-scratch runs around
    it (the nearest run where none lies on one side)."""
    out = {}
    for label in labels:
        out[f"{label}_ms"] = float(sum(r[f"{label}_ms"] for r in rows))
        out[f"{label}_max_error"] = float(max(r[f"{label}_error"] for r in rows))
        out[f"{label}_mean_error"] = float(np.mean([r[f"{label}_error"] for r in rows]))
        out[f"{label}_spp"] = float(np.mean([r[f"{label}_spp"] for r in rows]))
    out["naive_ms"] = float(sum(r["naive_ms"] for r in rows))
    out["speedup"] = out["fresh_ms"] / max(out["reuse_ms"], 1e-9)
    points = sorted((out[f"{label}_max_error"], out[f"{label}_ms"]) for label in labels if label.startswith("fresh"))
    out["matched_ms"] = at_error(points, out["reuse_max_error"])
    out["speedup_at_equal_error"] = out["matched_ms"] / max(out["reuse_ms"], 1e-9)
    # frames whose E with reuse exceeds the same frame's from-scratch E by more than 50% plus 0.1 points
    out["frames_worse"] = int(sum(r["reuse_error"] > 1.5 * r["fresh_error"] + 0.1 for r in rows))
    return out


def at_error(points: list[tuple], error: float) -> float:
    """Milliseconds at ``error`` on the curve ``points`` ((E, ms) sorted by E): interpolated in log ms between
    the points around it, the nearest point outside their range."""
    below = [p for p in points if p[0] <= error]
    above = [p for p in points if p[0] >= error]
    if not below or not above:
        return (above or below)[0 if above else -1][1]
    (e0, m0), (e1, m1) = below[-1], above[0]
    if e1 <= e0:
        return m0
    k = (error - e0) / (e1 - e0)
    return float(np.exp((1 - k) * np.log(m0) + k * np.log(m1)))


_COLUMNS = [("scene", "scene", ""), ("frame", "frame", ""), ("naive_ms", "naive ms", ".0f"),
            ("fresh_ms", "from scratch ms", ".0f"), ("fresh_error", "E (%)", ".3f"),
            ("reuse_ms", "with reuse ms", ".0f"), ("reuse_error", "E with reuse (%)", ".3f"),
            ("reuse_spp", "spp with reuse", ".4f")]
_SUMMARY = [("scene", "scene", ""), ("frames", "frames", ""), ("threshold", "threshold", ".3g"),
            ("naive_ms", "naive ms (all frames)", ".0f"), ("fresh_ms", "from scratch ms", ".0f"),
            ("reuse_ms", "with reuse ms", ".0f"), ("speedup", "speedup of reuse", ".2f"),
            ("fresh_max_error", "largest E from scratch (%)", ".3f"),
            ("reuse_max_error", "largest E with reuse (%)", ".3f"), ("frames_worse", "frames worse", ""),
            ("matched_ms", "from scratch ms at equal E", ".0f"),
            ("speedup_at_equal_error", "speedup of reuse at equal E", ".2f")]


def run(args) -> int:
    if args.frames < 2:
        raise SystemExit("bench animation: --frames must be at least 2")
    names = scene_names(args.scene)
    multiples(args.match)
    progress = Progress(len(names) * args.frames, "bench animation")
    rows, infos = [], []
    with registered_extension():
        for n in names:
            r, info = measure_scene(n, args, progress)
            rows += r
            infos.append(info)
    payload = {"bench": BENCH_NAME, "gl_renderer": gl_renderer(), "resolution": [args.width, args.height],
               "scenes": infos, "rows": rows}
    print(markdown_table(infos, _SUMMARY))
    if args.json:
        write_json(args.json, payload)
    if args.report:
        _report(Path(args.report), payload)
    return 0


def _report(folder: Path, payload: dict):
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "animation.csv", payload["rows"])
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for info in payload["scenes"]:
        rs = [r for r in payload["rows"] if r["scene"] == info["scene"]]
        f = [r["frame"] for r in rs]
        for label, style in (("fresh", "o-"), ("reuse", "s-")):
            a1.plot(f, [r[f"{label}_ms"] for r in rs], style, ms=3, label=f"{info['scene']} {label}")
            a2.plot(f, [r[f"{label}_error"] for r in rs], style, ms=3, label=f"{info['scene']} {label}")
    a1.set_xlabel("frame")
    a1.set_ylabel("ms")
    a1.set_title("time per frame")
    a2.set_xlabel("frame")
    a2.set_ylabel("E against the frame's naive render (%)")
    a2.set_title("error per frame")
    a1.legend(fontsize=7)
    save_figure(fig, folder / "animation.png")
    plt.close(fig)
    lines = [f"# A camera move, frame by frame and with reuse across frames ({payload['gl_renderer']})", "",
             f"Resolution {payload['resolution'][0]}x{payload['resolution'][1]}. Each frame: the naive render "
             "(the reference of its E), the pyramid from scratch and the pyramid that reuses the previous "
             "frame's samples (samplers/reuse.py), same threshold, same process, alternating order. `frames "
             "worse`: frames whose E with reuse exceeds 1.5 times the from-scratch E plus 0.1 points. At equal "
             "E: the from-scratch time at the largest per-frame E that reuse had, interpolated (log time) between "
             "the from-scratch runs around it (at the threshold and `--match` multiples of it).", "",
             markdown_table(payload["scenes"], _SUMMARY), "", "![per frame](animation.png)", "",
             markdown_table(payload["rows"], _COLUMNS), ""]
    atomic_write(folder / "animation.md", "\n".join(lines))
