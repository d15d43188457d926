"""Loading GLSL from ``gpu_shaders/``: ``#include`` resolution, ``#define`` injection, readable errors.

Modelled on moderngl-window's ShaderSource: ``#version`` must be the first line of the top file; defines
are inserted right after it followed by a ``#line``; ``#include "name"`` is resolved recursively (depth
limit 8) from ``gpu_shaders/`` or from the ``virtual`` mapping (how a sampler's GLSL is spliced in), each
included file getting its own source-string number so compile errors name the file and line.
"""

from __future__ import annotations

import math
import re
import weakref
from pathlib import Path

SHADER_DIR = Path(__file__).resolve().parent.parent / "gpu_shaders"
MAX_DEPTH = 8
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_ERROR_LOC = re.compile(r"(\d+):(\d+)\((\d+)\)")


class ShaderError(RuntimeError):
    """A shader that cannot be assembled or compiled; the message names the file and line."""


class ShaderSource:
    """One assembled shader: ``text`` to compile, and ``files`` indexed by GLSL source-string number."""

    def __init__(self, name: str, defines: dict | None = None, virtual: dict | None = None):
        self.name = name
        self.files: list[str] = []
        self._virtual = dict(virtual or {})
        body = self._read(name)
        lines = body.splitlines()
        if not lines or not lines[0].startswith("#version"):
            raise ShaderError(f"{name}:1: the first line must be #version")
        head = [lines[0]]
        for key, value in (defines or {}).items():
            head.append(f"#define {key} {_define_value(value)}")
        self.files.append(name)
        head.append("#line 2 0")
        self.text = "\n".join(head + self._expand(lines[1:], 0, 2, depth=0)) + "\n"

    def _read(self, name: str) -> str:
        if name in self._virtual:
            return self._virtual[name]
        path = SHADER_DIR / name
        if not path.is_file():
            raise ShaderError(f"shader file {name!r} not found in {SHADER_DIR}")
        return path.read_text()

    def _expand(self, lines, file_no, first_line, depth):
        out = []
        for offset, line in enumerate(lines):
            m = _INCLUDE.match(line)
            if not m:
                out.append(line)
                continue
            here = f"{self.files[file_no]}:{first_line + offset}"
            if depth >= MAX_DEPTH:
                raise ShaderError(f"{here}: #include nested deeper than {MAX_DEPTH} (a cycle?)")
            inc = m.group(1)
            try:
                text = self._read(inc)
            except ShaderError as exc:
                raise ShaderError(f"{here}: {exc}") from None
            self.files.append(inc)
            number = len(self.files) - 1
            out.append(f"#line 1 {number}")
            out.extend(self._expand(text.splitlines(), number, 1, depth + 1))
            out.append(f"#line {first_line + offset + 1} {file_no}")
        return out

    def explain(self, message: str) -> str:
        """Rewrite ``N:line(col)`` locations of a compiler message into ``file:line``."""
        def repl(m):
            n = int(m.group(1))
            name = self.files[n] if n < len(self.files) else f"<source {n}>"
            return f"{name}:{m.group(2)}({m.group(3)})"
        return _ERROR_LOC.sub(repl, message)


def _define_value(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ShaderError(f"a #define cannot hold the non-finite value {value!r}")
        return repr(value)
    return str(value)


def compute_program(ctx, name: str, defines: dict | None = None, virtual: dict | None = None):
    """Compile ``gpu_shaders/<name>`` as a compute shader."""
    src = ShaderSource(name, defines, virtual)
    try:
        return ctx.compute_shader(src.text)
    except Exception as exc:
        raise ShaderError(f"compiling {name}:\n{src.explain(str(exc))}") from exc


def render_program(ctx, vertex: str, fragment: str, defines: dict | None = None, virtual: dict | None = None):
    """Compile a vertex + fragment program from ``gpu_shaders/`` (same defines for both stages)."""
    vs = ShaderSource(vertex, defines, virtual)
    fs = ShaderSource(fragment, defines, virtual)
    try:
        return ctx.program(vertex_shader=vs.text, fragment_shader=fs.text)
    except Exception as exc:
        msg = str(exc)
        explain = fs.explain(msg) if "fragment" in msg.lower() else vs.explain(msg)
        raise ShaderError(f"compiling {vertex} + {fragment}:\n{explain}") from exc


_programs = weakref.WeakKeyDictionary()  # ctx -> {key: program}; a context's programs go with it


def cached_program(ctx, key, build):
    """The program ``build()`` makes, compiled once per context and ``key``."""
    cache = _programs.setdefault(ctx, {})
    prog = cache.get(key)
    if prog is None:
        prog = cache[key] = build()
    return prog


def cached_render(ctx, vertex: str, fragment: str, defines: dict | None = None, virtual: dict | None = None):
    """:func:`render_program`, compiled once per context, files, defines and virtual files."""
    defines, virtual = defines or {}, virtual or {}
    key = ("render", vertex, fragment, tuple(sorted(defines.items())), tuple(sorted(virtual.items())))
    return cached_program(ctx, key, lambda: render_program(ctx, vertex, fragment, defines, virtual))


def cached_compute(ctx, name: str, defines: dict | None = None, virtual: dict | None = None):
    """:func:`compute_program`, compiled once per context, file, defines and virtual files."""
    defines, virtual = defines or {}, virtual or {}
    key = ("compute", name, tuple(sorted(defines.items())), tuple(sorted(virtual.items())))
    return cached_program(ctx, key, lambda: compute_program(ctx, name, defines, virtual))
