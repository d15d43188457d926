"""Fidelity against Cycles on scenes made by others (benchmarks.md section 5).

    bin/pyramid bench fidelity [--scenes DIR] [--only NAME,...] [--width 400 --height 300] [--samples 128]
                               [--cache DIR] [--json PATH] [--report DIR]

For each .blend (those in ``--scenes``, else the embedded corpus of ``bench/fidelity_corpus.py``, one scene
per feature group, built with ``bpy`` into the cache folder): the scene's own camera (or one that frames the
visible geometry) and lights (or one sun where nothing lights the scene), at 400x300, opaque film, view
transform Standard, look None. Cycles renders the reference (CPU, 128 samples, denoised, at most 4 bounces:
1 diffuse, 1 glossy, 4 transmission) and, with a transparent film, the coverage mask (alpha > 0.5); both
are cached by the file's content and the settings. The Pyramid renders it with the scene's settings,
naive (every pixel sampled) and at its threshold, in this process. FLIP (``core/flip.py``, which agrees
with flip-evaluator's LDR FLIP to 1e-4 per pixel) between the Cycles reference and each Pyramid image,
both through the sRGB curve, averaged over the covered pixels; beside it the pyramid's spp and speedup over
naive, the warnings the export gave (what it did not evaluate) and a picture per scene: Cycles, Pyramid and
the FLIP map. Goal (issue 12): mean at most 0.10, no scene above 0.25.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import time
from pathlib import Path

import numpy as np

from .common import (
    Progress,
    add_output_arguments,
    atomic_write,
    gl_renderer,
    markdown_table,
    pyplot,
    registered_extension,
    save_figure,
    write_csv,
    write_json,
    write_png,
)

BENCH_NAME = "fidelity"
GOAL_MEAN, GOAL_WORST = 0.10, 0.25
ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / ".cache" / "fidelity"  # the corpus and the Cycles references
CYCLES = {"max_bounces": 4, "diffuse_bounces": 1, "glossy_bounces": 1, "transmission_bounces": 4}
MASK_SAMPLES = 8  # the coverage render only needs alpha
REPEATS = 2  # timed renders of each kind after the warm-up (the faster is kept)


def add_arguments(parser):
    parser.add_argument("--scenes", metavar="DIR", help="a folder of .blend files (default: the embedded corpus)")
    parser.add_argument("--only", metavar="NAMES", help="comma-separated scene names (file stems) to run")
    parser.add_argument("--width", type=int, default=400)
    parser.add_argument("--height", type=int, default=300)
    parser.add_argument("--samples", type=int, default=128, help="Cycles samples of the reference (default 128)")
    parser.add_argument("--cache", metavar="DIR", default=str(CACHE),
                        help="where the corpus and the Cycles references are kept (default .cache/fidelity)")
    add_output_arguments(parser)


def _scene_files(args) -> list[Path]:
    only = [n.strip() for n in (args.only or "").split(",") if n.strip()]
    if args.scenes:
        folder = Path(args.scenes)
        if not folder.is_dir():
            raise SystemExit(f"bench fidelity: --scenes {folder} is not a folder")
        files = sorted(folder.glob("*.blend"))
        if only:
            files = [f for f in files if f.stem in only]
        if not files:
            raise SystemExit(f"bench fidelity: no .blend files in {folder}" + (f" named {only}" if only else ""))
        return files
    from .fidelity_corpus import SCENES, build_corpus

    unknown = [n for n in only if n not in SCENES]
    if unknown:
        raise SystemExit(f"bench fidelity: unknown corpus scene(s) {unknown}: use {', '.join(SCENES)}")
    # The corpus as the builder's code makes it now: kept under that code's digest, so a changed builder
    # builds its scenes anew (and the references follow their files' digests).
    code = Path(__file__).with_name("fidelity_corpus.py").read_bytes()
    folder = Path(args.cache) / "corpus" / hashlib.sha256(code).hexdigest()[:12]
    names = only or list(SCENES)
    missing = [n for n in names if not (folder / f"{n}.blend").is_file()]
    if missing:
        for stale in folder.parent.glob("*"):  # what earlier builders made
            if stale.is_dir() and stale != folder:
                shutil.rmtree(stale)
            elif stale.is_file():
                stale.unlink()
        build_corpus(folder, missing)
    return [folder / f"{n}.blend" for n in names]


def _frame_camera(scene):
    """A camera that frames the visible geometry, when the scene has none: looking down at 20 degrees
    from -Y at the bounding sphere of the mesh objects."""
    import bpy
    from mathutils import Vector

    points = [obj.matrix_world @ Vector(c) for obj in scene.objects if obj.type == "MESH" and obj.visible_get()
              for c in obj.bound_box]
    if not points:
        return False
    lo = Vector((min(p.x for p in points), min(p.y for p in points), min(p.z for p in points)))
    hi = Vector((max(p.x for p in points), max(p.y for p in points), max(p.z for p in points)))
    centre, radius = (lo + hi) / 2, max((hi - lo).length / 2, 1e-3)
    data = bpy.data.cameras.new("FidelityCamera")
    cam = bpy.data.objects.new("FidelityCamera", data)
    scene.collection.objects.link(cam)
    half = min(data.angle_x, data.angle_y) / 2
    distance = radius / math.sin(half)
    direction = Vector((0.0, -math.cos(math.radians(20)), math.sin(math.radians(20))))
    cam.location = centre + direction * distance
    cam.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    data.clip_end = max(data.clip_end, 4 * distance)
    scene.camera = cam
    return True


def _lit(scene) -> bool:
    """Whether anything lights the scene: a light, emission, or a world that is not black."""
    if any(obj.type == "LIGHT" for obj in scene.objects):
        return True
    world = scene.world
    if world is None:
        return False
    if world.use_nodes and world.node_tree is not None:
        bg = next((n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground"), None)
        if bg is not None:
            return bg.inputs["Strength"].default_value > 0 and (
                bg.inputs["Color"].is_linked or max(bg.inputs["Color"].default_value[:3]) > 0)
        return True
    return max(world.color) > 0


def _prepare(scene, w, h) -> list[str]:
    """The protocol's settings on the open file (never saved); what was added, as notes."""
    import bpy

    notes = []
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    scene.render.film_transparent = False
    scene.render.use_border = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0
    if scene.camera is None:
        if not _frame_camera(scene):
            raise ValueError("nothing to render: no camera and no visible mesh")
        notes.append("no camera: one frames the visible geometry")
    if not _lit(scene):
        data = bpy.data.lights.new("FidelitySun", "SUN")
        data.energy = 3.0
        sun = bpy.data.objects.new("FidelitySun", data)
        sun.rotation_euler = (0.6, 0.2, 0.8)
        scene.collection.objects.link(sun)
        notes.append("nothing lit the scene: one sun added")
    return notes


def _read_exr(path) -> np.ndarray:
    import bpy

    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        px = np.empty(w * h * 4, np.float32)
        image.pixels.foreach_get(px)
        return px.reshape(h, w, 4)
    finally:
        bpy.data.images.remove(image)


def _cycles_render(scene, path, samples, denoise, transparent):
    import bpy

    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = samples
    cy.use_denoising = denoise
    for key, value in CYCLES.items():
        setattr(cy, key, value)
    scene.render.film_transparent = transparent
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    scene.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return (time.perf_counter() - t0) * 1000.0


def cycles_reference(scene, name: str, samples: int, cache) -> tuple[np.ndarray, np.ndarray, float | None]:
    """The Cycles reference of ``scene`` as it is set up (benchmarks.md section 5; ``samples``, denoised),
    kept in ``cache``/references under ``name`` (which names what the scene is: the caller's digest of it)
    with the resolution, the samples and Blender's version: (h, w, 3) linear, the coverage mask (h, w) and
    the reference's render ms (None when it came from the cache)."""
    import bpy

    r = scene.render
    w, h = r.resolution_x * r.resolution_percentage // 100, r.resolution_y * r.resolution_percentage // 100
    key = f"{name}-{w}x{h}-{samples}-{bpy.app.version_string}"
    folder = Path(cache) / "references"
    folder.mkdir(parents=True, exist_ok=True)
    ref_path, mask_path = folder / f"{key}.exr", folder / f"{key}-mask.npy"
    ms = None
    engine = scene.render.engine
    if not ref_path.is_file() or not mask_path.is_file():
        tmp, tmp_mask = folder / f".{key}.exr", folder / f".{key}-mask.exr"
        ms = _cycles_render(scene, tmp, samples, True, False)
        _cycles_render(scene, tmp_mask, MASK_SAMPLES, False, True)
        np.save(mask_path, _read_exr(tmp_mask)[..., 3] > 0.5)
        tmp_mask.unlink()
        tmp.replace(ref_path)  # last: a reference on disk always has its mask
        scene.render.film_transparent = False
    scene.render.engine = engine
    return _read_exr(ref_path)[..., :3], np.load(mask_path), ms


def to_display(linear: np.ndarray) -> np.ndarray:
    """Scene-linear colour as the Standard view transform shows it, in [0, 1] (what FLIP compares)."""
    from ..core.colour import linear_to_srgb

    return np.clip(linear_to_srgb(np.clip(linear, 0.0, None)), 0.0, 1.0)


def covered_flip(ref_display: np.ndarray, covered: np.ndarray, linear: np.ndarray) -> tuple[float, np.ndarray]:
    """FLIP of scene-linear ``linear`` against the display-encoded reference over its ``covered`` pixels
    (benchmarks.md section 5; NaN where none is covered), and the FLIP map."""
    from ..core.flip import flip_map

    fmap = flip_map(ref_display, to_display(linear[..., :3]))
    return (float(fmap[covered].mean()) if covered.any() else float("nan")), fmap


def measure(blend: Path, args, progress) -> dict:
    import bpy

    from ..engine.options import RenderOptions
    from ..gpu.pyramid import GPUPyramid
    from ..samplers.scene import SceneSampler
    from ..scene.export import export_scene

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    added = _prepare(scene, args.width, args.height)
    digest = hashlib.sha256(blend.read_bytes()).hexdigest()[:16]
    ref, covered, cycles_ms = cycles_reference(scene, f"{blend.stem}-{digest}", args.samples, args.cache)
    progress.step(f"{blend.stem}: Cycles reference" + (f" {cycles_ms / 1000:.1f} s" if cycles_ms else " (cached)"))
    t0 = time.perf_counter()
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    options = RenderOptions.from_settings(scene.pyramid)
    sampler = SceneSampler(data, **options.sampler_options())
    pyramid = GPUPyramid(sampler, options.config)
    w, h = sampler.width, sampler.height
    try:
        prepare_ms = (time.perf_counter() - t0) * 1000.0
        # A first render of each at full size (llvmpipe compiles each program variant on its first use, the
        # scene's buffers are uploaded), then the two timed alternately, the faster of REPEATS kept.
        pyramid.render_naive(w, h)
        pyramid.render(w, h, options.threshold)
        naive_ms = pyramid_ms = math.inf
        for _ in range(REPEATS):
            naive, ms = pyramid.render_naive(w, h)
            naive_ms = min(naive_ms, ms)
            attempt = pyramid.render(w, h, options.threshold)
            if attempt.timings_ms["total"] < pyramid_ms:
                res, pyramid_ms = attempt, attempt.timings_ms["total"]
    finally:
        pyramid.release()
        sampler.release()
    ref_s = to_display(ref)
    images = {"pyramid": res.image[..., :3], "naive": naive[..., :3]}
    flips, maps = {}, {}
    for key, img in images.items():
        flips[key], maps[key] = covered_flip(ref_s, covered, img)
    progress.step(f"{blend.stem}: FLIP {flips['pyramid']:.3f} (naive {flips['naive']:.3f})")
    row = {"scene": blend.stem, "flip": flips["pyramid"], "flip_naive": flips["naive"],
           "covered": float(covered.mean()), "spp": res.spp, "threshold": options.threshold,
           "pyramid_ms": pyramid_ms, "naive_ms": naive_ms, "speedup": naive_ms / pyramid_ms,
           "prepare_ms": prepare_ms, "cycles_ms": cycles_ms,
           "indirect": options.indirect, "warnings": list(data.warnings), "added": added}
    row["_images"] = (ref_s, to_display(images["pyramid"]), maps["pyramid"], covered)
    return row


def run(args) -> int:
    if args.width < 8 or args.height < 8 or args.samples < 1:
        raise SystemExit("bench fidelity: --width and --height must be at least 8, --samples at least 1")
    with registered_extension():
        files = _scene_files(args)
        progress = Progress(2 * len(files), "bench fidelity")
        rows = []
        for blend in files:
            try:
                rows.append(measure(blend, args, progress))
            except (ValueError, RuntimeError) as exc:
                progress.step(f"{blend.stem}: failed ({exc})", n=2)
                rows.append({"scene": blend.stem, "error_message": str(exc), "flip": None})
    done = [r for r in rows if r.get("flip") is not None and math.isfinite(r["flip"])]
    summary = {
        "scenes": len(rows), "rendered": len(done),
        "mean_flip": float(np.mean([r["flip"] for r in done])) if done else None,
        "worst_flip": float(max(r["flip"] for r in done)) if done else None,
        "worst_scene": max(done, key=lambda r: r["flip"])["scene"] if done else None,
        "mean_flip_naive": float(np.mean([r["flip_naive"] for r in done])) if done else None,
        "goal": {"mean": GOAL_MEAN, "worst": GOAL_WORST},
    }
    payload = {"bench": BENCH_NAME, "gl_renderer": gl_renderer(),
               "config": {"width": args.width, "height": args.height, "samples": args.samples,
                          "scenes": args.scenes or "embedded corpus", "cycles": CYCLES},
               "rows": [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows], "summary": summary}
    if args.json:
        write_json(args.json, payload)
    if args.report:
        _report(Path(args.report), payload, rows)
    for r in rows:
        if r.get("flip") is None:
            print(f"{r['scene']}: failed: {r['error_message']}")
        else:
            print(f"{r['scene']}: FLIP {r['flip']:.3f} (naive {r['flip_naive']:.3f}), {r['spp']:.3f} spp, "
                  f"{r['speedup']:.2f}x over naive, {len(r['warnings'])} warning(s)")
    if done:
        print(f"mean FLIP {summary['mean_flip']:.3f} (goal <= {GOAL_MEAN}), worst {summary['worst_flip']:.3f} "
              f"({summary['worst_scene']}; goal <= {GOAL_WORST}) over {len(done)} of {len(rows)} scenes")
    return 0


def _picture(ref, img, fmap, covered) -> np.ndarray:
    """Cycles | Pyramid | FLIP map (uncovered pixels dimmed), top row first, uint8."""
    heat = np.stack([fmap, fmap, fmap], -1) * np.where(covered, 1.0, 0.3)[..., None]
    strip = np.concatenate([ref, img, heat], 1)[::-1]
    return (np.clip(strip, 0, 1) * 255 + 0.5).astype(np.uint8)


def _report(folder: Path, payload: dict, rows: list[dict]):
    folder.mkdir(parents=True, exist_ok=True)
    table = payload["rows"]
    write_csv(folder / "fidelity.csv", [{k: v for k, v in r.items() if k not in ("warnings", "added")}
                                        for r in table])
    for r in rows:
        if "_images" in r:
            write_png(folder / f"{r['scene']}.png", _picture(*r["_images"]))
    done = [r for r in table if r.get("flip") is not None]
    if done:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.0, 3.2))
        x = np.arange(len(done))
        ax.bar(x - 0.2, [r["flip"] for r in done], 0.4, label="Pyramid (its threshold)")
        ax.bar(x + 0.2, [r["flip_naive"] for r in done], 0.4, label="Pyramid naive")
        ax.axhline(GOAL_WORST, color="k", ls="--", lw=0.8, label=f"worst-scene goal {GOAL_WORST}")
        ax.axhline(GOAL_MEAN, color="k", ls=":", lw=0.8, label=f"mean goal {GOAL_MEAN}")
        ax.set_xticks(x, [r["scene"] for r in done], rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("FLIP against Cycles (covered pixels)")
        ax.legend(fontsize=7)
        save_figure(fig, folder / "fidelity.png")
        plt.close(fig)
    s = payload["summary"]
    cols = [("scene", "scene", ""), ("flip", "FLIP", ".3f"), ("flip_naive", "FLIP naive", ".3f"),
            ("covered", "covered", ".2f"), ("spp", "spp", ".3f"), ("speedup", "speedup over naive", ".2f"),
            ("pyramid_ms", "pyramid ms", ".0f"), ("naive_ms", "naive ms", ".0f"), ("cycles_ms", "Cycles ms", ".0f")]
    lines = [f"# Fidelity against Cycles ({payload['gl_renderer']})", "",
             f"{payload['config']['width']}x{payload['config']['height']}, Cycles {payload['config']['samples']} "
             "samples denoised (1 diffuse, 1 glossy, 4 transmission bounces); FLIP over the pixels the geometry "
             "covers. Cycles ms is blank where the reference came from the cache.", ""]
    if s["mean_flip"] is not None:
        lines += [f"Mean FLIP **{s['mean_flip']:.3f}** (goal at most {GOAL_MEAN}), worst **{s['worst_flip']:.3f}** "
                  f"({s['worst_scene']}; goal at most {GOAL_WORST}), over {s['rendered']} of {s['scenes']} scenes.", ""]
    lines += [markdown_table(table, cols), ""]
    if done:
        lines += ["![FLIP per scene](fidelity.png)", ""]
    for r in table:
        lines.append(f"## {r['scene']}")
        if r.get("flip") is None:
            lines += ["", f"Failed: {r['error_message']}", ""]
            continue
        lines += ["", f"![{r['scene']}: Cycles, Pyramid, FLIP]({r['scene']}.png)", ""]
        for note in r["added"] + r["warnings"]:
            lines.append(f"- {note}")
        lines.append("")
    atomic_write(folder / "fidelity.md", "\n".join(lines))
