"""Materials and image textures from Blender into :class:`~pyramid.scene.data.Material` / ``Texture``.

Read from a material's active output, followed through reroutes, muted nodes and node groups
(``scene/nodes.py``, which also folds inputs built from constant nodes such as Math, Mix or Color Ramp): a
Principled BSDF gives base colour (a value or an Image Texture through the UVs), metallic, roughness,
alpha (a value or the same image's alpha) and emission (colour times strength); an Emission shader gives
emission, Diffuse and Glossy BSDFs their colour and roughness, Transparent a cut-out; Mix and Add Shader
combine what their shaders give (``_shader``). Anything else falls back to the material's viewport display
settings (diffuse_color, metallic, roughness). Every node or input that is not
evaluated, and what stands in for it, is named in ``notes`` (one sentence per material and node), which the
engine reports once per render.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import compat
from ..core.colour import srgb_to_linear
from .data import CHANNEL_ALPHA, CHANNEL_LUMINANCE, CHANNEL_NONE, NO_TEXTURE, Material, Texture
from .nodes import LUMINANCE, Texels, as_colour, as_float, constant, image_behind, socket_value, source, texel_values

MAX_TEXTURE_SIZE = 4096  # larger images are decimated to this (texture memory on the GPU is one buffer)
TEXEL_CHUNK = 1 << 20  # texels evaluated at once through nodes (TextureTable.add_texels)
UDIM_PIXELS = np.zeros((1, 1, 4), np.float32)  # a UDIM texture's own (unused) pixels, one array for all


class TextureTable:
    """Images used by the exported materials, each read once (keyed by the image's name).

    ``pixel_cache`` (``ExportCache.image_pixels`` of the previous export: (image name, decoded) or
    (image name, "tile", UDIM tile number) -> (state, pixels)): pixels reused while the image's state
    (file, size, channels, colour space) is the same. Images with unsaved changes (painted), generated
    images, sequences and movies are read every time. ``kept`` is the cache for the next export: the file
    images this one used, so removed ones do not stay in memory."""

    def __init__(self, pixel_cache: dict | None = None):
        self._pixel_cache = pixel_cache
        self.kept: dict = {}
        self.textures: list[Texture] = []
        self._index: dict = {}
        self.warnings: list[str] = []

    def add(self, node) -> int:
        image = node.image
        if image is None:
            return NO_TEXTURE
        key = (image.name, node.extension, node.interpolation)
        if key in self._index:
            return self._index[key]
        interp = _interpolation(node)
        if image.source == "TILED":
            self._index[key] = self._add_tiles(image, node.extension, interp)
            return self._index[key]
        srgb = is_srgb_bytes(image)  # kept encoded, decoded after the lookup interpolates (Texture)
        pixels = self.pixels(image, decode=not srgb)
        if pixels is None:
            self.warnings.append(f"image {image.name!r} has no pixel data (missing file?); its material uses "
                                 "the base colour value instead")
            self._index[key] = NO_TEXTURE
            return NO_TEXTURE
        self.textures.append(Texture(image.name, pixels, node.extension, interp, srgb=srgb))
        self._index[key] = len(self.textures) - 1
        return self._index[key]

    def add_texels(self, socket, stack: tuple, want: str):
        """A texture of the value of input ``socket`` per texel of the one Image Texture it follows from
        through nodes that act on each texel alone (scene/nodes.py: image_behind), as a colour (``want``
        "c") or a float in every colour channel ("f"): (texture index, the image node, its group stack), or
        None. The nodes then act before the lookup interpolates, where Cycles acts after: the same within a
        texel, a steep Color Ramp step smoothed over one texel. The pixel cache keeps the result across
        exports while the image and the nodes' settings are the same."""
        behind = image_behind(socket, stack)
        if behind is None:
            return None
        node, node_stack, signature = behind
        image = node.image
        if image is None or image.source == "TILED":
            return None
        key = ("texels", image.name, node.extension, node.interpolation, signature, want)
        return self._add_made(key, node, node_stack, socket.node.name,
                              lambda: self._through(socket, stack, node, node_stack, want))

    def add_texels_rgba(self, colour_socket, alpha_socket, stack: tuple):
        """A texture of a colour and an alpha input (of one node, inside the groups ``stack``) that both
        follow per texel from the same Image Texture (add_texels): the colour in rgb, the alpha in a.
        (texture index, the image node, its group stack), or None."""
        colour, alpha = image_behind(colour_socket, stack), image_behind(alpha_socket, stack)
        if colour is None or alpha is None or colour[:2] != alpha[:2]:
            return None
        node, node_stack = colour[:2]
        image = node.image
        if image is None or image.source == "TILED":
            return None
        key = ("texels rgba", image.name, node.extension, node.interpolation, colour[2], alpha[2])

        def load():
            rgb = self._through(colour_socket, stack, node, node_stack, "c")
            a = self._through(alpha_socket, stack, node, node_stack, "f")
            if rgb is None or a is None:
                return None
            rgb[..., 3] = a[..., 0]
            return rgb

        return self._add_made(key, node, node_stack, colour_socket.node.name, load)

    def _add_made(self, key, node, node_stack, through: str, load):
        """The texture ``load()`` makes from image node ``node``'s texels (None: it cannot), once per export
        under ``key`` and through the pixel cache (an export that changes nothing on the way computes nothing
        again): (texture index, ``node``, ``node_stack``), or None."""
        if key not in self._index:
            out = self._cached(key, _image_state(node.image), _cacheable(node.image), load)
            if out is None:
                self._index[key] = NO_TEXTURE
            else:
                self.textures.append(Texture(f"{node.image.name} through {through}", out, node.extension,
                                             _interpolation(node)))
                self._index[key] = len(self.textures) - 1
        index = self._index[key]
        return None if index == NO_TEXTURE else (index, node, node_stack)

    def _through(self, socket, stack, node, node_stack, want: str):
        """The texels of image node ``node`` through the nodes up to ``socket`` (add_texels), or None."""
        pixels = self.pixels(node.image)
        if pixels is None:
            return None
        out = np.ones(pixels.shape, np.float32)
        rows = max(1, TEXEL_CHUNK // max(pixels.shape[1], 1))
        for y0 in range(0, len(out), rows):  # (float64 temporaries, in strips)
            values = texel_values(socket, stack, Texels(node, node_stack, pixels[y0:y0 + rows].astype(np.float64)))
            if values is None:
                return None
            kind, a = values
            if kind == "c" and want == "c":
                out[y0:y0 + rows] = a
            else:
                out[y0:y0 + rows, :, :3] = (a if kind == "f" else a[..., :3] @ np.array(LUMINANCE))[..., None]
        return out

    def _add_tiles(self, image, extension: str, interp: str) -> int:
        """A UDIM image: a texture per tile it can read, then the one that maps uv onto them (Texture.tiles)."""
        pairs, missing = [], []
        for tile in image.tiles:
            state = (image.filepath_raw, len(image.packed_files), tuple(tile.size), int(tile.channels),
                     image.colorspace_settings.name)
            got = self._cached((image.name, "tile", int(tile.number)), state, not image.is_dirty,
                               lambda n=int(tile.number): tile_pixels(image, n))
            if got is None:
                missing.append(str(tile.number))
                continue
            pixels, srgb = got
            self.textures.append(Texture(f"{image.name} {tile.number}", pixels, extension, interp, srgb=srgb))
            pairs.append((int(tile.number), len(self.textures) - 1))
        if not pairs:
            self.warnings.append(f"UDIM image {image.name!r} has no tile with pixel data (missing files?); its "
                                 "material uses the base colour value instead")
            return NO_TEXTURE
        if missing:
            self.warnings.append(f"UDIM image {image.name!r}: tile(s) {', '.join(missing)} have no pixel data "
                                 "(missing files?); they render transparent black")
        self.textures.append(Texture(image.name, UDIM_PIXELS, extension, interp, tiles=tuple(pairs)))
        return len(self.textures) - 1

    def pixels(self, image, decode: bool = True):
        """The image's pixels ((h, w, 4) float32 scene-linear; not ``decode``: as stored) through the cache,
        or None without data."""
        return self._cached((image.name, decode), _image_state(image), _cacheable(image),
                            lambda: image_pixels(image, decode))

    def _cached(self, key, state, cacheable: bool, load):
        """``load()`` through the pixel cache under ``key`` while ``state`` is the same (None: no data)."""
        if self._pixel_cache is None or not cacheable:
            return load()
        hit = self._pixel_cache.get(key)
        if hit is None or hit[0] != state:
            got = load()
            if got is None:
                return None
            hit = (state, got)
        self.kept[key] = hit
        return hit[1]


def _interpolation(node) -> str:
    """An Image Texture node's interpolation as a Texture holds it (Closest, or Linear for the others)."""
    return "Closest" if node.interpolation == "Closest" else "Linear"


def _image_state(image) -> tuple:
    """What an image's pixels depend on: the pixel cache's state for them."""
    return (image.filepath_raw, bool(image.packed_file), tuple(image.size), int(image.channels),
            bool(image.is_float), image.colorspace_settings.name)


def _cacheable(image) -> bool:
    """Whether the pixel cache may keep what is made from an image (generated, painted, sequences and movies
    are read every time)."""
    return not image.is_dirty and image.source == "FILE"


def udim_path(filepath: str, number: int) -> str:
    """The file of UDIM tile ``number`` of a tiled image's ``filepath`` (its <UDIM> or <UVTILE> token)."""
    u, v = (number - 1001) % 10, (number - 1001) // 10
    return filepath.replace("<UDIM>", str(number)).replace("<UVTILE>", f"u{u + 1}_v{v + 1}")


def tile_pixels(image, number: int):
    """UDIM tile ``number`` of tiled ``image`` as (pixels as :func:`image_pixels` gives them, kept
    sRGB-encoded for :func:`is_srgb_bytes`; whether they are), or None without data: read from the image's
    packed data or from the tile's file, through a temporary image datablock (removed again)."""
    import os
    import tempfile

    import bpy

    packed = next((p.packed_file for p in image.packed_files if p.tile_number == number), None)
    tmp = None
    try:
        if packed is not None:
            fd, tmp = tempfile.mkstemp(suffix=os.path.splitext(image.filepath_raw)[1] or ".png")
            with os.fdopen(fd, "wb") as f:
                f.write(packed.data)
            path = tmp
        else:
            path = bpy.path.abspath(udim_path(image.filepath_raw, number), library=image.library)
            if not os.path.isfile(path):
                return None
        tile = bpy.data.images.load(path, check_existing=False)
        try:
            tile.colorspace_settings.name = image.colorspace_settings.name
            srgb = is_srgb_bytes(tile)
            pixels = image_pixels(tile, decode=not srgb)
            return None if pixels is None else (pixels, srgb)
        finally:
            bpy.data.images.remove(tile)
    except (RuntimeError, OSError):
        return None
    finally:
        if tmp is not None:
            os.unlink(tmp)


def is_srgb_bytes(image) -> bool:
    """Whether ``image`` holds sRGB-encoded bytes (what Blender's pixels give as stored values)."""
    return not image.is_float and image.colorspace_settings.name == "sRGB"


def image_pixels(image, decode: bool = True) -> np.ndarray | None:
    """An image's pixels as (h, w, 4) float32 (bottom row first), scene-linear (not ``decode``: as
    stored, sRGB-encoded for :func:`is_srgb_bytes`), or None without data."""
    w, h = int(image.size[0]), int(image.size[1])
    c = int(image.channels)
    if w <= 0 or h <= 0 or c <= 0 or not image.has_data and not _try_load(image):
        return None
    buf = np.empty(w * h * c, np.float32)
    try:
        image.pixels.foreach_get(buf)
    except (RuntimeError, ValueError):
        return None
    px = buf.reshape(h, w, c)
    out = np.ones((h, w, 4), np.float32)
    if c >= 3:
        out[:, :, :3] = px[:, :, :3]
    else:
        out[:, :, :3] = px[:, :, :1]
    if c in (2, 4):
        out[:, :, 3] = px[:, :, c - 1]
    # Byte images hold display-encoded values; float images are already scene-linear.
    if decode and is_srgb_bytes(image):
        out[:, :, :3] = srgb_to_linear(out[:, :, :3])
    step = max(1, -(-max(w, h) // MAX_TEXTURE_SIZE))
    if step > 1:
        out = np.ascontiguousarray(out[::step, ::step])
    return out


def _try_load(image) -> bool:
    try:
        image.pixels[0]  # noqa: B018 - touching pixels makes Blender load the image buffer
    except (IndexError, RuntimeError):
        return False
    return bool(image.has_data)


def _feeder(socket, stack: tuple = ()):
    """The real node feeding ``socket`` (through reroutes, muted nodes and node groups), or None."""
    src = source(socket, stack)
    return src.node if src is not None else None


def _active_output(tree, idname: str):
    outputs = [n for n in tree.nodes if n.bl_idname == idname]
    for n in outputs:
        if getattr(n, "is_active_output", False):
            return n
    return outputs[0] if outputs else None


def _rgb(value) -> tuple:
    return tuple(float(v) for v in list(value)[:3])


def _node_name(node) -> str:
    return f"{node.name!r} ({node.bl_idname.removeprefix('ShaderNode')})"


class _Notes:
    """What a material or world export could not evaluate: sentences for ``notes`` (None: not collected)."""

    def __init__(self, notes, owner: str):
        self.notes = notes
        self.owner = owner

    def add(self, text: str):
        if self.notes is not None:
            self.notes.append(f"{self.owner}: {text}")

    def linked_input(self, node, socket, stand_in: str, stack: tuple = ()):
        """``socket`` of ``node`` is fed by a node the engine does not evaluate."""
        src = _feeder(socket, stack)
        if src is not None:
            self.add(f"{_node_name(node)} input {socket.name!r} comes from {_node_name(src)}, which is not "
                     f"evaluated; {stand_in} is used")


def _folded(node, name: str, stack: tuple, say: _Notes):
    """An input's value when it is constant (folded through the node tree), else its own value, named."""
    socket = node.inputs[name]
    v = constant(socket, stack)
    if v is None:
        say.linked_input(node, socket, "its value", stack)
        return socket_value(socket)
    return v


def _float_input(node, name: str, stack: tuple, say: _Notes) -> float:
    return float(as_float(_folded(node, name, stack, say)))


def export_material(mat, textures: TextureTable, notes: list | None = None) -> Material:
    """One Blender material (or None) as a :class:`Material`; what is not evaluated is named in ``notes``.
    The active Material Output's Surface is followed through reroutes, muted nodes and node groups, and
    inputs built from constant nodes are folded (``scene/nodes.py``); shaders are read by :func:`_shader`."""
    if mat is None:
        return Material()
    name = mat.name
    say = _Notes(notes, f"material {name!r}")
    viewport = "the material's viewport display colour"
    if compat.uses_nodes(mat):
        out = _active_output(mat.node_tree, "ShaderNodeOutputMaterial")
        src = source(out.inputs["Surface"]) if out is not None else None
        if src is not None and not src.is_constant:
            found = _shader(src, textures, say)
            if found is not None:
                return dataclasses.replace(found, name=name)
            say.add(f"its surface shader {_node_name(src.node)} is not evaluated; {viewport} is used")
        else:
            say.add(f"no active Material Output with a linked Surface; {viewport} is used")
    return Material(name, base_color=_rgb(mat.diffuse_color), alpha=float(mat.diffuse_color[3]),
                    metallic=float(mat.metallic), roughness=float(mat.roughness), source="viewport")


# Shaders read as the nearest diffuse surface of their colour (what they add beyond it is named).
_AS_DIFFUSE = {"ShaderNodeBsdfTranslucent": "its light through the surface",
               "ShaderNodeSubsurfaceScattering": "the light scattered under the surface",
               "ShaderNodeBsdfSheen": "the sheen", "ShaderNodeBsdfToon": "the toon shading",
               "ShaderNodeBsdfHair": "the hair shading", "ShaderNodeBsdfHairPrincipled": "the hair shading",
               "ShaderNodeBsdfRayPortal": "the portal"}
_GLOSSY = ("ShaderNodeBsdfGlossy", "ShaderNodeBsdfAnisotropic")
_TRANSMITTING = ("ShaderNodeBsdfGlass", "ShaderNodeBsdfRefraction")
_FRESNEL = ("ShaderNodeFresnel", "ShaderNodeLayerWeight")  # a Mix Shader factor that picks the glossy rim


def _shader(src, textures: TextureTable, say: _Notes, depth: int = 0) -> Material | None:
    """The shader at output ``src`` (a :class:`~pyramid.scene.nodes.Source`) as one Material, or None
    where nothing stands in for it. Principled, Diffuse, Glossy and Emission are read; Transparent is a
    cut-out (alpha 0); Glass and Refraction transmit (refracted through the surface, Glass with its
    dielectric reflection too);
    Mix Shader blends the two shaders' parameters by its factor (a factor from an image's alpha with a
    Transparent side is that image's alpha cut-out; from Fresnel or Layer Weight between a diffuse and a
    glossy shader, the diffuse colour with the glossy roughness, as a Principled BSDF's specular is);
    Add Shader adds emission to a surface (two surfaces: their colours added)."""
    node, stack = src.node, src.stack
    kind = node.bl_idname
    if depth > 16:
        return None
    if kind == "ShaderNodeBsdfPrincipled":
        return _principled("", node, stack, textures, say)
    if kind == "ShaderNodeEmission":
        return Material(base_color=(0.0, 0.0, 0.0), **_emission_input(node, "Color", "Strength", stack, textures, say),
                        source="emission")
    if kind == "ShaderNodeBsdfDiffuse" or kind in _AS_DIFFUSE:
        if kind in _AS_DIFFUSE:
            say.add(f"{_node_name(node)} is read as a diffuse surface of its colour; {_AS_DIFFUSE[kind]} is "
                    "left out")
        colour = node.inputs.get("Color")  # (a Diffuse BSDF has no specular layer: specular 0)
        if colour is None:
            return Material(roughness=1.0, specular=0.0, source="diffuse")
        base, tex, uv, attribute = _colour_input(node, colour, stack, textures, say)
        return Material(base_color=base, texture=tex, uv_transform=uv, roughness=1.0, specular=0.0, source="diffuse",
                        vertex_color=attribute, **_normal_map(node, stack, textures, say))
    if kind in _GLOSSY:
        base, tex, uv, attribute, roughness, read = _lobe_inputs(node, stack, textures, say)
        return Material(base_color=base, texture=tex, uv_transform=uv, metallic=1.0, source="glossy",
                        roughness=roughness, **read, vertex_color=attribute)
    if kind == "ShaderNodeBsdfTransparent":
        return Material(alpha=0.0, source="transparent")
    if kind in _TRANSMITTING:
        base, tex, uv, attribute, roughness, read = _lobe_inputs(node, stack, textures, say)
        ior = _ior(node, stack, say)
        _note_rough_transmission(node, roughness, say)
        # A Refraction BSDF only refracts: no dielectric reflection (specular 0).
        specular = dielectric_f0(ior, 0.5) if kind == "ShaderNodeBsdfGlass" else 0.0
        return Material(base_color=base, texture=tex, uv_transform=uv, roughness=roughness, specular=specular,
                        transmission=1.0, ior=max(ior, 1.0), source="glass", **read, vertex_color=attribute)
    if kind == "ShaderNodeMixShader":
        return _mix_shader(node, stack, textures, say, depth)
    if kind == "ShaderNodeAddShader":
        parts = [_shader_input(node, node.inputs[i], stack, textures, say, depth) for i in (0, 1)]
        if any(p is None for p in parts):
            return next((p for p in parts if p is not None), None)
        a, b = parts
        if a.source == "emission" or b.source == "emission":
            surface, light = (b, a) if a.source == "emission" else (a, b)
            emitted = _emissions_added(_emission_of(surface), _emission_of(light), say, node)
            return dataclasses.replace(surface, **emitted)
        say.add(f"{_node_name(node)} adds two surfaces; their colours are added into one surface")
        out = _blend_materials(a, b, 0.5)
        base = np.minimum(1.0, np.add(a.base_color, b.base_color))
        emitted = _emissions_added(_emission_of(a), _emission_of(b), say, node)
        return dataclasses.replace(out, base_color=_rgb(base), **emitted)
    return None


def _shader_input(node, socket, stack, textures, say, depth) -> Material | None:
    """The shader linked to ``socket`` (an unlinked shader input is no light: None)."""
    src = source(socket, stack)
    if src is None or src.is_constant:
        return None
    found = _shader(src, textures, say, depth + 1)
    if found is None:
        say.add(f"{_node_name(src.node)} is not evaluated; {_node_name(node)} leaves it out")
    return found


def _add(a, b) -> tuple:
    return _rgb(np.add(a, b, dtype=np.float64))


def _emission_input(node, colour: str, strength: str, stack: tuple, textures: TextureTable, say: _Notes) -> dict:
    """The Material fields of a shader's emission, input ``colour`` times input ``strength``: ``emission``,
    and where the colour comes from an image (what :func:`_colour_input` reads: an Image Texture, a Multiply
    of it by a colour, an image through per-texel nodes), ``emission_texture`` and its UV transform."""
    scale = _float_input(node, strength, stack, say)
    if scale == 0.0:
        return {"emission": (0.0, 0.0, 0.0)}
    rgb, tex, uv, attribute = _colour_input(node, node.inputs[colour], stack, textures, say)
    if attribute is not None:
        say.add(f"{_node_name(node)} input {colour!r} reads a colour attribute, which the emission does not "
                "follow; it is left out of it")
    fields = {"emission": tuple(float(c) * scale for c in rgb)}
    if tex != NO_TEXTURE:
        fields.update(emission_texture=tex, emission_uv_transform=uv)
    return fields


def _emission_of(m: Material, weight: float = 1.0) -> tuple:
    """Material ``m``'s emission times ``weight``, its image and that image's UV transform."""
    return tuple(weight * float(c) for c in m.emission), m.emission_texture, m.emission_uv_transform


def _emissions_added(a: tuple, b: tuple, say: _Notes | None, node) -> dict:
    """The Material fields of emissions ``a`` plus ``b`` (each as :func:`_emission_of` gives it): one image
    can be kept. Where both emit and read different images (or one reads an image and the other not), the
    first that reads one is kept alone (named)."""
    (ea, ta, ua), (eb, tb, ub) = a, b
    if max(eb) <= 0.0 or (ta, ua) == (tb, ub):
        keep = (_add(ea, eb) if max(eb) > 0.0 else ea, ta, ua)
    elif max(ea) <= 0.0:
        keep = b
    else:
        keep = a if ta != NO_TEXTURE else b
        if say is not None:
            say.add(f"{_node_name(node)} adds emissions that do not read the same image; the one from an image "
                    "is kept alone")
    return {"emission": _rgb(keep[0]), "emission_texture": keep[1], "emission_uv_transform": keep[2]}


def _mix_shader(node, stack, textures, say, depth) -> Material | None:
    a = _shader_input(node, node.inputs[1], stack, textures, say, depth)
    b = _shader_input(node, node.inputs[2], stack, textures, say, depth)
    if a is None or b is None:  # one side unlinked or not evaluated (named): the other side, at full weight
        return a if a is not None else b
    fac_socket = node.inputs[0]
    fac = constant(fac_socket, stack)
    if fac is not None:
        return _blend_materials(a, b, min(1.0, max(0.0, float(as_float(fac)))), say, node)
    feeder = source(fac_socket, stack)
    fnode = feeder.node if feeder is not None else None
    # An image's alpha between a cut-out and a surface: the surface, cut where that image's alpha is.
    if fnode is not None and fnode.bl_idname == "ShaderNodeTexImage" and feeder.socket.name == "Alpha":
        cut, surface = (a, b) if a.source == "transparent" else (b, a)
        if cut.source == "transparent" and surface.texture != NO_TEXTURE and textures.add(fnode) == surface.texture:
            return dataclasses.replace(surface, alpha=1.0, alpha_from_texture=True)
    # A Fresnel-like factor from a diffuse to a glossy shader: a dielectric with the glossy roughness (and the
    # Fresnel node's IOR; Layer Weight's blend is read as the default F0).
    if fnode is not None and fnode.bl_idname in _FRESNEL and a.source == "diffuse" and b.source == "glossy":
        specular = Material.specular
        if fnode.bl_idname == "ShaderNodeFresnel":
            specular = dielectric_f0(_float_input(fnode, "IOR", feeder.stack, say), 0.5)
        return dataclasses.replace(a, roughness=b.roughness, specular=specular, source="diffuse+glossy")
    say.linked_input(node, fac_socket, "its value", stack)
    return _blend_materials(a, b, min(1.0, max(0.0, float(fac_socket.default_value))), say, node)


def _blend_materials(a: Material, b: Material, f: float, say: _Notes | None = None, node=None) -> Material:
    """``a`` and ``b`` mixed with weight ``f`` on ``b``: coverage (alpha) and emission by weight; colour,
    metallic and roughness by the weight of each side's covered surface. One image and one colour attribute
    can be kept: where the sides read different ones, the heavier side's (named)."""
    wa, wb = (1.0 - f) * a.alpha, f * b.alpha
    total = wa + wb
    ka, kb = (wa / total, wb / total) if total > 0 else (1.0 - f, f)
    heavier = a if ka >= kb else b

    def only(attr):
        va, vb = getattr(a, attr), getattr(b, attr)
        if kb == 0 or va == vb:
            return va
        if ka == 0:
            return vb
        empty = NO_TEXTURE if attr.endswith("texture") else None
        if empty in (va, vb):
            return va if va != empty else vb
        if say is not None:
            what = {"texture": "images", "mr_texture": "metallic/roughness images", "normal_texture": "normal maps",
                    "bump_texture": "bump images"}.get(attr, "colour attributes")
            say.add(f"{_node_name(node)} mixes two shaders that read different {what}; the heavier side's is used")
        return getattr(heavier, attr)

    texture, mr_texture, normal_texture = only("texture"), only("mr_texture"), only("normal_texture")
    bump_texture = only("bump_texture")
    return Material(
        base_color=_rgb(ka * np.asarray(a.base_color, np.float64) + kb * np.asarray(b.base_color, np.float64)),
        alpha=(1.0 - f) * a.alpha + f * b.alpha,
        metallic=ka * a.metallic + kb * b.metallic,
        roughness=ka * a.roughness + kb * b.roughness,
        specular=ka * a.specular + kb * b.specular,
        transmission=ka * a.transmission + kb * b.transmission,
        ior=a.ior if ka * a.transmission >= kb * b.transmission else b.ior,  # the side that transmits more
        **_emissions_added(_emission_of(a, 1.0 - f), _emission_of(b, f), say, node),
        texture=texture,
        uv_transform=a.uv_transform if texture == a.texture else b.uv_transform,
        **_image_fields(a if mr_texture == a.mr_texture else b, "mr_"),
        **_image_fields(a if normal_texture == a.normal_texture else b, "normal_"),
        **_image_fields(a if bump_texture == a.bump_texture else b, "bump_"),
        alpha_from_texture=heavier.alpha_from_texture,
        vertex_color=only("vertex_color"),
        source="mix",
    )


def _image_fields(m: Material, prefix: str) -> dict:
    """The fields of ``m`` that travel with one of its images (``mr_``, ``normal_``, ``bump_``)."""
    return {f.name: getattr(m, f.name) for f in dataclasses.fields(m) if f.name.startswith(prefix)}


IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # Material.uv_transform of the mesh's own UVs


def _is_uvs(src) -> bool:
    """Whether output ``src`` is the mesh's UVs (a UV Map node, or Texture Coordinate's UV output)."""
    node = src.node
    return node.bl_idname == "ShaderNodeUVMap" or (node.bl_idname == "ShaderNodeTexCoord" and src.socket.name == "UV")


def _mapping_values(node, stack: tuple, say: _Notes) -> dict:
    """A Mapping node's Location, Rotation and Scale (their values where linked, named)."""
    values = {}
    for key in ("Location", "Rotation", "Scale"):
        if key in node.inputs:
            v = constant(node.inputs[key], stack)
            if v is None:
                say.linked_input(node, node.inputs[key], "its value", stack)
                v = tuple(node.inputs[key].default_value)
            values[key] = v
    values.setdefault("Location", (0.0, 0.0, 0.0))
    return values


def uv_transform(image_node, stack: tuple, say: _Notes) -> tuple:
    """An Image Texture's lookup as ``Material.uv_transform``: the identity on the mesh's UVs (the Vector
    unlinked, a UV Map node or Texture Coordinate's UV), or a Mapping node's Point, Texture or Vector
    transform of them, exact since a UV has z = 0; anything else is named and the UVs are used."""
    vector = image_node.inputs.get("Vector")
    src = source(vector, stack) if vector is not None else None
    if src is None or src.is_constant:
        return IDENTITY_UV
    linear, offset = np.eye(3), np.zeros(3)
    feeder = src.node
    stand_in = "the mesh's active UV map is used"
    if feeder.bl_idname == "ShaderNodeMapping":
        kind = feeder.vector_type
        if kind == "NORMAL":
            say.add(f"{_node_name(feeder)} of type Normal is not evaluated on UVs; {stand_in}")
            return IDENTITY_UV
        values = _mapping_values(feeder, src.stack, say)
        linear = mapping_direction_matrix(kind, values["Rotation"], values["Scale"])
        loc = np.asarray([float(v) for v in values["Location"]], np.float64)
        offset = loc if kind == "POINT" else (-(linear @ loc) if kind == "TEXTURE" else np.zeros(3))
        inner = source(feeder.inputs["Vector"], src.stack)
        if inner is None or inner.is_constant:
            say.add(f"{_node_name(feeder)} input 'Vector' is not linked (one point for the whole surface); "
                    f"{stand_in}")
            return IDENTITY_UV
        src, feeder = inner, inner.node
    if not _is_uvs(src):
        say.add(f"{_node_name(image_node)} input 'Vector' comes from {_node_name(feeder)} output "
                f"{src.socket.name!r}, which is not evaluated; {stand_in}")
        return IDENTITY_UV
    return (float(linear[0, 0]), float(linear[0, 1]), float(offset[0]),
            float(linear[1, 0]), float(linear[1, 1]), float(offset[1]))


_COLOR_ATTRIBUTE = ("ShaderNodeVertexColor", "ShaderNodeAttribute")


def colour_attribute(socket, stack: tuple = ()) -> str | None:
    """The colour attribute feeding ``socket`` directly (a Color Attribute node, or an Attribute node of
    the geometry type): its name ("" for the mesh's default), else None."""
    src = source(socket, stack)
    node = src.node if src is not None else None
    if node is None or node.bl_idname not in _COLOR_ATTRIBUTE or src.socket.name not in ("Color", "Fac"):
        return None
    if node.bl_idname == "ShaderNodeAttribute":
        return node.attribute_name if node.attribute_type == "GEOMETRY" and node.attribute_name else None
    return node.layer_name


def _colour_input(node, socket, stack: tuple, textures: TextureTable, say: _Notes, depth: int = 0):
    """(base colour, texture index, UV transform, colour attribute) of a colour input: a constant; an Image
    Texture (white base) with its lookup's :func:`uv_transform`; a colour attribute (white base); or a
    Multiply of those by each other or by a constant colour (:func:`_multiply`), which the shading's
    base x image x attribute product holds exactly."""
    v = constant(socket, stack)
    if v is not None:
        return tuple(as_colour(v)[:3]), NO_TEXTURE, IDENTITY_UV, None
    src = source(socket, stack)
    found = src.node if src is not None else None
    attribute = colour_attribute(socket, stack)
    if attribute is not None:
        return (1.0, 1.0, 1.0), NO_TEXTURE, IDENTITY_UV, attribute
    if found is not None and found.bl_idname == "ShaderNodeTexImage" and src.socket.name == "Color":
        tex = textures.add(found)
        if tex != NO_TEXTURE:
            return (1.0, 1.0, 1.0), tex, uv_transform(found, src.stack, say), None
    elif found is not None and depth < 8 and _multiply(found) is not None:
        return _multiplied(found, src.stack, textures, say, depth, socket, stack)
    else:
        baked = textures.add_texels(socket, stack, "c")
        if baked is not None:
            return (1.0, 1.0, 1.0), baked[0], uv_transform(baked[1], baked[2], say), None
        say.linked_input(node, socket, "its value", stack)
    return _rgb(socket.default_value), NO_TEXTURE, IDENTITY_UV, None


def _multiply(node):
    """A colour Multiply node's (factor socket, A socket, B socket, clamps), or None for anything else (a Mix
    node of colours in Multiply mode, or the legacy MixRGB)."""
    if node.bl_idname == "ShaderNodeMix" and node.data_type == "RGBA" and node.blend_type == "MULTIPLY":
        ident = {s.identifier: s for s in node.inputs}
        return ident["Factor_Float"], ident["A_Color"], ident["B_Color"], node.clamp_result
    if node.bl_idname == "ShaderNodeMixRGB" and node.blend_type == "MULTIPLY":
        return node.inputs["Fac"], node.inputs["Color1"], node.inputs["Color2"], node.use_clamp
    return None


def _multiplied(node, stack: tuple, textures: TextureTable, say: _Notes, depth: int, socket, socket_stack: tuple):
    """A Multiply (mix(A, A x B, factor)) as one base colour, image and attribute: at factor 1 the product
    of both sides, at another constant factor A times ((1 - f) + f B) where B is a constant colour; else,
    where it reads one image alone, that image through it (TextureTable.add_texels; ``socket`` the input it
    feeds). Anything else (two images, an attribute with a linked factor) is named, and A alone is used."""
    fac_socket, a_socket, b_socket, clamps = _multiply(node)
    fac = constant(fac_socket, stack)
    f = None if fac is None else float(as_float(fac))
    if f is not None and getattr(node, "clamp_factor", True):
        f = min(max(f, 0.0), 1.0)
    b_value = constant(b_socket, stack)

    def per_texel():
        baked = textures.add_texels(socket, socket_stack, "c")
        return None if baked is None else ((1.0, 1.0, 1.0), baked[0], uv_transform(baked[1], baked[2], say), None)

    simple = f is not None and not clamps and (b_value is not None or f == 1.0)
    if not simple and (found := per_texel()) is not None:  # (before A: its own texture would go unused)
        return found
    a = _colour_input(node, a_socket, stack, textures, say, depth + 1)
    if f is not None and not clamps and b_value is not None:
        scale = (1.0 - f) + f * np.asarray(as_colour(b_value)[:3], np.float64)
        return _rgb(np.asarray(a[0], np.float64) * scale), *a[1:]
    b = _colour_input(node, b_socket, stack, textures, say, depth + 1) if f == 1.0 and not clamps else None
    if b is None or NO_TEXTURE not in (a[1], b[1]) or None not in (a[3], b[3]):
        found = per_texel() if simple else None
        if found is not None:
            return found
        say.add(f"{_node_name(node)} (Multiply) is not evaluated as it is set (a linked factor, a clamped result "
                "or two images or attributes); its input A is used")
        return a
    tex, uv = (a[1], a[2]) if a[1] != NO_TEXTURE else (b[1], b[2])
    return _rgb(np.asarray(a[0], np.float64) * np.asarray(b[0], np.float64)), tex, uv, a[3] or b[3]


# Separate nodes whose outputs pick one channel of an image's colour, by output name.
_SEPARATE = {"ShaderNodeSeparateColor": ("Red", "Green", "Blue"), "ShaderNodeSeparateRGB": ("R", "G", "B"),
             "ShaderNodeSeparateXYZ": ("X", "Y", "Z")}


def _image_channel(socket, stack: tuple, depth: int = 0):
    """Where a float input reads one channel of an Image Texture: (image node, its group stack, channel,
    scale), or None. Read: the image's Color (its luminance, Blender's implicit conversion) or Alpha, a
    Separate Color (RGB) / RGB / XYZ output of its Color, and a Math Multiply (unclamped) by a constant."""
    src = source(socket, stack)
    if src is None or src.is_constant or depth > 8:
        return None
    node, kind = src.node, src.node.bl_idname
    if kind == "ShaderNodeTexImage":
        return node, src.stack, CHANNEL_ALPHA if src.socket.name == "Alpha" else CHANNEL_LUMINANCE, 1.0
    if kind in _SEPARATE:
        names = _SEPARATE[kind]
        if (kind == "ShaderNodeSeparateColor" and node.mode != "RGB") or src.socket.name not in names:
            return None
        inner = source(node.inputs[0], src.stack)
        if inner is None or inner.is_constant or inner.node.bl_idname != "ShaderNodeTexImage" \
                or inner.socket.name != "Color":
            return None
        return inner.node, inner.stack, names.index(src.socket.name), 1.0
    if kind == "ShaderNodeMath" and node.operation == "MULTIPLY" and not node.use_clamp:
        for i in (0, 1):
            factor = constant(node.inputs[1 - i], src.stack)
            found = _image_channel(node.inputs[i], src.stack, depth + 1) if factor is not None else None
            if found is not None:
                return (*found[:3], found[3] * float(as_float(factor)))
    return None


def _metal_rough(node, stack: tuple, textures: TextureTable, say: _Notes, names: tuple):
    """The float inputs ``names`` (Roughness, then Metallic) of a shader: their values (a linked input's
    own value where an image is read or nothing is), and the ``Material`` fields of the one image they read
    per pixel (:func:`_image_channel`; an input reading a second image is named and keeps its value)."""
    values, reads = [], []
    for name in names:
        socket = node.inputs[name]
        v = constant(socket, stack)
        found = _image_channel(socket, stack) if v is None else None
        if found is not None:
            found = (textures.add(found[0]), *found)
        elif v is None:
            baked = textures.add_texels(socket, stack, "f")  # an image through texel-wise nodes, in red
            found = (baked[0], baked[1], baked[2], 0, 1.0) if baked is not None else None
        if v is None and found is None:
            say.linked_input(node, socket, "its value", stack)
        values.append(float(as_float(v)) if v is not None else float(socket.default_value))
        reads.append(found)
    fields = {}
    first = next((r for r in reads if r is not None), None)
    tex = first[0] if first is not None else NO_TEXTURE
    if tex != NO_TEXTURE:
        channels, scales = [CHANNEL_NONE, CHANNEL_NONE], [1.0, 1.0]
        for i, r in enumerate(reads):
            if r is None:
                continue
            if r[0] != tex:
                say.add(f"{_node_name(node)} input {names[i]!r} reads a second image ({_node_name(r[1])}); its "
                        "value is used")
                continue
            channels[i], scales[i] = r[3], r[4]
        fields = {"mr_texture": tex, "mr_channels": tuple(channels), "mr_scale": tuple(scales),
                  "mr_uv_transform": uv_transform(first[1], first[2], say)}
    return values, fields


def _normal_map(node, stack: tuple, textures: TextureTable, say: _Notes) -> dict:
    """The ``Material`` fields of a shader's Normal input (:func:`_normal_input`)."""
    socket = node.inputs.get("Normal")
    return _normal_input(node, socket, stack, textures, say) if socket is not None else {}


def _normal_input(node, socket, stack: tuple, textures: TextureTable, say: _Notes, depth: int = 0) -> dict:
    """The ``Material`` fields of a Normal input: a tangent-space Normal Map node reading an Image Texture's
    colour, with its Strength; a Bump node whose Height reads an image (:func:`_bump`), over such a Normal
    Map or none; anything else linked there is named and the surface's own normal kept."""
    src = source(socket, stack)
    if src is None or src.is_constant or depth > 2:
        return {}
    nm = src.node
    reason = None
    if nm.bl_idname == "ShaderNodeBump":
        fields = _bump(nm, src.stack, textures, say)
        below = _normal_input(nm, nm.inputs["Normal"], src.stack, textures, say, depth + 1)
        if "bump_texture" in below:
            say.add(f"{_node_name(nm)} input 'Normal' is another Bump; only the outer one is read")
            below = {k: v for k, v in below.items() if not k.startswith("bump_")}
        return {**below, **fields}
    if nm.bl_idname != "ShaderNodeNormalMap":
        reason = f"{_node_name(nm)} is not read"
    elif nm.space != "TANGENT":
        reason = f"{_node_name(nm)} is in {nm.space.lower().replace('_', ' ')} space; only tangent space is read"
    else:
        colour = source(nm.inputs["Color"], src.stack)
        image = colour.node if colour is not None and not colour.is_constant else None
        if image is None or image.bl_idname != "ShaderNodeTexImage" or colour.socket.name != "Color":
            reason = f"{_node_name(nm)} reads no image's colour"
        else:
            tex = textures.add(image)
            if tex == NO_TEXTURE:
                return {}  # (the image's missing pixels are named by the texture table)
            return {"normal_texture": tex, "normal_strength": _float_input(nm, "Strength", src.stack, say),
                    "normal_uv_transform": uv_transform(image, colour.stack, say)}
    say.add(f"{_node_name(node)} input {socket.name!r} is linked and not evaluated ({reason}); the surface's "
            "own normal is used")
    return {}


def _bump(node, stack: tuple, textures: TextureTable, say: _Notes) -> dict:
    """The ``Material`` fields of a Bump node whose Height reads one channel of an image
    (:func:`_image_channel`), with its Strength, Distance and Invert; a constant height bumps nothing, and
    any other height is named."""
    height = node.inputs["Height"]
    found = _image_channel(height, stack)
    if found is None:
        if constant(height, stack) is None:
            say.linked_input(node, height, "no bump (the surface's own normal)", stack)
        return {}
    image, image_stack, channel, scale = found
    tex = textures.add(image)
    if tex == NO_TEXTURE:
        return {}
    distance = _float_input(node, "Distance", stack, say) * scale * (-1.0 if node.invert else 1.0)
    return {"bump_texture": tex, "bump_channel": channel, "bump_distance": distance,
            "bump_strength": _float_input(node, "Strength", stack, say),
            "bump_uv_transform": uv_transform(image, image_stack, say)}


# Principled BSDF inputs the engine reads (the others are named when they are linked).
_PRINCIPLED_READ = ("Base Color", "Alpha", "Metallic", "Roughness", "Emission Color", "Emission Strength",
                    "Normal", "Transmission Weight", "IOR", "Specular IOR Level")
# Principled BSDF inputs whose layer the engine does not model: named where their constant value turns it on
# (above 0; where they are linked, the loop over linked inputs names them).
_PRINCIPLED_LEFT_OUT = {"Sheen Weight": "the sheen",
                        "Subsurface Weight": "the subsurface scattering (read as diffuse)",
                        "Anisotropic": "the anisotropy of the highlight", "Thin Film Thickness": "the thin film",
                        "Diffuse Roughness": "the diffuse roughness (read as Lambertian)"}


def _principled(name, node, stack: tuple, textures: TextureTable, say: _Notes) -> Material:
    alpha_socket = node.inputs["Alpha"]
    alpha_value = constant(alpha_socket, stack)
    alpha_node = _feeder(alpha_socket, stack) if alpha_value is None else None
    # An alpha that follows per texel from the image the base colour follows from (a cut-out mask made by
    # nodes), with that colour: one texture of both.
    both = None
    if alpha_node is not None and alpha_node.bl_idname != "ShaderNodeTexImage":
        both = textures.add_texels_rgba(node.inputs["Base Color"], alpha_socket, stack)
    if both is not None:
        base, tex, uv, vertex_color = (1.0, 1.0, 1.0), both[0], uv_transform(both[1], both[2], say), None
        alpha_from_texture, alpha_value = True, 1.0
    else:
        base, tex, uv, vertex_color = _colour_input(node, node.inputs["Base Color"], stack, textures, say)
        alpha_from_texture = False
    if not alpha_from_texture and alpha_node is not None and alpha_node.bl_idname == "ShaderNodeTexImage" \
            and tex != NO_TEXTURE:
        alpha_from_texture = textures.add(alpha_node) == tex
    if alpha_node is not None and not alpha_from_texture:
        say.linked_input(node, alpha_socket, "its value", stack)
    alpha = float(as_float(alpha_value)) if alpha_value is not None else float(alpha_socket.default_value)
    for socket in node.inputs:
        if socket.name not in _PRINCIPLED_READ and socket.name != "Weight" and _feeder(socket, stack) is not None:
            say.add(f"{_node_name(node)} input {socket.name!r} is linked and not evaluated; it is left out")
        elif socket.name in _PRINCIPLED_LEFT_OUT:
            value = constant(socket, stack)
            if value is not None and float(as_float(value)) > 0.0:
                say.add(f"{_node_name(node)} input {socket.name!r} is {float(as_float(value)):.3g}; "
                        f"{_PRINCIPLED_LEFT_OUT[socket.name]} is left out")
    emitted = _emission_input(node, "Emission Color", "Emission Strength", stack, textures, say)
    (roughness, metallic), read = _metal_rough(node, stack, textures, say, ("Roughness", "Metallic"))
    read.update(_normal_map(node, stack, textures, say))
    transmission = _transmitted(node, stack, say, metallic if "mr_texture" not in read else 0.0, roughness)
    ior = _ior(node, stack, say)
    specular, roughness = _coat(node, stack, say, _dielectric_f0(node, stack, say, ior), roughness, metallic, base,
                                read)
    return Material(
        name,
        base_color=base,
        alpha=alpha,
        metallic=metallic,
        roughness=roughness,
        specular=specular,
        transmission=transmission,
        ior=max(ior, 1.0),
        **read,
        **emitted,
        texture=tex,
        uv_transform=uv,
        alpha_from_texture=alpha_from_texture,
        vertex_color=vertex_color,
        source="principled",
    )


def _coat(node, stack: tuple, say: _Notes, specular: float, roughness: float, metallic: float, base, read: dict):
    """A Principled BSDF's (specular, roughness) with its coat: a dielectric layer of weight w, F0 c (from
    the Coat IOR) and its own roughness over the rest, whose reflectance Cycles adds to the base's
    ((1 - w c) of it). The engine has one specular lobe, so the coat becomes that lobe where it reflects
    at least half as much as the base's layer does (a clear coat over a dielectric paint: the sharp
    reflection that Cycles shows, at F0 w c + (1 - w c) F0), its roughness replacing the base's (and a
    roughness image's: ``read`` loses that channel); the base's own broader highlight is left out, and
    named. Over a metal, whose reflectance is far more, the coat is left out (named). A linked coat input
    is named by the loop over linked inputs and the coat left out."""
    weight_socket = node.inputs.get("Coat Weight")
    if weight_socket is None:
        return specular, roughness
    weight = constant(weight_socket, stack)
    if weight is None or float(as_float(weight)) <= 0.0:
        return specular, roughness
    w = min(float(as_float(weight)), 1.0)
    coat_ior = constant(node.inputs["Coat IOR"], stack)
    coat_rough = constant(node.inputs["Coat Roughness"], stack)
    if coat_ior is None or coat_rough is None:
        return specular, roughness
    c = w * dielectric_f0(float(as_float(coat_ior)), 0.5)
    f0_base = (1.0 - metallic) * specular + metallic * float(np.dot(LUMINANCE, np.asarray(base[:3], np.float64)))
    if c < 0.5 * (1.0 - c) * f0_base:
        say.add(f"{_node_name(node)} input 'Coat Weight' is {w:.3g}; the coat layer is left out (the base "
                "reflects far more)")
        return specular, roughness
    rough = min(max(float(as_float(coat_rough)), 0.0), 1.0)
    say.add(f"{_node_name(node)} input 'Coat Weight' is {w:.3g}: the coat is read as the specular layer "
            f"(roughness {rough:.3g}); the base's own highlight under it is left out")
    tint = constant(node.inputs["Coat Tint"], stack) if "Coat Tint" in node.inputs else None
    if tint is not None and not _white(tint):
        say.add(f"{_node_name(node)} input 'Coat Tint' is not evaluated; the coat is left untinted")
    if "mr_channels" in read:
        read["mr_channels"] = (CHANNEL_NONE, read["mr_channels"][1])
    return c + (1.0 - c) * specular, rough


def _white(value) -> bool:
    """Whether a tint input's constant colour is white (a tint that changes nothing)."""
    return all(abs(c - 1.0) <= 1e-6 for c in as_colour(value)[:3])


def dielectric_f0(ior: float, level: float) -> float:
    """A Principled BSDF's dielectric reflectance at normal incidence, as Cycles takes it: the Fresnel F0 of
    its IOR, ((IOR - 1) / (IOR + 1))^2, times 2 x Specular IOR Level (0.5 leaves it, 0 removes the specular,
    1 doubles it); 0.04 at the defaults (IOR 1.5, level 0.5)."""
    ior = max(float(ior), 1.0)
    return ((ior - 1.0) / (ior + 1.0)) ** 2 * 2.0 * max(float(level), 0.0)


def _dielectric_f0(node, stack: tuple, say: _Notes, ior: float) -> float:
    """A Principled BSDF's F0 (:func:`dielectric_f0`) from its IOR ``ior`` (read once by the caller, which
    keeps it for the refraction) and its Specular IOR Level, times a Specular Tint's luminance (Cycles tints
    the F0 by it; the engine's F0 has no colour: named)."""
    if "IOR" not in node.inputs or "Specular IOR Level" not in node.inputs:
        return Material.specular
    f0 = dielectric_f0(ior, _float_input(node, "Specular IOR Level", stack, say))
    tint = node.inputs.get("Specular Tint")
    value = constant(tint, stack) if tint is not None else None
    # (a linked tint is named with the other linked inputs the engine does not read)
    if value is not None and not _white(value):
        say.add(f"{_node_name(node)} input 'Specular Tint' is read by its luminance; the specular is left "
                "uncoloured")
        f0 *= max(float(np.dot(LUMINANCE, np.asarray(as_colour(value)[:3], np.float64))), 0.0)
    return f0


def _transmitted(node, stack: tuple, say: _Notes, metallic: float, roughness: float) -> float:
    """The share of a Principled BSDF that transmits: Transmission Weight under the metallic layer (a
    texture's metallic counts as 0), refracted through the surface and tinted by the base colour."""
    if "Transmission Weight" not in node.inputs:
        return 0.0
    weight = min(max(_float_input(node, "Transmission Weight", stack, say), 0.0), 1.0)
    share = weight * (1.0 - min(max(metallic, 0.0), 1.0))
    if share > 0.0:
        _note_rough_transmission(node, roughness, say)
    return share


def _lobe_inputs(node, stack: tuple, textures: TextureTable, say: _Notes):
    """What a Glossy, Glass or Refraction BSDF's inputs give: its colour (base, texture, UV transform, colour
    attribute), its roughness, and the Material fields its roughness image and Normal Map read."""
    base, tex, uv, attribute = _colour_input(node, node.inputs["Color"], stack, textures, say)
    (roughness,), read = _metal_rough(node, stack, textures, say, ("Roughness",))
    read.update(_normal_map(node, stack, textures, say))
    return base, tex, uv, attribute, roughness, read


def _ior(node, stack: tuple, say: _Notes) -> float:
    """A shader's IOR input (Material.ior's default where it has none)."""
    return _float_input(node, "IOR", stack, say) if "IOR" in node.inputs else Material.ior


def _note_rough_transmission(node, roughness: float, say: _Notes):
    """Name what a transmitting surface's refraction leaves out: it is traced as through a smooth surface
    (scene_lighting.glsl: transmitted_light)."""
    if roughness > 0.1:
        say.add(f"{_node_name(node)}: the light through the surface is refracted as through a smooth one "
                f"(roughness {roughness:g} does not blur it)")


def export_world(world, notes: list | None = None, textures: TextureTable | None = None):
    """The world: its Background node's colour times strength, or an Environment Texture feeding the
    colour (with a Mapping node's rotation and scale), else the viewport colour; what is not evaluated is
    named in ``notes``. ``textures``: the export's table, whose image cache the environment's pixels go
    through."""
    from .data import World

    if world is None:
        return World((0.0, 0.0, 0.0), "none")
    say = _Notes(notes, f"world {world.name!r}")
    if compat.uses_nodes(world):
        out = _active_output(world.node_tree, "ShaderNodeOutputWorld")
        found = source(out.inputs["Surface"]) if out is not None else None
        bg = found.node if found is not None else None
        stack = found.stack if found is not None else ()
        if bg is not None and bg.bl_idname == "ShaderNodeBackground":
            strength = _float_input(bg, "Strength", stack, say)
            colour = bg.inputs["Color"]
            value = constant(colour, stack)
            if value is not None:
                return World(tuple(c * strength for c in as_colour(value)[:3]), "background")
            src = source(colour, stack)
            if src is not None and src.node is not None and src.node.bl_idname == "ShaderNodeTexEnvironment":
                env = _environment(src.node, src.stack, strength, textures, say)
                if env is not None:
                    return env
            elif src is not None and src.node is not None and src.node.bl_idname == "ShaderNodeTexSky":
                env = _sky(src.node, src.stack, strength, textures, say)
                if env is not None:
                    return env
            else:
                say.linked_input(bg, colour, "the world's viewport colour (one uniform colour)", stack)
            return World(tuple(c * strength for c in _rgb(world.color)), "viewport")
        if bg is None:
            return World((0.0, 0.0, 0.0), "unlinked")
        say.add(f"its surface shader {_node_name(bg)} is not evaluated; the world's viewport colour is used")
    return World(_rgb(world.color), "viewport")


def _environment(node, stack: tuple, strength: float, textures: TextureTable | None, say: _Notes):
    """An Environment Texture node as the world (None, with a note, when its image has no pixels)."""
    from .data import World

    image = node.image
    stand_in = "the world's viewport colour is used"
    if image is None:
        say.add(f"{_node_name(node)} has no image; {stand_in}")
        return None
    pixels = textures.pixels(image) if textures is not None else image_pixels(image)
    if pixels is None:
        say.add(f"{_node_name(node)} image {image.name!r} has no pixel data (missing file?); {stand_in}")
        return None
    projection = node.projection if node.projection in ("EQUIRECTANGULAR", "MIRROR_BALL") else "EQUIRECTANGULAR"
    return World((strength, strength, strength), "environment", environment=pixels, projection=projection,
                 direction_matrix=_direction_matrix(node, stack, say))


SINGLE_SCATTERING_SKIES = ("NISHITA", "SINGLE_SCATTERING")  # Blender 4.x's name and 5.x's


def sky_of(node):
    """The :class:`~pyramid.scene.sky.Sky` of a Sky Texture node (Blender 5 calls the dust Aerosol)."""
    from .sky import Sky

    dust = getattr(node, "aerosol_density", None)
    return Sky(sun_elevation=float(node.sun_elevation), sun_rotation=float(node.sun_rotation),
               sun_size=float(node.sun_size), sun_intensity=float(node.sun_intensity),
               sun_disc=bool(node.sun_disc), altitude=float(node.altitude), air_density=float(node.air_density),
               dust_density=float(node.dust_density if dust is None else dust),
               ozone_density=float(node.ozone_density))


def _sky(node, stack: tuple, strength: float, textures: TextureTable | None, say: _Notes):
    """A Sky Texture node as the world: its sky as an environment image and its sun disc as a sun light
    (scene/sky.py); None, with a note, for the sky types it does not compute."""
    from .data import LIGHT_SUN, Light, World
    from .sky import sky_world

    kind = node.sky_type
    if kind == "PREETHAM":
        return _preetham(node, stack, strength, textures, say)
    if kind not in SINGLE_SCATTERING_SKIES and kind != "MULTIPLE_SCATTERING":
        say.add(f"{_node_name(node)}'s {kind.replace('_', ' ').title()} sky is not evaluated; the world's viewport "
                "colour is used")
        return None
    if kind == "MULTIPLE_SCATTERING":
        say.add(f"{_node_name(node)}'s Multiple Scattering sky is rendered as the Single Scattering one (light "
                "scattered once in the atmosphere: a yellower, darker sky than Cycles shows, most toward blue "
                "and with a low sun)")
    try:
        sky = sky_of(node)
    except ValueError as exc:
        say.add(f"{_node_name(node)}: {exc}; the world's viewport colour is used")
        return None
    pixels, seen, irradiance = _sky_cached(textures, sky, lambda: sky_world(sky))
    matrix = _direction_matrix(node, stack, say)
    sun = None
    if strength != 0.0 and np.any(irradiance > 0):
        # the world direction that the mapping takes to the sun's texture direction
        toward = np.linalg.lstsq(np.asarray(matrix, np.float64), sky.sun_direction, rcond=None)[0]
        length = float(np.linalg.norm(toward))
        if length > 0 and np.isfinite(length):
            sun = Light(LIGHT_SUN, np.zeros(3), -toward / length, irradiance * strength,
                        radius=0.5 * sky.sun_size, name=f"{node.name} sun")
    return World((strength, strength, strength), "sky", environment=pixels, projection="EQUIRECTANGULAR",
                 direction_matrix=matrix, sun=sun, seen=seen)


def _preetham(node, stack: tuple, strength: float, textures: TextureTable | None, say: _Notes):
    """A Preetham Sky Texture as the world: its sky as an environment image (scene/sky.py; no sun disc)."""
    from .data import World
    from .sky import preetham_world

    key = ("PREETHAM", tuple(float(v) for v in node.sun_direction), float(node.turbidity))
    if not all(np.isfinite(key[1])) or not np.isfinite(key[2]):
        say.add(f"{_node_name(node)}'s sun direction or turbidity is not a number; the world's viewport colour "
                "is used")
        return None
    pixels = _sky_cached(textures, key, lambda: preetham_world(*key[1:]))
    return World((strength, strength, strength), "sky", environment=pixels, projection="EQUIRECTANGULAR",
                 direction_matrix=_direction_matrix(node, stack, say))


def _sky_cached(textures: TextureTable | None, key, make):
    """``make()`` through the export's pixel cache (``textures``'), which keeps what the last export used:
    the same arrays while a sky's settings stay (World.keep_maps_of then keeps its maps)."""
    return make() if textures is None else textures._cached(("sky", key), None, True, make)


def euler_xyz_matrix(rotation) -> np.ndarray:
    """Blender's XYZ Euler rotation (radians) as a 3x3 matrix: X first, then Y, then Z."""
    x, y, z = (float(a) for a in rotation)
    cx, sx, cy, sy, cz, sz = np.cos(x), np.sin(x), np.cos(y), np.sin(y), np.cos(z), np.sin(z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def mapping_direction_matrix(vector_type: str, rotation, scale) -> np.ndarray:
    """The 3x3 matrix a Mapping node of ``vector_type`` applies to a direction (its Location moves points,
    which an environment lookup, a direction, does not see except for the POINT type's offset)."""
    r = euler_xyz_matrix(rotation)
    s = np.asarray([float(v) for v in scale], np.float64)
    safe = np.where(s != 0, s, 1.0)
    if vector_type == "TEXTURE":  # the inverse of POINT
        return np.diag(np.where(s != 0, 1.0 / safe, 0.0)) @ r.T
    if vector_type == "NORMAL":
        return r @ np.diag(np.where(s != 0, 1.0 / safe, 0.0))
    return r @ np.diag(s)  # POINT, VECTOR


def _direction_matrix(node, stack: tuple, say: _Notes) -> np.ndarray:
    """World direction -> image direction of an Environment Texture: the identity unlinked (Cycles looks
    up the direction itself), or a Mapping node's over the Texture Coordinate's Generated or Object output."""
    vector = node.inputs.get("Vector")
    src = source(vector, stack) if vector is not None else None
    if src is None or src.is_constant:
        return np.eye(3)
    matrix = np.eye(3)
    feeder = src.node
    if feeder.bl_idname == "ShaderNodeMapping":
        inputs = feeder.inputs
        values = _mapping_values(feeder, src.stack, say)
        loc = values["Location"]
        if feeder.vector_type == "POINT" and any(abs(float(v)) > 0 for v in loc):
            say.add(f"{_node_name(feeder)} input 'Location' moves the lookup point; the environment is "
                    "looked up by direction only, so it is left out")
        matrix = mapping_direction_matrix(feeder.vector_type, values["Rotation"], values["Scale"])
        inner = source(inputs["Vector"], src.stack)
        if inner is None or inner.is_constant:
            say.add(f"{_node_name(feeder)} input 'Vector' is not linked (one direction for the whole world); the "
                    "view direction is used")
            return matrix
        src, feeder = inner, inner.node
    if feeder.bl_idname != "ShaderNodeTexCoord" or src.socket.name not in ("Generated", "Object"):
        say.add(f"{_node_name(node)} input 'Vector' comes from {_node_name(feeder)} output {src.socket.name!r}, "
                "which is not evaluated; the view direction is used")
    return matrix
