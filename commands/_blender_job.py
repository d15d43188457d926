"""The part of ``bin/pyramid render`` that runs inside background Blender (the ``bpy`` module).

argv[1]: a JSON job: {"scene": demo name or .blend path, "width", "height", "settings": {scene.pyramid},
"renders": [{"name": ..., "settings": {...}}, ...], "out": folder}. It loads or builds the scene, then for
each render sets the engine's settings and renders the camera with bpy.ops.render.render into
``<out>/<name>.exr`` (multilayer, every pass), exactly as F12 with the installed extension would. A render
with ``"cycles": {"samples": N, "denoise": bool, "transparent": bool, "settings": {scene.cycles}}`` renders
with Cycles on the CPU instead. It writes ``<out>/job.json`` with what happened (and exits non-zero when a
render fails; an ``"optional"`` render's failure is recorded and the job goes on).
"""

import importlib
import json
import sys
import time
from pathlib import Path

import bpy

MODULE = "bl_ext.user_default.pyramid"


def main():
    job = json.loads(sys.argv[1])
    out = Path(job["out"])
    compat = importlib.import_module(MODULE + ".compat")  # importable before the extension is enabled
    compat.load_user_preferences(MODULE)  # the saved preferences enable the installed extension
    if MODULE not in bpy.context.preferences.addons:
        raise SystemExit(f"the Pyramid extension is not enabled in this Blender user folder ({MODULE})")
    scene_arg = job["scene"]
    if scene_arg.endswith(".blend"):
        bpy.ops.wm.open_mainfile(filepath=scene_arg)
        scene = bpy.context.scene
        if job.get("width"):
            scene.render.resolution_x, scene.render.resolution_y = job["width"], job["height"]
            scene.render.resolution_percentage = 100
    else:
        demo = __import__(MODULE + ".scene.demo", fromlist=["build"])
        scene = demo.build(scene_arg, job.get("width", 640), job.get("height", 400))
    scene.render.engine = "PYRAMID"
    for key, value in job.get("settings", {}).items():
        setattr(scene.pyramid, key, value)
    base = {p.identifier: getattr(scene.pyramid, p.identifier) for p in scene.pyramid.bl_rna.properties
            if p.identifier != "rna_type"}
    compat.set_multilayer_exr(scene.render.image_settings)
    report = {"renders": [], "scene": scene_arg, "blender": bpy.app.version_string}
    percentage = scene.render.resolution_percentage
    transparent = scene.render.film_transparent
    for r in job["renders"]:
        for key, value in {**base, **r.get("settings", {})}.items():
            setattr(scene.pyramid, key, value)
        # Warm-up renders run smaller: llvmpipe compiles a shader on its first use whatever the size.
        scene.render.resolution_percentage = int(r.get("percentage", percentage))
        cycles = r.get("cycles")
        path = out / f"{r['name']}.exr"
        scene.render.filepath = str(path)
        t0 = time.perf_counter()
        try:
            scene.render.engine = "CYCLES" if cycles else "PYRAMID"
            scene.render.film_transparent = bool(cycles.get("transparent")) if cycles else transparent
            if cycles:
                cy = scene.cycles
                cy.device, cy.samples = "CPU", int(cycles["samples"])
                cy.use_denoising = bool(cycles.get("denoise"))
                for key, value in cycles.get("settings", {}).items():
                    setattr(cy, key, value)
            bpy.ops.render.render(write_still=True)
            error = None
        except (RuntimeError, TypeError, AttributeError) as exc:  # (TypeError: a Blender without Cycles)
            error = str(exc).strip() or type(exc).__name__
        optional = bool(r.get("optional"))
        report["renders"].append({"name": r["name"], "file": str(path), "error": error, "optional": optional,
                                  "wall_ms": (time.perf_counter() - t0) * 1000.0})
        if error and not optional:
            break
    (out / "job.json").write_text(json.dumps(report, indent=2))
    return 1 if any(r["error"] and not r["optional"] for r in report["renders"]) else 0


if __name__ == "__main__":
    sys.exit(main())
