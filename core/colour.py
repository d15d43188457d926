"""The sRGB transfer function (IEC 61966-2-1), one definition for the texture export, the viewport's colour
management, the error measures that work on display values, and the PNGs the command line writes."""

from __future__ import annotations

import numpy as np

F32 = np.float32


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values to linear (what Blender applies to sRGB byte images), per channel, float32."""
    c = np.asarray(c, F32)
    return np.where(c <= F32(0.04045), c / F32(12.92), ((c + F32(0.055)) / F32(1.055)) ** F32(2.4)).astype(F32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear values to sRGB (what the Standard view transform applies), per channel, float32; negative
    values clip to 0, values above 1 stay above 1."""
    c = np.clip(np.asarray(c, F32), 0, None)
    return np.where(c <= F32(0.0031308), c * F32(12.92), F32(1.055) * c ** F32(1 / 2.4) - F32(0.055)).astype(F32)


def unorm8(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] as 8-bit (NaN as 0, clipped to [0, 1], rounded to nearest), computed in the values'
    own float precision."""
    v = np.asarray(values)
    v = np.clip(np.nan_to_num(v if v.dtype.kind == "f" else v.astype(np.float64), nan=0.0), 0, 1)
    return (v * v.dtype.type(255.0) + v.dtype.type(0.5)).astype(np.uint8)


def srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear values as 8-bit sRGB (NaN as 0, clipped to [0, 1], rounded to nearest)."""
    c = np.clip(np.nan_to_num(np.asarray(linear, F32), nan=0.0), 0.0, 1.0)
    return unorm8(linear_to_srgb(c))
