"""Image sets for the still-image benchmark: a folder searched recursively (each sub-folder a group), or
the embedded set the project makes itself (photographs bundled with scikit-image, and synthetic images
generated here), so the benchmark runs without ../shared."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..samplers.image import IMAGE_SUFFIXES, load_image

F32 = np.float32
SKIMAGE_PHOTOS = ("astronaut", "chelsea", "coffee", "rocket", "hubble_deep_field", "retina", "grass", "gravel",
                  "brick", "camera")


@dataclass
class ImageItem:
    name: str  # path relative to the set's root, e.g. "real/aloe.jpg"
    group: str
    load: object  # () -> (h, w, 3) float32

    def array(self) -> np.ndarray:
        return self.load()


def folder_set(root) -> list[ImageItem]:
    """Every JPEG/PNG/EXR/TIFF/HDR under ``root``; the group is the first sub-folder (or "." at top)."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"image folder {root} does not exist")
    items = []
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
            rel = p.relative_to(root)
            group = rel.parts[0] if len(rel.parts) > 1 else "."
            items.append(ImageItem(rel.as_posix(), group, lambda p=p: load_image(p)))
    if not items:
        raise ValueError(f"no images (JPEG, PNG, EXR, TIFF, HDR) under {root}")
    return items


def embedded_set() -> list[ImageItem]:
    """scikit-image's bundled photographs plus generated synthetic images (1024x768)."""
    import skimage.data

    items = []
    for name in SKIMAGE_PHOTOS:
        def load(name=name):
            a = np.asarray(getattr(skimage.data, name)())
            if a.ndim == 2:
                a = np.repeat(a[:, :, None], 3, axis=2)
            return (a[:, :, :3].astype(F32) / F32(255)).astype(F32)
        items.append(ImageItem(f"photographs/{name}", "photographs", load))
    for name, fn in SYNTHETIC.items():
        items.append(ImageItem(f"synthetic/{name}", "synthetic", fn))
    return items


def _grid(w=1024, h=768):
    y, x = np.mgrid[0:h, 0:w].astype(F32)
    return x / w, y / h


def _zoneplate():
    x, y = _grid()
    r2 = (x - 0.5) ** 2 * (4 / 3) ** 2 + (y - 0.5) ** 2
    v = 0.5 + 0.5 * np.cos(180.0 * r2)
    return np.stack([v, v, v], -1).astype(F32)


def _shaded_checker():
    x, y = _grid()
    chk = ((np.floor(x * 12) + np.floor(y * 9)) % 2).astype(F32)
    light = 0.35 + 0.6 * np.exp(-((x - 0.3) ** 2 + (y - 0.35) ** 2) * 4)
    return np.stack([chk * 0.8 * light + 0.1, chk * 0.5 * light + 0.15, 0.3 * light + 0.1 * chk], -1).astype(F32)


def _mandelbrot():
    x, y = _grid()
    c = (-2.2 + 3.0 * x) + 1j * (-1.1 + 2.2 * y)
    z = np.zeros_like(c)
    n = np.full(c.shape, 64, F32)
    for k in range(64):
        z = z * z + c
        escaped = (np.abs(z) > 2) & (n == 64)
        n[escaped] = k
        z[np.abs(z) > 2] = 2
    t = n / 64
    return np.stack([t, t ** 0.5, 1 - t], -1).astype(F32)


def _sky_and_spheres():
    x, y = _grid()
    img = np.stack([0.3 + 0.4 * y, 0.5 + 0.3 * y, 0.9 - 0.2 * y], -1)
    for cx, cy, r, col in ((0.3, 0.6, 0.18, (0.9, 0.2, 0.1)), (0.65, 0.55, 0.12, (0.1, 0.7, 0.3)),
                           (0.8, 0.3, 0.07, (1.0, 0.95, 0.7))):
        d2 = ((x - cx) * 4 / 3) ** 2 + (y - cy) ** 2
        inside = d2 < r * r
        shade = np.clip(1.0 - d2 / (r * r), 0, 1) ** 0.5
        for c in range(3):
            img[..., c] = np.where(inside, col[c] * (0.3 + 0.7 * shade), img[..., c])
    return img.astype(F32)


def _text_lines():
    rng = np.random.default_rng(7)
    img = np.ones((768, 1024), F32)
    for row in range(20, 740, 36):
        col = 40
        while col < 980:
            wlen = min(int(rng.integers(20, 90)), 1024 - col)
            img[row : row + 14, col : col + wlen] = (rng.random((14, wlen)) > 0.45) * 0.85
            col += wlen + 14
    return np.repeat((1 - img * 0.9)[:, :, None], 3, axis=2).astype(F32)


SYNTHETIC = {
    "zoneplate": _zoneplate,
    "shaded_checker": _shaded_checker,
    "mandelbrot": _mandelbrot,
    "sky_and_spheres": _sky_and_spheres,
    "text_lines": _text_lines,
}
