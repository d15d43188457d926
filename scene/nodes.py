"""Following Blender shader node trees: where an input's value comes from, and its value when constant.

A link is followed through what only routes values: reroutes, muted nodes (their internal links, as
Blender evaluates them), node groups (into the group's active Group Output, and from a Group Input back out
to the group node's input, nested to any depth). What is found is either a real node's output socket or an
unlinked input (a constant). ``constant`` folds the nodes whose output follows from constant inputs alone
(Value, RGB, Math, Mix, legacy MixRGB, Invert, Gamma, Bright/Contrast, Hue/Saturation/Value, Clamp,
Map Range, Color Ramp, Separate / Combine Color and XYZ), so a material built from such nodes exports its
values rather than a fallback. Operates on ``bpy`` node objects without importing ``bpy``.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass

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
    return _fold(src.socket, src.stack, depth + 1)


def _fold(out, stack, depth):
    node = out.node
    kind = node.bl_idname

    def inp(key, want=None):
        """An input by name or identifier, folded (None if not constant); ``want`` "f" float, "c" colour."""
        s = node.inputs.get(key) if hasattr(node.inputs, "get") else None
        if s is None:
            s = _by_identifier(node.inputs, key)
        if s is None:
            return None
        v = constant(s, stack, depth)
        if v is None or want is None:
            return v
        return as_float(v) if want == "f" else as_colour(v)

    if kind == "ShaderNodeValue":
        return float(out.default_value)
    if kind == "ShaderNodeRGB":
        return tuple(float(c) for c in out.default_value)
    if kind == "ShaderNodeMath":
        return _math(node, [inp(s.identifier, "f") for s in node.inputs])
    if kind == "ShaderNodeMix":
        return _mix_node(node, inp)
    if kind == "ShaderNodeMixRGB":
        f, a, b = inp("Fac", "f"), inp("Color1", "c"), inp("Color2", "c")
        if None in (f, a, b):
            return None
        return _blend(node.blend_type, f, a, b, node.use_clamp)
    if kind == "ShaderNodeInvert":
        f, c = inp("Fac", "f"), inp("Color", "c")
        if None in (f, c):
            return None
        return tuple(x + f * ((1.0 - x) - x) for x in c[:3]) + (c[3],)
    if kind == "ShaderNodeGamma":
        c, g = inp("Color", "c"), inp("Gamma", "f")
        if None in (c, g):
            return None
        return tuple(x ** g if x > 0 else x for x in c[:3]) + (c[3],)
    if kind == "ShaderNodeBrightContrast":
        c, bright, contrast = inp("Color", "c"), inp("Bright", "f"), inp("Contrast", "f")
        if None in (c, bright, contrast):
            return None
        a = 1.0 + contrast
        b = bright - contrast * 0.5
        return tuple(max(a * x + b, 0.0) for x in c[:3]) + (c[3],)
    if kind == "ShaderNodeHueSaturation":
        h, s, v, f, c = (inp("Hue", "f"), inp("Saturation", "f"), inp("Value", "f"), inp("Fac", "f"),
                         inp("Color", "c"))
        if None in (h, s, v, f, c):
            return None
        hh, ss, vv = colorsys.rgb_to_hsv(*(max(x, 0.0) for x in c[:3]))
        out_rgb = colorsys.hsv_to_rgb((hh + h + 0.5) % 1.0, min(max(ss * s, 0.0), 1.0), vv * v)
        return tuple(x + f * (y - x) for x, y in zip(c[:3], out_rgb, strict=True)) + (c[3],)
    if kind == "ShaderNodeClamp":
        v, lo, hi = inp("Value", "f"), inp("Min", "f"), inp("Max", "f")
        if None in (v, lo, hi):
            return None
        if getattr(node, "clamp_type", "MINMAX") == "RANGE" and lo > hi:
            lo, hi = hi, lo
        return min(max(v, lo), hi)
    if kind == "ShaderNodeMapRange":
        if getattr(node, "data_type", "FLOAT") != "FLOAT" or node.interpolation_type != "LINEAR":
            return None
        v, a, b, c, d = (inp(k, "f") for k in ("Value", "From Min", "From Max", "To Min", "To Max"))
        if None in (v, a, b, c, d) or a == b:
            return None
        t = (v - a) / (b - a)
        if node.clamp:
            t = min(max(t, 0.0), 1.0)
        return c + t * (d - c)
    if kind == "ShaderNodeValToRGB":
        f = inp("Fac", "f")
        if f is None:
            return None
        colour = tuple(float(x) for x in node.color_ramp.evaluate(min(max(f, 0.0), 1.0)))
        return colour if out.name == "Color" else colour[3]
    if kind in ("ShaderNodeSeparateColor", "ShaderNodeSeparateRGB", "ShaderNodeSeparateXYZ"):
        if getattr(node, "mode", "RGB") != "RGB":
            return None
        c = inp("Color" if kind != "ShaderNodeSeparateXYZ" else "Vector")
        if c is None:
            return None
        c = as_colour(c)
        index = {"Red": 0, "R": 0, "X": 0, "Green": 1, "G": 1, "Y": 1, "Blue": 2, "B": 2, "Z": 2}.get(out.name)
        return None if index is None else float(c[index])
    if kind in ("ShaderNodeCombineColor", "ShaderNodeCombineRGB", "ShaderNodeCombineXYZ"):
        if getattr(node, "mode", "RGB") != "RGB":
            return None
        names = {"ShaderNodeCombineColor": ("Red", "Green", "Blue"), "ShaderNodeCombineRGB": ("R", "G", "B"),
                 "ShaderNodeCombineXYZ": ("X", "Y", "Z")}[kind]
        vals = [inp(n, "f") for n in names]
        if None in vals:
            return None
        return (*vals, 1.0) if kind != "ShaderNodeCombineXYZ" else tuple(vals)
    return None


def _mix_node(node, inp):
    """ShaderNodeMix (Blender 3.4+): float or colour, with its blend mode for colours."""
    kind = node.data_type
    sockets = {"FLOAT": ("A_Float", "B_Float", "f"), "RGBA": ("A_Color", "B_Color", "c")}.get(kind)
    if sockets is None:
        return None
    f, a, b = inp("Factor_Float", "f"), inp(sockets[0], sockets[2]), inp(sockets[1], sockets[2])
    if None in (f, a, b):
        return None
    if node.clamp_factor:
        f = min(max(f, 0.0), 1.0)
    if kind == "FLOAT":
        return a + f * (b - a)
    return _blend(node.blend_type, f, a, b, node.clamp_result)


def _blend(mode, f, a, b, clamp):
    """Blender's colour blend of b over a with factor f (the common modes; None for the others)."""
    ops = {
        "MIX": lambda x, y: y,
        "ADD": lambda x, y: x + y,
        "MULTIPLY": lambda x, y: x * y,
        "SUBTRACT": lambda x, y: x - y,
        "SCREEN": lambda x, y: 1.0 - (1.0 - x) * (1.0 - y),
        "DIFFERENCE": lambda x, y: abs(x - y),
        "DARKEN": min,
        "LIGHTEN": max,
        "DIVIDE": lambda x, y: x / y if y != 0 else x,
    }
    op = ops.get(mode)
    if op is None:
        return None
    out = []
    for x, y in zip(a[:3], b[:3], strict=True):
        if mode in ("MIX", "ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "DIFFERENCE"):
            v = x + f * (op(x, y) - x)  # Blender's ramp_blend: a lerp towards the blended colour
        elif mode == "SCREEN":
            v = 1.0 - (1.0 - f + f * (1.0 - y)) * (1.0 - x)
        else:  # DARKEN, LIGHTEN
            v = x + f * (op(x, y) - x)
        out.append(min(max(v, 0.0), 1.0) if clamp else v)
    return (*out, a[3])


_MATH = {
    "ADD": lambda a, b, c: a + b,
    "SUBTRACT": lambda a, b, c: a - b,
    "MULTIPLY": lambda a, b, c: a * b,
    "DIVIDE": lambda a, b, c: a / b if b != 0 else 0.0,
    "MULTIPLY_ADD": lambda a, b, c: a * b + c,
    "POWER": lambda a, b, c: a ** b if a > 0 or float(b).is_integer() else 0.0,
    "MINIMUM": lambda a, b, c: min(a, b),
    "MAXIMUM": lambda a, b, c: max(a, b),
    "ABSOLUTE": lambda a, b, c: abs(a),
    "SQRT": lambda a, b, c: math.sqrt(a) if a > 0 else 0.0,
    "INVERSE_SQRT": lambda a, b, c: 1.0 / math.sqrt(a) if a > 0 else 0.0,
    "ROUND": lambda a, b, c: math.floor(a + 0.5),
    "FLOOR": lambda a, b, c: math.floor(a),
    "CEIL": lambda a, b, c: math.ceil(a),
    "FRACTION": lambda a, b, c: a - math.floor(a),
    "MODULO": lambda a, b, c: math.fmod(a, b) if b != 0 else 0.0,
    "SINE": lambda a, b, c: math.sin(a),
    "COSINE": lambda a, b, c: math.cos(a),
    "LESS_THAN": lambda a, b, c: float(a < b),
    "GREATER_THAN": lambda a, b, c: float(a > b),
    "SIGN": lambda a, b, c: float((a > 0) - (a < 0)),
}


def _math(node, values):
    op = _MATH.get(node.operation)
    if op is None or any(v is None for v in values[:2]):
        return None
    a, b = values[0], values[1]
    c = values[2] if len(values) > 2 and values[2] is not None else 0.0
    try:
        v = float(op(a, b, c))
    except (OverflowError, ValueError, ZeroDivisionError):
        return None
    if not math.isfinite(v):
        return None
    return min(max(v, 0.0), 1.0) if node.use_clamp else v
