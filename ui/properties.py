"""The Pyramid settings saved in the .blend: one PropertyGroup on the scene (``scene.pyramid``).

Names are the core's names (``start``, ``metric``, ``stencil``, ``threshold``, ``target_spp``; see
``core/config.py``), so a setting reads the same in Python, GLSL defines and the UI.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

# Enum items are module-level constants (Blender keeps references to the strings).
START_ITEMS = (
    ("2", "1/2", "The coarsest level has half the output resolution per axis"),
    ("4", "1/4", "The coarsest level has a quarter of the output resolution per axis (the paper's choice)"),
    ("8", "1/8", "The coarsest level has an eighth of the output resolution per axis"),
    ("16", "1/16", "The coarsest level has a sixteenth of the output resolution per axis"),
)
METRIC_ITEMS = (
    ("P1", "P1", "Residual of a constant fitted to the 3x3 neighbourhood"),
    ("P3", "P3", "Residual of a linear polynomial through the centre and its 4 axis neighbours (the paper's)"),
    ("P5", "P5", "Residual of a 5-term quadratic"),
    ("P9", "P9", "Residual of a 9-term biquadratic"),
    ("contrast", "Contrast", "Mitchell's contrast (max-min)/(max+min) over the 3x3 stencil"),
)
STENCIL_ITEMS = tuple((str(n), str(n), f"Compare the fit against {n} neighbours") for n in (4, 8, 12, 20, 24, 46))
MODE_ITEMS = (
    ("threshold", "Threshold", "Refine where the area-weighted error metric exceeds the threshold"),
    ("target_spp", "Target Samples", "Search the threshold that takes the given samples per pixel"),
    ("time_budget", "Time Budget", "Viewport: hold the target time per redraw: whole frames with the threshold "
                                   "adapted frame to frame where a frame fits, else each view refined over "
                                   "redraws of at most that time (final renders use the Threshold)"),
)
PRESET_ITEMS = (
    ("default", "Default", "The project's method: nested grids, area-weighted threshold, float levels"),
    ("paper", "Paper", "The paper's released harness: centre placement, 8-bit levels, one global threshold"),
)
INDIRECT_ITEMS = (
    ("none", "None", "Direct light and a constant world term only"),
    ("ao", "Ambient Occlusion", "World light weighted by the unoccluded fraction of the hemisphere"),
    ("diffuse", "Diffuse Bounce", "One bounce of diffuse indirect light (direct light and world at the bounce)"),
)
OVERLAY_ITEMS = (
    ("none", "Image", "The rendered image only"),
    ("levels", "Levels", "The pyramid level each pixel's value came from: white the coarsest, black the finest "
                         "(paper Figure 8d)"),
    ("mask", "Samples", "Pixels whose value is their own sample (paper Figure 8b)"),
    ("error", "Error x10", "Colour error against a full-sample reference render, times 10 (paper Figure 8c); the "
                           "reference is rendered when this is shown"),
)
OVERLAY_MODE_ITEMS = (
    ("over", "Over", "Blend the overlay over the image"),
    ("instead", "Instead", "Show the overlay instead of the image"),
)
PATTERN_ITEMS = (
    ("per_pixel", "Decorrelated", "Directions rotated by a per-pixel hash, and the noise filtered out of the "
                                  "light before the output, guided by the surfaces (soft shadows and "
                                  "bounced light as Cycles shows them)"),
    ("shared", "Shared", "Every pixel uses the same stratified directions: no noise, fewer samples, but faint "
                         "copies of objects along the shared directions and soft shadows drawn as a few hard "
                         "ones"),
)


def _redraw_viewports(_self, context):
    """Redraw the 3D viewports when a setting changes: a property set from a panel or a script does not
    always send the depsgraph update that makes a Rendered viewport look at its settings again."""
    wm = getattr(context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


class PyramidSceneSettings(bpy.types.PropertyGroup):
    """Render settings of the Pyramid engine (scene.pyramid)."""

    __slots__ = ()

    naive: BoolProperty(
        name="Naive",
        description="Take one sample per output pixel instead of the pyramid (for comparisons)",
        default=False,
        update=_redraw_viewports,
    )
    preset: EnumProperty(name="Method", description="Base configuration of the pyramid", items=PRESET_ITEMS,
                         default="default", update=_redraw_viewports)
    start: EnumProperty(name="Start Level", description="Resolution of the coarsest pyramid level",
                        items=START_ITEMS, default="4", update=_redraw_viewports)
    metric: EnumProperty(name="Metric", description="Interpolation error metric (paper section "
                         "\"Interpolation Error Metric\")", items=METRIC_ITEMS, default="P3", update=_redraw_viewports)
    stencil: EnumProperty(name="Stencil", description="Neighbours the metric's fit is compared against",
                          items=STENCIL_ITEMS, default="8", update=_redraw_viewports)
    guide: BoolProperty(
        name="Geometry Guided",
        description="Judge and interpolate the light per surface: a coarse sample lends its light only to "
                    "pixels on the same object, material and plane, and a pixel whose surface no coarse "
                    "sample hit is sampled (the default method's nested placement only)",
        default=True,
        update=_redraw_viewports,
    )
    reuse_frames: BoolProperty(
        name="Reuse Across Frames",
        description="Take the indirect light of the previous frame's samples (the last viewport redraw, or "
                    "the last frame of an animation) where they saw the same surface points, instead of "
                    "tracing it again; what moved and its surroundings are traced afresh, and a change of "
                    "lights, materials or world starts over",
        default=True,
        update=_redraw_viewports,
    )
    antialias: BoolProperty(
        name="Antialias Outlines",
        description="Where an outline crosses a pixel (a neighbour shows another surface or the "
                    "background), trace 4 more camera rays through it and average what they see: the colour "
                    "of the pixel around that shows the surface each one hits, or the background; with Film "
                    "Transparent the outline's alpha becomes its coverage",
        default=True,
        update=_redraw_viewports,
    )
    mode: EnumProperty(name="Refine By", description="Fixed threshold, or a threshold searched to a sample "
                       "budget", items=MODE_ITEMS, default="threshold", update=_redraw_viewports)
    threshold: FloatProperty(
        name="Threshold",
        description="A pixel is sampled where the area-weighted metric exceeds this (0 samples everything "
                    "that differs; larger is faster and less exact)",
        default=0.5, min=0.0, soft_max=8.0, precision=4, step=10,
        update=_redraw_viewports,
    )
    target_spp: FloatProperty(
        name="Target Samples",
        description="Samples per output pixel (all levels) the threshold search aims at",
        default=0.35, min=0.01, max=4.0, precision=3, step=1,
        update=_redraw_viewports,
    )
    indirect: EnumProperty(name="Indirect Light", description="The expensive channel, taken through the "
                           "pyramid", items=INDIRECT_ITEMS, default="diffuse", update=_redraw_viewports)
    indirect_samples: IntProperty(
        name="Indirect Samples",
        description="Rays per sample for ambient occlusion or the diffuse bounce (the sample is their mean)",
        default=16, min=1, max=1024,
        update=_redraw_viewports,
    )
    light_samples: IntProperty(
        name="Light Samples",
        description="Shadow rays per sample for soft lights (area lights, lights with a radius, a sun with an "
                    "angle)",
        default=8, min=1, max=256,
        update=_redraw_viewports,
    )
    ao_distance: FloatProperty(
        name="AO Distance", description="Occluders farther than this do not darken (ambient occlusion)",
        default=2.0, min=0.001, soft_max=100.0, unit="LENGTH",
        update=_redraw_viewports,
    )
    sample_pattern: EnumProperty(name="Render Pattern", description="How the indirect and shadow rays of a pixel "
                                 "are chosen in final renders (F12, batch)", items=PATTERN_ITEMS,
                                 default="per_pixel", update=_redraw_viewports)
    viewport_sample_pattern: EnumProperty(
        name="Viewport Pattern",
        description="How the indirect and shadow rays of a pixel are chosen in the viewport (Shared: fewer "
                    "samples for the same error, no filter pass)",
        items=PATTERN_ITEMS, default="shared", update=_redraw_viewports)
    shadows: BoolProperty(name="Shadows", description="Trace shadow rays to the lights", default=True,
                          update=_redraw_viewports)
    error_pass: BoolProperty(
        name="Error Pass",
        description="Also render the naive image and add an Error pass (|pyramid - naive| summed over RGB)",
        default=False,
        update=_redraw_viewports,
    )
    target_ms: FloatProperty(
        name="Frame Time",
        description="Time Budget mode: the viewport's time per redraw (milliseconds) that is held",
        default=50.0, min=1.0, soft_max=1000.0, max=60000.0, precision=0, step=500,
        update=_redraw_viewports,
    )
    demultiplex: BoolProperty(
        name="Demultiplex",
        description="Take only the light through the pyramid and apply albedo, textures and emission per output "
                    "pixel, so texture detail stays sharp (paper section \"Channel Demultiplexing\"); off "
                    "interpolates the finished colour",
        default=True,
        update=_redraw_viewports,
    )
    overlay: EnumProperty(name="Overlay", description="What the viewport shows over or instead of the image "
                          "(paper Figure 8)", items=OVERLAY_ITEMS, default="none", update=_redraw_viewports)
    overlay_mode: EnumProperty(name="Overlay Mode", description="Draw the overlay over the image or instead of it",
                               items=OVERLAY_MODE_ITEMS, default="over", update=_redraw_viewports)
    overlay_opacity: FloatProperty(
        name="Opacity", description="Opacity of an overlay drawn over the image", default=0.6, min=0.0, max=1.0,
        subtype="FACTOR",
        update=_redraw_viewports,
    )
    show_legend: BoolProperty(name="Legend", description="Draw a small legend of the overlay's colours in the "
                              "viewport", default=True, update=_redraw_viewports)
    show_stats: BoolProperty(name="Statistics", description="Draw level, samples per pixel, frame time and "
                             "threshold in the viewport (they are also in the status bar)", default=True,
                             update=_redraw_viewports)

    @classmethod
    def register(cls):
        bpy.types.Scene.pyramid = PointerProperty(type=cls, name="Pyramid", description="Pyramid render settings")

    @classmethod
    def unregister(cls):
        del bpy.types.Scene.pyramid


classes = (PyramidSceneSettings,)
register, unregister = bpy.utils.register_classes_factory(classes)
