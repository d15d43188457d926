"""Overlays of paper Figure 8 as RGBA images (bpy-free): the multigrid-level map, the sample mask, and the
error against a full-sample reference times 10; plus their legend entries. The viewport draws these over or
instead of the image (ui/), final renders store the same maps as passes, and reports save them as PNG.

All images are (H, W, 4) float32 in 0..1, straight (not premultiplied) alpha, display-referred colours.
"""

from __future__ import annotations

import numpy as np

F32 = np.float32
ERROR_SCALE = 10.0  # paper Figure 8c: "Color errors between full and reconstructed image (times 10)"
MODES = ("over", "instead")


def level_colours(n_levels: int) -> np.ndarray:
    """(n_levels, 3) grey per level: white the coarsest, black the finest (paper Figure 8d)."""
    if n_levels < 1:
        raise ValueError(f"need at least one level, got {n_levels}")
    if n_levels == 1:
        return np.zeros((1, 3), F32)
    g = 1.0 - np.arange(n_levels, dtype=F32) / F32(n_levels - 1)
    return np.repeat(g[:, None], 3, axis=1).astype(F32)


def level_map_rgba(level_map: np.ndarray, n_levels: int, alpha: float = 1.0) -> np.ndarray:
    """The level each output pixel's value came from, as grey (black = finest)."""
    lm = np.asarray(level_map)
    if lm.size and (lm.min() < 0 or lm.max() >= n_levels):
        raise ValueError(f"level map holds levels outside 0..{n_levels - 1}")
    rgb = level_colours(n_levels)[lm.astype(np.intp)]
    return np.concatenate([rgb, np.full(lm.shape + (1,), alpha, F32)], axis=-1)


def sample_mask_rgba(mask: np.ndarray, colour=(1.0, 0.35, 0.1), alpha: float = 1.0) -> np.ndarray:
    """Pixels whose value is their own sample in ``colour``; the others transparent."""
    m = np.asarray(mask, dtype=bool)
    out = np.zeros(m.shape + (4,), F32)
    out[m, :3] = colour
    out[m, 3] = alpha
    return out


def error_rgba(error: np.ndarray, scale: float = ERROR_SCALE, alpha: float = 1.0) -> np.ndarray:
    """Per-pixel error (core.errors.error_map: |dR|+|dG|+|dB|) times ``scale``, as grey; NaN in magenta."""
    e = np.asarray(error, dtype=F32)
    # the map sums three channels, so a third of it is the mean channel error the paper's figure shows
    g = np.clip(np.nan_to_num(e, nan=0.0) * F32(scale / 3.0), 0, 1)
    out = np.stack([g, g, g, np.full_like(g, alpha)], axis=-1)
    out[np.isnan(e)] = (1.0, 0.0, 1.0, alpha)
    return out.astype(F32)


def composite(image_rgba: np.ndarray, overlay_rgba: np.ndarray, mode: str = "over", opacity: float = 0.6):
    """The overlay drawn over the image (alpha-blended at ``opacity``) or instead of it."""
    if mode not in MODES:
        raise ValueError(f"overlay mode must be one of {MODES}, got {mode!r}")
    img = np.asarray(image_rgba, F32)
    ov = np.asarray(overlay_rgba, F32)
    if img.shape[:2] != ov.shape[:2]:
        raise ValueError(f"overlay {ov.shape[:2]} and image {img.shape[:2]} differ in size")
    if mode == "instead":
        out = ov.copy()
        out[..., 3] = np.where(ov[..., 3] > 0, 1.0, 0.0)
        return out
    a = (ov[..., 3:4] * F32(opacity)).astype(F32)
    out = img.copy()
    out[..., :3] = img[..., :3] * (1 - a) + ov[..., :3] * a
    return out


def legend(kind: str, n_levels: int = 3, level_names=None) -> list[tuple[str, tuple]]:
    """Legend entries (label, RGBA) of an overlay kind: "levels", "mask" or "error"."""
    if kind == "levels":
        names = level_names or [f"level {k}" for k in range(n_levels)]
        cols = level_colours(n_levels)
        return [(names[k], (*map(float, cols[k]), 1.0)) for k in range(n_levels)]
    if kind == "mask":
        return [("sampled", (1.0, 0.35, 0.1, 1.0)), ("interpolated", (0.0, 0.0, 0.0, 0.0))]
    if kind == "error":
        return [("0", (0.0, 0.0, 0.0, 1.0)), (f"{100 / ERROR_SCALE:.0f}% (x{ERROR_SCALE:.0f})", (1.0, 1.0, 1.0, 1.0)),
                ("not finite", (1.0, 0.0, 1.0, 1.0))]
    raise ValueError(f"unknown overlay {kind!r}: levels, mask or error")
