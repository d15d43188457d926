"""The headless GL context the GPU path renders in (moderngl over EGL; Mesa's llvmpipe without a GPU).

One context per process, created on first use. It never shares Blender's context: the engine renders
here and hands Blender plain arrays.
"""

from __future__ import annotations

import os
import threading

REQUIRED_GL = 430  # compute shaders, image load/store, SSBOs, indirect dispatch


class GLUnavailable(RuntimeError):
    """No usable GL context: moderngl missing, no EGL, or an OpenGL older than 4.3."""


_lock = threading.Lock()
_context = None


def get_context():
    """The process's headless moderngl context (created on first call).

    Raises
    ------
    GLUnavailable
        With a sentence saying what is missing and how to get it.
    """
    global _context
    with _lock:
        if _context is not None:
            return _context
        if os.environ.get("PYRAMID_NO_GL"):
            raise GLUnavailable("GL is switched off for this process (PYRAMID_NO_GL is set)")
        try:
            import moderngl
        except ImportError as exc:
            raise GLUnavailable(f"the moderngl package is not installed ({exc}); "
                                "run bin/setup or install the extension with its bundled wheels") from exc
        backend = os.environ.get("PYRAMID_GL_BACKEND", "egl")
        try:
            ctx = moderngl.create_context(standalone=True, backend=backend, require=REQUIRED_GL)
        except Exception as exc:  # moderngl raises plain Exception subclasses per backend
            raise GLUnavailable(
                f"cannot create a headless OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} context "
                f"through {backend.upper()} ({exc}); on Debian install libegl1 and libgl1-mesa-dri "
                "(Mesa's llvmpipe renders without a GPU)"
            ) from exc
        _context = ctx
        return ctx


def parking_framebuffer(ctx):
    """A 1x1 framebuffer to make current before releasing one of ours: a standalone context has no default
    framebuffer, and moderngl rebinds the current one later (binding a released one is a GL error)."""
    fbo = getattr(ctx, "pyramid_parking_fbo", None)
    if fbo is None:
        fbo = ctx.framebuffer(color_attachments=[ctx.texture((1, 1), 1, dtype="u1")])
        ctx.pyramid_parking_fbo = fbo
    return fbo


def renderer_name(ctx=None) -> str:
    """The GL renderer string (``llvmpipe (LLVM ...)`` or the GPU's name), for reports."""
    ctx = ctx or get_context()
    return ctx.info.get("GL_RENDERER", "unknown")


def check_error(ctx, where: str):
    """Raise RuntimeError when the context has a pending GL error."""
    err = ctx.error
    if err != "GL_NO_ERROR":
        raise RuntimeError(f"GL error {err} after {where}")
