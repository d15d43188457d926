"""The GPU side of the sampler protocol (see ``core/sampler.py`` for the numpy side).

A sampler that runs on the GPU also has

- ``glsl_file``: a file in ``gpu_shaders/`` defining ``vec4 pyramid_sample(vec2 pos)`` (pos in output-pixel
  units, as the numpy ``sample``), or ``glsl_source``: the same as a string;
- optionally ``gl_defines``: a dict of extra ``#define`` s (``PYRAMID_HAS_FINAL`` when the source also
  defines ``vec4 pyramid_final(ivec2 pixel, vec4 value)``, run once per output pixel after the pyramid);
- optionally ``gl_bind(ctx, program)``: upload its textures (once) and set its uniforms on ``program``
  before each pass that samples. Texture units are the sampler's own (the pyramid uses image units);
- optionally ``gl_before_final(ctx, frame, every_pixel, pace=None)``: GL work of its own before each pass
  that runs ``pyramid_final`` (the scene sampler rasterises the primary visibility there and draws its
  reflection grid), done before ``gl_bind``; ``pace``: the pyramid's ``Pace`` for large draws of its own.
  ``frame`` is a number unique to the render the pass belongs to (a pyramid render with its previews, or a
  naive render), so work that depends only on the view can be done once per render; ``every_pixel`` is False
  for a pass that runs ``pyramid_final`` on only some output pixels (the first look's reduced preview). It
  returns True when what an earlier pass of the render stored lets this one run the program compiled with
  the define ``PYRAMID_FINAL_STORED`` 1 (0 otherwise), a smaller one that composites from what was stored;
- optionally ``gl_begin_frame(frame, reuse)``: a render begins; ``reuse`` is True for a pyramid render that
  may take part in reuse across frames (False for a naive render and the target-spp solver's counting);
  and ``gl_resume_frame(frame)``: that render goes on after another one began;
- optionally ``gl_before_coarsest(ctx, frame, level, threshold)``: a pyramid render with nested placement at
  ``threshold`` samples its coarsest ``level`` (core/levels.py) next; the passes that sample the coarsest and
  the finer levels compile the sampler's GLSL with ``PYRAMID_COARSEST_LEVEL`` and ``PYRAMID_FINER_LEVEL``
  defined (the scene sampler records the coarsest level's indirect light for the finer levels' samples);
- optionally, for the geometry-guided pyramid (``core/guide.py``): ``uvec4 pyramid_guide(ivec2 pixel)`` in its
  GLSL with the define ``PYRAMID_HAS_GUIDE``, and the hooks ``gl_before_guide(ctx, frame, pace=None)`` (True
  where it drew a pass about as long as a viewport's redraw: a paced guide pass yields after it, then calls
  it again to bind what it drew) and ``gl_after_guide(ctx, frame)``
  around the pass that draws it; or a numpy ``guide(width, height)``, which
  the pyramid uploads. With the define ``PYRAMID_GUIDE_UNTRACED`` 1 also
  ``bool pyramid_guide_untraced(ivec2 pixel, out uvec4 guide)``: ``pyramid_guide`` where it is cheap (no ray
  traced), false elsewhere; the guide pass then draws that, and a compute pass over the pixels it returned
  false at runs ``pyramid_guide`` there (``pass_guide_deferred.glsl``).
"""

from __future__ import annotations

import itertools

from .shaders import SHADER_DIR

_frames = itertools.count(1)  # render numbers, unique in the process (samplers may serve several pyramids)


class GLSampler:
    """Adapter giving the pyramid a uniform view of a sampler's GPU parts."""

    def __init__(self, sampler):
        self.sampler = sampler
        self.channels = int(sampler.channels)
        self.output_channels = int(getattr(sampler, "output_channels", self.channels))
        if not 1 <= self.output_channels <= 4:
            raise ValueError(f"a GPU sampler outputs 1 to 4 channels, not {self.output_channels}")
        if hasattr(sampler, "glsl_source"):
            src = sampler.glsl_source
            self.source = src() if callable(src) else str(src)
        elif hasattr(sampler, "glsl_file"):
            self.source = (SHADER_DIR / sampler.glsl_file).read_text()
        else:
            raise TypeError(f"{type(sampler).__name__} has no GLSL (glsl_file or glsl_source): "
                            "it can only run on the numpy reference")
        defines = getattr(sampler, "gl_defines", None) or {}
        self.defines = dict(defines() if callable(defines) else defines)
        self.frame = 0
        # Whether its final pass may composite from what an earlier one of the render stored (gl_before_final)
        self.stores_final = hasattr(sampler, "gl_before_final")

    def begin_frame(self, reuse: bool = False):
        """A new render starts: the next final passes belong to it (see ``gl_before_final``). ``reuse``: it
        is a pyramid render that takes part in the sampler's reuse across frames, if it has any
        (``gl_begin_frame``)."""
        self.frame = next(_frames)
        begin = getattr(self.sampler, "gl_begin_frame", None)
        if begin is not None:
            begin(self.frame, reuse)

    def resume_frame(self, frame):
        """Render ``frame``, begun earlier, goes on (another may have begun since: a naive reference in the
        middle of a viewport's render); the sampler's per-render state is that render's again
        (``gl_resume_frame``)."""
        if frame == self.frame:
            return
        self.frame = frame
        resume = getattr(self.sampler, "gl_resume_frame", None)
        if resume is not None:
            resume(frame)

    def before_coarsest(self, ctx, level, threshold):
        """The current render (at ``threshold``) samples its coarsest ``level`` next (``gl_before_coarsest``)."""
        before = getattr(self.sampler, "gl_before_coarsest", None)
        if before is not None:
            before(ctx, self.frame, level, threshold)

    def bind(self, ctx, program):
        bind = getattr(self.sampler, "gl_bind", None)
        if bind is not None:
            bind(ctx, program)

    def before_final(self, ctx, *, every_pixel: bool = True, pace=None) -> bool:
        """The sampler's own work before a pass that runs ``pyramid_final`` on every output pixel or
        (``every_pixel`` False) on some; True when the pass may run the ``PYRAMID_FINAL_STORED`` program."""
        before = getattr(self.sampler, "gl_before_final", None)
        return before is not None and bool(before(ctx, self.frame, every_pixel, pace=pace))
