"""Render a scene's camera with the PYRAMID engine in background Blender, as a user would.

    bin/pyramid render [--scene NAME|FILE.blend] [--out DIR] [--config SPEC] [--naive]
                       [--threshold T | --target-spp S] [--width W --height H] [--report]

The extension zip is built (``bin/pyramid build``) when missing or older than its sources and installed into
an isolated Blender user folder (``.cache/blender-home``) with ``bpy.ops.extensions.package_install_files``;
then a background Blender (the ``bpy`` module) loads the scene, selects the engine and renders with
``bpy.ops.render.render``. Written to ``--out``: ``image.png`` (sRGB), ``levels.png`` (the level each pixel
came from), ``mask.png`` (white where the pixel is its own sample), ``passes.exr`` (multilayer: every pass)
and ``summary.json``. With ``--report`` it also renders the naive image and a few thresholds in the same
Blender process and writes ``error.png`` (the error map against the naive render), ``report.md``,
``sweep.csv`` and ``speed_error.png``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..core.colour import srgb8, unorm8

COMMAND_NAME = "render"
ROOT = Path(__file__).resolve().parents[1]
HOME = ROOT / ".cache" / "blender-home"
EXTENSION = "bl_ext.user_default.pyramid"
LEVEL_COLOURS = np.array([[48, 18, 59], [70, 107, 227], [40, 188, 235], [164, 252, 60], [251, 185, 56],
                          [216, 55, 6]], np.uint8)  # coarsest first
REPORT_THRESHOLDS = (0.25, 1.0, 4.0)
CYCLES_SAMPLES = 128  # the report's Cycles reference (benchmarks.md section 5), denoised
CYCLES_SWEEP = (1, 4, 16)  # Cycles with OpenImageDenoise at these samples, timed against the pyramid
SETTABLE = ("start", "metric", "stencil")  # the config fields stored as scene settings


def add_arguments(parser):
    parser.add_argument("--scene", default="interior",
                        help="a built-in demo scene (interior, outdoor, highpoly), a .blend file, or one of the "
                             "paper's renderers (mandelbrot, aurora)")
    parser.add_argument("--frame", type=int, default=30,
                        help="mandelbrot / aurora: the frame of the benchmark path (default 30)")
    parser.add_argument("--out", default=str(ROOT / "out" / "render"), help="output folder (default out/render)")
    add_settings_arguments(parser)
    parser.add_argument("--width", type=int, default=None, help="output width (demo scenes: 640)")
    parser.add_argument("--height", type=int, default=None, help="output height (demo scenes: 400)")
    parser.add_argument("--report", action="store_true",
                        help="also render the naive image and a threshold sweep (error map, speed-versus-error report)")
    parser.add_argument("--cycles-samples", type=int, default=CYCLES_SAMPLES,
                        help=f"with --report: the samples of the Cycles reference that FLIP is measured against, "
                             f"with the light paths Pyramid models (default {CYCLES_SAMPLES}; 0: no comparison)")
    parser.add_argument("--timeout", type=float, default=1800, help="seconds Blender may take (default 1800)")
    parser.add_argument("--blender-home", default=str(HOME),
                        help="isolated Blender user folder to install the extension into (default .cache/blender-home)")


def add_settings_arguments(parser):
    """The Pyramid settings a command line may give (read by :func:`settings_from_args`): ``render`` and
    ``farm bundle`` take the same ones."""
    parser.add_argument("--config", default=None,
                        help="pyramid configuration: default | paper, then start=, metric=, stencil= changes")
    parser.add_argument("--naive", action="store_true", help="one sample per output pixel instead")
    parser.add_argument("--threshold", type=float, default=None, help="refinement threshold (default: the scene's)")
    parser.add_argument("--target-spp", type=float, default=None, help="search the threshold for this spp")
    parser.add_argument("--indirect", choices=("none", "ao", "diffuse"), default=None,
                        help="the expensive channel (default: the scene's)")
    parser.add_argument("--samples", type=int, default=None, help="indirect rays per sample (default: the scene's)")


def run(args) -> int:
    from ..samplers.procedural import SCENES

    if args.scene in SCENES:
        return _run_procedural(args)
    try:
        # Every render of the job (the warm-ups, the naive render, the sweep, the main one) is the same still
        # frame: each is measured from scratch, not from the samples of the render before it.
        settings = {**settings_from_args(args), "reuse_frames": False}
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        home = ensure_installed(home=Path(args.blender_home), log=_log)
        renders = [{"name": "passes", "settings": {}}]
        if args.report:
            # Compile first (small warm-up renders), so the timings compare rendering, not shader compiles.
            # The main render goes last, so that every timed render is warm (first full-size renders pay for
            # allocations and caches that the small warm-ups do not touch).
            renders = [{"name": "warmup_naive", "settings": {"naive": True}, "percentage": 10},
                       {"name": "warmup_pyramid", "settings": {}, "percentage": 10},
                       {"name": "naive", "settings": {"naive": True}},
                       *({"name": f"sweep_{t:g}", "settings": {"naive": False, "mode": "threshold", "threshold": t}}
                         for t in REPORT_THRESHOLDS),
                       *renders, *cycles_renders(args.cycles_samples)]
        with tempfile.TemporaryDirectory(prefix=".render-", dir=out) as tmp:
            job = run_blender_job(args.scene, settings, renders, Path(tmp), home, width=args.width,
                                  height=args.height, timeout=args.timeout)
            write_outputs(job, Path(tmp), out, scene=args.scene, report=args.report,
                          cycles_samples=args.cycles_samples)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"render failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out}/image.png, levels.png, mask.png, passes.exr, summary.json"
          + (", error.png, report.md, sweep.csv, speed_error.png" if args.report else ""))
    return 0


def cycles_renders(samples: int) -> list:
    """The job's Cycles renders for the report's comparison (none for ``samples`` 0): the coverage mask
    (film transparent, which also loads Cycles before the timed ones), CYCLES_SWEEP with OpenImageDenoise,
    then the reference."""
    if samples <= 0:
        return []
    from ..bench.fidelity import CYCLES, MASK_SAMPLES

    def render(name, n, denoise, transparent=False):
        return {"name": name, "optional": True, "cycles": {"samples": n, "denoise": denoise,
                                                           "transparent": transparent, "settings": CYCLES}}

    return [render("cycles_mask", MASK_SAMPLES, False, True),
            *(render(f"cycles_{n}", n, True) for n in CYCLES_SWEEP if n < samples),
            render("cycles", samples, True)]


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _run_procedural(args) -> int:
    """The Mandelbrot zoom or the aurora: rendered in this process (no Blender scene to load), written like a
    scene render. ``--frame`` picks the frame of the benchmark path."""
    from ..core.config import parse_config
    from ..gpu.context import GLUnavailable
    from ..samplers import procedural

    name = args.scene
    w, h = args.width or 1024, args.height or 768
    out = Path(args.out)
    try:
        cfg = parse_config(args.config) if args.config else procedural.DEFAULT_CONFIG[name]
        threshold = procedural.DEFAULT_THRESHOLD[name] if args.threshold is None else args.threshold
        out.mkdir(parents=True, exist_ok=True)

        def passes(frame, kind):
            meta = {"Pyramid ms": frame.ms, "Pyramid mode": kind, "Pyramid config": cfg.spec(),
                    "Pyramid export ms": 0.0, "Pyramid bvh ms": 0.0, "Pyramid triangles": 0}
            if "precision" in frame.info:
                meta["Pyramid precision"] = frame.info["precision"]
            rgba = np.concatenate([frame.image, np.ones(frame.image.shape[:2] + (1,), np.float32)], axis=2)
            if frame.result is None:
                meta.update({"Pyramid spp": 1.0, "Pyramid threshold": float("nan")})
                levels = np.zeros(frame.image.shape[:2], np.float32)
                mask = np.ones(frame.image.shape[:2], np.float32)
            else:
                meta.update({"Pyramid spp": frame.result.spp, "Pyramid threshold": frame.result.threshold})
                levels = frame.result.level_map.astype(np.float32)
                mask = frame.result.sample_mask.astype(np.float32)
            return {"Combined": rgba, "Pyramid Level": levels[..., None], "Sample Mask": mask[..., None],
                    "_meta": meta}

        def render(naive=False, t=threshold):
            return procedural.render_frame(name, args.frame, w, h, config=cfg, threshold=t, naive=naive)

        render()  # compile and warm up, so the timed renders compare rendering
        render(naive=True)
        naive = passes(render(naive=True), "naive") if args.report else None
        sweep = [(f"sweep_{t:g}", passes(render(t=t), "threshold")) for t in
                 (procedural.DEFAULT_THRESHOLD[name] * k for k in (0.25, 1.0, 4.0))] if args.report else []
        main = passes(render(naive=args.naive), "naive" if args.naive else "threshold")
        write_multilayer_exr(out / "passes.exr", main)
        if args.report:
            sweep.append(("passes", main))
        write_products(main, naive, sweep, out, scene=name, display=True)
    except (GLUnavailable, RuntimeError, ValueError, OSError) as exc:
        print(f"render failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out}/image.png, levels.png, mask.png, passes.exr, summary.json"
          + (", error.png, report.md, sweep.csv, speed_error.png" if args.report else ""))
    return 0


def write_multilayer_exr(path: Path, passes: dict):
    """A multilayer EXR (float, one layer per pass, Blender's ``View Layer.<pass>.<channel>`` names)."""
    import OpenImageIO as oiio

    from ..bench.common import atomic_path

    names, planes = [], []
    for name, data in passes.items():
        if name.startswith("_"):
            continue
        chans = "RGBA" if data.shape[2] == 4 else ("RGB" if data.shape[2] == 3 else "X")
        for k in range(data.shape[2]):
            names.append(f"ViewLayer.{name}.{chans[k] if len(chans) > 1 else 'X'}")
            planes.append(data[..., k])
    pixels = np.ascontiguousarray(np.stack(planes, axis=-1), dtype=np.float32)
    h, w = pixels.shape[:2]
    spec = oiio.ImageSpec(w, h, len(names), oiio.FLOAT)
    spec.channelnames = tuple(names)
    for key, value in passes.get("_meta", {}).items():
        spec.attribute(key, str(value))
    with atomic_path(path) as tmp:
        o = oiio.ImageOutput.create(str(tmp))
        if o is None or not o.open(str(tmp), spec):
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
        o.write_image(pixels)
        o.close()


def settings_from_args(args) -> dict:
    s: dict = {}
    if args.config:
        from ..core.config import NAMED, parse_config

        cfg = parse_config(args.config)
        first = args.config.split(",")[0].strip()
        base_name = first if first in NAMED else "default"
        base = NAMED[base_name]
        other = [f for f, v in cfg.as_dict().items()
                 if f not in SETTABLE and f != "box_correction" and v != getattr(base, f)]
        if other:
            raise ValueError(f"the engine stores only {', '.join(SETTABLE)} on top of default|paper; "
                             f"cannot set {', '.join(other)} per render")
        s.update(preset=base_name, start=str(cfg.start), metric=cfg.metric, stencil=str(cfg.stencil))
    if args.naive:
        s["naive"] = True
    if args.threshold is not None and args.target_spp is not None:
        raise ValueError("give --threshold or --target-spp, not both")
    if args.threshold is not None:
        s.update(mode="threshold", threshold=float(args.threshold))
    if args.target_spp is not None:
        s.update(mode="target_spp", target_spp=float(args.target_spp))
    if args.indirect:
        s["indirect"] = args.indirect
    if args.samples:
        s["indirect_samples"] = int(args.samples)
    return s


def _newest_source() -> float:
    newest = (ROOT / "blender_manifest.toml").stat().st_mtime
    for folder in ("core", "gpu", "gpu_shaders", "samplers", "scene", "engine", "ui", "operators"):
        for p in (ROOT / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                newest = max(newest, p.stat().st_mtime)
    return max(newest, (ROOT / "__init__.py").stat().st_mtime)


def ensure_installed(*, home: Path = HOME, log=None) -> Path:
    """Build the zip if it is missing or older than the sources; (re)install it into ``home``."""
    from .build import DIST, build_extension, read_manifest, zip_name

    zip_path = DIST / zip_name(read_manifest())
    if not zip_path.is_file() or zip_path.stat().st_mtime < _newest_source():
        if log:
            log("building the extension zip")
        zip_path = build_extension(DIST)
    stamp = home / "installed.json"
    want = {"zip": str(zip_path), "mtime": zip_path.stat().st_mtime, "size": zip_path.stat().st_size}
    if stamp.is_file() and json.loads(stamp.read_text()) == want:
        return home
    if log:
        log(f"installing {zip_path.name} into {home}")
    shutil.rmtree(home, ignore_errors=True)
    home.mkdir(parents=True)
    install_zip(zip_path, home)
    stamp.write_text(json.dumps(want))
    return home


def install_zip(zip_path: Path, home: Path, *, python: str | None = None):
    """Install the extension zip into the user repository of ``home`` (an isolated Blender user folder) with
    ``bpy.ops.extensions.package_install_files``, enable it and save the preferences, as a user would.
    ``python``: the interpreter whose ``bpy`` installs it (default this one)."""
    script = ("import sys, bpy\n"
              "op = bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo='user_default', "
              "enable_on_install=True)\n"
              "assert op == {'FINISHED'}, f'the install operator returned {op}'\n"
              f"assert {EXTENSION!r} in bpy.context.preferences.addons, 'the extension did not enable'\n"
              "bpy.ops.wm.save_userpref()\n")
    res = subprocess.run([python or sys.executable, "-c", script, str(zip_path)], env=_env(home), capture_output=True,
                         text=True, timeout=300, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"installing the extension failed:\n{(res.stdout + res.stderr)[-3000:]}")


def _env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYRAMID_")}
    env["HOME"] = str(home)
    return env


def run_blender_job(scene: str, settings: dict, renders: list, out: Path, home: Path, *, width=None,
                    height=None, timeout=1800, python: str | None = None) -> dict:
    """Render ``renders`` of ``scene`` in background Blender (``python``'s ``bpy``, default this one's);
    returns its job report (job.json)."""
    if scene.endswith(".blend"):
        path = Path(scene).resolve()
        if not path.is_file():
            raise ValueError(f"no such .blend file: {scene}")
        scene = str(path)
    job = {"scene": scene, "settings": settings, "renders": renders, "out": str(out)}
    if width or height:
        job.update(width=int(width or 640), height=int(height or 400))
    try:
        res = subprocess.run([python or sys.executable, str(Path(__file__).with_name("_blender_job.py")),
                              json.dumps(job)],
                             env=_env(home), capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"Blender did not finish within {timeout:.0f} s") from None
    report_path = out / "job.json"
    if not report_path.is_file():
        raise RuntimeError(f"Blender failed before rendering:\n{(res.stdout + res.stderr)[-3000:]}")
    report = json.loads(report_path.read_text())
    failed = [r for r in report["renders"] if r["error"] and not r.get("optional")]
    if failed:
        raise RuntimeError(f"render {failed[0]['name']!r} failed: {failed[0]['error']}")
    return report


def read_passes(path: Path) -> dict:
    """A multilayer EXR from Blender as {pass: (h, w, c) float32 top row first} plus ``_meta`` (the
    attributes of the first part). Blender 4.x writes one part with every channel; 5.0 and later write
    one part per pass (multi-part EXR, ``image_settings.use_exr_interleave`` off): every part is read."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    groups: dict = {}
    meta: dict = {}
    try:
        part = 0
        while inp.seek_subimage(part, 0):
            spec = inp.spec()
            data = np.asarray(inp.read_image(part, 0, 0, spec.nchannels, "float"))
            if data.ndim == 2:
                data = data[:, :, None]
            if part == 0:
                meta = {a.name: a.value for a in spec.extra_attribs}
            for k, name in enumerate(spec.channelnames):
                parts = name.split(".")
                groups.setdefault(parts[-2] if len(parts) >= 2 else name, []).append(data[:, :, k])
            part += 1
    finally:
        inp.close()
    out = {n: np.stack(c, axis=-1) for n, c in groups.items()}
    out["_meta"] = meta
    return out


def _float(meta, key):
    try:
        return float(meta[key])
    except (KeyError, ValueError):
        return float("nan")


def _stats(passes: dict) -> dict:
    m = passes["_meta"]
    return {"spp": _float(m, "Pyramid spp"), "ms": _float(m, "Pyramid ms"),
            "threshold": _float(m, "Pyramid threshold"), "mode": m.get("Pyramid mode"),
            "config": m.get("Pyramid config"), "export_ms": _float(m, "Pyramid export ms"),
            "bvh_ms": _float(m, "Pyramid bvh ms"), "triangles": int(_float(m, "Pyramid triangles")),
            **({"primary": m["Pyramid primary"]} if "Pyramid primary" in m else {}),
            **({"precision": m["Pyramid precision"]} if "Pyramid precision" in m else {}),
            "warnings": [w for w in str(m.get("Pyramid warnings", "")).split("\n") if w]}


def write_outputs(job: dict, tmp: Path, out: Path, *, scene: str, report: bool, cycles_samples: int = 0):
    """Turn the job's EXRs into the PNGs, summary and (optionally) the report in ``out``; with the job's
    Cycles renders (:func:`cycles_renders` of ``cycles_samples``), the report's comparison against them."""
    main = read_passes(tmp / "passes.exr")
    os.replace(tmp / "passes.exr", out / "passes.exr")  # tmp is a folder inside out: one rename, whole or absent
    naive = read_passes(tmp / "naive.exr") if report else None
    sweep = [(r["name"], main if r["name"] == "passes" else read_passes(Path(r["file"]))) for r in job["renders"]
             if report and r["name"].startswith(("sweep_", "passes"))]
    walls = {r["name"]: r["wall_ms"] for r in job["renders"] if not r["error"]}
    cycles = None
    failed = [r for r in job["renders"] if r["error"] and r["name"].startswith("cycles")]
    if failed:  # the comparison is left out, and says why
        cycles = {"error": f"Cycles render {failed[0]['name']!r} failed: {failed[0]['error']}"}
    elif report and "cycles" in walls:
        def combined(name):
            return read_passes(tmp / f"{name}.exr")["Combined"]

        cycles = {"samples": cycles_samples, "reference": combined("cycles")[..., :3],
                  "covered": combined("cycles_mask")[..., 3] > 0.5,
                  "wall_ms": walls["cycles"], "pyramid_wall_ms": walls["passes"], "naive_wall_ms": walls["naive"],
                  "sweep": [(int(name.split("_")[1]), combined(name)[..., :3], walls[name]) for name in walls
                            if name.startswith("cycles_") and name != "cycles_mask"]}
    return write_products(main, naive, sweep, out, scene=scene, cycles=cycles)


def write_products(main: dict, naive: dict | None, sweep: list, out: Path, *, scene: str, display: bool = False,
                   cycles: dict | None = None):
    """The PNGs, summary and (when ``naive`` is given) the report from renders already read as passes
    (``{pass: (h, w, c) float32, "_meta": {...}}``, see :func:`read_passes`). ``display``: the Combined pass
    holds display-referred colours (written as they are) rather than scene-linear ones (sRGB-encoded).
    ``cycles`` (see :func:`write_outputs`): the Cycles renders the report compares against."""
    from ..bench.common import atomic_write, markdown_table, pyplot, save_figure, write_csv, write_json, write_png
    from ..core.errors import error_e

    def to8(rgb):
        return unorm8(rgb) if display else srgb8(rgb)

    combined = main["Combined"]
    h, w = combined.shape[:2]
    # Combined is premultiplied by alpha (film transparent); a PNG holds straight colours, divided before
    # the sRGB encoding.
    alpha = np.clip(np.nan_to_num(combined[..., 3:4]), 0, 1)
    straight = np.where(alpha > 0, combined[..., :3] / np.where(alpha > 0, alpha, 1), 0)
    write_png(out / "image.png", np.concatenate([to8(straight), unorm8(alpha)], axis=2))
    levels = main["Pyramid Level"][..., 0].astype(int)
    write_png(out / "levels.png", LEVEL_COLOURS[np.clip(levels, 0, len(LEVEL_COLOURS) - 1)])
    write_png(out / "mask.png", np.where(main["Sample Mask"][..., 0] > 0.5, 255, 0).astype(np.uint8))
    summary = {"scene": scene, "resolution": [w, h], **_stats(main)}
    if naive is not None:
        ref = naive["Combined"][..., :3]
        naive_ms = _float(naive["_meta"], "Pyramid ms")
        err = np.abs(combined[..., :3] - ref).sum(-1)
        import matplotlib

        cmap = matplotlib.colormaps["inferno"]
        scale = 0.1  # the colour map spans |dR|+|dG|+|dB| from 0 to 0.1
        write_png(out / "error.png", unorm8(cmap(np.clip(err / scale, 0, 1))[..., :3]))
        summary.update(naive_ms=naive_ms, error_e=error_e(combined[..., :3], ref), speedup=naive_ms / summary["ms"])
        rows = []
        for name, p in sweep:
            st = _stats(p)
            e = error_e(p["Combined"][..., :3], ref)
            rows.append({"render": name, "threshold": st["threshold"], "spp": st["spp"], "ms": st["ms"],
                         "error": e, "naive_ms": naive_ms, "speedup": naive_ms / st["ms"],
                         "overhead": st["ms"] / (st["spp"] * naive_ms)})
        rows.sort(key=lambda r: r["spp"])
        write_csv(out / "sweep.csv", rows)
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot([r["error"] for r in rows], [r["ms"] for r in rows], "o-", label="pyramid")
        ax.axhline(naive_ms, color="grey", ls="--", label="naive (1 spp)")
        ax.set_xlabel("E against the naive image (%)")
        ax.set_ylabel("ms per frame")
        ax.legend()
        ax.set_title(f"{Path(scene).stem}: speed versus error")
        save_figure(fig, out / "speed_error.png")
        plt.close(fig)
        table = markdown_table(rows, [("render", "render", ""), ("threshold", "threshold", ".3g"),
                                      ("spp", "spp", ".3f"), ("ms", "ms", ".0f"), ("error", "E (%)", ".3f"),
                                      ("speedup", "speedup", ".2f"), ("overhead", "pyramid/(spp x naive)", ".2f")])
        text = (f"# {Path(scene).stem}: pyramid versus naive\n\n"
                f"{w}x{h}, naive {naive_ms:.0f} ms (same process, renders warm). E is the paper's error (mean of "
                "|dR|+|dG|+|dB|, percent) against the naive render.\n\n"
                f"{table}\n\n![speed versus error](speed_error.png)\n\n"
                "Images: image.png (the `passes` render), levels.png, mask.png, error.png "
                f"(|dR|+|dG|+|dB| from 0 to {scale}).\n")
        if cycles is not None and "error" in cycles:
            summary["cycles"] = {"error": cycles["error"]}
            text += f"\n## Against Cycles\n\nNot measured: {cycles['error']}.\n"
        elif cycles is not None:
            summary["cycles"], section = _against_cycles(cycles, combined[..., :3], ref)
            text += section
        atomic_write(out / "report.md", text)
    write_json(out / "summary.json", summary)
    return summary


def _against_cycles(cycles: dict, image, naive) -> tuple[dict, str]:
    """FLIP against the Cycles reference (benchmarks.md section 5: over the pixels the geometry covers) of
    the pyramid's image, the naive one and the Cycles sweep: the summary's entry and the report's section."""
    from ..bench.common import markdown_table
    from ..bench.fidelity import covered_flip, to_display

    ref = to_display(cycles["reference"])
    covered = cycles["covered"]

    def flip(img):
        return covered_flip(ref, covered, img)[0]

    entry = {"samples": cycles["samples"], "wall_ms": cycles["wall_ms"], "covered": float(covered.mean()),
             "flip": flip(image), "flip_naive": flip(naive), "pyramid_wall_ms": cycles["pyramid_wall_ms"],
             "naive_wall_ms": cycles["naive_wall_ms"],
             "sweep": [{"samples": n, "flip": flip(img), "wall_ms": ms} for n, img, ms in sorted(cycles["sweep"])]}
    close = [c for c in entry["sweep"] if c["flip"] <= entry["flip"]]
    entry["cycles_as_close"] = close[0] if close else None
    table = markdown_table(
        [{"render": "pyramid (this image)", "flip": entry["flip"], "s": entry["pyramid_wall_ms"] / 1000},
         {"render": "naive (1 spp)", "flip": entry["flip_naive"], "s": entry["naive_wall_ms"] / 1000},
         *({"render": f"Cycles {c['samples']} spp, denoised", "flip": c["flip"], "s": c["wall_ms"] / 1000}
           for c in entry["sweep"]),
         {"render": f"Cycles {entry['samples']} spp, denoised (the reference)", "flip": 0.0,
          "s": entry["wall_ms"] / 1000}],
        [("render", "render", ""), ("flip", "FLIP", ".3f"), ("s", "wall s", ".1f")])
    if close:
        n = close[0]["samples"]
        verdict = (f"Cycles with OpenImageDenoise gets as close with {n} sample{'s' * (n != 1)}, in "
                   f"{close[0]['wall_ms'] / 1000:.1f} s: the pyramid's render took "
                   f"{entry['pyramid_wall_ms'] / close[0]['wall_ms']:.2f} of that time.")
    else:
        last = entry["sweep"][-1] if entry["sweep"] else None
        verdict = ("None of the Cycles renders tried gets as close" + (
            f" (at {last['samples']} samples: FLIP {last['flip']:.3f} in {last['wall_ms'] / 1000:.1f} s)."
            if last else "."))
    section = (f"\n## Against Cycles\n\nFLIP (0 = identical) against Cycles at {entry['samples']} samples, denoised, "
               "with the light paths Pyramid models (1 diffuse and 1 glossy bounce), over the pixels the geometry "
               f"covers ({100 * entry['covered']:.0f}% of the frame). Wall times are whole F12 renders in the same "
               f"Blender process (scene sync included).\n\n{table}\n\n{verdict}\n")
    return entry, section
