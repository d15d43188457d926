"""The paper's two interactive renderers as renderable "procedural scenes": the Mandelbrot zoom and the
aurora, one interface for ``bin/pyramid render --scene mandelbrot|aurora`` and for the Blender operators
that render them into Image datablocks. Each is rendered with the GPU pyramid (compiled once per size and
configuration and kept), or naively (one sample per pixel) for comparisons.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import DEFAULT, PyramidConfig
from ..core.solve import solve_for_counts

SCENES = ("mandelbrot", "aurora")
# The configurations and thresholds their benchmarks measured best (bench mandelbrot / bench aurora).
DEFAULT_CONFIG = {
    # integer iteration counts: a box correction would blur every band edge the naive render keeps sharp
    "mandelbrot": DEFAULT.replace(start=8, box_correction=False),
    "aurora": DEFAULT,
}
DEFAULT_THRESHOLD = {"mandelbrot": 0.03, "aurora": 0.1}
FRAMES = {"mandelbrot": 62, "aurora": 60}


@dataclass
class Frame:
    """A rendered frame: display-referred RGB (H, W, 3) float32 in 0..1, top row first, the pyramid's result
    (None for a naive render), the wall time in ms, and what was rendered (``info``: the Mandelbrot view and
    its precision mode, or the aurora's data source)."""

    image: np.ndarray
    result: object
    ms: float
    info: dict


_cache: dict = {}


def check_scene(name: str) -> str:
    if name not in SCENES:
        raise ValueError(f"unknown procedural scene {name!r}: use one of {', '.join(SCENES)}")
    return name


def _renderer(name, width, height, config: PyramidConfig):
    """(sampler, GPUPyramid), kept for the last size and configuration of each scene (an older one's GPU
    textures are freed: a user trying sizes up to 8K must not keep them all)."""
    key = (name, int(width), int(height), config)
    hit = _cache.get(key)
    if hit is None:
        from ..gpu.pyramid import GPUPyramid

        for old in [k for k in _cache if k[0] == name]:
            _free(*_cache.pop(old))

        if name == "mandelbrot":
            from .mandelbrot import MandelbrotSampler

            sampler = MandelbrotSampler(width, height, precision="ds")
        else:
            from .aurora import AuroraSampler, load_scene

            sampler = AuroraSampler(width, height, load_scene())
        hit = _cache[key] = (sampler, GPUPyramid(sampler, config))
    return hit


def render_frame(name: str, frame: int, width: int, height: int, *, config: PyramidConfig | None = None,
                 threshold: float | None = None, target_spp: float | None = None, naive: bool = False) -> Frame:
    """Render frame ``frame`` of the scene's benchmark path (zoom or camera flight).

    Parameters
    ----------
    name : str
        ``"mandelbrot"`` or ``"aurora"``.
    frame : int
        Frame of the path (0-based; Mandelbrot frames past 61 keep zooming, aurora frames keep flying).
    width, height : int
    config : PyramidConfig, optional
        Default: the configuration its benchmark reports (:data:`DEFAULT_CONFIG`).
    threshold : float, optional
        Default: :data:`DEFAULT_THRESHOLD`.
    target_spp : float, optional
        Solve the threshold for this spp instead (within ``core.solve.TARGET_TOLERANCE``; ``threshold``
        is the solver's first guess). ``info["solver_evaluations"]`` says how many sample counts it took.
    naive : bool
        One sample per output pixel instead of the pyramid.
    """
    check_scene(name)
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or frame < 0:
        raise ValueError(f"frame must be a non-negative integer, got {frame!r}")
    config = config or DEFAULT_CONFIG[name]
    threshold = DEFAULT_THRESHOLD[name] if threshold is None else float(threshold)
    sampler, pyramid = _renderer(name, width, height, config)
    if name == "mandelbrot":
        info = sampler.set_frame(int(frame)).describe()
    else:
        info = {"frame": int(frame), "source": sampler.at_frame(int(frame)).scene.source}
    if naive:
        image, ms = pyramid.render_naive(width, height)
        return Frame(np.clip(image, 0.0, 1.0), None, ms, info)
    if target_spp is not None:
        sol = solve_for_counts(lambda t: pyramid.count_samples(width, height, t), width * height, float(target_spp),
                               guess=threshold, max_evaluations=24)
        threshold = sol.threshold
        info["solver_evaluations"] = sol.evaluations
    result = pyramid.render(width, height, threshold)
    return Frame(np.clip(result.image, 0.0, 1.0), result, result.timings_ms["total"], info)


def has_renderers() -> bool:
    return bool(_cache)


def release():
    """Free the kept renderers (their GPU textures, and the aurora's shared scene tables)."""
    for sampler, pyramid in _cache.values():
        _free(sampler, pyramid, tables=True)
    _cache.clear()


def _free(sampler, pyramid, *, tables=False):
    """The renderer's GPU objects: the pyramid's, the Mandelbrot's palette; ``tables``: also the aurora scene
    tables (shared by every aurora sampler of the process, uploaded again when next used)."""
    pyramid.release()
    if hasattr(sampler, "gl_release"):
        sampler.gl_release()
    elif tables:
        sampler.scene.gl_release()
