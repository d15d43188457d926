"""Final and animation renders of the PYRAMID engine: Blender in, render result out.

Every failure becomes a message in Blender (``error_set`` and an ERROR report, which also stops Blender from
writing the frame), never an exception into Blender: a missing moderngl or GL context, no camera, a
panoramic camera, a scene too large for a GPU buffer, a cancelled render. A cancelled render writes no
result at all, so no partial file appears. The scene is only read, never changed.
"""

from __future__ import annotations

import time
import traceback

_renderer = None  # FrameRenderer kept between frames of an animation (Blender makes a new engine per frame)
_export_cache = None


def free_cache():
    """Drop what is kept between frames (on unregister)."""
    global _renderer, _export_cache
    from . import glthread

    if _renderer is not None and not glthread.stopped():
        try:
            glthread.run_gl(_renderer.free)
        except Exception:  # noqa: BLE001 - freeing GL objects of a lost context must not block unregister
            traceback.print_exc()
    _renderer = None
    _export_cache = None


def _fail(engine, message: str):
    engine.error_set(message)
    engine.report({"ERROR"}, message)


def render(engine, depsgraph):
    """``RenderEngine.render``: one frame (animations call it once per frame)."""
    from .requirements import missing

    problem = missing()
    if problem:
        _fail(engine, problem)
        return
    from ..gpu.context import GLUnavailable
    from ..gpu.shaders import ShaderError
    from ..scene.export import ExportCancelled
    from .frame import RenderCancelled

    try:
        _render(engine, depsgraph)
    except (RenderCancelled, ExportCancelled):
        engine.report({"ERROR"}, "Pyramid: render cancelled; no image was written")
    except GLUnavailable as exc:
        _fail(engine, f"Pyramid cannot render: {exc}")
    except ShaderError as exc:
        _fail(engine, f"Pyramid: a shader failed to compile: {exc}")
    except MemoryError:
        _fail(engine, "Pyramid: out of memory for this resolution and scene; lower the resolution")
    except (ValueError, RuntimeError) as exc:
        _fail(engine, f"Pyramid: {exc}")
    except Exception as exc:  # noqa: BLE001 - a bug must reach the user as a message, not take Blender down
        traceback.print_exc()
        _fail(engine, f"Pyramid: internal error ({type(exc).__name__}: {exc})")


def _render(engine, depsgraph):
    global _renderer, _export_cache
    from ..scene.camera import NO_CAMERA
    from ..scene.export import ExportCache, export_scene
    from .frame import FrameRenderer, RenderCancelled
    from .options import RenderOptions
    from .passes import add_passes

    scene = depsgraph.scene_eval
    view_layer = depsgraph.view_layer_eval
    settings = scene.pyramid
    options = RenderOptions.from_settings(settings)
    width, height = int(engine.resolution_x), int(engine.resolution_y)
    _check_size(width, height)

    def test_break():
        return bool(engine.test_break())

    def progress(fraction, text):
        engine.update_progress(min(max(fraction, 0.0), 1.0))
        engine.update_stats("", f"Pyramid | {text}")

    t0 = time.perf_counter()
    progress(0.0, "exporting the scene")
    if _export_cache is None:
        _export_cache = ExportCache()
    data = export_scene(depsgraph, cache=_export_cache, test_break=test_break, size=(width, height))
    for w in data.warnings:
        engine.report({"WARNING"}, f"Pyramid: {w}")
    if data.camera is None:
        raise ValueError(NO_CAMERA)
    if not data.meshes:
        engine.report({"WARNING"}, "Pyramid: the scene has no visible geometry; only the world is rendered")
    if test_break():
        raise RenderCancelled("render cancelled")
    if _renderer is None:
        _renderer = FrameRenderer()
    # GL work runs in the one thread the GL context lives in (engine/glthread.py); Blender renders from a
    # new render thread each time, and the viewport and operators use the context too.
    from .glthread import run_gl

    renderer = _renderer
    frame = run_gl(lambda: renderer.render(data, options, test_break=test_break, progress=progress))
    if test_break():
        raise RenderCancelled("render cancelled")
    for w in frame.stats.get("warnings", ()):
        engine.report({"WARNING"}, f"Pyramid: {w}")
    frame.stats["warnings"] = [*data.warnings, *frame.stats.get("warnings", ())]  # all of them in the file

    x0, y0, w, h = data.camera.window
    layer_name = view_layer.name
    # Blender adds its own Depth pass when the view layer asks for it.
    existing = {"Depth"} if getattr(view_layer, "use_pass_z", False) else set()
    add_passes(engine, layer_name, options.error_pass, existing)
    result = engine.begin_result(0, 0, w, h, layer=layer_name)
    try:
        layer = result.layers[0]
        if (result.resolution_x, result.resolution_y) != (w, h):
            raise RuntimeError(f"Blender's render result is {result.resolution_x}x{result.resolution_y}, the "
                               f"engine rendered {w}x{h} (border region {x0},{y0})")
        passes = {p.name: p for p in layer.passes}
        _set_pass(passes, "Combined", frame.combined)
        _set_pass(passes, "Depth", frame.depth[:, :, None])
        _set_pass(passes, "Albedo", frame.albedo)
        _set_pass(passes, "Pyramid Level", frame.level_map[:, :, None].astype("float32"))
        _set_pass(passes, "Sample Mask", frame.sample_mask[:, :, None].astype("float32"))
        if frame.error is not None:
            _set_pass(passes, "Error", frame.error[:, :, None])
    except BaseException:
        engine.end_result(result, cancel=True)
        raise
    engine.end_result(result)
    _stamp(engine, frame.stats)
    total = (time.perf_counter() - t0) * 1000.0
    progress(1.0, f"{frame.stats['spp']:.3f} spp, {frame.stats['ms']:.0f} ms pyramid, {total:.0f} ms total")


def _set_pass(passes, name, array):
    p = passes.get(name)
    if p is None:
        return
    import numpy as np

    a = np.ascontiguousarray(array, dtype=np.float32)
    h, w, c = a.shape
    if c != p.channels:
        if c > p.channels:
            a = np.ascontiguousarray(a[:, :, : p.channels])
        else:
            a = np.concatenate([a, np.ones((h, w, p.channels - c), np.float32)], axis=2)
    # foreach_set takes the flat buffer as one copy; assigning ``p.rect`` goes through Python floats
    # (about 3 s per 10 million values: minutes for the passes of an 8K frame).
    p.rect.foreach_set(np.ascontiguousarray(a).reshape(-1))


MAX_SIDE = 16384


def _check_size(width: int, height: int):
    if width < 1 or height < 1:
        raise ValueError(f"the output is {width}x{height} pixels; it needs at least 1x1")
    if width > MAX_SIDE or height > MAX_SIDE:
        raise ValueError(f"the output is {width}x{height} pixels; this engine renders up to {MAX_SIDE} pixels "
                         "per side (the GL texture limit)")


def _stamp(engine, st: dict):
    """Engine facts into the image metadata (EXR and PNG headers), as Cycles records its samples: on the
    engine's whole result, not the region result."""
    from ..core.result import spp_text

    full = engine.get_result()
    if full is None:
        return
    nan = float("nan")
    for key, value in (("Pyramid spp", spp_text(st["spp"])), ("Pyramid ms", f"{st['ms']:.1f}"),
                       ("Pyramid threshold", f"{st['threshold']:.6g}"), ("Pyramid mode", st["mode"]),
                       ("Pyramid config", st["config"]), ("Pyramid triangles", str(st["triangles"])),
                       ("Pyramid export ms", f"{st['export_ms']:.1f}"), ("Pyramid bvh ms", f"{st['bvh_ms']:.1f}"),
                       ("Pyramid bvh", st["bvh"]), ("Pyramid primary", st["primary"]),
                       ("Pyramid naive ms", f"{st.get('naive_ms', nan):.1f}"),
                       ("Pyramid error E", f"{st.get('error_e', nan):.4f}"),
                       ("Pyramid reused meshes", str(st["reused_meshes"])),
                       ("Pyramid reused frame", "yes" if st.get("reused_frame") else "no"),
                       ("Pyramid antialiased outline pixels", str(st.get("outline_pixels", 0)))):
        full.stamp_data_add_field(key, value)
    if st.get("warnings"):  # what was left out or stood in for, one per line (summary.json lists them)
        full.stamp_data_add_field("Pyramid warnings", "\n".join(st["warnings"]))
