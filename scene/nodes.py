"""Following Blender shader node trees: where an input's value comes from, and its value when constant.

A link is followed through what only routes values: reroutes, muted nodes (their internal links, as
Blender evaluates them), node groups (into the group's active Group Output, and from a Group Input back out
to the group node's input, nested to any depth). What is found is either a real node's output socket or an
unlinked input (a constant). ``constant`` folds the nodes whose output follows from constant inputs alone
(Value, RGB, Math, Mix, legacy MixRGB, Invert, Gamma, Bright/Contrast, Hue/Saturation/Value, Clamp,
Map Range, Color Ramp, Separate / Combine Color and XYZ), so a material built from such nodes exports its
values rather than a fallback. The same evaluation runs over arrays: where those nodes act on one Image
Texture's colour or alpha (``image_behind``), ``texel_values`` gives their result for every texel of the
image, which the export keeps as a texture of its own. Operates on ``bpy`` node objects without importing
``bpy``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_DEPTH = 64  # nodes followed for one value (a cycle in a broken file ends here)
LUMINANCE = (0.2126, 0.7152, 0.0722)  # a colour read as a float (Blender's implicit conversion)


@dataclass(frozen=True)
class Source:
    """What feeds an input: ``socket`` an output of ``node`` (a real node), with ``stack`` the group nodes
    it lies inside (outermost first); or ``socket`` the unlinked input whose default is the value."""

    socket: object
    stack: tuple = ()

    @property
    def node(self):
        return None if self.is_constant else self.socket.node

    @property
    def is_constant(self) -> bool:
        return not getattr(self.socket, "is_output", False)


def _group_output(tree):
    outs = [n for n in tree.nodes if n.bl_idname == "NodeGroupOutput"]
    for n in outs:
        if getattr(n, "is_active_output", False):
            return n
    return outs[0] if outs else None


def _by_identifier(sockets, identifier):
    for s in sockets:
        if s.identifier == identifier:
            return s
    return None


def source(socket, stack: tuple = (), depth: int = 0) -> Source | None:
    """Where input ``socket`` (of a node inside the groups ``stack``) gets its value; None where the value
    is undefined (a muted node without a pass-through, an empty group, a loop)."""
    if depth > MAX_DEPTH:
        return None
    links = [link for link in socket.links if getattr(link, "is_valid", True)
             and not getattr(link, "is_muted", False)] if socket.is_linked else []
    if not links:
        return Source(socket, stack)
    return _output_source(links[0].from_socket, stack, depth + 1)


def _output_source(out, stack, depth) -> Source | None:
    node = out.node
    kind = node.bl_idname
    if kind == "NodeReroute":
        return source(node.inputs[0], stack, depth)
    if getattr(node, "mute", False):
        for link in node.internal_links:
            if link.to_socket.identifier == out.identifier:
                return source(link.from_socket, stack, depth)
        return None
    if kind == "ShaderNodeGroup":
        tree = node.node_tree
        gout = _group_output(tree) if tree is not None else None
        inner = _by_identifier(gout.inputs, out.identifier) if gout is not None else None
        return source(inner, (*stack, node), depth) if inner is not None else None
    if kind == "NodeGroupInput":
        if not stack:
            return None
        outer = _by_identifier(stack[-1].inputs, out.identifier)
        return source(outer, stack[:-1], depth) if outer is not None else None
    return Source(out, stack)


def as_float(v):
    """A folded value as a float (a colour by its luminance, as Blender converts it)."""
    if isinstance(v, tuple):
        return sum(w * c for w, c in zip(LUMINANCE, v[:3], strict=False)) if len(v) >= 3 else float(v[0])
    return float(v)


def as_colour(v):
    """A folded value as RGBA (a float as grey)."""
    if isinstance(v, tuple):
        return (*v[:3], v[3] if len(v) > 3 else 1.0) if len(v) >= 3 else (v[0],) * 3 + (1.0,)
    return (float(v),) * 3 + (1.0,)


def socket_value(socket):
    """An input's own value (its default_value): a float, or a tuple."""
    v = socket.default_value
    try:
        return tuple(float(c) for c in v)
    except TypeError:
        return float(v)


def constant(socket, stack: tuple = (), depth: int = 0):
    """The value of input ``socket`` when it follows from constants alone: a float, or a tuple (colours
    as RGBA, vectors as XYZ); None otherwise."""
    src = source(socket, stack, depth)
    if src is None:
        return None
    if src.is_constant:
        return socket_value(src.socket) if hasattr(src.socket, "default_value") else None
    v = _node_value(src.socket, src.stack, depth + 1, None)
    return None if v is None else _to_python(v)


@dataclass(frozen=True)
class Texels:
    """An Image Texture node (inside the groups ``stack``) whose outputs an evaluation takes texel by texel:
    ``color`` (h, w, 4) float64, scene-linear, its Color output; its alpha channel the Alpha output."""

    node: object
    stack: tuple
    color: object


# What the evaluation of a node depends on besides its inputs (the settings of the folded kinds).
_SETTINGS = ("operation", "use_clamp", "data_type", "blend_type", "clamp_factor", "clamp_result", "clamp",
             "clamp_type", "interpolation_type", "mode")


def image_behind(socket, stack: tuple = ()):
    """The one Image Texture whose Color or Alpha the value of ``socket`` follows from through nodes that
    act on each texel alone (the folded kinds, ``constant``) with every other input constant: (its node, its
    group stack, a signature of everything else the value depends on: the nodes' settings and constant
    inputs, hashable, equal while they are the same); None where there is none, more than one, or another
    kind of node on the way."""
    found: list = []
    signature: list = []

    def walk(sock, stk, depth):
        src = source(sock, stk, depth)
        if src is None or depth > MAX_DEPTH:
            return False
        if src.is_constant:
            signature.append(socket_value(src.socket) if hasattr(src.socket, "default_value") else None)
            return True
        node = src.node
        if node.bl_idname == "ShaderNodeTexImage":
            if src.socket.name not in ("Color", "Alpha"):
                return False
            if not any(n == node and st == src.stack for n, st in found):  # (bpy wrappers: compare, not is)
                found.append((node, src.stack))
            signature.append(src.socket.name)
            return True
        if node.bl_idname not in _TEXEL_WISE:
            return False
        signature.append((node.bl_idname, src.socket.identifier,
                          *(getattr(node, name, None) for name in _SETTINGS)))
        if node.bl_idname == "ShaderNodeValToRGB":
            ramp = node.color_ramp
            signature.append((ramp.interpolation, ramp.color_mode, ramp.hue_interpolation,
                              *((float(e.position), tuple(e.color)) for e in ramp.elements)))
        if node.bl_idname in ("ShaderNodeValue", "ShaderNodeRGB"):
            signature.append(socket_value(src.socket))
        return all(walk(i, src.stack, depth + 1) for i in node.inputs if i.enabled)

    if not walk(socket, stack, 0) or len(found) != 1:
        return None
    return (*found[0], tuple(signature))


def texel_values(socket, stack: tuple, texels: Texels):
    """The value of input ``socket`` per texel of ``texels`` (see :func:`image_behind`): ("f", (h, w)) or
    ("c", (h, w, 4)) float64 arrays, non-finite results as 0; None where it cannot be evaluated."""
    v = _value(socket, stack, 0, texels)
    if v is None:
        return None
    shape = texels.color.shape[:2]
    if v[0] == "f":
        return "f", np.where(np.isfinite(v[1]), np.broadcast_to(v[1], shape), 0.0)
    a = np.broadcast_to(_as_colour(v), shape + (4,))
    return "c", np.where(np.isfinite(a), a, 0.0)


# Values while evaluating: (kind, array): "f" a float (shape S), "c" an RGBA colour (S + (4,)), "v" an XYZ
# vector (S + (3,)), with S = () for constants and the texel grid's shape where an image is read.


def _wrap(v):
    if isinstance(v, tuple):
        a = np.asarray(v, np.float64)
        return ("v", a) if len(v) == 3 else ("c", np.asarray(as_colour(v), np.float64))
    return "f", np.asarray(float(v), np.float64)


def _to_python(v):
    kind, a = v
    if np.ndim(a) != (0 if kind == "f" else 1) or not np.all(np.isfinite(a)):
        return None
    return float(a) if kind == "f" else tuple(float(x) for x in a)


def _as_float(v) -> np.ndarray:
    kind, a = v
    if kind == "f":
        return a
    return a[..., 0] * LUMINANCE[0] + a[..., 1] * LUMINANCE[1] + a[..., 2] * LUMINANCE[2]


def _as_colour(v) -> np.ndarray:
    kind, a = v
    if kind == "c":
        return a
    rgb = a if kind == "v" else np.stack([a, a, a], -1)
    return np.concatenate([rgb, np.ones(rgb.shape[:-1] + (1,))], -1)


def _value(socket, stack, depth, texels):
    src = source(socket, stack, depth)
    if src is None or depth > MAX_DEPTH:
        return None
    if src.is_constant:
        return _wrap(socket_value(src.socket)) if hasattr(src.socket, "default_value") else None
    if texels is not None and src.node == texels.node and src.stack == texels.stack:
        if src.socket.name == "Color":
            return "c", texels.color
        return ("f", texels.color[..., 3]) if src.socket.name == "Alpha" else None
    return _node_value(src.socket, src.stack, depth + 1, texels)


_TEXEL_WISE = {"ShaderNodeValue", "ShaderNodeRGB", "ShaderNodeMath", "ShaderNodeMix", "ShaderNodeMixRGB",
               "ShaderNodeInvert", "ShaderNodeGamma", "ShaderNodeBrightContrast", "ShaderNodeHueSaturation",
               "ShaderNodeClamp", "ShaderNodeMapRange", "ShaderNodeValToRGB", "ShaderNodeSeparateColor",
               "ShaderNodeSeparateRGB", "ShaderNodeSeparateXYZ", "ShaderNodeCombineColor",
               "ShaderNodeCombineRGB", "ShaderNodeCombineXYZ"}


def _node_value(out, stack, depth, texels):
    """The value of output ``out`` of a folded kind of node, or None."""
    node = out.node
    kind = node.bl_idname

    def inp(key, want=None):
        """An input by name or identifier (None if it cannot be evaluated); ``want`` "f" float, "c" colour."""
        s = node.inputs.get(key) if hasattr(node.inputs, "get") else None
        if s is None:
            s = _by_identifier(node.inputs, key)
        if s is None:
            return None
        v = _value(s, stack, depth, texels)
        if v is None or want is None:
            return v
        return _as_float(v) if want == "f" else _as_colour(v)

    with np.errstate(all="ignore"):
        if kind == "ShaderNodeValue":
            return "f", np.asarray(float(out.default_value))
        if kind == "ShaderNodeRGB":
            return "c", np.asarray([float(c) for c in out.default_value])
        if kind == "ShaderNodeMath":
            return _math(node, [inp(s.identifier, "f") for s in node.inputs])
        if kind == "ShaderNodeMix":
            return _mix_node(node, inp)
        if kind == "ShaderNodeMixRGB":
            f, a, b = inp("Fac", "f"), inp("Color1", "c"), inp("Color2", "c")
            return None if any(x is None for x in (f, a, b)) else _blend(node.blend_type, f, a, b, node.use_clamp)
        if kind == "ShaderNodeInvert":
            f, c = inp("Fac", "f"), inp("Color", "c")
            if f is None or c is None:
                return None
            rgb = c[..., :3] + f[..., None] * ((1.0 - c[..., :3]) - c[..., :3])
            return "c", _with_alpha(rgb, c)
        if kind == "ShaderNodeGamma":
            c, g = inp("Color", "c"), inp("Gamma", "f")
            if c is None or g is None:
                return None
            x = c[..., :3]
            return "c", _with_alpha(np.where(x > 0, np.power(np.maximum(x, 1e-30), g[..., None]), x), c)
        if kind == "ShaderNodeBrightContrast":
            c, bright, contrast = inp("Color", "c"), inp("Bright", "f"), inp("Contrast", "f")
            if c is None or bright is None or contrast is None:
                return None
            a = (1.0 + contrast)[..., None]
            b = (bright - contrast * 0.5)[..., None]
            return "c", _with_alpha(np.maximum(a * c[..., :3] + b, 0.0), c)
        if kind == "ShaderNodeHueSaturation":
            h, sat, val, f, c = (inp("Hue", "f"), inp("Saturation", "f"), inp("Value", "f"), inp("Fac", "f"),
                                 inp("Color", "c"))
            if any(x is None for x in (h, sat, val, f, c)):
                return None
            hh, ss, vv = _rgb_to_hsv(np.maximum(c[..., :3], 0.0))
            rgb = _hsv_to_rgb(np.mod(hh + h + 0.5, 1.0), np.clip(ss * sat, 0.0, 1.0), vv * val)
            return "c", _with_alpha(c[..., :3] + f[..., None] * (rgb - c[..., :3]), c)
        if kind == "ShaderNodeClamp":
            v, lo, hi = inp("Value", "f"), inp("Min", "f"), inp("Max", "f")
            if v is None or lo is None or hi is None:
                return None
            if getattr(node, "clamp_type", "MINMAX") == "RANGE":
                lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
            return "f", np.minimum(np.maximum(v, lo), hi)
        if kind == "ShaderNodeMapRange":
            if getattr(node, "data_type", "FLOAT") != "FLOAT" or node.interpolation_type != "LINEAR":
                return None
            v, a, b, c, d = (inp(k, "f") for k in ("Value", "From Min", "From Max", "To Min", "To Max"))
            if any(x is None for x in (v, a, b, c, d)) or np.any(a == b):
                return None
            t = (v - a) / (b - a)
            if node.clamp:
                t = np.clip(t, 0.0, 1.0)
            return "f", c + t * (d - c)
        if kind == "ShaderNodeValToRGB":
            f = inp("Fac", "f")
            if f is None:
                return None
            colour = _ramp(node.color_ramp, np.clip(f, 0.0, 1.0))
            return ("c", colour) if out.name == "Color" else ("f", colour[..., 3])
        if kind in ("ShaderNodeSeparateColor", "ShaderNodeSeparateRGB", "ShaderNodeSeparateXYZ"):
            if getattr(node, "mode", "RGB") != "RGB":
                return None
            c = inp("Color" if kind != "ShaderNodeSeparateXYZ" else "Vector")
            if c is None:
                return None
            index = {"Red": 0, "R": 0, "X": 0, "Green": 1, "G": 1, "Y": 1, "Blue": 2, "B": 2, "Z": 2}.get(out.name)
            return None if index is None else ("f", _as_colour(c)[..., index])
        if kind in ("ShaderNodeCombineColor", "ShaderNodeCombineRGB", "ShaderNodeCombineXYZ"):
            if getattr(node, "mode", "RGB") != "RGB":
                return None
            names = {"ShaderNodeCombineColor": ("Red", "Green", "Blue"), "ShaderNodeCombineRGB": ("R", "G", "B"),
                     "ShaderNodeCombineXYZ": ("X", "Y", "Z")}[kind]
            vals = [inp(n, "f") for n in names]
            if any(x is None for x in vals):
                return None
            vals = np.broadcast_arrays(*vals)
            if kind == "ShaderNodeCombineXYZ":
                return "v", np.stack(vals, -1)
            return "c", np.stack([*vals, np.ones_like(vals[0])], -1)
    return None


def _with_alpha(rgb, colour):
    rgb = np.asarray(rgb, np.float64)
    alpha = np.broadcast_to(colour[..., 3:], rgb.shape[:-1] + (1,))
    return np.concatenate([rgb, alpha], -1)


RAMP_TABLE = 4096  # a Color Ramp taken per texel is Blender's own evaluation at this many points


def _ramp(ramp, f):
    """A Color Ramp at factors ``f`` (in [0, 1]): Blender's evaluation for a constant, else interpolated
    from a table of it (exact for the Linear mode, within 1/4096 of a step for Constant)."""
    if np.ndim(f) == 0:
        return np.asarray([float(x) for x in ramp.evaluate(float(f))])
    grid = np.linspace(0.0, 1.0, RAMP_TABLE)
    table = np.array([[float(x) for x in ramp.evaluate(float(t))] for t in grid])
    pos = f * (RAMP_TABLE - 1)
    i0 = np.clip(np.floor(pos).astype(np.int64), 0, RAMP_TABLE - 2)
    w = (pos - i0)[..., None]
    if ramp.interpolation == "CONSTANT":
        return table[np.clip(np.round(pos).astype(np.int64), 0, RAMP_TABLE - 1)]
    return table[i0] * (1.0 - w) + table[i0 + 1] * w


def _rgb_to_hsv(rgb):
    """Vectorised colorsys.rgb_to_hsv (components in [0, 1] for colours within it)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    maxc, minc = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    v = maxc
    span = maxc - minc
    s = np.where(maxc > 0, span / np.where(maxc > 0, maxc, 1.0), 0.0)
    safe = np.where(span > 0, span, 1.0)
    rc, gc, bc = (maxc - r) / safe, (maxc - g) / safe, (maxc - b) / safe
    h = np.where(r == maxc, bc - gc, np.where(g == maxc, 2.0 + rc - bc, 4.0 + gc - rc))
    h = np.where(span > 0, np.mod(h / 6.0, 1.0), 0.0)
    return h, s, v


def _hsv_to_rgb(h, s, v):
    """Vectorised colorsys.hsv_to_rgb."""
    h, s, v = np.broadcast_arrays(np.asarray(h, np.float64), np.asarray(s, np.float64), np.asarray(v, np.float64))
    i = np.floor(h * 6.0)
    f = h * 6.0 - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    i = np.mod(i, 6).astype(np.int64)
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    rgb = np.stack([r, g, b], -1)
    return np.where((s == 0.0)[..., None], np.stack([v, v, v], -1), rgb)


def _mix_node(node, inp):
    """ShaderNodeMix (Blender 3.4+): float or colour, with its blend mode for colours."""
    kind = node.data_type
    sockets = {"FLOAT": ("A_Float", "B_Float", "f"), "RGBA": ("A_Color", "B_Color", "c")}.get(kind)
    if sockets is None:
        return None
    f, a, b = inp("Factor_Float", "f"), inp(sockets[0], sockets[2]), inp(sockets[1], sockets[2])
    if f is None or a is None or b is None:
        return None
    if node.clamp_factor:
        f = np.clip(f, 0.0, 1.0)
    if kind == "FLOAT":
        return "f", a + f * (b - a)
    return _blend(node.blend_type, f, a, b, node.clamp_result)


_BLENDS = {
    "MIX": lambda x, y: y,
    "ADD": lambda x, y: x + y,
    "MULTIPLY": lambda x, y: x * y,
    "SUBTRACT": lambda x, y: x - y,
    "DIFFERENCE": lambda x, y: np.abs(x - y),
    "DARKEN": np.minimum,
    "LIGHTEN": np.maximum,
    "DIVIDE": lambda x, y: np.where(y != 0, x / np.where(y != 0, y, 1.0), x),
}


def _blend(mode, f, a, b, clamp):
    """Blender's colour blend of b over a with factor f (the common modes; None for the others): a lerp
    towards the blended colour (Blender's ramp_blend), Screen its own formula."""
    x, y, f = a[..., :3], b[..., :3], np.asarray(f)[..., None]
    if mode == "SCREEN":
        v = 1.0 - (1.0 - f + f * (1.0 - y)) * (1.0 - x)
    elif mode in _BLENDS:
        v = x + f * (_BLENDS[mode](x, y) - x)
    else:
        return None
    if clamp:
        v = np.clip(v, 0.0, 1.0)
    return "c", _with_alpha(v, a)


def _safe(cond, value, fallback=0.0):
    return np.where(cond, value, fallback)


_MATH = {
    "ADD": lambda a, b, c: a + b,
    "SUBTRACT": lambda a, b, c: a - b,
    "MULTIPLY": lambda a, b, c: a * b,
    "DIVIDE": lambda a, b, c: _safe(b != 0, a / np.where(b != 0, b, 1.0)),
    "MULTIPLY_ADD": lambda a, b, c: a * b + c,
    "POWER": lambda a, b, c: _safe((a > 0) | (b == np.floor(b)), np.power(a, b)),
    "MINIMUM": lambda a, b, c: np.minimum(a, b),
    "MAXIMUM": lambda a, b, c: np.maximum(a, b),
    "ABSOLUTE": lambda a, b, c: np.abs(a),
    "SQRT": lambda a, b, c: _safe(a > 0, np.sqrt(np.maximum(a, 0.0))),
    "INVERSE_SQRT": lambda a, b, c: _safe(a > 0, 1.0 / np.sqrt(np.where(a > 0, a, 1.0))),
    "ROUND": lambda a, b, c: np.floor(a + 0.5),
    "FLOOR": lambda a, b, c: np.floor(a),
    "CEIL": lambda a, b, c: np.ceil(a),
    "FRACTION": lambda a, b, c: a - np.floor(a),
    "MODULO": lambda a, b, c: _safe(b != 0, np.fmod(a, np.where(b != 0, b, 1.0))),
    "SINE": lambda a, b, c: np.sin(a),
    "COSINE": lambda a, b, c: np.cos(a),
    "LESS_THAN": lambda a, b, c: (a < b).astype(np.float64),
    "GREATER_THAN": lambda a, b, c: (a > b).astype(np.float64),
    "SIGN": lambda a, b, c: np.sign(a),
}


def _math(node, values):
    op = _MATH.get(node.operation)
    if op is None or any(v is None for v in values[:2]):
        return None
    a, b = values[0], values[1]
    c = values[2] if len(values) > 2 and values[2] is not None else np.asarray(0.0)
    v = np.asarray(op(a, b, c), np.float64)
    if np.ndim(v) == 0 and not np.isfinite(v):
        return None  # (a constant that is not a number is not folded)
    return "f", np.clip(v, 0.0, 1.0) if node.use_clamp else v
