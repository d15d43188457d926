"""Still-image reconstruction (benchmarks.md section 1): E at a target spp, paper protocol and project default.

    bin/pyramid bench images [--images DIR] [--spp 0.33] [--config paper|default|<spec>] [--json PATH]
                             [--report DIR] [--impl glsl|numpy] [--limit N]

A sample is a bilinear point lookup of the image stretched to 1024x768; the truth is the mean of 16x16
lookups per pixel; the threshold is solved per image so that spp is within 0.001 of the target. With
``--report`` the whole study runs: the paper and the default configuration side by side, the ablation of the
default, Table 1 (start level), Table 2 (metric x stencil), the contrast / random / uniform baselines,
Figure 7 (E versus spp) and Figure 8 panels.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.baselines import render_uniform
from ..core.config import DEFAULT, EXACT_FITS, PAPER, POLY_TERMS, STARTS, STENCILS, PyramidConfig, parse_config
from ..core.errors import error_e, error_map, measure
from ..core.reference import render_naive, render_reference
from ..core.solve import solve_threshold
from ..samplers.image import ImageSampler
from . import common
from .imageset import embedded_set, folder_set

BENCH_NAME = "images"
SHARED_IMAGES = Path(__file__).resolve().parents[2] / "shared" / "data" / "paper_images"

# benchmarks.md, "Anchor": an independent re-reading of the released harness, paper configuration, 0.33 spp.
ANCHOR = {
    "real/aloe.jpg": 1.77, "real/cabbage.jpg": 2.76, "real/desks.jpg": 1.97, "real/erosion.jpg": 2.65,
    "real/ferns.jpg": 12.90, "real/foliage.jpg": 15.18, "real/lichen.jpg": 12.69, "real/marble.jpg": 1.18,
    "real/mirror.jpg": 1.54, "real/ocean.jpg": 9.12, "real/port.jpg": 8.72, "real/portrait.jpg": 1.15,
    "real/rain.jpg": 3.02, "real/redcup.jpg": 1.43, "real/snow.jpg": 8.10, "real/sphere.jpg": 3.37,
    "real/spheres.jpg": 3.59, "real/tree.jpg": 9.75, "real/vinyard.jpg": 2.20, "real/woods.jpg": 6.20,
    "synthetic/aurora.jpg": 0.19, "synthetic/campus.jpg": 2.15, "synthetic/checker.jpg": 2.97,
    "synthetic/denali.jpg": 1.05, "synthetic/global.jpg": 0.21, "synthetic/ifs.jpg": 3.45,
    "synthetic/sheep.jpg": 1.77, "synthetic/tree.jpg": 3.29,
}
ANCHOR_MEAN = 4.44

ABLATION = [
    ("paper (centre grids, 8-bit, clamp, one threshold)", PAPER),
    ("paper + float levels", PAPER.replace(storage="f32")),
    ("paper + footprint selection", PAPER.replace(footprint=True)),
    ("paper + box correction (final tent filter)", PAPER.replace(box_correction=True)),
    ("nested grids (float, extrapolated borders)", DEFAULT.replace(area_power=0.0, box_correction=False)),
    ("nested + area-weighted threshold", DEFAULT.replace(box_correction=False)),
    ("nested + area-weighted + box correction = default", DEFAULT),
    ("default without area weighting", DEFAULT.replace(area_power=0.0)),
    ("default with 8-bit levels", DEFAULT.replace(storage="u8")),
    ("default with clamped borders", DEFAULT.replace(border="clamp")),
]
FIG7_SPP = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
FIG8_PREFERRED = ("real/portrait.jpg", "real/aloe.jpg", "synthetic/ifs.jpg")


def add_arguments(parser):
    parser.add_argument("--images", metavar="DIR",
                        help=f"image folder, searched recursively (default: the embedded set; the reference set "
                             f"is {SHARED_IMAGES})")
    parser.add_argument("--spp", type=float, default=0.33, help="target samples per pixel (default 0.33)")
    parser.add_argument("--config", default="default", help="paper, default, or a spec like 'paper,metric=P5'")
    parser.add_argument("--impl", choices=("glsl", "numpy"), default="glsl",
                        help="the GPU path (default) or the numpy reference")
    parser.add_argument("--size", default="1024x768", help="output size WxH (the protocol's is 1024x768)")
    parser.add_argument("--limit", type=int, help="only the first N images (quick runs)")
    common.add_output_arguments(parser)


@dataclass
class Solved:
    config: PyramidConfig
    threshold: float
    spp: float
    converged: bool
    result: object  # PyramidResult at the solved threshold
    error: float


class Case:
    """One image of the set: its sampler, truth, and a renderer per configuration."""

    def __init__(self, item, width, height, impl):
        self.item = item
        self.width, self.height = width, height
        self.impl = impl
        self.sampler = ImageSampler(item.array(), width, height, name=item.name)
        self.truth = self.sampler.box_truth()
        self._gpu = {}
        self.thresholds = {}  # last solved threshold per config (a good guess for the next solve)

    def gpu(self, cfg):
        from ..gpu.pyramid import GPUPyramid

        g = self._gpu.get(cfg)
        if g is None:
            g = self._gpu[cfg] = GPUPyramid(self.sampler, cfg)
        return g

    def render(self, cfg, threshold):
        if self.impl == "glsl":
            return self.gpu(cfg).render(self.width, self.height, threshold)
        return render_reference(self.sampler, self.width, self.height, cfg, threshold)

    def count(self, cfg, threshold):
        if self.impl == "glsl":
            counts = self.gpu(cfg).count_samples(self.width, self.height, threshold)
            return _Count(sum(counts) / float(self.width * self.height))
        return self.render(cfg, threshold)

    def solve(self, cfg, target, guess=None) -> Solved:
        if guess is None:
            guess = self.thresholds.get(cfg, 0.5 if cfg.metric == "random" else 0.6)
        sol = solve_threshold(lambda t: self.count(cfg, t), target, guess=guess)
        self.thresholds[cfg] = sol.threshold if math.isfinite(sol.threshold) and sol.threshold > 0 else guess
        res = self.render(cfg, sol.threshold)
        return Solved(cfg, sol.threshold, res.spp, sol.converged, res, error_e(res.image, self.truth))

    def close(self):
        for g in self._gpu.values():
            g.release()
        self._gpu.clear()
        self.sampler.gl_release()


class _Count:
    def __init__(self, spp):
        self.spp = spp


def _parse_size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"--size takes WxH, e.g. 1024x768; got {text!r}") from None
    return w, h


def run(args):
    width, height = _parse_size(args.size)
    try:
        cfg = parse_config(args.config)
        items = folder_set(args.images) if args.images else embedded_set()
    except ValueError as exc:
        raise SystemExit(f"bench images: {exc}") from None
    if args.limit:
        items = items[: args.limit]
    set_name = str(args.images) if args.images else "embedded (scikit-image photographs + generated synthetic)"
    study = bool(args.report)
    n_steps = len(items) * (1 + (_study_steps() if study else 0))
    progress = common.Progress(n_steps, "bench images")
    renderer = common.gl_renderer() if args.impl == "glsl" else "numpy reference"
    t_start = time.perf_counter()
    per_image = []
    study_rows = []
    panels = []
    fig8_names = _pick_fig8(items)
    for item in items:
        case = Case(item, width, height, args.impl)
        try:
            rec = _measure_main(case, cfg, args.spp)
            progress.step(item.name)
            if study:
                rows, extra = _study(case, cfg, args.spp, progress)
                study_rows.extend(rows)
                rec["paper"] = extra["paper"]
                if item.name in fig8_names:
                    panels.append(_panel_data(case, extra["solved"]))
            per_image.append(rec)
        finally:
            case.close()
    elapsed = time.perf_counter() - t_start
    summary = _summary(per_image, cfg, args.spp, set_name, renderer, width, height, elapsed, args.impl)
    if args.json:
        common.write_json(args.json, summary)
    if args.report:
        _write_report(Path(args.report), summary, per_image, study_rows, panels)
    _print_summary(summary)
    return 0


def _measure_main(case, cfg, target) -> dict:
    s = case.solve(cfg, target)
    m = measure(s.result.image, case.truth)
    if case.impl == "glsl":
        g = case.gpu(cfg)
        _, ms = common.timed(lambda: g.render(case.width, case.height, s.threshold), repeats=2)
        _, naive_ms = common.timed(lambda: g.render_naive(case.width, case.height), repeats=2)
    else:
        _, ms = common.timed(lambda: case.render(cfg, s.threshold))
        _, naive_ms = common.timed(lambda: render_naive(case.sampler, case.width, case.height))
    return {
        "name": case.item.name, "group": case.item.group, "spp": s.spp, "threshold": s.threshold,
        "converged": s.converged, "error": m["error"], "psnr": m["psnr"], "ssim": m["ssim"], "flip": m["flip"],
        "ms": ms, "naive_ms": naive_ms, "speedup": naive_ms / ms if ms > 0 else float("nan"),
        "samples_per_level": s.result.samples_per_level,
    }


def _study_configs(cfg):
    """(table, label, config) of every solve the study makes besides the main configuration."""
    out = [("main", "paper", PAPER)]
    for label, c in ABLATION:
        out.append(("ablation", label, c))
    for start in STARTS[1:]:
        out.append(("table1", f"1/{start}", PAPER.replace(start=start)))
    for metric in POLY_TERMS:
        for stencil in STENCILS:
            if (metric, stencil) not in EXACT_FITS:
                out.append(("table2", f"{metric}x{stencil}", PAPER.replace(metric=metric, stencil=stencil)))
    out.append(("baseline", "contrast", PAPER.replace(metric="contrast")))
    out.append(("baseline", "random", PAPER.replace(metric="random")))
    return out


def _study_steps():
    return len(_study_configs(DEFAULT)) + 1 + 2  # + uniform + the two Figure 7 sweeps


def _study(case, cfg, target, progress):
    rows = []
    solved = {}
    for table, label, c in _study_configs(cfg):
        s = solved.get(c) or case.solve(c, target)
        solved[c] = s
        rows.append({"table": table, "label": label, "name": case.item.name, "group": case.item.group,
                     "config": c.spec(), "threshold": s.threshold, "spp": s.spp, "converged": s.converged,
                     "error": s.error})
        progress.step(f"{case.item.name} {label}")
    image, spp = render_uniform(case.sampler, case.width, case.height, target)
    rows.append({"table": "baseline", "label": "uniform + bilinear", "name": case.item.name,
                 "group": case.item.group, "config": "uniform", "threshold": float("nan"), "spp": spp,
                 "converged": True, "error": error_e(image, case.truth)})
    progress.step(f"{case.item.name} uniform")
    for label, c in (("paper", PAPER), ("default", cfg)):
        guess = None
        for spp in FIG7_SPP:
            s = case.solve(c, spp, guess=guess)
            guess = s.threshold if math.isfinite(s.threshold) and s.threshold > 0 else guess
            rows.append({"table": "fig7", "label": label, "name": case.item.name, "group": case.item.group,
                         "config": c.spec(), "target": spp, "threshold": s.threshold, "spp": s.spp,
                         "converged": s.converged, "error": s.error})
        progress.step(f"{case.item.name} figure 7 {label}")
    paper = solved[PAPER]
    return rows, {"paper": {"error": paper.error, "spp": paper.spp, "threshold": paper.threshold},
                  "solved": {"paper": paper, "default": case.solve(cfg, target)}}


def _pick_fig8(items):
    names = [it.name for it in items]
    chosen = [n for n in FIG8_PREFERRED if n in names]
    for group in dict.fromkeys(it.group for it in items):
        if len(chosen) >= 3:
            break
        first = next(it.name for it in items if it.group == group)
        if first not in chosen:
            chosen.append(first)
    return chosen[:3]


def _panel_data(case, solved):
    return {
        "name": case.item.name,
        "truth": case.truth,
        "panels": {k: (s.result.image, error_map(s.result.image, case.truth), s.result.level_map, s.error, s.spp)
                   for k, s in solved.items()},
        "levels": solved["paper"].config.levels,
    }


def _group_means(rows, key="error"):
    groups = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r[key])
    return {g: float(np.mean(v)) for g, v in groups.items()}


def _summary(per_image, cfg, target, set_name, renderer, width, height, elapsed, impl):
    out = {
        "bench": BENCH_NAME,
        "gl_renderer": renderer,
        "implementation": impl,
        "config": cfg.spec(),
        "config_name": "default" if cfg == DEFAULT else ("paper" if cfg == PAPER else "custom"),
        "images_dir": set_name,
        "size": [width, height],
        "target_spp": target,
        "mean_error": float(np.mean([r["error"] for r in per_image])),
        "mean_spp": float(np.mean([r["spp"] for r in per_image])),
        "group_errors": _group_means(per_image),
        "all_converged": all(r["converged"] for r in per_image),
        "seconds": elapsed,
        "images": [{k: r[k] for k in ("name", "group", "spp", "threshold", "error", "psnr", "ssim", "flip")}
                   for r in per_image],
        "rows": [{k: r[k] for k in ("name", "group", "threshold", "spp", "error", "ms", "naive_ms", "speedup")}
                 for r in per_image],
    }
    if per_image and "paper" in per_image[0]:
        paper_mean = float(np.mean([r["paper"]["error"] for r in per_image]))
        out["paper_mean_error"] = paper_mean
        out["ratio_to_paper"] = out["mean_error"] / paper_mean if paper_mean > 0 else float("nan")
        paper_groups = _group_means([{"group": r["group"], "error": r["paper"]["error"]} for r in per_image])
        out["paper_group_errors"] = paper_groups
        out["group_ratio_to_paper"] = {g: out["group_errors"][g] / paper_groups[g] for g in paper_groups}
        anchored = [r for r in per_image if r["name"] in ANCHOR]
        if anchored:
            out["anchor"] = {
                "images": len(anchored),
                "anchor_mean_error": float(np.mean([ANCHOR[r["name"]] for r in anchored])),
                "paper_mean_error": float(np.mean([r["paper"]["error"] for r in anchored])),
            }
    return out


def _print_summary(s):
    line = (f"bench images: {len(s['images'])} images, config {s['config_name']}, mean E {s['mean_error']:.3f}% "
            f"at mean spp {s['mean_spp']:.4f}")
    if "paper_mean_error" in s:
        line += f"; paper config mean E {s['paper_mean_error']:.3f}% (ratio {s['ratio_to_paper']:.3f})"
    print(line)
    for g, e in sorted(s["group_errors"].items()):
        extra = f" (paper {s['paper_group_errors'][g]:.3f}%)" if "paper_group_errors" in s else ""
        print(f"  {g}: mean E {e:.3f}%{extra}")
    if "anchor" in s:
        a = s["anchor"]
        print(f"  anchor (benchmarks.md): {a['anchor_mean_error']:.3f}% over {a['images']} images; "
              f"measured paper config {a['paper_mean_error']:.3f}%")


# -- report ---------------------------------------------------------------------------------------------
def _mean_by(rows, table):
    """label -> (mean E, mean spp, converged fraction, per-group mean E) over the rows of one table."""
    out = {}
    for r in rows:
        if r["table"] != table:
            continue
        out.setdefault(r["label"], []).append(r)
    res = {}
    for label, rs in out.items():
        res[label] = {
            "error": float(np.mean([r["error"] for r in rs])),
            "spp": float(np.mean([r["spp"] for r in rs])),
            "converged": float(np.mean([bool(r["converged"]) for r in rs])),
            "groups": _group_means(rs),
        }
    return res


def _write_report(out_dir: Path, s, per_image, rows, panels):
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = common.pyplot()
    common.write_csv(out_dir / "images.csv", per_image)
    common.write_csv(out_dir / "study.csv", rows)
    groups = sorted({r["group"] for r in per_image})
    md = [f"# Still-image reconstruction at {s['target_spp']} spp", "",
          f"Image set: {s['images_dir']} ({len(per_image)} images, groups: {', '.join(groups)}); output "
          f"{s['size'][0]}x{s['size'][1]}; implementation {s['implementation']} on `{s['gl_renderer']}`; "
          f"{s['seconds']:.0f} s. Protocol: benchmarks.md section 1 (bilinear point samples, truth = 16x16 "
          f"lookups per pixel, threshold solved per image to spp within 0.001). E is the paper's measure "
          f"(mean |dR|+|dG|+|dB| in percent).", ""]
    md += ["## Paper configuration versus the project default", ""]
    cols = ["all"] + groups
    md.append("| configuration | " + " | ".join(f"mean E ({g})" for g in cols) + " |")
    md.append("|---|" + "---|" * len(cols))
    md.append("| paper | " + " | ".join(f"{_mean_e(per_image, g, paper=True):.3f}%" for g in cols) + " |")
    md.append(f"| {s['config_name']} | " + " | ".join(f"{_mean_e(per_image, g):.3f}%" for g in cols) + " |")
    md.append("| ratio | " + " | ".join(f"{_mean_e(per_image, g) / _mean_e(per_image, g, paper=True):.3f}"
                                        for g in cols) + " |")
    md.append("")
    if "anchor" in s:
        a = s["anchor"]
        md += [f"Anchor (benchmarks.md, the released harness re-read): mean {a['anchor_mean_error']:.2f}% over "
               f"{a['images']} images; this run's paper configuration: {a['paper_mean_error']:.3f}% "
               f"(difference {a['paper_mean_error'] - a['anchor_mean_error']:+.3f}).", ""]
    md += ["Per image (default: E, PSNR, SSIM, FLIP at the solved threshold; paper: E):", ""]
    table = [{**r, "paper_error": r["paper"]["error"], "anchor": ANCHOR.get(r["name"], float("nan"))}
             for r in per_image]
    md.append(common.markdown_table(table, [
        ("name", "image", ""), ("anchor", "anchor E %", ".2f"), ("paper_error", "paper E %", ".2f"),
        ("error", "default E %", ".2f"), ("psnr", "PSNR dB", ".2f"), ("ssim", "SSIM", ".4f"),
        ("flip", "FLIP", ".4f"), ("spp", "spp", ".4f"), ("threshold", "threshold", ".4g")]))
    md.append("")
    abl = _mean_by(rows, "ablation")
    base = abl[ABLATION[0][0]]["error"]
    md += ["## Ablation: what each change buys", "",
           "Each row is solved to the same spp on every image; the ratio is against the paper row. Rows 2-4 are "
           "the three easy changes (each a few percent); the gain comes from nested grids (every sample is an "
           "output pixel, coarse samples are reused and the finer level's samples inform the interpolation of "
           "cell centres) and from weighting the threshold by the area a new sample stands for (the budget goes "
           "where predicted error times affected pixels is largest).", ""]
    md.append("| change | mean E | ratio to paper | " + " | ".join(f"E ({g})" for g in groups) + " |")
    md.append("|---|---|---|" + "---|" * len(groups))
    for label, _ in ABLATION:
        a = abl[label]
        md.append(f"| {label} | {a['error']:.3f}% | {a['error'] / base:.3f} | "
                  + " | ".join(f"{a['groups'].get(g, float('nan')):.3f}%" for g in groups) + " |")
    md.append("")
    t1 = _mean_by(rows, "table1")
    md += ["## Table 1: start level (paper configuration)", "",
           "| begin pyramid at | mean E | paper (32 images) |", "|---|---|---|"]
    paper_t1 = {"1/2": "2.18%", "1/4": "2.31%", "1/8": "2.60%", "1/16": "2.84%"}
    for label in ("1/2", "1/4", "1/8", "1/16"):
        if label in t1:
            md.append(f"| {label} | {t1[label]['error']:.3f}% | {paper_t1[label]} |")
    md.append("")
    t2 = _mean_by(rows, "table2")
    md += ["## Table 2: metric x stencil (paper configuration otherwise)", "",
           "`*`: the polynomial fits the stencil exactly (the paper's mark). The stencil named 46 is the released "
           "code's 7x7 box cut at Manhattan distance 4 (36 taps).", "",
           "| | " + " | ".join(str(n) for n in STENCILS) + " |", "|---|" + "---|" * len(STENCILS)]
    for metric in POLY_TERMS:
        cells = []
        for n in STENCILS:
            key = f"{metric}x{n}"
            cells.append("*" if (metric, n) in EXACT_FITS else (f"{t2[key]['error']:.3f}%" if key in t2 else ""))
        md.append(f"| {metric} | " + " | ".join(cells) + " |")
    md.append("")
    bl = _mean_by(rows, "baseline")
    md += ["## Baselines at the same spp", "", "| method | mean E | mean spp |", "|---|---|---|"]
    md.append(f"| paper P3x8 | {abl[ABLATION[0][0]]['error']:.3f}% | {abl[ABLATION[0][0]]['spp']:.4f} |")
    for label in ("contrast", "random", "uniform + bilinear"):
        if label in bl:
            md.append(f"| {label} | {bl[label]['error']:.3f}% | {bl[label]['spp']:.4f} |")
    md.append(f"| default | {abl[ABLATION[6][0]]['error']:.3f}% | {abl[ABLATION[6][0]]['spp']:.4f} |")
    md.append("")
    if "uniform + bilinear" in bl:
        u, p, d = bl["uniform + bilinear"]["error"], abl[ABLATION[0][0]]["error"], abl[ABLATION[6][0]]["error"]
        verdict = "beats" if u < p else "does not beat"
        md += [f"Uniform sampling with bilinear upsampling at the same spp {verdict} the paper configuration on "
               f"this set ({u:.3f}% versus {p:.3f}%): the paper's samples at offset level centres are spent on "
               f"levels that never reach the output. The default is {d / u:.3f} of uniform.", ""]
    md += _figure7(out_dir, rows, plt)
    md += _figure8(out_dir, panels, plt)
    md += ["## Speed", "",
           "Image lookups are far cheaper than the pyramid's own passes, so on this benchmark the pyramid is not "
           "faster than one lookup per pixel; the speed benchmarks are the renderers (`bench mandelbrot`, `bench "
           "aurora`, `bench scene`). Measured here, same run:", ""]
    md.append(common.markdown_table(per_image[:8], [("name", "image", ""), ("ms", "pyramid ms", ".1f"),
                                                    ("naive_ms", "naive ms", ".1f"), ("speedup", "speedup", ".2f")]))
    md.append("")
    common.atomic_write(out_dir / "report.md", "\n".join(md) + "\n")


def _mean_e(per_image, group, paper=False):
    rs = [r for r in per_image if group == "all" or r["group"] == group]
    return float(np.mean([r["paper"]["error"] if paper else r["error"] for r in rs]))


def _figure7(out_dir, rows, plt):
    fig7 = [r for r in rows if r["table"] == "fig7"]
    if not fig7:
        return []
    labels = list(dict.fromkeys(r["label"] for r in fig7))
    fig, axes = plt.subplots(1, len(labels) + 1, figsize=(5 * (len(labels) + 1), 4), sharey=True)
    for ax, label in zip(axes, labels, strict=False):
        for name in dict.fromkeys(r["name"] for r in fig7):
            rs = sorted((r for r in fig7 if r["label"] == label and r["name"] == name), key=lambda r: r["spp"])
            ax.plot([r["spp"] for r in rs], [r["error"] for r in rs], lw=0.8)
        ax.axvline(0.33, color="k", lw=0.6, ls=":")
        ax.set_title(f"{label}: each line one image")
        ax.set_xlabel("samples per pixel")
    axes[0].set_ylabel("E (%)")
    ax = axes[-1]
    table = []
    for label in labels:
        means = []
        for target in FIG7_SPP:
            rs = [r for r in fig7 if r["label"] == label and r["target"] == target]
            means.append((float(np.mean([r["spp"] for r in rs])), float(np.mean([r["error"] for r in rs]))))
            table.append({"config": label, "target": target, "spp": means[-1][0], "error": means[-1][1]})
        ax.plot([m[0] for m in means], [m[1] for m in means], marker="o", label=label)
    ax.set_title("mean over the set")
    ax.set_xlabel("samples per pixel")
    ax.legend()
    common.save_figure(fig, out_dir / "figure7.png")
    plt.close(fig)
    md = ["## Figure 7: E versus samples per pixel", "", "![Figure 7](figure7.png)", ""]
    md.append(common.markdown_table(table, [("config", "config", ""), ("target", "target spp", ".1f"),
                                            ("spp", "mean spp", ".4f"), ("error", "mean E %", ".3f")]))
    return md + [""]


def _figure8(out_dir, panels, plt):
    if not panels:
        return []
    md = ["## Figure 8: reconstruction, error x10 and multigrid levels", "",
          "Levels: black is the finest (the 1:1 level), white the coarsest.", ""]
    for p in panels:
        fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
        for row, key in enumerate(("paper", "default")):
            img, err, levels, e, spp = p["panels"][key]
            axes[row, 0].imshow(np.clip(img, 0, 1), interpolation="nearest")
            axes[row, 0].set_title(f"{key}: reconstruction at {spp:.3f} spp (E {e:.2f}%)")
            axes[row, 1].imshow(np.clip(np.nan_to_num(err) * 10 / 3, 0, 1), cmap="gray", interpolation="nearest")
            axes[row, 1].set_title("error x10")
            finest = p["levels"] - 1
            axes[row, 2].imshow(finest - levels.astype(float), cmap="gray", vmin=0, vmax=finest,
                                interpolation="nearest")
            axes[row, 2].set_title("multigrid level (black = finest)")
            for ax in axes[row]:
                ax.set_axis_off()
        safe = p["name"].replace("/", "_").rsplit(".", 1)[0]
        common.save_figure(fig, out_dir / f"figure8_{safe}.png")
        plt.close(fig)
        md += [f"### {p['name']}", "", f"![{p['name']}](figure8_{safe}.png)", ""]
    return md
