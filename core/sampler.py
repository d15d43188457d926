"""The sampler protocol: what the pyramid asks for a value at a position.

A sampler is any object with

- ``channels``: int >= 1, the number of values per sample (RGB, RGBA, a scalar such as an iteration count,
  or more);
- ``sample(x, y) -> ndarray (N, channels)``: values at output-pixel positions (float32 arrays of length N,
  any sub-pixel position, possibly up to a few pixels outside the image at its border).

Optionally, ``sample_level(x, y, level, first, threshold) -> ndarray (N, channels)``: the same for the
samples of ``level`` (:class:`~pyramid.core.levels.Level`) of a pyramid render at ``threshold`` with nested
placement, whose pixels are output pixels the finer levels keep; ``first``: the coarsest level, which begins
a render. The pyramid calls
it instead of ``sample`` there (the scene sampler's finer samples take the coarsest level's indirect light).

Optionally, ``final(image) -> image`` maps the finished (H, W, channels) pyramid output to what is shown,
with ``output_channels`` channels (default: ``channels``): the place for channels that are cheap but
interpolate badly (stars, textures, a colour table), composited at full resolution after the pyramid
(paper section "Channel Demultiplexing").

A sampler that also runs on the GPU provides the GLSL of the same functions (see ``gpu/sampler.py``).
"""

from __future__ import annotations

import numpy as np


def call_sampler(sampler, x: np.ndarray, y: np.ndarray, level=None, first: bool = False,
                 threshold: float = 0.0) -> np.ndarray:
    """Call ``sampler.sample`` (or, for a ``level`` of a nested pyramid at ``threshold``, ``sample_level``
    where it has one) and check what comes back: (N, channels) float32."""
    n = int(np.size(x))
    channels = int(sampler.channels)
    if n == 0:
        return np.zeros((0, channels), dtype=np.float32)
    x, y = np.asarray(x, np.float32), np.asarray(y, np.float32)
    by_level = getattr(sampler, "sample_level", None) if level is not None else None
    out = np.asarray(sampler.sample(x, y) if by_level is None else by_level(x, y, level, first, threshold))
    if out.ndim == 1 and channels == 1:
        out = out[:, None]
    if out.shape != (n, channels):
        raise ValueError(f"sampler {type(sampler).__name__} returned shape {out.shape}, expected {(n, channels)}")
    return out.astype(np.float32, copy=False)


def output_channels(sampler) -> int:
    return int(getattr(sampler, "output_channels", sampler.channels))


def apply_final(sampler, image: np.ndarray) -> np.ndarray:
    """The sampler's final pass on a finished (H, W, channels) image, when it has one."""
    final = getattr(sampler, "final", None)
    if final is None:
        return image
    out = np.asarray(final(image), dtype=np.float32)
    want = (image.shape[0], image.shape[1], output_channels(sampler))
    if out.shape != want:
        raise ValueError(f"{type(sampler).__name__}.final returned shape {out.shape}, expected {want}")
    return out


class FunctionSampler:
    """Wrap a plain function ``f(x, y) -> (N, channels)`` as a sampler (tests, quick experiments)."""

    def __init__(self, function, channels: int):
        if channels < 1:
            raise ValueError(f"a sampler needs at least one channel, got {channels}")
        self.function = function
        self.channels = channels

    def sample(self, x, y):
        return self.function(x, y)
