"""Mandelbrot zoom (benchmarks.md section 2, the paper's "Pyramidal Fractal Renderer", Figures 4 and 5).

    bin/pyramid bench mandelbrot [--json PATH] [--report DIR] [--frames N] [--width W --height H]
                                 [--precision ds|f32|f64] [--thresholds 0,0.01,...] [--config NAME|SPEC ...]
                                 [--interior-check] [--repeats K] [--profile]

The 62-frame zoom (centre -0.7451580638016240 + 0.1125749162054177i, field of view 1.0 times 0.8 per
frame, iteration limit 255) at 1024x768, rendered per frame by the naive renderer (one sample per pixel)
and by the GPU pyramid at every threshold, in the same run. Four levels from 1/8 resolution, the iteration
count in the pyramid, the colour table only in the final pass.

Thresholds are in units of the stored value count/255: "1%" is 0.01, i.e. 1% of the iteration range
(2.55 iterations), also 1% of the colour table; 0 interpolates only where the metric is exactly 0.
E is the paper's measure on the final RGB colours against the naive image of the same frame. Speedup of a
threshold = total naive ms over the path / total pyramid ms over the path; per-frame speedups are in the
rows. ``--frames N`` (N < 62) takes N frames spread evenly over the same path (quick runs).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..core.config import DEFAULT, PAPER, parse_config
from ..core.errors import error_e, error_map, measure, psnr
from ..samplers.mandelbrot import (
    CENTRE,
    FOV_RATIO,
    FOV_START,
    ITER_LIMIT,
    PRECISIONS,
    ZOOM_FRAMES,
    MandelbrotSampler,
    fma_is_fused,
    frame_fov,
    frame_zoom,
    has_fp64,
)
from . import common

BENCH_NAME = "mandelbrot"
THRESHOLDS = (0.0, 0.01, 0.03, 0.06, 0.12)
FIGURE4_THRESHOLD = 0.06
# The two configurations of the issue, both with four levels from 1/8 resolution. The default's box
# correction is off: it turns point samples into pixel-area estimates, but here the reference is the
# naive point-sampled image and the stored value is an integer count, which it would smear across every
# band edge (an error the naive renderer does not make).
CONFIGS = {
    "default": DEFAULT.replace(start=8, box_correction=False),
    "paper": PAPER.replace(start=8),
}


def add_arguments(parser):
    parser.add_argument("--frames", type=int, default=ZOOM_FRAMES,
                        help=f"frames of the zoom path (default {ZOOM_FRAMES}; fewer are spread over the path)")
    parser.add_argument("--width", type=int, default=1024, help="output width (default 1024)")
    parser.add_argument("--height", type=int, default=768, help="output height (default 768)")
    parser.add_argument("--precision", choices=tuple(PRECISIONS), default="ds",
                        help="f32, ds (double-single, the paper's; default) or f64 (native double)")
    parser.add_argument("--thresholds", default=",".join(f"{t:g}" for t in THRESHOLDS),
                        help="comma-separated thresholds in units of count/255 (default 0,0.01,0.03,0.06,0.12)")
    parser.add_argument("--config", action="append", metavar="NAME|SPEC",
                        help="pyramid configuration, repeatable: 'default' (DEFAULT, start 8, no box correction), "
                             "'paper' (PAPER, start 8) or a spec such as 'paper,start=8,metric=P1'; "
                             "default: both named ones; the first is the headline")
    parser.add_argument("--interior-check", action="store_true",
                        help="skip the loop for points inside the main cardioid / period-2 bulb (naive and "
                             "pyramid alike; same counts, less time)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="time every render this many times and keep the fastest (default 1)")
    parser.add_argument("--work", action="store_true",
                        help="also compute, for every row, the iteration work of the samples taken over the naive "
                             "render's (from float64 counts; slow): the speedup a pyramid with free passes would get")
    parser.add_argument("--profile", action="store_true",
                        help="also time every pass separately on a few frames (always done with --report)")
    common.add_output_arguments(parser)


def frame_list(n: int) -> list[int]:
    """``n`` frames of the 62-frame path: all of them, or ``n`` spread evenly from the first to the last."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= ZOOM_FRAMES:
        raise ValueError(f"--frames must be from 1 to {ZOOM_FRAMES}, got {n!r}")
    if n == 1:
        return [ZOOM_FRAMES - 1]
    return sorted({int(round(v)) for v in np.linspace(0, ZOOM_FRAMES - 1, n)})


def parse_thresholds(text: str) -> list[float]:
    try:
        values = [float(t) for t in str(text).split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"--thresholds takes comma-separated numbers, got {text!r}") from None
    if not values or any(not math.isfinite(t) or t < 0 for t in values):
        raise ValueError(f"--thresholds must be finite numbers >= 0, got {text!r}")
    return values


def resolve_config(text: str):
    """A named configuration of this benchmark, or a spec for :func:`parse_config`."""
    if text in CONFIGS:
        return text, CONFIGS[text]
    return text, parse_config(text)


def _timed_render(g, w, h, t):
    res = g.render(w, h, t)
    return res, res.timings_ms["total"]


def _best(fn, repeats):
    out, best = None, math.inf
    for _ in range(max(1, repeats)):
        out, ms = fn()
        best = min(best, ms)
    return out, best


def run(args):
    try:
        frames = frame_list(args.frames)
        thresholds = parse_thresholds(args.thresholds)
        configs = dict(resolve_config(c) for c in (args.config or list(CONFIGS)))
        if args.repeats < 1:
            raise ValueError(f"--repeats must be at least 1, got {args.repeats}")
        sampler = MandelbrotSampler(args.width, args.height, precision=args.precision,
                                    interior_check=args.interior_check)
    except ValueError as exc:
        raise SystemExit(f"bench mandelbrot: {exc}") from None
    from ..gpu.context import GLUnavailable, get_context
    from ..gpu.pyramid import GPUPyramid

    try:
        ctx = get_context()
        pyramids = {name: GPUPyramid(sampler, cfg) for name, cfg in configs.items()}
    except (GLUnavailable, RuntimeError) as exc:
        raise SystemExit(f"bench mandelbrot: {exc}") from None
    w, h = sampler.width, sampler.height
    precision_detail = _precision_detail(ctx, args.precision)
    naive_pyr = next(iter(pyramids.values()))
    # Warm up: llvmpipe compiles each shader variant on its first dispatch.
    sampler.set_frame(frames[0])
    naive_pyr.render_naive(min(w, 64), min(h, 48))
    for g in pyramids.values():
        g.render(min(w, 64), min(h, 48), 0.0)

    want_profile = bool(args.profile or args.report)
    profile_frames = _profile_frames(frames) if want_profile else []
    kept_counts: dict = {}  # float64 counts of the profiled frames, computed once for --work and the breakdown
    steps = len(frames) * (1 + len(configs) * len(thresholds)) + len(profile_frames) * (1 + 2 * len(configs))
    progress = common.Progress(steps, "bench mandelbrot")
    rows = []
    load_start = _load()
    t_start = time.perf_counter()
    figure_frame = frames[-1]
    figure = None
    for f in frames:
        sampler.set_frame(f)
        if args.work:
            reference, count_image = _f64_counts(f, w, h, kept_counts if f in profile_frames else None)
            naive_work = _lane_work(count_image.ravel())
        naive_img, naive_ms = _best(lambda: naive_pyr.render_naive(w, h), args.repeats)
        progress.step(f"frame {f} naive {naive_ms:.0f} ms")
        frame_rows = []
        for cname, g in pyramids.items():
            for t in thresholds:
                res, ms = _best(lambda g=g, t=t: _timed_render(g, w, h, t), args.repeats)
                frame_rows.append({
                    "frame": f, "zoom": frame_zoom(f), "fov": frame_fov(f, w, h), "config": cname, "threshold": t,
                    "spp": res.spp,
                    "error": error_e(res.image, naive_img), "psnr": psnr(res.image, naive_img), "ms": ms,
                    "precision": args.precision, "samples_per_level": list(res.samples_per_level),
                })
                if args.work:  # an untimed render that keeps its levels
                    levels = g.render(w, h, t, keep_levels=True).levels
                    work = _work_ratio(levels, reference, count_image if g.config.placement == "nested" else None)
                    frame_rows[-1].update(work=work, naive_work=naive_work, work_ratio=work / naive_work)
                if f == figure_frame and cname == next(iter(pyramids)) and t == _figure_threshold(thresholds):
                    figure = {"naive": naive_img, "result": res, "threshold": t, "frame": f, "config": cname}
                progress.step(f"frame {f} {cname} t={t:g} {ms:.0f} ms")
        # The naive render again after the frame's pyramid renders, the faster kept: a load change on the
        # (shared) machine during the frame can then only lower the speedups.
        naive_ms = min(naive_ms, naive_pyr.render_naive(w, h)[1])
        for r in frame_rows:
            r["naive_ms"] = naive_ms
            r["speedup"] = naive_ms / r["ms"]
        rows.extend(frame_rows)
    elapsed = time.perf_counter() - t_start
    summary = _summarise(rows, configs, thresholds)
    breakdown = []
    if profile_frames:
        twice = MandelbrotSampler(w, h, precision=args.precision, interior_check=args.interior_check,
                                  cost_repeat=2)
        setups = ((sampler, pyramids), (twice, {name: GPUPyramid(twice, cfg) for name, cfg in configs.items()}))
        for _, ps in setups:
            for g in ps.values():
                g.render(min(w, 64), min(h, 48), 0.0)
                g.render_naive(min(w, 64), min(h, 48))
        for f in profile_frames:
            breakdown += _breakdown(setups, w, h, f, _profile_thresholds(thresholds), progress, kept_counts)
    payload = {
        "bench": BENCH_NAME,
        "gl_renderer": common.gl_renderer(),
        "config": {
            "width": w, "height": h, "frames": frames, "precision": args.precision,
            "precision_detail": precision_detail, "thresholds": thresholds,
            "threshold_unit": "count/255 (0.01 = 1% of the iteration range and of the colour table)",
            "configs": {k: v.spec() for k, v in configs.items()}, "interior_check": bool(args.interior_check),
            "iter_limit": ITER_LIMIT, "centre": list(CENTRE), "fov_start": FOV_START, "fov_ratio": FOV_RATIO,
            "repeats": args.repeats, "command": " ".join(["bin/pyramid", "bench", BENCH_NAME] + _argv_tail()),
            "code_version": _code_version(),
            "load_average": {"start": load_start, "end": _load(), "cpus": os.cpu_count()},
        },
        "rows": rows,
        "summary": summary,
        "headline": _headline(summary, next(iter(configs))),
        "pass_breakdown": breakdown,
        "seconds": elapsed,
    }
    if args.json:
        common.write_json(args.json, payload)
    if args.report:
        extra = _precision_demo(ctx, args, frames[-1])
        _write_report(Path(args.report), payload, figure, extra)
    _print_summary(payload)
    return 0


def _argv_tail():
    argv = sys.argv[1:]
    if BENCH_NAME in argv:
        return argv[argv.index(BENCH_NAME) + 1:]
    return argv


def _load():
    """The 1-minute load average (the CPU is shared; llvmpipe's passes slow down under load)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _code_version() -> str:
    """The commit the run measured, with '+dirty' when the working tree differs (the core moves fast)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], check=False, cwd=root, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], check=False, cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + ("+dirty" if dirty else "")


def _figure_threshold(thresholds):
    return min(thresholds, key=lambda t: abs(t - FIGURE4_THRESHOLD))


def _precision_detail(ctx, precision):
    if precision == "ds":
        how = "fma" if fma_is_fused(ctx) else "Dekker split (this driver's fma() is not fused)"
        return f"double-single (float-float), two-product by {how}"
    if precision == "f64":
        return "native float64 (GL_ARB_gpu_shader_fp64)"
    return "float32"


def _summarise(rows, configs, thresholds):
    out = []
    for cname in configs:
        for t in thresholds:
            rs = [r for r in rows if r["config"] == cname and r["threshold"] == t]
            if not rs:
                continue
            total = sum(r["ms"] for r in rs)
            naive = sum(r["naive_ms"] for r in rs)
            out.append({
                "config": cname, "threshold": t, "frames": len(rs), "total_ms": total, "total_naive_ms": naive,
                "speedup": naive / total, "ms": total / len(rs), "naive_ms": naive / len(rs),
                "error": float(np.mean([r["error"] for r in rs])), "max_error": float(max(r["error"] for r in rs)),
                "spp": float(np.mean([r["spp"] for r in rs])),
                "min_frame_speedup": float(min(r["speedup"] for r in rs)),
                "max_frame_speedup": float(max(r["speedup"] for r in rs)), "precision": rs[0]["precision"],
            })
            if "work" in rs[0]:
                out[-1]["work_speedup"] = sum(r["naive_work"] for r in rs) / sum(r["work"] for r in rs)
    return out


def _headline(summary, cname):
    rs = [s for s in summary if s["config"] == cname]
    zero = next((s for s in rs if s["threshold"] == 0.0), None)
    ok = [s for s in rs if s["error"] <= 1.0]
    best = max(ok, key=lambda s: s["speedup"]) if ok else None
    return {
        "config": cname,
        "speedup_threshold0": zero["speedup"] if zero else None,
        "best_threshold_e_le_1": best["threshold"] if best else None,
        "best_speedup_e_le_1": best["speedup"] if best else None,
        "best_error": best["error"] if best else None,
        # --work: the most any pyramid with free passes could reach with these decisions
        "work_bound_threshold0": zero.get("work_speedup") if zero else None,
        "work_bound_e_le_1": max((s["work_speedup"] for s in ok if "work_speedup" in s), default=None),
        "targets": {"threshold0": 2.5, "e_le_1": 3.5},
    }


# -- where the time goes ---------------------------------------------------------------------------------
# Two measurements. (1) Sampling versus the pyramid's own passes, through the public API only: the same
# render with a sampler that computes every count twice (``cost_repeat=2``: same counts, so the same
# decisions) costs T2 = passes + 2 x sampling, against T1 = passes + sampling. (2) Each of the core's
# passes (its attributes ``p_*`` with ``run``, ``run_indirect`` or ``draw``) timed alone.

def _per_pass(g, render):
    """Milliseconds per pass of ``render()`` on pyramid ``g`` (``bench.common.pass_times``), to 0.01 ms."""
    return {k: round(v, 2) for k, v in common.pass_times(g, render)[1].items()}


def _profile_frames(frames):
    if len(frames) <= 4:
        return list(frames)
    return [frames[int(round(k))] for k in np.linspace(0, len(frames) - 1, 4)]


def _profile_thresholds(thresholds):
    return sorted({thresholds[0], _figure_threshold(thresholds)})


def _fastest(fn, repeats=3):
    return min(fn() for _ in range(repeats))


SIMD_LANES = 8  # llvmpipe, 256-bit vectors of float32: a vector runs until its slowest lane is done


def _f64_counts(frame, w, h, keep: dict | None = None):
    """The float64 reference sampler of a frame and its count image (slow: numpy). ``keep``: a dict that
    holds them by frame (the profiled frames' counts serve both the --work rows and the breakdown)."""
    if keep is not None and frame in keep:
        return keep[frame]
    reference = MandelbrotSampler.at_frame(frame, w, h, precision="f64")
    out = reference, reference.count_image()
    if keep is not None:
        keep[frame] = out
    return out


def _lane_work(counts: np.ndarray) -> float:
    """Iterations a SIMD machine spends on samples taken in this order: groups of SIMD_LANES consecutive
    samples each cost their largest count (the loop runs count + 1 tests, at most the limit)."""
    c = np.minimum(counts.astype(np.float64) + 1.0, ITER_LIMIT)
    n = c.size // SIMD_LANES * SIMD_LANES
    return float(c[:n].reshape(-1, SIMD_LANES).max(axis=1).sum() * SIMD_LANES + c[n:].sum())


def _work_ratio(levels, reference, count_image=None) -> float:
    """The iteration work of a pyramid render's samples (every level, each in row order), from float64
    counts; over the naive render's work (rows of pixels) it bounds the speedup a pyramid with free passes
    could reach. A model (lanes and order roughly as llvmpipe runs them), independent of the machine's
    load. ``count_image``: the counts at pixel centres, enough for nested grids (every sample is one)."""
    total = 0.0
    for lv in levels:
        ii, jj = np.nonzero(lv.sampled)
        if not ii.size:
            continue
        if count_image is not None:
            k = int(lv.level.spacing)
            total += _lane_work(count_image[ii * k, jj * k])
        else:
            x, y = lv.level.positions(ii, jj)
            total += _lane_work(reference.counts(x, y))
    return total


def _breakdown(setups, w, h, frame, thresholds, progress, kept_counts=None):
    """Sampling versus passes on one frame (see above). ``setups``: (sampler, {name: pyramid}) with
    cost_repeat 1 and 2."""
    (s1, p1), (s2, p2) = setups
    s1.set_frame(frame)
    s2.set_frame(frame)
    reference, count_image = _f64_counts(frame, w, h, kept_counts)
    naive_work = _lane_work(count_image.ravel())
    n1 = next(iter(p1.values()))
    n2 = next(iter(p2.values()))
    t1 = _fastest(lambda: n1.render_naive(w, h)[1])
    t2 = _fastest(lambda: n2.render_naive(w, h)[1])
    naive_sample = max(t2 - t1, 1e-6)
    out = [{"frame": frame, "config": "naive", "threshold": None, "spp": 1.0, "total_ms": t1,
            "sample_ms": t2 - t1, "overhead_ms": 2 * t1 - t2, "sample_ratio": 1.0, "work_ratio": 1.0,
            "passes": _per_pass(n1, lambda: n1.render_naive(w, h))}]
    progress.step(f"profile frame {frame} naive")
    for cname, g in p1.items():
        for t in thresholds:
            res = g.render(w, h, t, keep_levels=True)
            nested = count_image if g.config.placement == "nested" else None
            work = _work_ratio(res.levels, reference, nested) / naive_work
            a = _fastest(lambda g=g, t=t: g.render(w, h, t).timings_ms["total"])
            b = _fastest(lambda c=cname, t=t: p2[c].render(w, h, t).timings_ms["total"])
            out.append({"frame": frame, "config": cname, "threshold": t, "spp": res.spp, "total_ms": a,
                        "sample_ms": b - a, "overhead_ms": 2 * a - b, "sample_ratio": (b - a) / naive_sample,
                        "work_ratio": work, "naive_ms": t1,
                        "passes": _per_pass(g, lambda g=g, t=t: g.render(w, h, t))})
            progress.step(f"profile frame {frame} {cname} t={t:g}")
        progress.step("", n=max(0, 2 - len(thresholds)))
    return out


# -- precision demonstration (report only) ----------------------------------------------------------------

def _precision_demo(ctx, args, frame):
    """Naive renders of the deepest frame in every precision the driver has: the iteration counts of each
    against float64, and images (float32 falls apart into blocks there)."""
    from ..gpu.pyramid import GPUPyramid

    w, h = args.width, args.height
    counts, images = {}, {}
    for prec in PRECISIONS:
        if prec == "f64" and not has_fp64(ctx):
            continue
        s = MandelbrotSampler(w, h, precision=prec, interior_check=args.interior_check, colour=False)
        s.set_frame(frame)
        g = GPUPyramid(s, next(iter(CONFIGS.values())))
        g.render_naive(min(w, 64), min(h, 48))  # llvmpipe compiles on the first dispatch
        value, ms = g.render_naive(w, h)
        counts[prec] = np.rint(value[:, :, 0] * 255.0).astype(np.int32)
        images[prec] = s.palette[np.clip(counts[prec], 0, 255)]
        counts[prec + "_ms"] = ms
        g.release()
    ref = counts.get("f64")
    stats = {}
    for prec in PRECISIONS:
        if prec in counts:
            stats[prec] = {
                "naive_ms": counts[prec + "_ms"],
                "distinct_counts": int(np.unique(counts[prec]).size),
                "match_f64": float((counts[prec] == ref).mean()) if ref is not None else None,
            }
    return {"frame": frame, "stats": stats, "images": images, "fp64": has_fp64(ctx)}


# -- report -----------------------------------------------------------------------------------------------

def _save_png(path, image):
    from io import BytesIO

    plt = common.pyplot()
    buf = BytesIO()
    plt.imsave(buf, np.clip(np.nan_to_num(image), 0, 1), format="png")
    common.atomic_write(path, buf.getvalue())


def _write_report(out_dir: Path, p, figure, extra):
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = common.pyplot()
    cfg = p["config"]
    rows = [{k: v for k, v in r.items() if k != "samples_per_level"} for r in p["rows"]]
    common.write_csv(out_dir / "mandelbrot_frames.csv", rows)
    common.write_csv(out_dir / "mandelbrot_summary.csv", p["summary"])
    hd = p["headline"]
    md = [f"# Mandelbrot zoom: naive versus pyramid ({cfg['precision']})", "",
          f"`{cfg['command']}` on `{p['gl_renderer']}` (code {cfg['code_version']}), {p['seconds']:.0f} s. "
          f"Output {cfg['width']}x{cfg['height']},"
          f" {len(cfg['frames'])} frames of the zoom (centre {CENTRE[0]!r} + {CENTRE[1]!r}i, zoom "
          f"{FOV_START} x {FOV_RATIO}^frame down to {frame_zoom(cfg['frames'][-1]):.3g}; the image spans "
          f"4 x zoom vertically, as in the authors' released renderer), iteration limit "
          f"{cfg['iter_limit']}, interior check {'on' if cfg['interior_check'] else 'off'}. Load average "
          f"{cfg['load_average']['start']} at the start, {cfg['load_average']['end']} at the end, on "
          f"{cfg['load_average']['cpus']} CPUs (other work on the machine slows the many short pyramid passes "
          "more than the one naive pass).", "",
          f"Precision: **{cfg['precision']}**, {cfg['precision_detail']}. The pyramid stores the integer "
          f"iteration count as count/255 (one channel); the colour table is applied only in the final pass.", "",
          f"Threshold unit: {cfg['threshold_unit']}. Threshold 0 interpolates only where the metric is exactly "
          f"0. E: the paper's measure on the final RGB against the naive image of the same frame. Speedup: "
          f"total naive ms / total pyramid ms over the path, both measured in this run (each render timed "
          f"{cfg['repeats']}x, fastest kept; the naive render also once more after each frame's pyramid "
          "renders, the faster kept, so a load change during a frame cannot favour the pyramid).", "",
          "Configurations: " + "; ".join(f"**{k}** `{v}`" for k, v in cfg["configs"].items()) + ".", ""]
    s0, sb = hd["speedup_threshold0"], hd["best_speedup_e_le_1"]
    md += ["## Headline", "",
           f"Configuration **{hd['config']}** (the first given): speedup at threshold 0: "
           f"**{_fmt(s0, '.2f')}x** (target 2.5x); best speedup with mean E <= 1%: **{_fmt(sb, '.2f')}x** at "
           f"threshold {_fmt(hd['best_threshold_e_le_1'], 'g')} (mean E {_fmt(hd['best_error'], '.3f')}%; target "
           "3.5x).", ""]
    if hd.get("work_bound_threshold0") is not None or hd.get("work_bound_e_le_1") is not None:
        md += [f"Work bound (`--work`, below): a pyramid whose own passes cost nothing could reach at most "
               f"**{_fmt(hd.get('work_bound_threshold0'), '.2f')}x** at threshold 0 and "
               f"**{_fmt(hd.get('work_bound_e_le_1'), '.2f')}x** at the thresholds measured with mean E <= 1%, "
               "with the samples these decisions take.", ""]
    md += ["## Summary per threshold", ""]
    md.append(common.markdown_table(p["summary"], [
        ("config", "config", ""), ("threshold", "threshold", "g"), ("speedup", "speedup", ".2f"),
        ("ms", "pyramid ms/frame", ".1f"), ("naive_ms", "naive ms/frame", ".1f"), ("error", "mean E %", ".3f"),
        ("max_error", "max E %", ".3f"), ("spp", "mean spp", ".3f"),
        ("min_frame_speedup", "min frame speedup", ".2f"), ("max_frame_speedup", "max frame speedup", ".2f")]
        + ([("work_speedup", "work bound", ".2f")] if "work_speedup" in p["summary"][0] else [])))
    md.append("")
    if "work_speedup" in p["summary"][0]:
        md += ["`work bound` (`--work`): total naive iteration work over total pyramid iteration work along the "
               "path, in groups of 8 SIMD lanes that cost their slowest lane, from float64 counts: the speedup a "
               "pyramid whose own passes cost nothing would reach (see 'Where the time goes').", ""]
    md += _figure5(out_dir, p, plt)
    if figure is not None:
        md += _figure4(out_dir, figure, plt)
    md += _breakdown_md(p["pass_breakdown"])
    md += _precision_md(out_dir, extra, plt)
    md += ["Per-frame rows: `mandelbrot_frames.csv`; summary: `mandelbrot_summary.csv`.", ""]
    common.atomic_write(out_dir / "report.md", "\n".join(md) + "\n")


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def _figure5(out_dir, p, plt):
    rows = p["rows"]
    configs = list(p["config"]["configs"])
    fig, axes = plt.subplots(1, len(configs), figsize=(7 * len(configs), 4.5), sharey=True, squeeze=False)
    for ax, cname in zip(axes[0], configs, strict=True):
        rs = [r for r in rows if r["config"] == cname]
        frames = sorted({r["frame"] for r in rs})
        naive = {r["frame"]: r["naive_ms"] for r in rs}
        ax.plot(frames, [naive[f] for f in frames], color="k", lw=2, label="naive")
        for t in p["config"]["thresholds"]:
            tr = sorted((r for r in rs if r["threshold"] == t), key=lambda r: r["frame"])
            ax.plot([r["frame"] for r in tr], [r["ms"] for r in tr], lw=1.2, label=f"threshold {t * 100:g}%")
        ax.set_title(f"{cname}: ms per frame ({p['config']['precision']})")
        ax.set_xlabel("frame (field of view 0.8^frame)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("ms per frame (log)")
    axes[0][-1].legend(fontsize=8)
    common.save_figure(fig, out_dir / "figure5.png")
    plt.close(fig)
    return ["## Figure 5: time per frame along the zoom", "", "![Figure 5](figure5.png)", ""]


def _figure4(out_dir, fig4, plt):
    res = fig4["result"]
    _save_png(out_dir / "figure4.png", res.image)
    err = error_map(res.image, fig4["naive"])
    m = measure(res.image, fig4["naive"])
    fig, axes = plt.subplots(2, 2, figsize=(13, 10))
    axes[0, 0].imshow(np.clip(fig4["naive"], 0, 1))
    axes[0, 0].set_title(f"naive, frame {fig4['frame']}")
    axes[0, 1].imshow(np.clip(res.image, 0, 1))
    axes[0, 1].set_title(f"pyramid ({fig4['config']}) at {fig4['threshold'] * 100:g}%: E {m['error']:.2f}%, "
                         f"{res.spp:.3f} spp")
    axes[1, 0].imshow(res.sample_mask, cmap="gray")
    axes[1, 0].set_title("pixels holding their own sample (white)")
    axes[1, 1].imshow(np.clip(np.nan_to_num(err) * 10 / 3, 0, 1), cmap="gray")
    axes[1, 1].set_title("error x10")
    for ax in axes.ravel():
        ax.set_axis_off()
    common.save_figure(fig, out_dir / "figure4_panels.png")
    plt.close(fig)
    return [f"## Figure 4: frame {fig4['frame']} reconstructed at {fig4['threshold'] * 100:g}%", "",
            "![Figure 4](figure4.png)", "",
            f"E {m['error']:.3f}%, PSNR {m['psnr']:.2f} dB, SSIM {m['ssim']:.4f}, FLIP {m['flip']:.4f}, "
            f"{res.spp:.3f} spp. Panels (naive, pyramid, sample mask, error x10):", "",
            "![Figure 4 panels](figure4_panels.png)", ""]


def _breakdown_md(breakdown):
    if not breakdown:
        return []
    md = ["## Where the time goes", "",
          "`sample ms` is the sampler's share of a render, `overhead ms` the rest (the pyramid's metric, "
          "selection, list and fill passes, the output pass with the colour table, readback): measured by "
          "rendering the same frame with a sampler that computes every count twice (same counts, same "
          "decisions): sample = T2 - T1, overhead = 2 T1 - T2 (fastest of 3 each). `sample ratio` = pyramid "
          "sample ms / naive sample ms: the speedup cannot exceed 1 / sample ratio however cheap the passes. "
          "`work ratio`: the same bound from the counts instead of the clock (load-independent): the "
          "iterations of the samples the pyramid takes over those of the naive render, in groups of 8 SIMD "
          "lanes that each cost their slowest lane, from float64 counts. "
          "`passes`: each of the core's passes timed alone (finish before and after, so they add up to a "
          "little more than the total).",
          "", "| frame | config | threshold | spp | total ms | sample ms | overhead ms | sample ratio | "
          "work ratio | bound 1/work | passes (ms) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for b in breakdown:
        passes = ", ".join(f"{k} {v:.1f}" for k, v in b["passes"].items()) or "n/a"
        thr = "" if b["threshold"] is None else f"{b['threshold']:g}"
        work = b["work_ratio"]
        md.append(f"| {b['frame']} | {b['config']} | {thr} | {b['spp']:.3f} | {b['total_ms']:.1f} | "
                  f"{b['sample_ms']:.1f} | {b['overhead_ms']:.1f} | {b['sample_ratio']:.3f} | {work:.3f} | "
                  f"{_fmt(1 / work if work > 0 else None, '.2f')} | {passes} |")
    return md + [""]


def _precision_md(out_dir, extra, plt):
    if not extra:
        return []
    st = extra["stats"]
    images = extra["images"]
    h, w = next(iter(images.values())).shape[:2]
    cw, ch = min(w, 256), min(h, 192)
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    fig, axes = plt.subplots(1, len(images), figsize=(5 * len(images), 4), squeeze=False)
    for ax, (prec, img) in zip(axes[0], images.items(), strict=True):
        ax.imshow(img[y0:y0 + ch, x0:x0 + cw], interpolation="nearest")
        match = st[prec]["match_f64"]
        ax.set_title(f"{prec}: {st[prec]['distinct_counts']} distinct counts"
                     + (f", {match * 100:.2f}% = f64" if match is not None else ""))
        ax.set_axis_off()
    common.save_figure(fig, out_dir / "precision.png")
    plt.close(fig)
    md = [f"## Precision at frame {extra['frame']} (naive renders of the whole frame; the images show its "
          f"centre {cw}x{ch})", ""]
    if not extra["fp64"]:
        md += ["Native float64 is not available on this driver (no GL_ARB_gpu_shader_fp64): f64 left out.", ""]
    md += ["| precision | naive ms | distinct counts | counts equal to f64 |", "|---|---|---|---|"]
    for prec, s in st.items():
        match = s["match_f64"]
        md.append(f"| {prec} | {s['naive_ms']:.1f} | {s['distinct_counts']} | "
                  f"{'n/a' if match is None else f'{match * 100:.3f}%'} |")
    return md + ["", "![precision](precision.png)", ""]


def _print_summary(p):
    cfg = p["config"]
    print(f"bench mandelbrot: {cfg['width']}x{cfg['height']}, {len(cfg['frames'])} frames, precision "
          f"{cfg['precision']} ({cfg['precision_detail']}), on {p['gl_renderer']}, {p['seconds']:.0f} s")
    print(common.markdown_table(p["summary"], [
        ("config", "config", ""), ("threshold", "threshold", "g"), ("speedup", "speedup", ".2f"),
        ("ms", "pyramid ms/frame", ".1f"), ("naive_ms", "naive ms/frame", ".1f"), ("error", "mean E %", ".3f"),
        ("max_error", "max E %", ".3f"), ("spp", "mean spp", ".3f"), ("precision", "precision", "")]
        + ([("work_speedup", "work bound", ".2f")] if "work_speedup" in p["summary"][0] else [])))
    hd = p["headline"]
    print(f"headline ({hd['config']}): threshold 0 {_fmt(hd['speedup_threshold0'], '.2f')}x (target 2.5x); "
          f"best at mean E <= 1%: {_fmt(hd['best_speedup_e_le_1'], '.2f')}x at threshold "
          f"{_fmt(hd['best_threshold_e_le_1'], 'g')} (target 3.5x)")
