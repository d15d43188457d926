"""Presets of the Pyramid settings: Paper, Balanced and Fast, applied by one operator (``pyramid.preset``).

Built in rather than files in Blender's presets folder, so they are the same on every install and cannot be
lost; each lists every setting it changes, the rest stays as the user left it.
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty

# name -> (label, tooltip, values in scene.pyramid)
PRESETS = {
    "paper": ("Paper", "The paper's method at its Figure 8 operating point: centre placement, 8-bit levels, "
              "P3 against 8 neighbours, one global threshold searched for 1/2 sample per pixel", {
                  "naive": False, "preset": "paper", "start": "4", "metric": "P3", "stencil": "8",
                  "mode": "target_spp", "target_spp": 0.5, "demultiplex": True, "indirect": "ao",
                  "indirect_samples": 16, "light_samples": 8, "sample_pattern": "shared",
                  "viewport_sample_pattern": "shared", "shadows": True}),
    "balanced": ("Balanced", "The project's method at a threshold that keeps the error near 1%: nested grids, "
                 "area-weighted threshold, float levels", {
                     "naive": False, "preset": "default", "start": "4", "metric": "P3", "stencil": "8",
                     "mode": "threshold", "threshold": 0.5, "demultiplex": True, "indirect": "diffuse",
                     "indirect_samples": 16, "light_samples": 4, "sample_pattern": "per_pixel",
                     "viewport_sample_pattern": "shared", "shadows": True}),
    "fast": ("Fast", "Interactive: a coarser start, a 4-neighbour stencil, fewer indirect rays, and the "
             "threshold adapted to hold 50 ms per viewport frame", {
                 "naive": False, "preset": "default", "start": "8", "metric": "P3", "stencil": "4",
                 "mode": "time_budget", "target_ms": 50.0, "threshold": 1.0, "demultiplex": True,
                 "indirect": "ao", "indirect_samples": 4, "light_samples": 1, "sample_pattern": "shared",
                 "viewport_sample_pattern": "shared", "shadows": True}),
}
PRESET_ITEMS = tuple((key, label, tip) for key, (label, tip, _values) in PRESETS.items())


def apply_preset(settings, name: str) -> dict:
    """Set the values of preset ``name`` on ``settings`` (a ``scene.pyramid``); returns them."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; one of {', '.join(PRESETS)}")
    values = PRESETS[name][2]
    for key, value in values.items():
        setattr(settings, key, value)
    return values


class PYRAMID_OT_preset(bpy.types.Operator):  # noqa: N801 - Blender's CATEGORY_OT_name convention
    """Apply a preset of the Pyramid render settings"""

    bl_idname = "pyramid.preset"
    bl_label = "Pyramid Preset"
    bl_options = {"REGISTER", "UNDO"}

    name: EnumProperty(name="Preset", description="Which configuration to apply", items=PRESET_ITEMS)

    @classmethod
    def description(cls, context, properties):
        return PRESETS[properties.name][1]

    def execute(self, context):
        apply_preset(context.scene.pyramid, self.name)
        self.report({"INFO"}, f"Pyramid: {PRESETS[self.name][0]} preset applied")
        return {"FINISHED"}


class PYRAMID_MT_presets(bpy.types.Menu):  # noqa: N801 - Blender's CATEGORY_MT_name convention
    bl_label = "Pyramid Presets"

    def draw(self, context):
        for key, (label, _tip, _values) in PRESETS.items():
            self.layout.operator(PYRAMID_OT_preset.bl_idname, text=label).name = key


classes = (PYRAMID_OT_preset, PYRAMID_MT_presets)
register, unregister = bpy.utils.register_classes_factory(classes)
