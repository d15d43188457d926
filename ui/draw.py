"""Drawing numpy images, overlays, legends and statistics with Blender's ``gpu`` module.

Everything here draws into whatever framebuffer is bound: the 3D viewport's in ``view_draw``, or a
``gpu.types.GPUOffScreen`` in tests. Coordinates are pixels of that framebuffer, origin bottom left (numpy
rows bottom to top, as Blender's images). Each function sets its own pixel-space projection, so the result
does not depend on the matrices the caller left behind.

Colour: the viewport's colour buffer is scene-linear and Blender applies the scene's view transform when it
shows it, so the rendered image is drawn as it is (``RenderEngine.bind_display_space_shader`` binds the
image shader for that), while the overlays and the legend, whose colours are display-referred
(``core/overlays.py``), are converted to linear first (``scene_linear=True``) so that the Standard view
transform brings back exactly their colours. An offscreen framebuffer shows values as they are
(``scene_linear=False``).

The ``gpu`` module draws in background mode only after Blender has initialised the GPU (any render of the
Workbench engine does); before that it raises "not available in background mode".
"""

from __future__ import annotations

import numpy as np

from ..core.colour import srgb_to_linear

F32 = np.float32
LEGEND_FONT_SIZE = 12  # pixels at UI scale 1
LEGEND_SWATCH = 12
LEGEND_PAD = 6


def display_to_target(rgba: np.ndarray, scene_linear: bool) -> np.ndarray:
    """Display-referred RGBA (straight alpha) as the values to draw into the target framebuffer."""
    out = np.array(rgba, F32, copy=True)
    if scene_linear:
        out[..., :3] = srgb_to_linear(out[..., :3])
    return out


def _check_rgba(image) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"an image to draw is (height, width, 1|3|4), not {a.shape}")
    a = a.astype(F32, copy=False)
    if a.shape[2] == 1:
        a = np.concatenate([np.repeat(a, 3, axis=2), np.ones(a.shape[:2] + (1,), F32)], axis=2)
    elif a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,), F32)], axis=2)
    return np.ascontiguousarray(a)


IMAGE_FORMAT = "RGBA16F"  # the viewport's image and overlay textures: half floats, as Blender's own viewport
# display keeps renders (a 1920x1080 upload took 29 ms as RGBA32F on llvmpipe, 9 to 23 ms as RGBA16F, in
# Blender's UI thread); 11 bits of mantissa are far below what a display shows


def make_texture(image, texture_format: str = IMAGE_FORMAT):
    """A ``gpu.types.GPUTexture`` (``texture_format``) holding ``image`` (h, w, 1|3|4) float, rows bottom to top."""
    import gpu

    a = _check_rgba(image)
    h, w = a.shape[:2]
    limit = gpu.capabilities.max_texture_size_get()
    if w > limit or h > limit:
        raise ValueError(f"a {w}x{h} image is larger than this GPU's textures ({limit} pixels per side)")
    buf = gpu.types.Buffer("FLOAT", a.size, a.reshape(-1))
    return gpu.types.GPUTexture((w, h), format=texture_format, data=buf)


def upscale_nearest(image: np.ndarray, factor: int) -> np.ndarray:
    """Each pixel repeated ``factor`` times per axis (the viewport's pixel size: Blender's textures made
    from Python filter linearly, so blocky pixels are made here)."""
    if factor == 1:
        return image
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


class TextureCache:
    """Keeps one texture per name and uploads again only when a different array is given (by identity):
    the viewport redraws far more often than the session makes a new image."""

    def __init__(self):
        self._items: dict = {}

    def get(self, name: str, source, prepare=None):
        """The texture of ``prepare(source)`` (``source`` itself without ``prepare``) under ``name``; None
        for None. ``prepare`` runs only when ``source`` is a new array."""
        if source is None:
            self._items.pop(name, None)
            return None
        item = self._items.get(name)
        if item is None or item[0] is not source:
            item = (source, make_texture(prepare(source) if prepare is not None else source))
            self._items[name] = item
        return item[1]


def _pixel_projection(target_size):
    """Projection matrix mapping framebuffer pixels (0..w, 0..h) to clip space."""
    from mathutils import Matrix

    w, h = (float(v) for v in target_size)
    return Matrix(((2.0 / w, 0, 0, -1.0), (0, 2.0 / h, 0, -1.0), (0, 0, -1.0, 0), (0, 0, 0, 1.0)))


class _PixelSpace:
    """``with _PixelSpace(size):`` draws in framebuffer pixels without a depth test, restoring the caller's
    matrices and depth test after (the depth test a caller left on, as Blender 4.2 does after a render, would
    reject every flat quad drawn here)."""

    def __init__(self, target_size):
        self.size = target_size

    def __enter__(self):
        import gpu

        self._mv = gpu.matrix.push_pop()
        self._pr = gpu.matrix.push_pop_projection()
        self._mv.__enter__()
        self._pr.__enter__()
        gpu.matrix.load_identity()
        gpu.matrix.load_projection_matrix(_pixel_projection(self.size))
        self._depth = gpu.state.depth_test_get()
        gpu.state.depth_test_set("NONE")
        return self

    def __exit__(self, *exc):
        import gpu

        gpu.state.depth_test_set(self._depth)
        self._pr.__exit__(*exc)
        self._mv.__exit__(*exc)
        return False


_QUAD = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


def _rect_batch(shader, rect, uv=True):
    from gpu_extras.batch import batch_for_shader

    x, y, w, h = (float(v) for v in rect)
    pos = [(x + u * w, y + v * h, 0.0) for u, v in _QUAD]
    attrs = {"pos": pos, "texCoord": list(_QUAD)} if uv else {"pos": pos}
    return batch_for_shader(shader, "TRI_FAN", attrs)


def _check_rect(rect, target_size):
    if len(rect) != 4 or rect[2] <= 0 or rect[3] <= 0:
        raise ValueError(f"a rectangle is (x, y, width, height) with a positive size, not {tuple(rect)}")
    if len(target_size) != 2 or min(target_size) < 1:
        raise ValueError(f"the framebuffer size must be at least 1x1, not {tuple(target_size)}")


def draw_texture(texture, rect, target_size, *, opacity: float = 1.0, blend: str = "ALPHA_PREMULT"):
    """Draw ``texture`` stretched over ``rect`` (x, y, w, h in pixels) of a ``target_size`` framebuffer.

    ``blend``: ``ALPHA_PREMULT`` for the rendered image (premultiplied, as Blender's render results),
    ``ALPHA`` for overlays (straight alpha), ``NONE`` to replace. ``opacity`` scales the texture (all four
    channels with premultiplied alpha, alpha only otherwise).
    """
    import gpu

    _check_rect(rect, target_size)
    if opacity >= 1.0:
        shader = gpu.shader.from_builtin("IMAGE")
    else:
        shader = gpu.shader.from_builtin("IMAGE_COLOR")
    batch = _rect_batch(shader, rect)
    previous = gpu.state.blend_get()
    gpu.state.blend_set(blend)
    try:
        with _PixelSpace(target_size):
            shader.bind()
            shader.uniform_sampler("image", texture)
            if opacity < 1.0:
                o = float(max(opacity, 0.0))
                shader.uniform_float("color", (o, o, o, o) if blend == "ALPHA_PREMULT" else (1.0, 1.0, 1.0, o))
            batch.draw(shader)
    finally:
        gpu.state.blend_set(previous)


def draw_rect(rect, colour, target_size, *, blend: str = "ALPHA"):
    """A filled rectangle in one colour (RGBA as it lands in the framebuffer)."""
    import gpu

    _check_rect(rect, target_size)
    shader = gpu.shader.from_builtin("UNIFORM_COLOR")
    batch = _rect_batch(shader, rect, uv=False)
    previous = gpu.state.blend_get()
    gpu.state.blend_set(blend)
    try:
        with _PixelSpace(target_size):
            shader.bind()
            shader.uniform_float("color", tuple(float(c) for c in colour))
            batch.draw(shader)
    finally:
        gpu.state.blend_set(previous)


def draw_overlay(texture, rect, target_size, *, mode: str = "over", opacity: float = 0.6):
    """An overlay texture (straight alpha, already in the target's colour space) over the image already drawn
    (``mode="over"``, at ``opacity``), or instead of it: black where the overlay is transparent, as
    ``core.overlays.composite`` with ``mode="instead"``."""
    from ..core.overlays import MODES

    if mode not in MODES:
        raise ValueError(f"overlay mode must be one of {MODES}, got {mode!r}")
    if mode == "instead":
        draw_rect(rect, (0.0, 0.0, 0.0, 1.0), target_size, blend="NONE")
        draw_texture(texture, rect, target_size, blend="ALPHA")
    else:
        draw_texture(texture, rect, target_size, opacity=opacity, blend="ALPHA")


def legend_layout(entries, *, origin=(10, 10), scale: float = 1.0, title: str | None = None) -> list[dict]:
    """Where each legend row goes: swatch rectangles and text positions, bottom-up from ``origin``
    (bpy-free, so tests can look at the pixels of each swatch). Entries are (label, RGBA) from
    ``core.overlays.legend``; a row with alpha 0 gets an outlined empty swatch."""
    x0, y0 = origin
    s = LEGEND_SWATCH * scale
    step = (LEGEND_SWATCH + LEGEND_PAD) * scale
    rows = []
    for k, (label, colour) in enumerate(reversed(list(entries))):
        y = y0 + k * step
        rows.append({"swatch": (x0, y, s, s), "colour": tuple(colour), "label": label,
                     "text": (x0 + s + LEGEND_PAD * scale, y + 2 * scale)})
    if title:
        rows.append({"swatch": None, "colour": None, "label": title,
                     "text": (x0, y0 + len(rows) * step + 2 * scale)})
    return rows


def draw_legend(entries, target_size, *, origin=(10, 10), scale: float = 1.0, title: str | None = None,
                scene_linear: bool = False, text_colour=(1.0, 1.0, 1.0, 1.0)):
    """Draw a legend (swatches and labels with ``blf``) on a dark translucent box; returns its rows."""
    import blf

    rows = legend_layout(entries, origin=origin, scale=scale, title=title)
    if not rows:
        return rows
    font = 0
    blf.size(font, LEGEND_FONT_SIZE * scale)
    right = max(r["text"][0] + blf.dimensions(font, r["label"])[0] for r in rows)
    top = max(r["text"][1] for r in rows) + LEGEND_FONT_SIZE * scale
    pad = LEGEND_PAD * scale
    box = (origin[0] - pad, origin[1] - pad, right - origin[0] + 2 * pad, top - origin[1] + 2 * pad)
    draw_rect(box, (0.0, 0.0, 0.0, 0.55), target_size)
    tc = display_to_target(np.array(text_colour, F32), scene_linear)
    for r in rows:
        if r["swatch"] is not None:
            c = display_to_target(np.array(r["colour"], F32), scene_linear)
            x, y, w, h = r["swatch"]
            if c[3] > 0:
                draw_rect(r["swatch"], c, target_size, blend="NONE")
            else:  # "transparent" entries: an outline
                edge = (*tc[:3], 1.0)
                for side in ((x, y, w, 1), (x, y + h - 1, w, 1), (x, y, 1, h), (x + w - 1, y, 1, h)):
                    draw_rect(side, edge, target_size)
        with _PixelSpace(target_size):
            blf.color(font, *(float(v) for v in tc))
            blf.position(font, float(r["text"][0]), float(r["text"][1]), 0.0)
            blf.draw(font, r["label"])
    return rows


def draw_text_lines(lines, target_size, *, origin=(10, 10), scale: float = 1.0, scene_linear: bool = False,
                    colour=(1.0, 1.0, 1.0, 1.0), align: str = "left"):
    """Lines of text from ``origin`` upwards (the first line on top), e.g. the viewport statistics;
    ``align="right"`` ends each line at ``origin[0]``."""
    import blf

    font = 0
    blf.size(font, LEGEND_FONT_SIZE * scale)
    c = display_to_target(np.array(colour, F32), scene_linear)
    step = (LEGEND_FONT_SIZE + 4) * scale
    with _PixelSpace(target_size):
        blf.color(font, *(float(v) for v in c))
        for k, line in enumerate(reversed(list(lines))):
            x = float(origin[0]) - (blf.dimensions(font, line)[0] if align == "right" else 0.0)
            blf.position(font, x, float(origin[1] + k * step), 0.0)
            blf.draw(font, line)


def draw_frame(frame, region_size, textures: TextureCache, *, pixel_size: int = 1, scene_linear: bool = True,
               bind_display=None, unbind_display=None, ui_scale: float = 1.0, show_stats: bool = True):
    """Draw a :class:`~pyramid.engine.viewport.ViewportFrame` over the whole bound framebuffer of
    ``region_size``: the image (between ``bind_display()`` and ``unbind_display()``: the engine's
    display-space shader), the overlay, the legend (bottom left) and the statistics (bottom right).

    ``scene_linear``: the framebuffer is scene-linear (the viewport), so display-referred colours are
    converted first; False for an offscreen buffer read as it is.
    """
    w, h = (int(v) for v in region_size)
    rect = (0, 0, w, h)
    if frame.image is not None:
        tex = textures.get("image", frame.image, lambda a: upscale_nearest(a, pixel_size))
        if bind_display is not None:
            bind_display()
        try:
            draw_texture(tex, rect, (w, h))
        finally:
            if unbind_display is not None:
                unbind_display()
    else:
        textures.get("image", None)
    if frame.overlay is not None:
        tex = textures.get("overlay", frame.overlay,
                           lambda a: upscale_nearest(display_to_target(a, scene_linear), pixel_size))
        draw_overlay(tex, rect, (w, h), mode=frame.overlay_mode, opacity=frame.overlay_opacity)
    else:
        textures.get("overlay", None)
    margin = 12 * ui_scale
    if frame.legend:
        draw_legend(frame.legend, (w, h), origin=(margin, margin), scale=ui_scale, title=frame.legend_title,
                    scene_linear=scene_linear)
    text = frame.message or frame.stats_text
    if frame.message or show_stats:
        draw_text_lines([text], (w, h), origin=(w - margin, margin), scale=ui_scale, scene_linear=scene_linear,
                        align="right")
    return text


def read_framebuffer(width: int, height: int) -> np.ndarray:
    """(height, width, 4) float32 of the bound framebuffer, rows bottom to top (for tests and exports)."""
    import gpu

    fb = gpu.state.active_framebuffer_get()
    buf = fb.read_color(0, 0, width, height, 4, 0, "FLOAT")
    buf.dimensions = width * height * 4
    return np.array(buf, dtype=F32).reshape(height, width, 4)
