"""Render Properties > Pyramid: the engine's settings (scene.pyramid) and the film options it honours."""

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


class RENDER_PT_pyramid(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801 - Blender's CATEGORY_PT_name convention
    bl_label = "Pyramid"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.pyramid
        layout.prop(settings, "naive")
        col = layout.column()
        col.active = not settings.naive
        col.prop(settings, "preset")
        col.prop(settings, "start")
        col.prop(settings, "metric")
        col.prop(settings, "stencil")
        col.prop(settings, "mode")
        if settings.mode == "threshold":
            col.prop(settings, "threshold")
        else:
            col.prop(settings, "target_spp")
        layout.prop(settings, "error_pass")


class RENDER_PT_pyramid_light(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801 - Blender's CATEGORY_PT_name convention
    bl_label = "Light Paths"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.pyramid
        layout.prop(settings, "shadows")
        layout.prop(settings, "light_samples")
        layout.prop(settings, "indirect")
        col = layout.column()
        col.active = settings.indirect != "none"
        col.prop(settings, "indirect_samples")
        col.prop(settings, "sample_pattern")
        sub = col.column()
        sub.active = settings.indirect == "ao"
        sub.prop(settings, "ao_distance")


class RENDER_PT_pyramid_film(PyramidButtonsPanel, bpy.types.Panel):  # noqa: N801 - Blender's CATEGORY_PT_name convention
    bl_label = "Film"
    bl_parent_id = "RENDER_PT_pyramid"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(context.scene.render, "film_transparent", text="Transparent")


classes = (RENDER_PT_pyramid, RENDER_PT_pyramid_light, RENDER_PT_pyramid_film)
register, unregister = bpy.utils.register_classes_factory(classes)
