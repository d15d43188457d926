"""Blender demo scenes through the engine's pipeline: export, BVH, rays per second, naive versus pyramid.

Per scene (``scene/demo.py``, built with ``bpy`` in this process, benchmarks.md section 4):

- export ms (``scene/export.py`` from the evaluated depsgraph, after Blender has evaluated it) and BVH build
  ms (``core/bvh.py``);
- rays per second on the camera's primary rays for the GLSL tracer, and on the same rays for Embree
  (``embreex``, instances flattened) and a Python loop over ``BVHTree.ray_cast`` (a subset of the rays, in a
  ``bpy`` subprocess; ``bench/rays.py``'s helpers);
- naive ms (one sample per output pixel) and, at several thresholds, pyramid ms, spp, E against the naive
  image (and PSNR), the speedup naive / pyramid and the overhead ratio ``pyramid ms / (spp x naive ms)``
  (1.0: the pyramid costs only the samples it takes), all in the same process on the same compiled shaders
  (after a warm-up render that lets llvmpipe compile; per threshold, naive and pyramid renders alternate
  ``--repeats`` times and the best of each is kept, so load changes on a shared machine hit both).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.config import PyramidConfig
from .common import (
    DEMO_SCENES,
    Progress,
    add_output_arguments,
    gl_renderer,
    markdown_table,
    pyplot,
    registered_extension,
    save_figure,
    scene_names,
    timed,
    timed_cpu,
    write_csv,
    write_json,
)

BENCH_NAME = "scene"
DEFAULT_THRESHOLDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


def add_arguments(parser):
    parser.add_argument("--scene", default="interior", help=f"one of {', '.join(DEMO_SCENES)}, or all")
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=300)
    parser.add_argument("--thresholds", default=",".join(str(t) for t in DEFAULT_THRESHOLDS),
                        help="comma-separated pyramid thresholds")
    parser.add_argument("--repeats", type=int, default=2, help="timed repeats per measurement (best is kept)")
    parser.add_argument("--no-ablation", dest="ablation", action="store_false",
                        help="skip the ablation (the default configuration without the geometry guide, and from "
                             "a coarser first level)")
    parser.add_argument("--work", action="store_true",
                        help="also count the BVH traversal steps of the samples each pyramid render takes, over "
                             "those of the naive render (a load-independent cost model; nested placement)")
    parser.add_argument("--bvhtree-rays", type=int, default=20000,
                        help="rays for the BVHTree.ray_cast Python loop (0 skips it)")
    parser.add_argument("--cycles", type=int, default=128, metavar="N",
                        help="FLIP against a Cycles reference of N samples, denoised, with the light paths Pyramid "
                             "models (benchmarks.md section 5; kept in .cache/fidelity/references); 0: none")
    parser.add_argument("--cache", metavar="DIR", default=None,
                        help="where the Cycles references are kept (default .cache/fidelity, as bench fidelity)")
    parser.add_argument("--converged", type=int, default=0, metavar="N",
                        help="also measure E against a converged render: the mean of N unfiltered naive renders "
                             "with other rays (0, the default, skips it; about N naive renders' time)")
    add_output_arguments(parser)


def measure_scene(name, args, progress) -> tuple[list[dict], dict]:
    import bpy

    from ..core.bvh import build_scene_bvh
    from ..engine.options import RenderOptions
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.scene import SceneSampler
    from ..scene import demo
    from ..scene.export import export_scene

    scene = demo.build(name, args.width, args.height)
    cycles = _cycles(scene, name, args.cycles, args.cache, progress)
    dg = bpy.context.evaluated_depsgraph_get()
    for inst in dg.object_instances:  # make Blender evaluate everything before the export is timed
        _ = inst.object.data
    data, export_ms = timed(lambda: export_scene(dg), args.repeats)
    bvh, bvh_ms = timed(lambda: build_scene_bvh(data.geometry(), origin=data.camera.position), args.repeats)
    progress.step(f"{name}: exported in {export_ms:.0f} ms, BVH in {bvh_ms:.0f} ms")
    options = RenderOptions.from_settings(scene.pyramid)
    sampler = SceneSampler(data, bvh=bvh, **options.sampler_options())
    pyramid = GPUPyramid(sampler, options.config)
    w, h = sampler.width, sampler.height
    thresholds = [float(t) for t in args.thresholds.split(",") if t.strip()]
    converged = _converged(data, bvh, options, w, h, args.converged)
    rows, naive_ms = _sweep(name, pyramid, w, h, thresholds, args.repeats, progress, converged=converged,
                            cycles=cycles)
    noise_e = _naive_noise(data, bvh, options, pyramid, w, h)
    if args.work:
        _step_work(rows, data, bvh, options, pyramid, thresholds, w, h)
    progress.step(f"{name}: naive {naive_ms:.0f} ms")
    ablation = []
    if args.ablation:
        for label, cfg, coarse in _variants(options.config):
            if cfg == options.config and coarse:
                v_rows = rows  # the main sweep
            else:
                own = None if coarse else SceneSampler(data, bvh=bvh, **{**options.sampler_options(),
                                                                          "coarse_indirect": False})
                variant = GPUPyramid(own or sampler, cfg)
                v_rows, _ = _sweep(name, variant, w, h, thresholds, args.repeats, progress, label)
                variant.release()
                if own is not None:
                    own.release()
            ablation.append(_best_at_e1(name, label, cfg, v_rows))
    pyramid.release()
    rays = _ray_rates(data, bvh, sampler, args, progress, name)
    sampler.release()
    info = {"scene": name, "width": w, "height": h, "export_ms": export_ms, "bvh_ms": bvh_ms,
            "triangles": data.triangle_count, "unique_triangles": data.unique_triangle_count,
            "instances": int(len(data.instance_mesh)), "meshes": len(data.meshes), "lights": len(data.lights),
            "naive_ms": naive_ms, "naive_noise_e": noise_e, "converged_renders": args.converged,
            "naive_error_converged": rows[0].get("naive_error_converged"),
            "naive_flip": rows[0].get("naive_flip"), "cycles_samples": args.cycles,
            "options": {k: v for k, v in options.__dict__.items() if k != "config"},
            "config": options.config.spec(), "ablation": ablation, **rays}
    best = _within_e1(rows)
    top = _best_at_e1(name, "", options.config, rows)
    if best:
        info.update(best_speedup_at_e1=top["speedup"], overhead_at_best=top["overhead"],
                    threshold_at_best=top["threshold"], spp_at_best=top["spp"], error_at_best=top["error"],
                    flip_at_best=next((r.get("flip") for r in rows if r["threshold"] == top["threshold"]), None))
    # The operating point: E <= 1% and overhead <= 1.3 (fixed per-frame costs weigh more at low spp).
    both = [r for r in best if r["overhead"] <= 1.3]
    if both:
        top = max(both, key=lambda r: r["speedup"])
        info.update(speedup_at_e1_overhead13=top["speedup"], threshold_at_e1_overhead13=top["threshold"],
                    overhead_at_e1_overhead13=top["overhead"], error_at_e1_overhead13=top["error"])
    both_cpu = [r for r in best if r["overhead_cpu"] <= 1.3]
    if both_cpu:
        top = max(both_cpu, key=lambda r: r["speedup_cpu"])
        info.update(cpu_speedup_at_e1_overhead13=top["speedup_cpu"], cpu_threshold_at_e1_overhead13=top["threshold"],
                    cpu_overhead_at_e1_overhead13=top["overhead_cpu"])
    return rows, info


def _variants(config):
    """The ablation (issue "geometry-guided pyramid"), as (label, configuration, whether the finer samples
    take the coarsest level's indirect light): the default configuration without the geometry guide (the
    method before it), without the light filter of the levels before the finest (the metric then sees their
    noise), with every sample tracing its own indirect light (samplers/scene.py: coarse_indirect), the
    default, and the default from a coarser first level (1/8), which the guide makes safe (a thin object
    the coarse level misses is sampled anyway)."""
    return [("no guide", config.replace(guide=False), True),
            ("no level filter", config.replace(filter_levels=False), True),
            ("no coarse indirect", config, False), ("default", config, True),
            ("start 8", config.replace(start=8), True)]


def _cycles(scene, name, samples, cache, progress):
    """The Cycles reference of demo scene ``name`` as built (its display image and coverage mask:
    bench/fidelity.py cycles_reference, named by a digest of the demo builders' source, kept in ``cache``
    or bench fidelity's), or None for 0 ``samples``."""
    if samples <= 0:
        return None
    import hashlib

    from ..scene import demo
    from .fidelity import CACHE, cycles_reference, to_display

    digest = hashlib.sha256(Path(demo.__file__).read_bytes()).hexdigest()[:16]
    ref, covered, ms = cycles_reference(scene, f"demo-{name}-{digest}", samples, cache or CACHE)
    progress.step(f"{name}: Cycles reference" + (f" {ms / 1000:.1f} s" if ms else " (cached)"), n=0)
    return to_display(ref), covered


def _sweep(name, pyramid, w, h, thresholds, repeats, progress, label="", converged=None, cycles=None):
    """Naive and pyramid renders per threshold: the rows (E, spp, ms, speedup, overhead; with a
    ``converged`` render, E of both against it; with ``cycles`` (:func:`_cycles`), FLIP of both against
    it) and the best naive ms. Naive and pyramid alternate, so a change of load on a shared machine hits
    both alike; each row keeps its own best naive time for its ratios."""
    from ..core.errors import error_e, psnr
    from .fidelity import covered_flip

    # Warm-up: llvmpipe compiles each program on its first use, and the naive pass of each configuration is
    # a program of its own (the guide's defines differ).
    pyramid.render_naive(w, h)
    pyramid.render(w, h, thresholds[0])
    naive, naive_ms = None, float("inf")
    rows = []
    for t in thresholds:
        row_naive, row_ms, res = float("inf"), float("inf"), None
        cpu_naive, cpu_ms = float("inf"), float("inf")
        for _ in range(max(1, repeats)):
            (img, _), ms, cpu = timed_cpu(lambda: pyramid.render_naive(w, h))
            row_naive, cpu_naive = min(row_naive, ms), min(cpu_naive, cpu)
            if naive is None:
                naive = img
            res_k, ms, cpu = timed_cpu(lambda t=t: pyramid.render(w, h, t))
            cpu_ms = min(cpu_ms, cpu)
            if ms < row_ms:
                row_ms, res = ms, res_k
        naive_ms = min(naive_ms, row_naive)
        e = error_e(res.image[..., :3], naive[..., :3])
        rows.append({"scene": name, "threshold": t, "spp": res.spp, "ms": row_ms, "error": e,
                     "psnr": psnr(res.image[..., :3], naive[..., :3]), "naive_ms": row_naive,
                     "speedup": row_naive / row_ms, "overhead": row_ms / (res.spp * row_naive),
                     "cpu_ms": cpu_ms, "naive_cpu_ms": cpu_naive, "speedup_cpu": cpu_naive / cpu_ms,
                     "overhead_cpu": cpu_ms / (res.spp * cpu_naive)})
        if converged is not None:
            rows[-1].update(error_converged=error_e(res.image[..., :3], converged),
                            naive_error_converged=error_e(naive[..., :3], converged))
        if cycles is not None:
            rows[-1].update(flip=covered_flip(*cycles, res.image)[0], naive_flip=covered_flip(*cycles, naive)[0])
        tag = f" ({label})" if label else ""
        progress.step(f"{name}{tag}: threshold {t:g}: {res.spp:.3f} spp, E {e:.3f}%, {row_naive / row_ms:.2f}x")
    return rows, naive_ms


def _within_e1(rows) -> list:
    """The rows with E <= 1% (the issues' operating point)."""
    return [r for r in rows if r["error"] <= 1.0]


def _best_at_e1(name, label, config, rows) -> dict:
    """One ablation row: the fastest threshold with E <= 1% (and the fewest samples with E <= 1%)."""
    out = {"scene": name, "variant": label, "start": config.start, "guide": config.guide}
    best = _within_e1(rows)
    if best:
        top = max(best, key=lambda r: r["speedup"])
        out.update(speedup=top["speedup"], threshold=top["threshold"], spp=top["spp"], error=top["error"],
                   overhead=top["overhead"], min_spp=min(r["spp"] for r in best))
    return out


def _converged(data, bvh, options, w, h, renders: int):
    """The mean of ``renders`` unfiltered naive renders (H, W, 3), each with its own pattern seed, or None
    for 0: an estimate of the converged image whose noise falls as 1/sqrt(renders), so that E against it
    tells how close a render is to the truth, not how like one noisy naive render it is."""
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.scene import SceneSampler

    if renders <= 0:
        return None
    total = np.zeros((h, w, 3), np.float64)
    for i in range(renders):
        s = SceneSampler(data, bvh=bvh, seed=1000 + i, **options.sampler_options())
        p = GPUPyramid(s, options.config)
        try:
            p.denoise_steps = ()  # unbiased: the filter's bias would stay in any mean of filtered renders
            total += p.render_naive(w, h)[0][..., :3]
        finally:
            p.release()
            s.release()
    return (total / renders).astype(np.float32)


def _naive_noise(data, bvh, options, pyramid, w, h) -> float:
    """E between the naive render and another naive render as valid as it: the same scene with the next
    pattern seed (every sample's ray directions rotated anew). It is the part of E that the naive image's own
    noise accounts for: a render as close to the truth as the naive one, but with other rays, has about
    this E against it. (Where the rays are decorrelated between pixels, the light filter leaves some noise
    in both; with the shared pattern it is the difference of their ghost copies.)"""
    from ..core.errors import error_e
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.scene import SceneSampler

    other = SceneSampler(data, bvh=bvh, seed=pyramid.sampler.sampler.seed + 1, **options.sampler_options())
    op = GPUPyramid(other, options.config)
    try:
        image, _ = op.render_naive(w, h)
    finally:
        op.release()
        other.release()
    naive, _ = pyramid.render_naive(w, h)
    return error_e(image[..., :3], naive[..., :3])


def _step_work(rows, data, bvh, options, pyramid, thresholds, w, h):
    """Per row: ``work`` = the BVH traversal steps of the samples the pyramid took (every level) over the
    naive render's, and ``hardness`` = work / spp: how much costlier than the average pixel the pixels the
    pyramid samples are (the overhead ratio a pyramid whose passes were free would have, if time went as
    traversal steps). Nested placement: every sample sits on an output pixel centre."""
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.scene import SceneSampler

    if options.config.placement != "nested":
        return
    counter = SceneSampler(data, bvh=bvh, count_steps=True, **options.sampler_options())
    cp = GPUPyramid(counter, options.config)
    try:
        steps = cp.render_naive(w, h)[0][..., 0].astype(np.float64)
    finally:
        cp.release()
        counter.release()
    total = float(steps.sum())
    for row, t in zip(rows, thresholds, strict=True):
        res = pyramid.render(w, h, t, keep_levels=True)
        work = 0.0
        for lv in res.levels:
            ii, jj = np.nonzero(lv.sampled)
            k = int(lv.level.spacing)
            work += float(steps[ii * k, jj * k].sum())
        row["work"] = work / total
        row["hardness"] = row["work"] / res.spp


def _ray_rates(data, bvh, sampler, args, progress, name) -> dict:
    """Primary rays of the camera through the GLSL tracer, Embree and BVHTree.ray_cast (same rays)."""
    from embreex import mesh_construction, rtcore_scene

    from .rays import flatten, run_bvhtree

    cam = data.camera
    w, h = sampler.width, sampler.height
    y, x = np.mgrid[0:h, 0:w]
    o_rel, d, length = cam.rays((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32),
                                cam.position)
    origins = o_rel.astype(np.float64) + cam.position
    tracer = sampler.tracer
    warm = tracer.upload_rays(origins[:64], d[:64], 0.0, length[:64])
    tracer.dispatch(warm)
    tracer.release_batch(warm)
    batch = tracer.upload_rays(origins, d, 0.0, length)
    glsl_ms = min(tracer.dispatch(batch) for _ in range(max(1, args.repeats)))
    hits = tracer.read(batch)
    tracer.release_batch(batch)
    verts, tris, _ = flatten(data.geometry(), cam.position)
    out = {"rays": int(len(d)), "glsl_ms": glsl_ms, "glsl_rays_per_s": len(d) / glsl_ms * 1e3,
           "hit_fraction": float(np.isfinite(hits["t"]).mean())}
    if len(tris):
        es = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(es, verts, tris)
        es.run(o_rel[:1], d[:1])  # builds
        _, embree_ms = timed(lambda: es.run(o_rel, d, dists=length), args.repeats)
        out.update(embree_ms=embree_ms, embree_rays_per_s=len(d) / embree_ms * 1e3)
        if args.bvhtree_rays > 0:
            rng = np.random.default_rng(5)
            pick = np.sort(rng.choice(len(d), size=min(args.bvhtree_rays, len(d)), replace=False))
            bt = run_bvhtree(verts, tris, o_rel[pick], d[pick])
            cast_ms = float(bt["cast_s"]) * 1000.0
            out.update(bvhtree_rays=int(len(pick)), bvhtree_ms=cast_ms, bvhtree_rays_per_s=len(pick) / cast_ms * 1e3)
    progress.step(f"{name}: rays {out['glsl_rays_per_s'] / 1e6:.2f} M/s GLSL")
    return out


def run(args) -> int:
    names = scene_names(args.scene)
    thresholds = [t for t in args.thresholds.split(",") if t.strip()]
    # The default's sweep, then those of _variants' other configurations (one of them is the default).
    sweeps = 1 + (len(_variants(PyramidConfig())) - 1 if args.ablation else 0)
    progress = Progress(len(names) * (sweeps * len(thresholds) + 3), "bench scene")
    rows, infos = [], []
    with registered_extension():
        for n in names:
            r, info = measure_scene(n, args, progress)
            rows += r
            infos.append(info)
    payload = {"bench": BENCH_NAME, "gl_renderer": gl_renderer(), "config": infos[0]["config"],
               "resolution": [args.width, args.height], "scenes": infos, "rows": rows}
    for info in infos:
        print(f"{info['scene']}: export {info['export_ms']:.0f} ms, BVH {info['bvh_ms']:.0f} ms, "
              f"{info['triangles']} triangles, naive {info['naive_ms']:.0f} ms, GLSL "
              f"{info['glsl_rays_per_s'] / 1e6:.2f} Mrays/s, Embree {info.get('embree_rays_per_s', 0) / 1e6:.2f} "
              f"Mrays/s, BVHTree {info.get('bvhtree_rays_per_s', 0) / 1e3:.1f} krays/s, E naive vs naive with "
              f"other rays {info['naive_noise_e']:.3f}%")
    print(markdown_table(rows, _COLUMNS))
    ablation = [a for info in infos for a in info["ablation"]]
    if ablation:
        print(markdown_table(ablation, _ABLATION_COLUMNS))
    if args.json:
        write_json(args.json, payload)
    if args.report:
        _report(Path(args.report), payload)
    return 0


_COLUMNS = [("scene", "scene", ""), ("threshold", "threshold", ".3g"), ("spp", "spp", ".3f"),
            ("ms", "ms", ".0f"), ("naive_ms", "naive ms", ".0f"), ("error", "E (%)", ".3f"),
            ("psnr", "PSNR", ".1f"), ("speedup", "speedup", ".2f"), ("overhead", "ms/(spp x naive)", ".2f"),
            ("speedup_cpu", "speedup (CPU time)", ".2f"), ("overhead_cpu", "overhead (CPU time)", ".2f"),
            ("work", "step work", ".3f"), ("hardness", "work / spp", ".2f"),
            ("flip", "FLIP vs Cycles", ".3f"), ("error_converged", "E vs converged (%)", ".3f"),
            ("naive_error_converged", "naive E vs converged (%)", ".3f")]


_ABLATION_COLUMNS = [("scene", "scene", ""), ("variant", "configuration", ""),
                     ("speedup", "best speedup at E<=1%", ".2f"), ("threshold", "at threshold", ".3g"),
                     ("spp", "spp there", ".4f"), ("error", "E there (%)", ".3f"),
                     ("overhead", "ms/(spp x naive) there", ".2f"), ("min_spp", "fewest spp at E<=1%", ".4f")]


def _report(folder: Path, payload: dict):
    from .common import atomic_write

    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "scene.csv", payload["rows"])
    write_csv(folder / "scene_summary.csv", [{k: v for k, v in i.items() if not isinstance(v, dict)}
                                             for i in payload["scenes"]])
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for info in payload["scenes"]:
        rs = sorted((r for r in payload["rows"] if r["scene"] == info["scene"]), key=lambda r: r["error"])
        line, = ax.plot([r["error"] for r in rs], [r["ms"] for r in rs], "o-", label=f"{info['scene']} pyramid")
        ax.axhline(info["naive_ms"], color=line.get_color(), ls="--", lw=0.8, label=f"{info['scene']} naive")
    ax.set_xlabel("E against the naive image (%)")
    ax.set_ylabel("ms per frame")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.set_title("Blender scenes: speed versus error")
    save_figure(fig, folder / "scene_ms_vs_error.png")
    plt.close(fig)
    lines = [f"# Blender demo scenes ({payload['gl_renderer']})", "",
             f"Resolution {payload['resolution'][0]}x{payload['resolution'][1]}; naive and pyramid timed in the "
             "same process on the same compiled shaders, alternating (best of the repeats). Wall-clock ratios "
             "swing with the load of other processes on a shared machine; the CPU-time columns count only "
             "this process's threads (llvmpipe renders on them). `E naive vs naive, other rays`: E between "
             "the naive image and a naive render with the next pattern seed (other ray directions), the part "
             "of E that the naive image's own noise accounts for. `FLIP vs Cycles` (`--cycles N`, "
             "benchmarks.md section 5): FLIP against Cycles at N samples, denoised, with the light paths "
             "Pyramid models, over the pixels the geometry covers: how far each image is from the one the "
             "user will finally render.", ""]
    summary_cols = [("scene", "scene", ""), ("triangles", "triangles", ""), ("instances", "instances", ""),
                    ("export_ms", "export ms", ".0f"), ("bvh_ms", "BVH ms", ".0f"),
                    ("glsl_rays_per_s", "GLSL rays/s", ".3g"), ("embree_rays_per_s", "Embree rays/s", ".3g"),
                    ("bvhtree_rays_per_s", "BVHTree rays/s", ".3g"), ("naive_ms", "naive ms", ".0f"),
                    ("naive_noise_e", "E naive vs naive, other rays (%)", ".3f"),
                    ("naive_flip", "naive FLIP vs Cycles", ".3f"),
                    ("best_speedup_at_e1", "best speedup at E<=1%", ".2f"), ("flip_at_best", "FLIP there", ".3f"),
                    ("overhead_at_best", "overhead there", ".2f"),
                    ("speedup_at_e1_overhead13", "best speedup at E<=1%, overhead<=1.3", ".2f"),
                    ("cpu_speedup_at_e1_overhead13", "same, CPU time", ".2f")]
    lines += [markdown_table(payload["scenes"], summary_cols), "", markdown_table(payload["rows"], _COLUMNS), ""]
    ablation = [a for info in payload["scenes"] for a in info.get("ablation", [])]
    if ablation:
        lines += ["## Ablation", "",
                  "Each configuration swept over the same thresholds against the same naive render: which change "
                  "buys how much. `no guide` is the method before the geometry guide; `no level filter` "
                  "filters the light of the finest level only (where the scene's rays are decorrelated), so "
                  "the metric sees the coarser levels' noise; `start 8` starts "
                  "from 1/8 resolution, which the guide makes safe (geometry the coarse level misses is sampled "
                  "all the same).", "", markdown_table(ablation, _ABLATION_COLUMNS), ""]
    if any("work" in r for r in payload["rows"]):
        lines += ["`step work` (`--work`): the BVH traversal steps of every ray of the samples the pyramid took, "
                  "over those of the naive render (counted by the same shaders compiled with BVH_COUNT_STEPS). "
                  "`work / spp`: how much costlier than the average pixel the pixels the pyramid samples are "
                  "(edges and shadow boundaries); it is the overhead ratio a pyramid whose own passes cost "
                  "nothing would have if time went as traversal steps, so the measured overhead ratio cannot "
                  "be expected below it.", ""]
    if any("error_converged" in r for r in payload["rows"]):
        n = payload["scenes"][0]["converged_renders"]
        lines += [f"`E vs converged` (`--converged {n}`): E against the mean of {n} unfiltered naive renders "
                  "with other rays (its own noise about 1/sqrt({n}) of one render's), for the pyramid and for "
                  "the naive render: how close each is to the truth, where E against the naive image also "
                  "counts the naive image's own noise.".replace("{n}", str(n)), ""]
    lines += ["![ms versus E](scene_ms_vs_error.png)", ""]
    atomic_write(folder / "scene.md", "\n".join(lines))
