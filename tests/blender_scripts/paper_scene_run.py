"""Run Render Paper Scene (the Mandelbrot zoom and the aurora into Image datablocks) from Python in background
Blender, as a script would; report the images and their properties for tests/test_paper_scene_operator.py."""

import _common

_common.hide_venv_gl()
bpy = _common.start()
import numpy as np  # noqa: E402

scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 192, 128, 50
result = {}


def run(key, **kw):
    try:
        ret = sorted(bpy.ops.pyramid.render_paper_scene(**kw))
    except RuntimeError as exc:
        result[key] = {"ret": None, "error": str(exc)}
        return
    img = bpy.data.images[{"mandelbrot": "Pyramid Mandelbrot", "aurora": "Pyramid Aurora"}[kw["scene_name"]]]
    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    result[key] = {"ret": ret, "error": None, "size": list(img.size), "colorspace": img.colorspace_settings.name,
                   "pixels": px.reshape(img.size[1], img.size[0], 4).tolist(),
                   "props": {k: img[k] for k in img.keys() if k.startswith("pyramid_")}}  # noqa: SIM118 - ID props


run("mandelbrot_best", scene_name="mandelbrot", frame=12, use_scene_settings=False)
scene.pyramid.naive = True
run("mandelbrot_naive", scene_name="mandelbrot", frame=12)
scene.pyramid.naive = False
scene.pyramid.threshold = 0.25
run("aurora_scene", scene_name="aurora", frame=20)
result["threshold"] = scene.pyramid.threshold
scene.pyramid.mode = "target_spp"
scene.pyramid.target_spp = 0.3
run("mandelbrot_target", scene_name="mandelbrot", frame=30)
result["target_spp"] = scene.pyramid.target_spp
scene.pyramid.mode = "threshold"
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 100, 100, 1
run("one_pixel", scene_name="aurora", frame=0)
# Disabling the extension frees the kept renderers in the GL thread (an error there would show in the log).
import sys  # noqa: E402

kept = sys.modules[_common.EXTENSION_MODULE + ".samplers.procedural"]._cache
result["kept_before_disable"] = len(kept)
bpy.ops.preferences.addon_disable(module=_common.EXTENSION_MODULE)
result["kept_after_disable"] = len(kept)
_common.report(result)
