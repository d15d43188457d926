"""Disable and enable the installed extension N times (argv[1]) in one process; report what changed.

A snapshot holds everything registration can touch: bpy.types names, RenderEngine subclasses, scene
properties, panels that list the engine, application handlers and the render-engine enum.
"""

import sys

import _common

bpy = _common.start()
import addon_utils  # noqa: E402

N = int(sys.argv[1])
MOD = _common.EXTENSION_MODULE


def snapshot():
    def engines(cls):
        out = set()
        for sub in cls.__subclasses__():
            if getattr(sub, "is_registered", False):  # unregistered classes stay Python subclasses
                out.add(getattr(sub, "bl_idname", sub.__name__))
            out |= engines(sub)
        return out

    return {
        "types": sorted(dir(bpy.types)),
        "engines": sorted(engines(bpy.types.RenderEngine)),
        "scene_props": sorted(bpy.types.Scene.bl_rna.properties.keys()),
        "panels": sorted(p.__name__ for p in bpy.types.Panel.__subclasses__()
                         if "PYRAMID" in getattr(p, "COMPAT_ENGINES", ())),
        "handlers": {name: len(getattr(bpy.app.handlers, name)) for name in dir(bpy.app.handlers)
                     if not name.startswith("_") and isinstance(getattr(bpy.app.handlers, name), list)},
        "engine_selectable": _selectable(),
    }


def _selectable():
    """Whether a scene accepts PYRAMID as its render engine (the enum's items are dynamic)."""
    render = bpy.context.scene.render
    before = render.engine
    try:
        render.engine = "PYRAMID"
    except TypeError:
        return False
    render.engine = before
    return True


def diff(a, b):
    return {k: (a[k], b[k]) if not isinstance(a[k], list) else
            {"only_before": sorted(set(a[k]) - set(b[k])), "only_after": sorted(set(b[k]) - set(a[k]))}
            for k in a if a[k] != b[k]}


on0 = snapshot()
addon_utils.disable(MOD)
off0 = snapshot()
bad = []
for i in range(N):
    addon_utils.enable(MOD)
    on = snapshot()
    if on != on0:
        bad.append({"cycle": i, "enabled": diff(on0, on)})
    # The engine works after every re-registration: a scene can select it and read its settings.
    bpy.context.scene.render.engine = "PYRAMID"
    assert bpy.context.scene.pyramid.threshold >= 0
    bpy.context.scene.render.engine = "BLENDER_WORKBENCH"
    addon_utils.disable(MOD)
    off = snapshot()
    if off != off0:
        bad.append({"cycle": i, "disabled": diff(off0, off)})

_common.report({
    "cycles": N,
    "mismatches": bad,
    "enabled_adds": diff(off0, on0),
    "pyramid_in_enum_when_on": on0["engine_selectable"],
    "pyramid_in_enum_when_off": off0["engine_selectable"],
})
