"""The world's environment image (Blender's Environment Texture node) as the shading reads it.

Directions map to image coordinates as Cycles maps them (``direction_to_uv``: equirectangular, with +X at
the image's centre column and the zenith at its top row, or a mirror ball seen from -Y). What the renderer
looks up (:class:`EnvironmentMaps`):

- a chain of prefiltered levels (each a 2x2 box average of the one before): level 0 is the background seen
  by the camera, coarser levels stand in for a glossy lobe (:func:`reflection_lookup`, from the roughness) and
  for the directions of the diffuse and AO rays (``diffuse_lod``: a cosine lobe needs no detail finer than a
  few degrees, and a blurred image gives those rays less variance);
- the world split in two at a luminance ``clamp``: the *peak* (what exceeds the clamp in the brightest
  ``PEAK_SOLID_ANGLE`` of the sphere: a sun, a window), sampled as a light with shadow rays (a table of its
  power per texel of a world-space equirectangular grid, ``PEAK_SIZE``), and the *rest*, which the
  expensive channel's rays estimate well (its dynamic range is bounded);
- the diffuse irradiance map of the rest, E(n) / pi over world-space normals n (equirectangular,
  ``IRRADIANCE_SIZE``), which is what the diffuse light D is for a surface that sees the whole sky
  (scene_lighting.glsl: the world term without an expensive channel).

``gpu_shaders/scene_world.glsl`` is the GLSL of the same lookups; ``samplers/scene_reference.py`` uses this
module's numpy versions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

F32 = np.float32
PROJECTIONS = {"EQUIRECTANGULAR": 0, "MIRROR_BALL": 1}
MAX_ENVIRONMENT_WIDTH = 2048  # level 0 at most this wide (a 360-degree panorama: 5.7 texels per degree)
DIFFUSE_WIDTH = 64  # the level that diffuse and AO rays read is about this wide
IRRADIANCE_SIZE = (32, 16)  # (width, height) of the irradiance map
_SOURCE_SIZE = (64, 32)  # directions the irradiance integral sums over (a latitude-longitude grid)
PEAK_SIZE = _SOURCE_SIZE  # the peak's grid (world-space equirectangular), the same directions
PEAK_SOLID_ANGLE = 0.01  # the peak lies in at most this fraction of the sphere (the brightest texels)
PEAK_MIN_POWER = 0.05  # a peak with less of the world's power than this is left in the rest
TWO_PI = 2.0 * math.pi


def direction_to_uv(d: np.ndarray, projection: int) -> np.ndarray:
    """(n, 2) float32 image coordinates (u right, v up) of texture-space directions ``d`` (n, 3)."""
    d = np.asarray(d, F32)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    if projection == PROJECTIONS["EQUIRECTANGULAR"]:
        pole = (x == 0) & (y == 0)  # straight up or down: the centre column (as the GLSL, where atan(0, 0)
        u = F32(0.5) - np.where(pole, F32(0), np.arctan2(y, x)) / F32(TWO_PI)  # is undefined)
        v = F32(0.5) + np.arctan2(z, np.sqrt(x * x + y * y)) / F32(math.pi)
        return np.stack([u, v], -1).astype(F32)
    # Mirror ball: the ball seen from -Y; a direction is the reflection of the view ray at the ball's
    # normal, so the normal is the half vector between it and (0, -1, 0) (Cycles: direction_to_mirrorball).
    n = d / np.sqrt((d * d).sum(-1, keepdims=True)).astype(F32)
    yy = n[:, 1] - F32(1.0)
    div = F32(2.0) * np.sqrt(np.maximum(F32(-0.5) * yy, F32(0.0)))
    div = np.where(div > 0, div, F32(1.0)).astype(F32)
    return np.stack([F32(0.5) * (n[:, 0] / div + 1), F32(0.5) * (n[:, 2] / div + 1)], -1).astype(F32)


def uv_to_direction_equirect(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The inverse of the equirectangular ``direction_to_uv``: unit directions (n, 3)."""
    phi = (0.5 - np.asarray(u, np.float64)) * TWO_PI
    lat = (np.asarray(v, np.float64) - 0.5) * math.pi
    return np.stack([np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi), np.sin(lat)], -1)


def bilinear(pixels: np.ndarray, uv: np.ndarray, wrap_u: bool) -> np.ndarray:
    """(n, 4) float32: ``pixels`` ((h, w, 4), rows bottom to top) at ``uv`` with texel centres at half
    integers, repeating in u when ``wrap_u`` and clamped at the edges otherwise (scene_surface.glsl:
    texture_lookup, extension codes 3 and 1)."""
    h, w = pixels.shape[:2]
    s = np.asarray(uv, F32) * np.array([w, h], F32) - F32(0.5)
    f0 = np.floor(s)
    fr = (s - f0).astype(F32)
    i0 = f0.astype(np.int64)

    def at(dx, dy):
        qx, qy = i0[:, 0] + dx, np.clip(i0[:, 1] + dy, 0, h - 1)
        qx = np.mod(qx, w) if wrap_u else np.clip(qx, 0, w - 1)
        return pixels[qy, qx].astype(F32)

    fx, fy = fr[:, :1], fr[:, 1:]
    top = at(0, 0) * (1 - fx) + at(1, 0) * fx
    bottom = at(0, 1) * (1 - fx) + at(1, 1) * fx
    return (top * (1 - fy) + bottom * fy).astype(F32)


def halve(px: np.ndarray) -> np.ndarray:
    """A 2x2 box average (an odd row or column is repeated first)."""
    h, w = px.shape[:2]
    if h % 2:
        px = np.concatenate([px, px[-1:]], 0)
    if w % 2:
        px = np.concatenate([px, px[:, -1:]], 1)
    return (0.25 * (px[0::2, 0::2] + px[1::2, 0::2] + px[0::2, 1::2] + px[1::2, 1::2])).astype(F32)


# The levels a glossy lobe reads (:func:`reflection_lookup`). Their texels are LOBE_TEXELS x 2 GGX alpha
# wide (alpha = roughness^2 radians): the lobe holds half its energy within 2 alpha of the mirror direction
# (half-vector slopes up to alpha), and a level (a chain of 2x2 box averages read bilinearly) blurs about as
# a Gaussian whose sigma is half its texel width, which holds half its energy within 1.18 sigma; so texels
# 2 x 2 / 1.18 = 3.4 alpha wide. The lobe reaches LOBE_REACH alpha from the mirror direction (4/5 of its
# energy); seen at a grazing angle, the surface's horizon cuts that reach, and the part below it (which the
# surface cannot reflect) is not read: the levels are read at the middle of what lies above the horizon,
# with their blur narrowed to its width. Measured against the lobe integrated from level 0 (GGX with its
# masking, importance sampled, 3000 directions) for 120 random views of each of Blender's 8 studio HDRIs
# at roughness 0.15, 0.3 and 0.5: the mean error of the looked-up luminance (tone mapped y / (1 + y)) is
# 0.038 (views below 0.35 of the normal: 0.045), where texels 2 alpha wide read at the mirror direction
# gave 0.048 (0.060) and the wider texels alone 0.045 (0.062); reaches of 2, 3 and 5 alpha gave 0.042,
# 0.040 and 0.040. (With the lobe taken as the split sum takes it, symmetric around the mirror direction,
# texels 1.7 x 2 alpha wide also gave the least error of 1, 1.4, 1.7, 2, 2.8 and 4: 0.031 against 0.040.)
LOBE_TEXELS = 1.7
LOBE_REACH = 4.0
SHARPEST = 0.002  # texels at least 2 x 0.002 radians wide (a mirror: level 0 up to 1571 texels wide)


def reflection_lookup(n, r, roughness, width0: float, levels: int):
    """Where and at which level (between 0 and ``levels - 1``) the prefiltered levels are read for glossy
    lobes of ``roughness`` ((k,)) around mirror directions ``r`` of surfaces of normal ``n`` ((k, 3) unit
    vectors): ((k, 3) float32 directions, (k,) float32 levels)."""
    n, r = np.asarray(n, F32), np.asarray(r, F32)
    lobe = np.asarray(roughness, F32) ** 2  # GGX alpha
    reach = F32(LOBE_REACH) * np.maximum(lobe, F32(SHARPEST))
    e = np.arcsin(np.clip(np.sum(n * r, -1), 0, 1)).astype(F32)  # the mirror direction's elevation
    lo, hi = np.maximum(e - reach, F32(0)), e + reach
    centre = np.minimum(np.maximum(e, F32(0.5) * (lo + hi)), F32(math.pi / 2))
    narrow = (hi - lo) / (F32(2) * reach)
    along = r - np.sin(e)[:, None] * n
    length = np.linalg.norm(along, axis=-1, keepdims=True)
    along = np.where(length > F32(1e-6), along / np.maximum(length, F32(1e-6)), F32(0))
    d = (np.cos(centre)[:, None] * along + np.sin(centre)[:, None] * n).astype(F32)
    lod = np.log2(F32(width0) * np.maximum(F32(LOBE_TEXELS) * lobe * narrow, F32(SHARPEST)) / F32(math.pi))
    return d, np.clip(lod, 0, levels - 1).astype(F32)


@dataclass
class EnvironmentMaps:
    """The prefiltered levels and the irradiance map of one environment image (see the module)."""

    levels: list  # (h, w, 4) float32 arrays, level 0 first
    irradiance: np.ndarray  # (IRRADIANCE_SIZE[1], IRRADIANCE_SIZE[0], 4) float32, world-space equirect
    projection: int
    clamp: float = math.inf  # luminance above which the diffuse level's radiance belongs to the peak
    peak: np.ndarray | None = None  # (PEAK_SIZE[1], PEAK_SIZE[0], 4): rgb the peak's radiance, a the
    # cumulative distribution of its power within the row (None: no peak)
    peak_rows: np.ndarray | None = None  # (1, PEAK_SIZE[1], 4): r the cumulative distribution over rows
    wrap_u: bool = field(init=False)

    def __post_init__(self):
        self.wrap_u = self.projection == PROJECTIONS["EQUIRECTANGULAR"]

    @property
    def width0(self) -> float:
        return float(self.levels[0].shape[1])

    @property
    def diffuse_lod(self) -> float:
        return float(min(max(math.log2(self.width0 / DIFFUSE_WIDTH), 0.0), len(self.levels) - 1))

    def radiance(self, tex_dirs: np.ndarray, lod) -> np.ndarray:
        """(n, 3) float32 radiance of the image along texture-space directions, between the two levels
        around ``lod`` (a scalar or (n,))."""
        uv = direction_to_uv(tex_dirs, self.projection)
        lod = np.broadcast_to(np.asarray(lod, F32), (len(uv),))
        l0 = np.floor(lod).astype(np.int64)
        f = (lod - l0).astype(F32)[:, None]
        out = np.zeros((len(uv), 3), F32)
        top = len(self.levels) - 1
        for k in np.unique(l0):
            m = l0 == k
            a = bilinear(self.levels[k], uv[m], self.wrap_u)[:, :3]
            b = bilinear(self.levels[min(k + 1, top)], uv[m], self.wrap_u)[:, :3]
            out[m] = a * (1 - f[m]) + b * f[m]
        return out

    def rest(self, radiance: np.ndarray) -> np.ndarray:
        """The rest's share of diffuse-level radiance (n, 3): scaled down to luminance ``clamp``."""
        return rest_of(radiance, self.clamp)

    def sample_peak(self, u: np.ndarray):
        """Directions drawn from the peak's power (scene_world.glsl world_peak_sample) for points ``u`` (n, 2)
        in [0, 1)^2: (world directions (n, 3), solid-angle densities (n,), the peak's radiance (n, 3))."""
        u = np.asarray(u, F32)
        rows = self.peak_rows[0, :, 0]
        h, w = self.peak.shape[:2]
        i = np.minimum(np.searchsorted(rows, u[:, 1], side="right"), h - 1)
        r0 = np.where(i > 0, rows[np.maximum(i - 1, 0)], F32(0))
        pr = (rows[i] - r0).astype(F32)
        cols = self.peak[i, :, 3]
        j = np.minimum((cols <= u[:, :1]).sum(1), w - 1)
        c0 = np.where(j > 0, cols[np.arange(len(u)), np.maximum(j - 1, 0)], F32(0))
        pc = (cols[np.arange(len(u)), j] - c0).astype(F32)
        fy = np.clip((u[:, 1] - r0) / np.maximum(pr, F32(1e-30)), 0, 1)
        fx = np.clip((u[:, 0] - c0) / np.maximum(pc, F32(1e-30)), 0, 1)
        uu = ((j + fx) / F32(w)).astype(F32)
        vv = ((i + fy) / F32(h)).astype(F32)
        lat = (vv - F32(0.5)) * F32(math.pi)
        phi = (F32(0.5) - uu) * F32(TWO_PI)
        d = np.stack([np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi), np.sin(lat)], -1).astype(F32)
        pdf = (pr * pc * F32(w * h) / (F32(2.0 * math.pi * math.pi) * np.maximum(np.cos(lat), F32(1e-6))))
        return d, pdf.astype(F32), self.peak[i, j, :3].astype(F32)

    def irradiance_at(self, normals: np.ndarray) -> np.ndarray:
        """(n, 3) float32: E(n) / pi from the irradiance map at world-space unit normals."""
        uv = direction_to_uv(normals, PROJECTIONS["EQUIRECTANGULAR"])
        return bilinear(self.irradiance, uv, True)[:, :3]


def environment_maps(pixels: np.ndarray, projection: int, direction_matrix: np.ndarray, *,
                     seen: np.ndarray | None = None) -> EnvironmentMaps:
    """The levels and irradiance map of ``pixels`` ((h, w, 4) float32 linear, rows bottom to top), an image
    in ``projection`` looked up along ``direction_matrix @ world direction`` (3x3, the Mapping node's).
    ``seen``: level 0 instead, an image of the same size with what only the camera and mirror-like
    reflections see (a sky's sun disc, whose light a sun light brings: scene/sky.py)."""
    px = np.ascontiguousarray(pixels, F32)
    while px.shape[1] > MAX_ENVIRONMENT_WIDTH:
        px = halve(px)
    levels = [px]
    while levels[-1].shape[1] > 4 and levels[-1].shape[0] > 2:
        levels.append(halve(levels[-1]))
    if seen is not None:
        if seen.shape != px.shape:
            raise ValueError(f"the image the camera sees is {seen.shape}, the environment {px.shape}")
        levels[0] = np.ascontiguousarray(seen, F32)
    maps = EnvironmentMaps(levels, np.zeros((IRRADIANCE_SIZE[1], IRRADIANCE_SIZE[0], 4), F32), projection)
    src, d_omega = texel_directions(_SOURCE_SIZE)
    matrix = np.asarray(direction_matrix, np.float64)
    radiance = maps.radiance((src @ matrix.T).astype(F32), maps.diffuse_lod)
    _split_peak(maps, radiance, d_omega)
    maps.irradiance = _irradiance(src, d_omega, maps.rest(radiance))
    return maps


def luminance(c: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of (n, 3) linear colours (scene_surface.glsl luminance)."""
    return (np.asarray(c, F32) @ np.array([0.2126, 0.7152, 0.0722], F32)).astype(F32)


def rest_of(radiance: np.ndarray, clamp: float) -> np.ndarray:
    """(n, 3) radiance scaled down to luminance ``clamp`` where brighter (its hue kept; scene_world.glsl
    world_rest)."""
    radiance = np.asarray(radiance, F32)
    y = luminance(radiance)
    c = F32(clamp)
    scale = np.where(y > c, c / np.maximum(y, F32(1e-30)), F32(1.0)).astype(F32)
    return (radiance * scale[:, None]).astype(F32)


def _split_peak(maps: EnvironmentMaps, radiance: np.ndarray, d_omega: np.ndarray):
    """Set ``maps.clamp`` and the peak's tables from the diffuse level's radiance on the source grid."""
    y = luminance(radiance).astype(np.float64)
    order = np.argsort(y)[::-1]
    covered = np.cumsum(d_omega[order]) / d_omega.sum()
    k = int(np.searchsorted(covered, PEAK_SOLID_ANGLE))  # the brightest texels within the solid angle
    if k >= len(y) or not y[order[k]] > 0:
        return
    clamp = float(y[order[k]])
    peak = radiance.astype(np.float64) - rest_of(radiance, clamp).astype(np.float64)
    power = luminance(peak.astype(F32)).astype(np.float64) * d_omega
    if not power.sum() > PEAK_MIN_POWER * (y * d_omega).sum():
        return
    w, h = PEAK_SIZE
    power = power.reshape(h, w)
    row_power = power.sum(1)
    rows = np.cumsum(row_power) / row_power.sum()
    cols = np.cumsum(power, 1) / np.where(row_power > 0, row_power, 1.0)[:, None]
    maps.clamp = clamp
    maps.peak = np.zeros((h, w, 4), F32)
    maps.peak[..., :3] = peak.reshape(h, w, 3)
    maps.peak[..., 3] = cols
    maps.peak_rows = np.zeros((1, h, 4), F32)
    maps.peak_rows[0, :, 0] = rows


def texel_directions(size) -> tuple[np.ndarray, np.ndarray]:
    """World-space unit directions of an equirectangular grid's texel centres (rows bottom to top) and
    each texel's solid angle."""
    w, h = size
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    dirs = uv_to_direction_equirect(u.ravel(), v.ravel())
    lat = (v.ravel() - 0.5) * math.pi
    return dirs, (TWO_PI / w) * (math.pi / h) * np.cos(lat)


def _irradiance(src: np.ndarray, d_omega: np.ndarray, radiance: np.ndarray) -> np.ndarray:
    """E(n) / pi at the irradiance map's texel normals: the cosine-weighted mean of ``radiance`` (along the
    source directions ``src``, texels of solid angle ``d_omega``) over the hemisphere of n (normalised so
    a uniform world of radiance L gives L exactly)."""
    normals, _ = texel_directions(IRRADIANCE_SIZE)
    kernel = np.maximum(normals @ src.T, 0.0) * d_omega[None, :]
    irr = (kernel @ radiance.astype(np.float64)) / kernel.sum(1, keepdims=True)
    out = np.ones((IRRADIANCE_SIZE[1], IRRADIANCE_SIZE[0], 4), F32)
    out[:, :, :3] = irr.reshape(IRRADIANCE_SIZE[1], IRRADIANCE_SIZE[0], 3)
    return out
