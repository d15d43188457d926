"""The geometry guide of the pyramid: which surface lies under each output pixel, and when two pixels lie
on the same one (the numpy side of ``gpu_shaders/guide.glsl``, which performs the same float32 operations).

A sampler with geometry (a scene) knows, at every output pixel and for the price of one primary ray, the
surface there. The guided pyramid uses it in both halves of the method (issue "geometry-guided pyramid"):
a coarse pixel's error metric sees only the neighbours on its own surface (an object's outline is not an
error of the fit on either side), and a finer pixel is interpolated only from the coarser samples on its
own surface, or sampled where there is none (a thin object that the coarse level missed), in the spirit of
joint bilateral upsampling (Kopf et al. 2007) with a binary weight.

A guide is a (H, W, 4) uint32 array, row ``y`` and column ``x`` of output pixel (x, y):

- 0: the surface id, ``(instance << 12) | (material & 0xFFF)``, or :data:`NONE` where no surface is;
- 1: the distance from the camera to the hit (float32 bits);
- 2: the hit's plane offset, dot(n, p - camera) (float32 bits): constant along a plane however grazing the
  view, and different on two parallel planes at different depths (a step of one mesh);
- 3: the shading normal n (facing the camera), octahedral in 2 x 16 bits.

Two pixels a and b lie on the same surface when the ids match and either no surface is at either, or their
normals are within :data:`NORMAL_COS` and their plane offsets differ by at most
(:data:`PLANE_TOLERANCE` + |n_a - n_b|) times the larger distance (on a curved surface the offset changes
by at most |dn| times the distance, so a sphere is one surface; a step of a staircase is not).
"""

from __future__ import annotations

import numpy as np

F32 = np.float32
NONE = np.uint32(0xFFFFFFFF)
NORMAL_COS = F32(0.9)  # normals more than about 26 degrees apart: a crease, two surfaces
PLANE_TOLERANCE = F32(0.02)  # plane offsets 2% of the distance apart: two surfaces
# The same constants for the GLSL side (guide_rule.glsl)
GLSL_DEFINES = {
    "GUIDE_NORMAL_COS": repr(float(NORMAL_COS)),
    "GUIDE_PLANE_TOLERANCE": repr(float(PLANE_TOLERANCE)),
    "GUIDE_NORMAL_SCALE": repr(float(F32(2.0 / 65535.0))),
}


def encode_normal(n: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors as octahedral 16+16-bit uint32 (x in the low half)."""
    n = np.asarray(n, F32)
    s = np.abs(n[..., 0]) + np.abs(n[..., 1]) + np.abs(n[..., 2])
    s = np.where(s > 0, s, F32(1))
    u, v, z = n[..., 0] / s, n[..., 1] / s, n[..., 2] / s
    su = np.where(u >= 0, F32(1), F32(-1))
    sv = np.where(v >= 0, F32(1), F32(-1))
    fu = (F32(1) - np.abs(v)) * su
    fv = (F32(1) - np.abs(u)) * sv
    u, v = np.where(z < 0, fu, u), np.where(z < 0, fv, v)
    qu = np.floor(np.clip(u * F32(0.5) + F32(0.5), 0, 1) * F32(65535) + F32(0.5)).astype(np.uint32)
    qv = np.floor(np.clip(v * F32(0.5) + F32(0.5), 0, 1) * F32(65535) + F32(0.5)).astype(np.uint32)
    return qu | (qv << np.uint32(16))


def decode_normal(q: np.ndarray) -> np.ndarray:
    """The unit normals of :func:`encode_normal`'s codes (guide.glsl: guide_normal, same operations)."""
    q = np.asarray(q, np.uint32)
    u = (q & np.uint32(0xFFFF)).astype(F32) * F32(2.0 / 65535.0) - F32(1)
    v = (q >> np.uint32(16)).astype(F32) * F32(2.0 / 65535.0) - F32(1)
    z = (F32(1) - np.abs(u)) - np.abs(v)
    su = np.where(u >= 0, F32(1), F32(-1))
    sv = np.where(v >= 0, F32(1), F32(-1))
    fu = (F32(1) - np.abs(v)) * su
    fv = (F32(1) - np.abs(u)) * sv
    x, y = np.where(z < 0, fu, u), np.where(z < 0, fv, v)
    length = np.sqrt((x * x + y * y) + z * z)
    return np.stack([x / length, y / length, z / length], -1).astype(F32)


def encode_guide(surface_id, distance, plane, normal) -> np.ndarray:
    """A guide (..., 4) uint32 from its parts (see the module docstring); ``surface_id`` :data:`NONE`
    where nothing was hit (the other parts are then ignored)."""
    sid = np.asarray(surface_id, np.uint32)
    out = np.zeros(sid.shape + (4,), np.uint32)
    out[..., 0] = sid
    out[..., 1] = np.asarray(distance, F32).view(np.uint32)
    out[..., 2] = np.asarray(plane, F32).view(np.uint32)
    out[..., 3] = encode_normal(normal)
    hit = sid != NONE
    out[~hit, 1:] = 0
    return out


def surface_ids(instance, material) -> np.ndarray:
    """The guide's surface id of (instance, material) pairs; :data:`NONE` where instance < 0."""
    inst = np.asarray(instance, np.int64)
    sid = ((inst.astype(np.uint64) << np.uint64(12)) | (np.asarray(material, np.int64).astype(np.uint64)
                                                           & np.uint64(0xFFF))) & np.uint64(0xFFFFFFFF)
    return np.where(inst >= 0, sid.astype(np.uint32), NONE)


def same_surface(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether the pixels of guides ``a`` and ``b`` ((..., 4) uint32, broadcast) lie on the same surface."""
    a, b = np.broadcast_arrays(np.asarray(a, np.uint32), np.asarray(b, np.uint32))
    na, nb = decode_normal(a[..., 3]), decode_normal(b[..., 3])
    return same_surface_cos(a, b, (na[..., 0] * nb[..., 0] + na[..., 1] * nb[..., 1]) + na[..., 2] * nb[..., 2])


def same_surface_cos(a: np.ndarray, b: np.ndarray, dot: np.ndarray) -> np.ndarray:
    """:func:`same_surface` of guides whose decoded normals' cosine ``dot`` is known (float32, as
    (na.x nb.x + na.y nb.y) + na.z nb.z)."""
    a, b = np.broadcast_arrays(np.asarray(a, np.uint32), np.asarray(b, np.uint32))
    dot = np.asarray(dot, F32)
    ida, idb = a[..., 0], b[..., 0]
    dn = np.sqrt(np.maximum(F32(2) - F32(2) * dot, F32(0)))
    da, db = a[..., 1].view(F32), b[..., 1].view(F32)
    ca, cb = a[..., 2].view(F32), b[..., 2].view(F32)
    with np.errstate(invalid="ignore", over="ignore"):
        tol = (PLANE_TOLERANCE + dn) * np.maximum(da, db)
        close = (dot >= NORMAL_COS) & (np.abs(ca - cb) <= tol)
    return (ida == idb) & ((ida == NONE) | close)


def at_level_pixels(image: np.ndarray, spacing: float, height: int, width: int, extra: int = 0) -> np.ndarray:
    """An output-size image (the guide, a sampler's light base) at a nested level's pixels (level pixel
    (i, j) is output pixel (i·s, j·s)), with ``extra`` rows and columns past the level that repeat its last
    ones (the virtual points and the apron)."""
    s = int(spacing)
    i = np.minimum(np.arange(height + extra), height - 1) * s
    j = np.minimum(np.arange(width + extra), width - 1) * s
    return image[i][:, j]


def check_guide(guide, width: int, height: int) -> np.ndarray:
    """The guide as a (height, width, 4) uint32 array, or ValueError with what is wrong."""
    g = np.asarray(guide)
    if g.shape != (height, width, 4) or g.dtype != np.uint32:
        raise ValueError(f"a guide is a ({height}, {width}, 4) uint32 array, not {g.shape} {g.dtype}")
    return g
