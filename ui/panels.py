"""Render Properties > Pyramid: presets, Sampling, Channels, Overlays (with the analysis operators) and Film.

Every property carries its tooltip in ``ui/properties.py``; the panels only arrange them. The built-in panels
the engine honours (camera, light, world, output, dimensions) are enabled for it in ``engine/__init__.py``.
"""

from __future__ import annotations

import bpy


class PyramidButtonsPanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {"PYRAMID"}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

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
        col.separator()
        col.prop(settings, "mode")
        if settings.mode == "threshold":
            col.prop(settings, "threshold")
        elif settings.mode == "target_spp":
            col.prop(settings, "target_spp")
        else:
            col.prop(settings, "target_ms")
            col.prop(settings, "threshold", text="Render Threshold")
        layout.prop(context.scene.render, "preview_pixel_size", text="Viewport Pixel Size")


class RENDER_PT_pyramid_channels(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801
    bl_label = "Channels"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.split_layout()
        settings = context.scene.pyramid
        layout.prop(settings, "demultiplex")
        layout.prop(settings, "indirect")
        col = layout.column()
        col.active = settings.indirect != "none"
        col.prop(settings, "indirect_samples")
        col.prop(settings, "sample_pattern")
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
        layout.row().prop(settings, "overlay", expand=True)
        col = layout.column()
        col.active = settings.overlay != "none"
        col.prop(settings, "overlay_mode")
        sub = col.column()
        sub.active = settings.overlay_mode == "over"
        sub.prop(settings, "overlay_opacity")
        col.prop(settings, "show_legend")
        layout.prop(settings, "show_stats")
        layout.prop(settings, "error_pass")
        col = layout.column(align=True)
        col.operator("pyramid.error_map", icon="IMAGE_RGB")
        col.operator("pyramid.sweep", icon="GRAPH")
        col.operator("pyramid.export_maps", icon="EXPORT")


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


classes = (RENDER_PT_pyramid, RENDER_PT_pyramid_sampling, RENDER_PT_pyramid_channels, RENDER_PT_pyramid_overlays,
           RENDER_PT_pyramid_paper_scenes, RENDER_PT_pyramid_film)
register, unregister = bpy.utils.register_classes_factory(classes)
