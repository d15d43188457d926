"""Aurora volume renderer (benchmarks.md section 3, the paper's "Interactive Aurora Renderer", Figures 2 and 3).

    bin/pyramid bench aurora [--json PATH] [--report DIR] [--frames N] [--width W --height H]
                             [--source auto|data|procedural] [--config NAME|SPEC ...]
                             [--thresholds-paper LIST] [--thresholds-default LIST] [--breakdown-frames N]

The fixed 60-frame camera path of ``samplers/aurora.py`` (70 km altitude, flying towards a folded stretch
of the auroral oval), rendered per frame by the naive renderer (one ray-marched sample per pixel) and by the
GPU pyramid at every threshold of each configuration, in the same run, with the identical sampler. Three
passes (1/4, 1/2, full resolution), metric P3 against 8 neighbours, in both configurations: ``paper``
(PAPER: the paper's centre grids, 8-bit levels, one threshold; the headline, since the figure to reach is
the paper's claim for its own method) and ``default`` (DEFAULT: the project's nested grids, float levels,
area-weighted threshold, box correction). Stars are composited only in the final pass.

E is the paper's measure (benchmarks.md) on the final composited colours, stars included, both images
clipped to 0..1 (what is displayed), against the naive image of the same frame. Speedup of a threshold =
total naive ms over the path / total pyramid ms over the path, same run; per-frame speedups are in the
rows. ``--frames N`` renders the first N frames of the path (N >= 60 for the protocol; fewer for quick runs).
"Where the time goes" times every pass of a few frames separately (``ctx.finish()`` around each pass:
measurement only, those renders are not in the timed rows).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.config import DEFAULT, PAPER, parse_config
from ..core.errors import error_e, error_map, measure, psnr
from ..samplers.aurora import DEFAULT_STEP_KM, PATH_FRAMES, AuroraSampler, load_scene
from . import common

BENCH_NAME = "aurora"
# Thresholds per configuration: from refining much (spp about 0.3) down to the coarsest level alone (inf:
# 1/16 spp, bilinear everywhere). The two configurations' thresholds are on different scales (DEFAULT
# weights the metric by the area a new sample stands for).
THRESHOLDS = {
    "paper": (0.01, 0.02, 0.05, 0.1, math.inf),
    "default": (0.01, 0.03, 0.1, 0.3, math.inf),
}
CONFIGS = {"paper": PAPER, "default": DEFAULT}
E_MARKS = (0.6, 1.0)  # the paper's operating points, % E


def add_arguments(parser):
    parser.add_argument("--frames", type=int, default=PATH_FRAMES,
                        help=f"frames of the camera path (default {PATH_FRAMES}; the protocol needs at least 60)")
    parser.add_argument("--width", type=int, default=1280, help="output width (default 1280)")
    parser.add_argument("--height", type=int, default=720, help="output height (default 720)")
    parser.add_argument("--source", choices=("auto", "data", "procedural"), default="auto",
                        help="scene: the shared aurora maps (data), the embedded procedural scene, or auto "
                             "(data when ../shared/data/aurora is present)")
    parser.add_argument("--config", action="append", metavar="NAME|SPEC",
                        help="pyramid configuration, repeatable: 'paper', 'default' or a spec such as "
                             "'paper,storage=f32' (its thresholds: those of the named base); default: both "
                             "named ones; the first is the headline")
    parser.add_argument("--thresholds-paper", metavar="LIST",
                        default=",".join(f"{t:g}" for t in THRESHOLDS["paper"]),
                        help="thresholds of paper-based configurations (comma-separated; inf allowed)")
    parser.add_argument("--thresholds-default", metavar="LIST",
                        default=",".join(f"{t:g}" for t in THRESHOLDS["default"]),
                        help="thresholds of default-based configurations")
    parser.add_argument("--step-km", type=float, default=DEFAULT_STEP_KM,
                        help=f"ray-march step near curtains, km (default {DEFAULT_STEP_KM:g}, the authors')")
    parser.add_argument("--breakdown-frames", type=int, default=3,
                        help="frames (spread over the path) whose passes are timed one by one (default 3; 0: none)")
    parser.add_argument("--screenshot-frame", type=int, default=None,
                        help="frame of the Figure 2 screenshot (default: the last)")
    common.add_output_arguments(parser)


def _thresholds(text: str) -> list[float]:
    try:
        out = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"thresholds must be comma-separated numbers, got {text!r}") from None
    if not out or any(math.isnan(t) or t < 0 for t in out):
        raise ValueError(f"thresholds must be numbers >= 0 (inf allowed), got {text!r}")
    return out


def _configs(args):
    names = args.config or ["paper", "default"]
    out = []
    for spec in names:
        cfg = parse_config(spec)
        base = "paper" if spec.split(",")[0].strip() == "paper" else "default"
        ths = _thresholds(args.thresholds_paper if base == "paper" else args.thresholds_default)
        out.append((spec, cfg, ths))
    if len({n for n, _, _ in out}) != len(out):
        raise ValueError("each --config may be given once")
    return out


def _clip(img):
    return np.clip(img, 0.0, 1.0)


def _fmt_t(t: float) -> str:
    return "inf" if math.isinf(t) else f"{t:g}"


def run(args):
    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    if args.width < 16 or args.height < 16:
        raise ValueError(f"--width/--height must be at least 16, got {args.width}x{args.height}")
    from ..gpu.pyramid import GPUPyramid

    configs = _configs(args)
    w, h, frames = args.width, args.height, args.frames
    shot_frame = frames - 1 if args.screenshot_frame is None else args.screenshot_frame
    if not 0 <= shot_frame < frames:
        raise ValueError(f"--screenshot-frame must be within 0..{frames - 1}")
    scene = load_scene(args.source)
    sampler = AuroraSampler(w, h, scene, step_km=args.step_km, frames=max(frames, PATH_FRAMES))
    pyramids = {name: GPUPyramid(sampler, cfg) for name, cfg, _ in configs}
    naive_pyr = pyramids[configs[0][0]]
    n_renders = sum(len(t) for _, _, t in configs)
    breakdown_frames = _spread(frames, args.breakdown_frames)
    progress = common.Progress(frames * (1 + n_renders) + len(breakdown_frames) * (1 + n_renders) + 1,
                               "bench aurora")

    # Warm-up (compilation, texture upload, first-use costs), not timed.
    sampler.at_frame(0)
    naive_pyr.render_naive(w, h)
    for name, _, ths in configs:
        pyramids[name].render(w, h, ths[0])
    progress.step("warm-up")

    rows = []
    naive_rows = []
    shots = {}
    for f in range(frames):
        sampler.at_frame(f)
        naive, naive_ms = naive_pyr.render_naive(w, h)
        naive = _clip(naive)
        naive_rows.append({"frame": f, "naive_ms": naive_ms})
        progress.step(f"frame {f} naive {naive_ms:.0f} ms")
        if f == shot_frame:
            shots["naive"] = naive.copy()
        for name, _, ths in configs:
            for t in ths:
                res = pyramids[name].render(w, h, t)
                ms = res.timings_ms["total"]
                img = _clip(res.image)
                rows.append({
                    "config": name, "threshold": t, "frame": f, "spp": res.spp,
                    "error": error_e(img, naive), "psnr": psnr(img, naive), "ms": ms, "naive_ms": naive_ms,
                    "speedup": naive_ms / ms, "samples_per_level": list(res.samples_per_level),
                })
                if f == shot_frame:
                    shots[(name, t)] = (img, res.sample_mask.copy(), res.level_map.copy())
                progress.step(f"frame {f} {name} t={_fmt_t(t)} {ms:.0f} ms")
    summary = _summarise(rows, configs)
    shot = _shot_info(summary, configs, shots, shot_frame)

    breakdown = []
    for f in breakdown_frames:
        breakdown += _pass_breakdown(pyramids, naive_pyr, sampler, configs, w, h, f, progress)
    cost = _sample_cost(sampler, pyramids[configs[0][0]], configs[0], w, h, shot_frame)

    headline_name = configs[0][0]
    head = [s for s in summary if s["config"] == headline_name]
    best = _best_at(head, 0.6)
    payload = {
        "bench": BENCH_NAME,
        "gl_renderer": common.gl_renderer(),
        "config": {
            "width": w, "height": h, "frames": frames, "scene": scene.source, "step_km": args.step_km,
            "configs": {name: cfg.spec() for name, cfg, _ in configs},
            "thresholds": {name: ths for name, _, ths in configs},
            "headline": headline_name,
            "e_measure": "E of benchmarks.md on final colours (stars included), both clipped to 0..1",
        },
        "rows": rows,
        "naive": naive_rows,
        "summary": summary,
        "headline": {
            "config": headline_name,
            "best_speedup_at_e_0.6": best["speedup"] if best else None,
            "threshold": best["threshold"] if best else None,
            "mean_error": best["mean_error"] if best else None,
            "max_frame_error": best["max_error"] if best else None,
            "reached_3x_at_e_0.6": bool(best and best["speedup"] >= 3.0),
        },
        "e_reachable": {name: max(s["mean_error"] for s in summary if s["config"] == name)
                        for name, _, _ in configs},
        "screenshot": {k: v for k, v in shot.items() if k != "images"},
        "pass_breakdown": breakdown,
        "sample_cost": cost,
    }
    if args.json:
        common.write_json(args.json, payload)
    if args.report:
        _write_report(Path(args.report), payload, shot)
    _print_summary(payload)
    return 0


def _spread(frames: int, n: int) -> list[int]:
    if n <= 0:
        return []
    if n == 1:
        return [frames - 1]
    return sorted({round(i * (frames - 1) / (n - 1)) for i in range(n)})


def _summarise(rows, configs):
    out = []
    for name, _, ths in configs:
        for t in ths:
            sel = [r for r in rows if r["config"] == name and r["threshold"] == t]
            total = sum(r["ms"] for r in sel)
            naive_total = sum(r["naive_ms"] for r in sel)
            out.append({
                "config": name, "threshold": t, "frames": len(sel),
                "spp": float(np.mean([r["spp"] for r in sel])),
                "mean_error": float(np.mean([r["error"] for r in sel])),
                "max_error": float(np.max([r["error"] for r in sel])),
                "mean_psnr": float(np.mean([r["psnr"] for r in sel if math.isfinite(r["psnr"])] or [math.inf])),
                "total_ms": total, "naive_total_ms": naive_total,
                "ms_per_frame": total / len(sel), "naive_ms_per_frame": naive_total / len(sel),
                "fps": 1000.0 * len(sel) / total, "naive_fps": 1000.0 * len(sel) / naive_total,
                "speedup": naive_total / total,
            })
    return out


def _best_at(summary_rows, e_max):
    """The fastest finite threshold at path-mean E <= e_max (inf, no refinement at all, is only the limit)."""
    ok = [s for s in summary_rows if s["mean_error"] <= e_max and math.isfinite(s["threshold"])]
    return max(ok, key=lambda s: s["speedup"]) if ok else None


def _nearest_e(summary_rows, target):
    finite = [s for s in summary_rows if math.isfinite(s["threshold"])] or summary_rows
    return min(finite, key=lambda s: abs(s["mean_error"] - target))


def _shot_info(summary, configs, shots, frame):
    """Figure 2: the headline configuration at the finite threshold whose path-mean E is nearest 1%."""
    name = configs[0][0]
    pick = _nearest_e([s for s in summary if s["config"] == name], 1.0)
    img, mask, level_map = shots[(name, pick["threshold"])]
    naive = shots["naive"]
    m = measure(img, naive, full=True)
    return {"config": name, "threshold": pick["threshold"], "frame": frame, "path_mean_error": pick["mean_error"],
            "error": m["error"], "psnr": m["psnr"], "ssim": m["ssim"], "flip": m["flip"],
            "spp": float(mask.mean()),
            "images": {"pyramid": img, "naive": naive, "mask": mask, "level_map": level_map}}


# -- per-pass breakdown -----------------------------------------------------------------------------------
# Passes that take samples (the sampler's ray march runs in them); the rest is the pyramid's overhead.
SAMPLE_PASSES = {"grid", "sample", "sample_grid", "sample_list", "naive"}
OUTPUT_PASSES = {"output", "naive_out"}


def _pass_breakdown(pyramids, naive_pyr, sampler, configs, w, h, frame, progress):
    sampler.at_frame(frame)
    out = []
    (_, total), acc = common.pass_times(naive_pyr, lambda: naive_pyr.render_naive(w, h))
    out.append({"frame": frame, "config": "naive", "threshold": None, "spp": 1.0, "total_ms": total,
                "passes": acc, "other_ms": total - sum(acc.values())})
    progress.step(f"breakdown frame {frame} naive")
    for name, _, ths in configs:
        pyr = pyramids[name]
        for t in ths:
            res, acc = common.pass_times(pyr, lambda pyr=pyr, t=t: pyr.render(w, h, t))
            total = res.timings_ms["total"]
            out.append({"frame": frame, "config": name, "threshold": t, "spp": res.spp, "total_ms": total,
                        "samples_per_level": list(res.samples_per_level), "passes": acc,
                        "other_ms": total - sum(acc.values())})
            progress.step(f"breakdown frame {frame} {name} t={_fmt_t(t)}")
    for r in out:
        r["pixels"] = w * h
        p = r["passes"]
        r["sample_ms"] = sum(v for k, v in p.items() if k in SAMPLE_PASSES)
        r["output_ms"] = sum(v for k, v in p.items() if k in OUTPUT_PASSES)
        r["overhead_ms"] = sum(v for k, v in p.items() if k not in SAMPLE_PASSES | OUTPUT_PASSES)
    return out


def _sample_cost(sampler, pyr, config_entry, w, h, frame, n=4000):
    """March iterations per ray (the per-sample cost) of the pixels the pyramid refines versus all pixels,
    at the headline configuration's second-smallest threshold: the refined pixels are where curtains are,
    which are the expensive rays."""
    _, cfg, ths = config_entry
    t = ths[min(1, len(ths) - 1)]
    sampler.at_frame(frame)
    res = pyr.render(w, h, t, keep_levels=True)
    rng = np.random.default_rng(0)
    out = {"frame": frame, "threshold": t, "levels": []}
    for st in res.levels:
        ys, xs = np.nonzero(st.sampled)
        if ys.size == 0:
            out["levels"].append({"level": st.level.index, "samples": 0, "mean_iterations": None})
            continue
        pick = rng.choice(ys.size, size=min(n, ys.size), replace=False)
        px, py = st.level.positions(ys[pick], xs[pick])
        it = sampler.march_steps(px, py)
        out["levels"].append({"level": st.level.index, "samples": int(ys.size), "mean_iterations": float(it.mean())})
    yy = rng.uniform(0, h, n).astype(np.float32)
    xx = rng.uniform(0, w, n).astype(np.float32)
    out["all_pixels_mean_iterations"] = float(sampler.march_steps(xx, yy).mean())
    return out


# -- report -----------------------------------------------------------------------------------------------
def _print_summary(p):
    cfg = p["config"]
    print(f"aurora {cfg['width']}x{cfg['height']}, {cfg['frames']} frames, scene {cfg['scene']}, "
          f"GL {p['gl_renderer']}")
    for s in p["summary"]:
        print(f"  {s['config']:<8} t={_fmt_t(s['threshold']):<6} spp {s['spp']:.3f}  E {s['mean_error']:.3f}% "
              f"(max {s['max_error']:.3f}%)  {s['ms_per_frame']:.0f} ms/frame  naive "
              f"{s['naive_ms_per_frame']:.0f} ms  speedup {s['speedup']:.2f}x")
    hl = p["headline"]
    if hl["best_speedup_at_e_0.6"] is not None:
        print(f"  headline ({hl['config']}): {hl['best_speedup_at_e_0.6']:.2f}x at E {hl['mean_error']:.3f}% "
              f"(threshold {_fmt_t(hl['threshold'])}); >= 3x at E <= 0.6%: {hl['reached_3x_at_e_0.6']}")


def _write_report(out_dir: Path, p, shot):
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = p["config"]
    common.write_csv(out_dir / "rows.csv", [{k: v for k, v in r.items() if k != "samples_per_level"}
                                            for r in p["rows"]])
    common.write_csv(out_dir / "summary.csv", p["summary"])
    common.write_csv(out_dir / "pass_breakdown.csv", [_flat_breakdown(r) for r in p["pass_breakdown"]])
    _figure3(out_dir / "figure3.png", p)
    _figure2(out_dir / "figure2.png", shot)
    md = [f"# Aurora volume renderer ({cfg['width']}x{cfg['height']}, {cfg['frames']} frames)", ""]
    md += [f"GL renderer: `{p['gl_renderer']}`. Scene: `{cfg['scene']}`. March step {cfg['step_km']:g} km "
           "near curtains (the authors' step), distance-field jumps elsewhere. Naive and pyramid use the "
           "identical sampler; stars are composited in the final pass of both.", ""]
    md += ["Configurations (three passes 1/4, 1/2, full; P3 against 8 neighbours in both):", ""]
    for name, spec in cfg["configs"].items():
        tag = " **(headline)**" if name == cfg["headline"] else ""
        md.append(f"- `{name}`{tag}: `{spec}`")
    md += ["", f"The headline is `{cfg['headline']}`: the figure to reach (>= 3x at E <= 0.6%) restates the "
           "paper's claim for its own method, so its method is what is measured first; the project default is "
           "reported beside it.", ""]
    if cfg["frames"] < PATH_FRAMES:
        md += [f"**A quick run: {cfg['frames']} frames, fewer than the protocol's {PATH_FRAMES}.**", ""]
    md += ["## Summary over the path", "",
           "Speedup = total naive ms over the path / total pyramid ms over the path (same run). E: "
           f"{cfg['e_measure']}, mean (and worst frame) over the path.", ""]
    md.append(common.markdown_table(p["summary"], [
        ("config", "config", ""), ("threshold", "threshold", "g"), ("spp", "spp", ".3f"),
        ("mean_error", "E %", ".3f"), ("max_error", "max E %", ".3f"), ("mean_psnr", "PSNR dB", ".1f"),
        ("ms_per_frame", "ms/frame", ".0f"), ("naive_ms_per_frame", "naive ms/frame", ".0f"),
        ("fps", "fps", ".2f"), ("naive_fps", "naive fps", ".2f"), ("speedup", "speedup", ".2f")]))
    hl = p["headline"]
    md += [""]
    if hl["best_speedup_at_e_0.6"] is not None:
        md.append(f"Headline (fastest finite threshold at path-mean E <= 0.6%): "
                  f"**{hl['best_speedup_at_e_0.6']:.2f}x** at path-mean E {hl['mean_error']:.3f}% "
                  f"(worst frame {hl['max_frame_error']:.3f}%), `{hl['config']}` threshold "
                  f"{_fmt_t(hl['threshold'])}; target >= 3x at E <= 0.6%: "
                  f"{'reached' if hl['reached_3x_at_e_0.6'] else 'not reached'}.")
    else:
        md.append("Headline: no finite threshold of the headline configuration stays at E <= 0.6%.")
    for name, emax in p["e_reachable"].items():
        if emax < E_MARKS[-1]:
            md.append(f"\n`{name}`: the largest path-mean E over these thresholds is {emax:.3f}%, so the "
                      f"paper's {' and '.join(f'{e:g}%' for e in E_MARKS if e > emax)} operating point(s) "
                      "are not reached on this path: the curtains are smooth at this resolution, and "
                      "threshold inf (coarsest level only, bilinear everywhere) is the limit.")
    md += ["", "![Figure 3](figure3.png)", "",
           "Figure 3: frame rate along the path per threshold, and the naive renderer (same run).", ""]
    md += ["## Figure 2", "",
           f"Frame {shot['frame']}, `{shot['config']}` at threshold {_fmt_t(shot['threshold'])} (the finite "
           f"threshold whose path-mean E is nearest 1%: {shot['path_mean_error']:.3f}%). This frame: E "
           f"{shot['error']:.3f}%, PSNR {shot['psnr']:.1f} dB, SSIM {shot['ssim']:.4f}, FLIP {shot['flip']:.4f}, "
           f"{100 * shot['spp']:.1f}% of output pixels are own samples.", "",
           "![Figure 2](figure2.png)", "",
           "Pyramid, naive, where the output pixels' values were sampled (white) rather than interpolated, "
           "and the error map. Full-resolution images: `screenshot.png` (pyramid), `screenshot_naive.png`.", ""]
    md += _breakdown_md(p["pass_breakdown"], p["sample_cost"])
    common.atomic_write(out_dir / "report.md", "\n".join(md) + "\n")


def _flat_breakdown(r):
    flat = {k: v for k, v in r.items() if k not in ("passes", "samples_per_level")}
    for k, v in r["passes"].items():
        flat[f"pass_{k}_ms"] = v
    return flat


def _breakdown_md(breakdown, cost):
    if not breakdown:
        return []
    md = ["## Where the time goes", "",
          "Each pass of a few frames timed separately (`ctx.finish()` before and after each draw or dispatch, "
          "so these totals are a little above the timed rows). *Sample* passes run the sampler's ray march "
          "(the coarsest grid, the compacted sample lists of the finer levels; the naive renderer's one "
          "pass); *overhead* is the pyramid's own work (metric, selection, list compaction, indirect "
          "arguments, cell flags, fill); *output* is the final pass (box filter / correction, stars, "
          "readback of the image).", ""]
    rows = []
    for r in breakdown:
        rows.append({"frame": r["frame"], "config": r["config"],
                     "threshold": "" if r["threshold"] is None else _fmt_t(r["threshold"]), "spp": r["spp"],
                     "total": r["total_ms"], "sample": r["sample_ms"], "overhead": r["overhead_ms"],
                     "output": r["output_ms"], "other": r["other_ms"],
                     "passes": ", ".join(f"{k} {v:.0f}" for k, v in r["passes"].items())})
    md.append(common.markdown_table(rows, [
        ("frame", "frame", ""), ("config", "config", ""), ("threshold", "threshold", ""), ("spp", "spp", ".3f"),
        ("total", "total ms", ".0f"), ("sample", "sample ms", ".0f"), ("overhead", "overhead ms", ".0f"),
        ("output", "output ms", ".0f"), ("other", "other ms", ".0f"), ("passes", "per pass (ms)", "")]))
    # Per-sample cost: sample-pass ms per sample, against the naive pass's ms per pixel.
    md += ["", "Cost per sample (ns) in the sample passes, against the naive renderer's cost per pixel in the "
           "same frame:", ""]
    per = []
    for frame in sorted({r["frame"] for r in breakdown}):
        naive = next(r for r in breakdown if r["frame"] == frame and r["config"] == "naive")
        n_px = naive["pixels"]
        for r in breakdown:
            if r["frame"] != frame or r["config"] == "naive":
                continue
            counts = r.get("samples_per_level") or []
            p = r["passes"]
            coarse_ms = p.get("grid", p.get("sample_grid", 0.0))
            list_ms = p.get("sample", p.get("sample_list", 0.0))
            finer = sum(counts[1:])
            per.append({"frame": frame, "config": r["config"], "threshold": _fmt_t(r["threshold"]),
                        "naive_ns": 1e6 * naive["sample_ms"] / n_px,
                        "coarse_ns": 1e6 * coarse_ms / counts[0] if counts else float("nan"),
                        "list_ns": 1e6 * list_ms / finer if finer else float("nan"),
                        "fixed_ms": r["overhead_ms"] + r["output_ms"]})
    md.append(common.markdown_table(per, [
        ("frame", "frame", ""), ("config", "config", ""), ("threshold", "threshold", ""),
        ("naive_ns", "naive ns/pixel", ".0f"), ("coarse_ns", "coarsest level ns/sample", ".0f"),
        ("list_ns", "finer levels (list) ns/sample", ".0f"),
        ("fixed_ms", "non-sampling passes (overhead + output), ms", ".0f")]))
    if cost:
        md += ["", f"March iterations per ray (frame {cost['frame']}, headline configuration, threshold "
               f"{_fmt_t(cost['threshold'])}; numpy march on up to 4000 rays per set): all pixels "
               f"{cost['all_pixels_mean_iterations']:.0f}; "
               + "; ".join(f"level {lv['level']} samples ({lv['samples']}) "
                           + (f"{lv['mean_iterations']:.0f}" if lv["mean_iterations"] is not None else "-")
                           for lv in cost["levels"])
               + ". The finer levels refine where the curtains are, and those are the rays that march longest, "
               "so a refined sample costs more than the average pixel; the rest of the per-sample difference "
               "is the compacted list (neighbouring lanes hold unrelated rays of different lengths).", ""]
    return md


def _figure3(path, p):
    plt = common.pyplot()
    names = list(p["config"]["configs"])
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4.2), squeeze=False)
    naive = p["naive"]
    for ax, name in zip(axes[0], names, strict=True):
        ths = p["config"]["thresholds"][name]
        cmap = plt.get_cmap("viridis")
        for i, t in enumerate(ths):
            sel = [r for r in p["rows"] if r["config"] == name and r["threshold"] == t]
            e = np.mean([r["error"] for r in sel])
            ax.plot([r["frame"] for r in sel], [1000.0 / r["ms"] for r in sel], color=cmap(i / max(len(ths) - 1, 1)),
                    label=f"t={_fmt_t(t)} (E {e:.2f}%)")
        ax.plot([r["frame"] for r in naive], [1000.0 / r["naive_ms"] for r in naive], "k--", lw=2, label="naive")
        ax.set_xlabel("frame")
        ax.set_ylabel("frames per second")
        ax.set_title(f"{name}: {p['config']['width']}x{p['config']['height']}")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(f"Aurora renderer frame rate ({p['gl_renderer'][:40]})")
    common.save_figure(fig, path)
    plt.close(fig)


def _figure2(path, shot):
    plt = common.pyplot()
    im = shot["images"]
    err = error_map(im["pyramid"], im["naive"])
    aspect = im["naive"].shape[0] / im["naive"].shape[1]
    fig, axes = plt.subplots(2, 2, figsize=(16, 2 * (8 * aspect + 0.5)))
    panels = [(im["pyramid"], f"pyramid, threshold {_fmt_t(shot['threshold'])}: E {shot['error']:.3f}%"),
              (im["naive"], "naive (one sample per pixel)"),
              (im["mask"].astype(float), "own samples (white)"),
              (np.clip(err / max(float(np.nanmax(err)), 1e-6), 0, 1), "|dR|+|dG|+|dB|, scaled to its maximum")]
    for ax, (img, title) in zip(axes.ravel(), panels, strict=True):
        ax.imshow(img, cmap="gray" if img.ndim == 2 else None, interpolation="nearest", vmin=0, vmax=1)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    common.save_figure(fig, path)
    plt.close(fig)
    _save_png(Path(path).with_name("screenshot.png"), im["pyramid"])
    _save_png(Path(path).with_name("screenshot_naive.png"), im["naive"])


def _save_png(path, img):
    """The image itself as an 8-bit PNG."""
    common.write_png(path, np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8))
