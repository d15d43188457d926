"""Export Maps: one multilayer EXR (``core/imageio.py``: numpy and the standard library, so it works in a stock
Blender) with the pyramid's image and the maps of paper Figure 8:
Combined (RGBA), Pyramid Level (0 = coarsest), Sample Mask (1 = own sample), Error (|pyramid - reference|
summed over RGB) and the Reference (full-sample) image."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from ..engine.requirements import operator_poll
from . import _common

# (layer, channels), names as the engine's render passes; readers list them in this order (the file's channel list
# itself is sorted by name, as OpenEXR requires).
LAYERS = (("Combined", "RGBA"), ("Pyramid Level", "X"), ("Sample Mask", "X"), ("Error", "X"),
          ("Reference", "RGBA"))


def write_maps(path: str, frame, metadata: dict):
    """Write the maps of a :class:`~pyramid.engine.frame.FrameResult` (with a reference) as a float32 EXR,
    rows top to bottom as image files keep them (the frame's arrays are Blender's, bottom to top)."""
    import numpy as np

    from ..core.imageio import write_exr

    planes = {"Combined": frame.combined, "Pyramid Level": frame.level_map[..., None],
              "Sample Mask": frame.sample_mask[..., None], "Error": frame.error[..., None],
              "Reference": frame.reference}
    layers = {layer: (np.asarray(planes[layer], np.float32)[::-1, :, :len(chans)], chans) for layer, chans in LAYERS}
    write_exr(path, layers, metadata=metadata, compression="zip")


class PYRAMID_OT_export_maps(bpy.types.Operator, ExportHelper):  # noqa: N801
    """Render the current view (in a 3D viewport) or the scene camera with its full-sample reference and write
    the image, level map, sample mask and error into one multilayer EXR"""

    bl_idname = "pyramid.export_maps"
    bl_label = "Export Maps"
    bl_options = {"REGISTER"}

    filename_ext = ".exr"
    filter_glob: StringProperty(default="*.exr", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return operator_poll(cls, context)

    def execute(self, context):
        if not self.filepath:
            return _common.fail(self, ValueError("no file to write: give a filepath"))
        path = bpy.path.abspath(self.filepath)
        try:
            from ..core.result import spp_text

            data = _common.export_for(context, view=_common.use_view(context))
            frame = _common.render_with_reference(data, _common.options_of(context.scene))
            m = _common.measures(frame.combined, frame.reference)
            st = frame.stats
            write_maps(path, frame, {"Pyramid spp": spp_text(st["spp"]), "Pyramid threshold": f"{st['threshold']:.6g}",
                                     "Pyramid config": st["config"], "Pyramid error E": f"{m['E']:.4f}",
                                     "Pyramid PSNR": f"{m['PSNR']:.3f}"})
        except (ValueError, RuntimeError, OSError, MemoryError) as exc:
            return _common.fail(self, exc)
        self.report({"INFO"}, f"Pyramid: maps written to {path} ({_common.format_measures(m)})")
        return {"FINISHED"}


classes = (PYRAMID_OT_export_maps,)
register, unregister = bpy.utils.register_classes_factory(classes)
