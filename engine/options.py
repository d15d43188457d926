"""The engine's settings as plain values (no ``bpy``): what one render of the PYRAMID engine is asked to do."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.config import NAMED, PyramidConfig


@dataclass(frozen=True)
class RenderOptions:
    """Everything a render needs from ``scene.pyramid`` (see ``ui/properties.py`` for the meaning)."""

    naive: bool = False
    config: PyramidConfig = NAMED["default"].replace(box_correction=False, guide=True)
    mode: str = "threshold"
    threshold: float = 0.5
    target_spp: float = 0.35
    indirect: str = "diffuse"
    indirect_samples: int = 16
    light_samples: int = 8
    ao_distance: float = 2.0
    pattern: str = "per_pixel"
    shadows: bool = True
    demultiplex: bool = True
    error_pass: bool = False
    reuse_frames: bool = True
    antialias: bool = True

    @classmethod
    def from_settings(cls, s, *, viewport: bool = False) -> RenderOptions:
        """From a ``PyramidSceneSettings`` (or any object with the same attributes); ``viewport``: for the
        viewport, which has a sample pattern of its own."""
        base = NAMED.get(s.preset)
        if base is None:
            raise ValueError(f"unknown method {s.preset!r}")
        # No box correction: the engine's samples are point samples at pixel centres, as the naive render
        # it is compared with, and albedo is applied per pixel afterwards; the correction's blur of the
        # light would be a difference from that reference at every pixel.
        # The geometry guide where the placement allows it (core/guide.py: scenes; nested placement).
        guide = bool(s.guide) and base.placement == "nested"
        config = base.replace(start=int(s.start), metric=s.metric, stencil=int(s.stencil), box_correction=False,
                              guide=guide)
        return cls(
            naive=bool(s.naive), config=config, mode=s.mode, threshold=float(s.threshold),
            target_spp=float(s.target_spp), indirect=s.indirect, indirect_samples=int(s.indirect_samples),
            light_samples=int(s.light_samples), ao_distance=float(s.ao_distance),
            pattern=s.viewport_sample_pattern if viewport else s.sample_pattern,
            shadows=bool(s.shadows), demultiplex=bool(s.demultiplex), error_pass=bool(s.error_pass),
            reuse_frames=bool(s.reuse_frames), antialias=bool(s.antialias),
        )

    def sampler_options(self) -> dict:
        return {"indirect": self.indirect, "indirect_samples": self.indirect_samples,
                "light_samples": self.light_samples, "ao_distance": self.ao_distance,
                "pattern": self.pattern, "shadows": self.shadows, "demultiplex": self.demultiplex,
                "antialias": self.antialias}
