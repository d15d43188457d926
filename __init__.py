"""Pyramid: adaptive pyramidal rendering for Blender (the extension's root package).

This module only registers the Blender-facing submodules; everything else (core/, gpu/, samplers/) imports
without ``bpy``.
"""

_SUBMODULES = ("ui.properties", "engine", "ui.presets", "operators", "ui.panels")


def register():
    import importlib

    for name in _SUBMODULES:
        importlib.import_module(f".{name}", __name__).register()


def unregister():
    import importlib

    for name in reversed(_SUBMODULES):
        importlib.import_module(f".{name}", __name__).unregister()
