"""Operators of the Pyramid extension (Render Properties > Pyramid > Overlays, F3 search, Python).

Each module in ``MODULES`` defines its operator classes and ``register``/``unregister``; adding an operator
module is one line here.
"""

from __future__ import annotations

import importlib

MODULES = ("error_map", "sweep", "export_maps", "procedural")


def _modules():
    return [importlib.import_module(f".{name}", __name__) for name in MODULES]


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
