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

COMMAND_NAME = "render"
ROOT = Path(__file__).resolve().parents[1]
HOME = ROOT / ".cache" / "blender-home"
EXTENSION = "bl_ext.user_default.pyramid"
LEVEL_COLOURS = np.array([[48, 18, 59], [70, 107, 227], [40, 188, 235], [164, 252, 60], [251, 185, 56],
                          [216, 55, 6]], np.uint8)  # coarsest first
REPORT_THRESHOLDS = (0.25, 1.0, 4.0)
SETTABLE = ("start", "metric", "stencil")  # the config fields stored as scene settings


def add_arguments(parser):
    parser.add_argument("--scene", default="interior",
                        help="a built-in demo scene (interior, outdoor, highpoly) or a .blend file")
    parser.add_argument("--out", default=str(ROOT / "out" / "render"), help="output folder (default out/render)")
    parser.add_argument("--config", default=None,
                        help="pyramid configuration: default | paper, then start=, metric=, stencil= changes")
    parser.add_argument("--naive", action="store_true", help="one sample per output pixel instead")
    parser.add_argument("--threshold", type=float, default=None, help="refinement threshold (default: the scene's)")
    parser.add_argument("--target-spp", type=float, default=None, help="search the threshold for this spp")
    parser.add_argument("--width", type=int, default=None, help="output width (demo scenes: 640)")
    parser.add_argument("--height", type=int, default=None, help="output height (demo scenes: 400)")
    parser.add_argument("--indirect", choices=("none", "ao", "diffuse"), default=None,
                        help="the expensive channel (default: the scene's)")
    parser.add_argument("--samples", type=int, default=None, help="indirect rays per sample (default: the scene's)")
    parser.add_argument("--report", action="store_true",
                        help="also render the naive image and a threshold sweep (error map, speed-versus-error report)")
    parser.add_argument("--timeout", type=float, default=1800, help="seconds Blender may take (default 1800)")
    parser.add_argument("--blender-home", default=str(HOME),
                        help="isolated Blender user folder to install the extension into (default .cache/blender-home)")


def run(args) -> int:
    try:
        settings = _settings(args)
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
                       *renders]
        with tempfile.TemporaryDirectory(prefix=".render-", dir=out) as tmp:
            job = run_blender_job(args.scene, settings, renders, Path(tmp), home, width=args.width,
                                  height=args.height, timeout=args.timeout)
            write_outputs(job, Path(tmp), out, scene=args.scene, report=args.report)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"render failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out}/image.png, levels.png, mask.png, passes.exr, summary.json"
          + (", error.png, report.md, sweep.csv, speed_error.png" if args.report else ""))
    return 0


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _settings(args) -> dict:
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
    script = ("import sys, bpy\n"
              "op = bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo='user_default', "
              "enable_on_install=True)\n"
              f"assert {EXTENSION!r} in bpy.context.preferences.addons, 'the extension did not enable'\n"
              "bpy.ops.wm.save_userpref()\n")
    res = subprocess.run([sys.executable, "-c", script, str(zip_path)], env=_env(home), capture_output=True,
                         text=True, timeout=300, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"installing the extension failed:\n{(res.stdout + res.stderr)[-3000:]}")
    stamp.write_text(json.dumps(want))
    return home


def _env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYRAMID_")}
    env["HOME"] = str(home)
    return env


def run_blender_job(scene: str, settings: dict, renders: list, out: Path, home: Path, *, width=None,
                    height=None, timeout=1800) -> dict:
    """Render ``renders`` of ``scene`` in background Blender; returns its job report (job.json)."""
    if scene.endswith(".blend"):
        path = Path(scene).resolve()
        if not path.is_file():
            raise ValueError(f"no such .blend file: {scene}")
        scene = str(path)
    job = {"scene": scene, "settings": settings, "renders": renders, "out": str(out)}
    if width or height:
        job.update(width=int(width or 640), height=int(height or 400))
    try:
        res = subprocess.run([sys.executable, str(Path(__file__).with_name("_blender_job.py")), json.dumps(job)],
                             env=_env(home), capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"Blender did not finish within {timeout:.0f} s") from None
    report_path = out / "job.json"
    if not report_path.is_file():
        raise RuntimeError(f"Blender failed before rendering:\n{(res.stdout + res.stderr)[-3000:]}")
    report = json.loads(report_path.read_text())
    failed = [r for r in report["renders"] if r["error"]]
    if failed:
        raise RuntimeError(f"render {failed[0]['name']!r} failed: {failed[0]['error']}")
    return report


def _srgb8(linear: np.ndarray) -> np.ndarray:
    c = np.clip(np.nan_to_num(linear, nan=0.0), 0.0, 1.0)
    s = np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return (s * 255.0 + 0.5).astype(np.uint8)


def _write_png(path: Path, pixels: np.ndarray):
    import OpenImageIO as oiio

    from ..bench.common import atomic_write

    pixels = np.ascontiguousarray(pixels)
    h, w = pixels.shape[:2]
    c = 1 if pixels.ndim == 2 else pixels.shape[2]
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp) / path.name
        out = oiio.ImageOutput.create(str(tmp_path))
        out.open(str(tmp_path), oiio.ImageSpec(w, h, c, oiio.UINT8))
        out.write_image(pixels)
        out.close()
        atomic_write(path, tmp_path.read_bytes())


def read_passes(path: Path) -> dict:
    """A multilayer EXR from Blender as {pass: (h, w, c) float32 top row first} plus ``_meta``."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        data = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float"))
    finally:
        inp.close()
    groups: dict = {}
    for k, name in enumerate(spec.channelnames):
        parts = name.split(".")
        groups.setdefault(parts[-2] if len(parts) >= 2 else name, []).append(data[:, :, k])
    out = {n: np.stack(c, axis=-1) for n, c in groups.items()}
    out["_meta"] = {a.name: a.value for a in spec.extra_attribs}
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
            "bvh_ms": _float(m, "Pyramid bvh ms"), "triangles": int(_float(m, "Pyramid triangles"))}


def write_outputs(job: dict, tmp: Path, out: Path, *, scene: str, report: bool):
    """Turn the job's EXRs into the PNGs, summary and (optionally) the report in ``out``."""
    from ..bench.common import atomic_write, markdown_table, pyplot, save_figure, write_csv, write_json
    from ..core.errors import error_e

    main = read_passes(tmp / "passes.exr")
    combined = main["Combined"]
    h, w = combined.shape[:2]
    _write_png(out / "image.png", np.concatenate([_srgb8(combined[..., :3]),
                                                  (np.clip(combined[..., 3:], 0, 1) * 255 + 0.5).astype(np.uint8)],
                                                 axis=2))
    levels = main["Pyramid Level"][..., 0].astype(int)
    _write_png(out / "levels.png", LEVEL_COLOURS[np.clip(levels, 0, len(LEVEL_COLOURS) - 1)])
    _write_png(out / "mask.png", np.where(main["Sample Mask"][..., 0] > 0.5, 255, 0).astype(np.uint8))
    shutil.copyfile(tmp / "passes.exr", tmp / "passes.partial")
    os.replace(tmp / "passes.partial", out / "passes.exr")
    summary = {"scene": scene, "resolution": [w, h], **_stats(main)}
    if report:
        naive = read_passes(tmp / "naive.exr")
        ref = naive["Combined"][..., :3]
        naive_ms = _float(naive["_meta"], "Pyramid ms")
        err = np.abs(combined[..., :3] - ref).sum(-1)
        import matplotlib

        cmap = matplotlib.colormaps["inferno"]
        scale = 0.1  # the colour map spans |dR|+|dG|+|dB| from 0 to 0.1
        _write_png(out / "error.png", (cmap(np.clip(err / scale, 0, 1))[..., :3] * 255 + 0.5).astype(np.uint8))
        summary.update(naive_ms=naive_ms, error_e=error_e(combined[..., :3], ref), speedup=naive_ms / summary["ms"])
        rows = []
        for r in job["renders"]:
            if not r["name"].startswith(("sweep_", "passes")):
                continue
            p = read_passes(Path(r["file"]))
            st = _stats(p)
            e = error_e(p["Combined"][..., :3], ref)
            rows.append({"render": r["name"], "threshold": st["threshold"], "spp": st["spp"], "ms": st["ms"],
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
                f"{w}x{h}, naive {naive_ms:.0f} ms (same Blender process). E is the paper's error (mean of "
                "|dR|+|dG|+|dB|, percent) against the naive render.\n\n"
                f"{table}\n\n![speed versus error](speed_error.png)\n\n"
                "Images: image.png (the `passes` render), levels.png, mask.png, error.png "
                f"(|dR|+|dG|+|dB| from 0 to {scale}).\n")
        atomic_write(out / "report.md", text)
    write_json(out / "summary.json", summary)
    return summary
