"""The render passes of the PYRAMID engine, declared once for the compositor and for the render result."""

from __future__ import annotations

# (name, channels, channel ids, type). "Combined" and "Depth" are Blender's own names, so the compositor
# and file outputs treat them as usual; "Albedo" is the demultiplexed surface colour (paper section
# "Channel Demultiplexing"); "Pyramid Level" is the level each pixel's value came from (0 = coarsest) and
# "Sample Mask" is 1 where the pixel's value is its own sample; "Error" (|pyramid - naive| summed over
# RGB, the per-pixel term of the paper's E) only when the settings ask for a reference.
PASSES = (
    ("Combined", 4, "RGBA", "COLOR"),
    ("Depth", 1, "Z", "VALUE"),
    ("Albedo", 3, "RGB", "COLOR"),
    ("Pyramid Level", 1, "X", "VALUE"),
    ("Sample Mask", 1, "X", "VALUE"),
)
ERROR_PASS = ("Error", 1, "X", "VALUE")


def pass_list(error_pass: bool) -> tuple:
    """The passes a render with these settings produces."""
    return PASSES + ((ERROR_PASS,) if error_pass else ())


def register_passes(engine, scene, view_layer):
    """``update_render_passes``: tell the compositor which passes the view layer gets."""
    settings = getattr(scene, "pyramid", None)
    for name, channels, chan_id, kind in pass_list(bool(settings and settings.error_pass)):
        engine.register_pass(scene, view_layer, name, channels, chan_id, kind)


def add_passes(engine, view_layer_name: str, error_pass: bool, existing=()):
    """Add the non-default passes to the coming render result (before ``begin_result``)."""
    for name, channels, chan_id, _kind in pass_list(error_pass):
        if name == "Combined" or name in existing:
            continue
        engine.add_pass(name, channels, chan_id, layer=view_layer_name)
