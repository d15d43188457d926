"""Image lookup as a sampler: the still-image benchmark's stand-in for a ray tracer (benchmarks.md section 1).

A sample at output position (x, y) is a bilinear lookup of the source image at texture coordinate
(x/W, y/H) (so pixel centres sit at ((j+0.5)/W, (i+0.5)/H)): a point sample with clamp-to-edge, no mipmaps,
the source stretched to the output whatever its aspect ratio. ``gpu_shaders/image_sampler.glsl`` does the
same float32 arithmetic with ``texelFetch``, so both implementations see identical samples.

The truth for an output pixel is the mean of 16x16 such lookups spread over its footprint, at offsets
k/16 (k = 0..15) from the pixel's corner, as in the authors' released harness. Bilinear interpolation is
separable, so that mean is two sparse matrix products (exact, and fast).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

F32 = np.float32


class ImageSampler:
    """Bilinear point samples of ``source`` (h, w, c) float32 stretched to ``width`` x ``height``."""

    glsl_file = "image_sampler.glsl"

    def __init__(self, source: np.ndarray, width: int, height: int, name: str = "image"):
        source = np.asarray(source)
        if source.ndim == 2:
            source = source[:, :, None]
        if source.ndim != 3 or source.shape[0] < 1 or source.shape[1] < 1:
            raise ValueError(f"source image must be (height, width, channels), got shape {source.shape}")
        self.source = source.astype(F32, copy=False)
        self.width = int(width)
        self.height = int(height)
        self.channels = self.source.shape[2]
        self.name = name
        self.scale = (F32(self.source.shape[1] / self.width), F32(self.source.shape[0] / self.height))

    def sample(self, x, y):
        hs, ws = self.source.shape[:2]
        sx = np.asarray(x, F32) * self.scale[0] - F32(0.5)
        sy = np.asarray(y, F32) * self.scale[1] - F32(0.5)
        fx0 = np.floor(sx)
        fy0 = np.floor(sy)
        frx = (sx - fx0)[:, None]
        fry = (sy - fy0)[:, None]
        x0 = fx0.astype(np.int64)
        y0 = fy0.astype(np.int64)
        xa, xb = np.clip(x0, 0, ws - 1), np.clip(x0 + 1, 0, ws - 1)
        ya, yb = np.clip(y0, 0, hs - 1), np.clip(y0 + 1, 0, hs - 1)
        s = self.source
        one = F32(1)
        with np.errstate(invalid="ignore", over="ignore"):  # NaN/Inf sources give NaN/Inf samples
            h0 = (one - frx) * s[ya, xa] + frx * s[ya, xb]
            h1 = (one - frx) * s[yb, xa] + frx * s[yb, xb]
            return (one - fry) * h0 + fry * h1

    def gl_bind(self, ctx, program):
        """Upload the source once (float32, so texelFetch returns the numpy values bit for bit)."""
        tex = getattr(self, "_gl_texture", None)
        if tex is None or getattr(self, "_gl_ctx", None) is not ctx:
            import moderngl

            c = min(4, max(self.channels, 1))
            data = self.source if c == self.channels else self.source[:, :, :c]
            tex = ctx.texture((self.source.shape[1], self.source.shape[0]), c,
                              data=np.ascontiguousarray(data, dtype=F32).tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self._gl_texture, self._gl_ctx = tex, ctx
        tex.use(location=0)
        u = program.get("image_source", None)
        if u is not None:
            u.value = 0
        u = program.get("image_scale", None)
        if u is not None:
            u.value = (float(self.scale[0]), float(self.scale[1]))

    def gl_release(self):
        tex = getattr(self, "_gl_texture", None)
        if tex is not None:
            tex.release()
            self._gl_texture = None

    def box_truth(self, subsamples: int = 16) -> np.ndarray:
        """Mean of ``subsamples``² bilinear lookups over each output pixel (the harness's truth)."""
        offsets = np.arange(subsamples) / subsamples
        ax = _box_matrix(self.width, self.source.shape[1], offsets)
        ay = _box_matrix(self.height, self.source.shape[0], offsets)
        out = np.empty((self.height, self.width, self.channels), dtype=F32)
        for c in range(self.channels):
            plane = self.source[:, :, c].astype(np.float64)
            out[:, :, c] = ay @ (ax @ plane.T).T
        return out


def _box_matrix(n_out: int, n_src: int, offsets: np.ndarray):
    """Sparse (n_out, n_src) matrix: row i averages the bilinear weights at positions i + offsets."""
    import scipy.sparse as sp

    pos = (np.arange(n_out)[:, None] + offsets[None, :]) * (n_src / n_out) - 0.5
    x0 = np.floor(pos)
    fr = pos - x0
    x0 = x0.astype(np.int64)
    rows = np.repeat(np.arange(n_out), offsets.size)
    cols = np.concatenate([np.clip(x0 + d, 0, n_src - 1).ravel() for d in (0, 1)])
    vals = np.concatenate([(1 - fr).ravel(), fr.ravel()]) / offsets.size
    return sp.csr_matrix((vals, (np.concatenate([rows, rows]), cols)), shape=(n_out, n_src))


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".exr", ".tif", ".tiff", ".hdr")


def load_image(path, channels: int = 3) -> np.ndarray:
    """Read an image file through OpenImageIO as (h, w, channels) float32.

    8-bit files map to k/255 exactly; float files (EXR, HDR) keep their values. Greyscale is repeated to
    ``channels``; extra channels (alpha) are dropped when ``channels`` is smaller.
    """
    import OpenImageIO as oiio

    path = Path(path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read image {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        fmt = "uint8" if spec.format == oiio.UINT8 else "float"
        data = inp.read_image(0, 0, 0, spec.nchannels, fmt)
    finally:
        inp.close()
    if data is None:
        raise OSError(f"cannot decode image {path}: {oiio.geterror()}")
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[:, :, None]
    img = data.astype(F32) / F32(255) if data.dtype == np.uint8 else data.astype(F32)
    if img.shape[2] == 1 and channels > 1:
        img = np.repeat(img, channels, axis=2)
    return np.ascontiguousarray(img[:, :, :channels])
