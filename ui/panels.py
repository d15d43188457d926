"""Render Properties > Pyramid: presets, Sampling, Channels, Overlays (with the analysis operators) and Film;
the 3D View's sidebar tab Pyramid and a section of the viewport's Shading popover (Rendered shading) with
what an artist changes while looking at the preview. Both show the same ``scene.pyramid`` properties.

Every property carries its tooltip in ``ui/properties.py``; the panels only arrange them. The built-in panels
the engine honours (camera, light, world, output, dimensions) are enabled for it in ``engine/__init__.py``.
"""

from __future__ import annotations

import bpy

from ..core.config import NAMED


class PyramidPanel:
    """Shown while the scene renders with Pyramid."""

    COMPAT_ENGINES = {"PYRAMID"}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class PyramidButtonsPanel(PyramidPanel):
    """Render Properties > Pyramid and its subpanels."""

    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    def split_layout(self):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        return layout


class RENDER_PT_pyramid(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801 - Blender's CATEGORY_PT_name convention
    bl_label = "Pyramid"

    def draw_header_preset(self, context):
        self.layout.menu("PYRAMID_MT_presets", text="Presets")

    def draw(self, context):
        from .presets import PRESETS

        row = self.layout.row(align=True)
        for key, (label, _tip, _values) in PRESETS.items():
            row.operator("pyramid.preset", text=label).name = key


def draw_refinement(layout, settings):
    """How the pyramid refines: the mode and its threshold, target samples or frame time."""
    layout.prop(settings, "mode")
    if settings.mode == "threshold":
        layout.prop(settings, "threshold")
    elif settings.mode == "target_spp":
        layout.prop(settings, "target_spp")
    else:
        layout.prop(settings, "target_ms")
        layout.prop(settings, "threshold", text="Render Threshold")


def draw_overlay_settings(layout, settings, *, compact: bool = False):
    """The overlay (none, level map, sample mask, error x10) and how it is drawn; ``compact``: a menu instead
    of a row of buttons (the sidebar is too narrow for their names)."""
    if compact:
        layout.prop(settings, "overlay")
    else:
        layout.row().prop(settings, "overlay", expand=True)
    col = layout.column()
    col.active = settings.overlay != "none"
    col.prop(settings, "overlay_mode")
    sub = col.column()
    sub.active = settings.overlay_mode == "over"
    sub.prop(settings, "overlay_opacity")
    col.prop(settings, "show_legend")
    layout.prop(settings, "show_stats")


def draw_analysis(layout):
    """The analysis operators; in a 3D viewport they measure its view, elsewhere the scene camera."""
    col = layout.column(align=True)
    col.operator("pyramid.error_map", icon="IMAGE_RGB")
    col.operator("pyramid.sweep", icon="GRAPH")
    col.operator("pyramid.export_maps", icon="EXPORT")


class RENDER_PT_pyramid_sampling(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Sampling"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.split_layout()
        settings = context.scene.pyramid
        layout.prop(settings, "naive")
        col = layout.column()
        col.active = not settings.naive
        col.prop(settings, "preset")
        col.prop(settings, "start")
        col.prop(settings, "metric")
        col.prop(settings, "stencil")
        sub = col.column()
        sub.active = NAMED[settings.preset].placement == "nested"
        sub.prop(settings, "guide")
        col.prop(settings, "reuse_frames")
        col.separator()
        draw_refinement(col, settings)
        layout.prop(context.scene.render, "preview_pixel_size", text="Viewport Pixel Size")


class RENDER_PT_pyramid_channels(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Channels"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.split_layout()
        settings = context.scene.pyramid
        layout.prop(settings, "demultiplex")
        sub = layout.column()
        sub.active = settings.demultiplex
        sub.prop(settings, "antialias")
        layout.prop(settings, "indirect")
        col = layout.column()
        col.active = settings.indirect != "none"
        col.prop(settings, "indirect_samples")
        col.prop(settings, "sample_pattern")
        col.prop(settings, "viewport_sample_pattern")
        sub = col.column()
        sub.active = settings.indirect == "ao"
        sub.prop(settings, "ao_distance")
        layout.prop(settings, "shadows")
        col = layout.column()
        col.active = settings.shadows
        col.prop(settings, "light_samples")


class RENDER_PT_pyramid_overlays(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Overlays"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.split_layout()
        settings = context.scene.pyramid
        draw_overlay_settings(layout, settings)
        layout.prop(settings, "error_pass")
        draw_analysis(layout)


class RENDER_PT_pyramid_paper_scenes(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Paper Scenes"
    bl_parent_id = "RENDER_PT_pyramid"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        col = self.split_layout().column(align=True)
        for key, label, icon in (("mandelbrot", "Render Mandelbrot Zoom", "SEQ_CHROMA_SCOPE"),
                                 ("aurora", "Render Aurora", "LIGHT_SUN")):
            col.operator("pyramid.render_paper_scene", text=label, icon=icon).scene_name = key


class RENDER_PT_pyramid_film(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Film"
    bl_parent_id = "RENDER_PT_pyramid"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.split_layout()
        layout.prop(context.scene.render, "film_transparent", text="Transparent")


def draw_preview(layout, context):
    """What an artist changes while looking at the Rendered viewport: the refinement, the start level, the
    overlay with its legend, the live statistics, and the analysis of the current view. The same
    ``scene.pyramid`` properties as Render Properties > Pyramid (one source of truth)."""
    from ..engine import live

    settings = context.scene.pyramid
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    col.active = not settings.naive
    draw_refinement(col, settings)
    col.prop(settings, "start")
    layout.separator()
    draw_overlay_settings(layout, settings, compact=True)
    box = layout.box()
    lines = live.lines()
    if not lines:
        lines = ["Switch the viewport to Rendered shading"]
    for line in lines:
        box.label(text=line)
    draw_analysis(layout)


class VIEW3D_PT_pyramid(PyramidPanel, bpy.types.Panel):  # noqa: N801
    """The Pyramid tab of the 3D View's sidebar (N): the viewport preview's settings and statistics."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Pyramid"
    bl_label = "Pyramid Preview"

    def draw(self, context):
        draw_preview(self.layout, context)


def draw_shading_popover(self, context):
    """Appended to the viewport's Shading popover: the preview settings while it shows Rendered shading."""
    shading = getattr(context.space_data, "shading", None)
    if context.engine != "PYRAMID" or shading is None or shading.type != "RENDERED":
        return
    layout = self.layout
    layout.separator()
    layout.label(text="Pyramid")
    draw_preview(layout.column(), context)


classes = (RENDER_PT_pyramid, RENDER_PT_pyramid_sampling, RENDER_PT_pyramid_channels, RENDER_PT_pyramid_overlays,
           RENDER_PT_pyramid_paper_scenes, RENDER_PT_pyramid_film, VIEW3D_PT_pyramid)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.VIEW3D_PT_shading.append(draw_shading_popover)


def unregister():
    bpy.types.VIEW3D_PT_shading.remove(draw_shading_popover)
    _unregister_classes()
