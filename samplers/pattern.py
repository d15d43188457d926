"""Procedural test patterns as samplers (numpy and GLSL): exact inputs for the hard cases.

- ``constant``: the colour ``a``;
- ``ramp``: ``a + x·b + y·c`` per channel (exactly representable for dyadic coefficients);
- ``zoneplate``: ``0.5 + 0.5·cos(k·((x-cx)² + (y-cy)²))`` with (cx, cy) = ``b.xy`` (detail at every scale);
- ``disc``: ``a`` inside the circle of centre ``b.xy`` and radius ``b.z``, ``c`` outside (a hard edge).
"""

from __future__ import annotations

import numpy as np

F32 = np.float32
KINDS = {"constant": 0, "ramp": 1, "zoneplate": 2, "disc": 3}


class PatternSampler:
    """A pattern of ``kind`` with parameters a, b, c (4-vectors) and k; ``channels`` of them are used."""

    glsl_file = "pattern_sampler.glsl"

    def __init__(self, kind: str, channels: int = 3, a=(0.5,) * 4, b=(0.0,) * 4, c=(0.0,) * 4, k: float = 1.0):
        if kind not in KINDS:
            raise ValueError(f"unknown pattern {kind!r}: use one of {sorted(KINDS)}")
        if not 1 <= channels <= 4:
            raise ValueError(f"patterns have 1 to 4 channels, got {channels}")
        self.kind = kind
        self.channels = channels
        self.a, self.b, self.c = (np.asarray((list(v) + [0.0] * 4)[:4], F32) for v in (a, b, c))
        self.k = F32(k)

    def sample(self, x, y):
        x = np.asarray(x, F32)[:, None]
        y = np.asarray(y, F32)[:, None]
        a, b, c = self.a[None, :], self.b[None, :], self.c[None, :]
        if self.kind == "constant":
            v = np.broadcast_to(a, (x.shape[0], 4))
        elif self.kind == "ramp":
            v = (a + x * b) + y * c
        elif self.kind == "zoneplate":
            dx, dy = x - b[:, 0:1], y - b[:, 1:2]
            v = np.broadcast_to(F32(0.5) + F32(0.5) * np.cos(self.k * (dx * dx + dy * dy)), (x.shape[0], 4))
        else:
            dx, dy = x - b[:, 0:1], y - b[:, 1:2]
            inside = (dx * dx + dy * dy) <= b[:, 2:3] * b[:, 2:3]
            v = np.where(inside, a, c)
        return np.ascontiguousarray(v[:, : self.channels], dtype=F32)

    def gl_bind(self, ctx, program):
        for name, value in (("pattern_kind", KINDS[self.kind]), ("pattern_a", tuple(map(float, self.a))),
                            ("pattern_b", tuple(map(float, self.b))), ("pattern_c", tuple(map(float, self.c))),
                            ("pattern_k", float(self.k))):
            u = program.get(name, None)
            if u is not None:
                u.value = value
