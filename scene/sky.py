"""Blender's Sky Texture (single scattering: Blender 4.x's Nishita sky, 5.x's Single Scattering) as the world.

Cycles renders this sky from a table of its radiance that it computes when the scene syncs
(``intern/sky``: single scattering of sunlight by air molecules, aerosols and ozone in a spherical
atmosphere, 21 wavelengths from 380 to 780 nm turned into CIE XYZ), looked up bilinearly along the view
direction, plus a sun disc with limb darkening. This module computes the same table with the same
physical data (Nishita et al. 1993, "Display of the Earth Taking into Account Atmospheric Scattering"; the
sun's optical depth by an 8-node Gauss-Laguerre quadrature as Blender does), looks it up as Cycles does
(:func:`sky_radiance`) and gives the renderer two things (:func:`sky_world`):

- the sky without the sun disc as an equirectangular environment image (``scene/environment.py`` does the
  rest: the background, reflections, the irradiance map, and the brightest part sampled as a light);
- the sun disc as a sun light of the disc's angular size and its irradiance (the disc's radiance summed
  over its solid angle, limb darkening and the horizon included), so its shadows are as sharp as Cycles'
  (an environment image's peak is sampled at a few degrees' resolution); the disc itself is drawn only
  in the image's finest level, which the camera and mirror-like reflections see.

Blender 5's default Multiple Scattering sky adds light scattered more than once; it is rendered as this
single-scattering sky, and the export says so (``scene/materials.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .environment import TWO_PI, texel_directions, uv_to_direction_equirect

F32 = np.float32

# The atmosphere (SI units: metres, m^-1).
RAYLEIGH_SCALE = 8e3  # scale heights of the air molecules and of the aerosols
MIE_SCALE = 1.2e3
MIE_COEFF = 2e-5  # the aerosols' scattering coefficient at sea level (grey)
MIE_EXTINCTION = 1.11  # their extinction over their scattering
MIE_G = 0.76  # their anisotropy (Cornette-Shanks phase)
EARTH_RADIUS = 6360e3
ATMOSPHERE_RADIUS = 6420e3
STEPS = 32  # segments of the view ray
ALTITUDE_RANGE = (1.0, 59999.0)  # what Cycles clamps the camera's altitude to (metres)
WAVELENGTHS = np.linspace(380.0, 780.0, 21)  # nm
STEP_LAMBDA = 20.0
# The sun's spectral irradiance above the atmosphere (W m^-2 nm^-1), the air's Rayleigh scattering and the
# ozone's absorption coefficients (m^-1) at sea level / at the ozone layer's peak, per wavelength: the data
# Blender's sky model uses.
SUN_IRRADIANCE = np.array([
    1.45756829855592995315, 1.56596305559738380175, 1.65148449067670455293, 1.71496242737209314555,
    1.75797983805020541226, 1.78256407885924539336, 1.79095108475838560302, 1.78541550133410664714,
    1.76815554864306845317, 1.74122069647250410362, 1.70647127164943679389, 1.66556087452739887134,
    1.61993437242451854274, 1.57083597368892080581, 1.51932335059305478886, 1.46628494965214395407,
    1.41245852740172450623, 1.35844961970384092709, 1.30474913844739281998, 1.25174963272610817455,
    1.19975998755420620867])
RAYLEIGH_COEFF = np.array([
    5.424820087636473e-05, 4.418549866505454e-05, 3.635151910165377e-05, 3.017929012024763e-05,
    2.526320226989157e-05, 2.130859310621843e-05, 1.809838025320633e-05, 1.547057129129042e-05,
    1.330284977336850e-05, 1.150184784075764e-05, 9.99557429990163e-06, 8.72799973630707e-06,
    7.65513700977967e-06, 6.74217203751443e-06, 5.96134125832052e-06, 5.29034598065810e-06,
    4.71115687557433e-06, 4.20910481110487e-06, 3.77218381260133e-06, 3.39051255477280e-06,
    3.05591531679811e-06])
OZONE_COEFF = np.array([
    3.25126849861e-09, 5.85395365047e-09, 1.977191155085e-08, 7.309568762914e-08, 2.0084561514287e-07,
    4.0383958096161e-07, 6.3551335912363e-07, 9.6707041180970e-07, 1.54797400424410e-06,
    2.09038647223331e-06, 2.46128056164565e-06, 2.73551299461512e-06, 2.15125863128643e-06,
    1.59051840791988e-06, 1.12356197979857e-06, 7.3527551487574e-07, 4.6450130357806e-07,
    3.3096079921048e-07, 2.2512612292678e-07, 1.4879129266490e-07, 1.6828623364192e-07])
# CIE 1931 2-degree colour matching functions at those wavelengths.
CMF_XYZ = np.array([
    [0.00136800000, 0.00003900000, 0.00645000100], [0.01431000000, 0.00039600000, 0.06785001000],
    [0.13438000000, 0.00400000000, 0.64560000000], [0.34828000000, 0.02300000000, 1.74706000000],
    [0.29080000000, 0.06000000000, 1.66920000000], [0.09564000000, 0.13902000000, 0.81295010000],
    [0.00490000000, 0.32300000000, 0.27200000000], [0.06327000000, 0.71000000000, 0.07824999000],
    [0.29040000000, 0.95400000000, 0.02030000000], [0.59450000000, 0.99500000000, 0.00390000000],
    [0.91630000000, 0.87000000000, 0.00165000100], [1.06220000000, 0.63100000000, 0.00080000000],
    [0.85444990000, 0.38100000000, 0.00019000000], [0.44790000000, 0.17500000000, 0.00002000000],
    [0.16490000000, 0.06100000000, 0.00000000000], [0.04677000000, 0.01700000000, 0.00000000000],
    [0.01135916000, 0.00410200000, 0.00000000000], [0.00289932700, 0.00104700000, 0.00000000000],
    [0.00069007860, 0.00024920000, 0.00000000000], [0.00016615050, 0.00006000000, 0.00000000000],
    [0.00004150994, 0.00001499000, 0.00000000000]])
# Gauss-Laguerre nodes and weights (8 nodes, exp(x) folded into the weights, the last node scaled to the
# atmosphere's edge): the optical depth toward the sun, which falls about exponentially along the ray.
QUADRATURE_NODES = np.array([0.006811185292, 0.03614807107, 0.09004346519, 0.1706680068, 0.2818362161,
                             0.4303406404, 0.6296271457, 0.9145252695])
QUADRATURE_WEIGHTS = np.array([0.01750893642, 0.04135477391, 0.06678839063, 0.09507698807, 0.1283416365,
                               0.1707430204, 0.2327233347, 0.3562490486])
TABLE_SIZE = (512, 128)  # (longitudes, elevations) of the radiance table, as Cycles makes it
LIMB_DARKENING = 0.6
ROWS_PER_CHUNK = 8  # table rows computed at once (bounds the temporary arrays to tens of MB)
SKY_WIDTH = 1024  # the environment image's width: the sky without its disc has no detail finer than a degree

# CIE XYZ to linear Rec. 709 (D65 white, no chromatic adaptation), from the primaries: what Cycles turns
# the sky's XYZ into in Blender's default colour management (an E-white XYZ adapted to D65 came out 19%
# less red and 10% bluer than Cycles' sky; this matrix within 1%).


def _xyz_of(x, y):
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


def _rec709_from_xyz() -> np.ndarray:
    primaries = np.array([_xyz_of(0.64, 0.33), _xyz_of(0.30, 0.60), _xyz_of(0.15, 0.06)]).T
    scale = np.linalg.solve(primaries, _xyz_of(0.3127, 0.3290))
    return np.linalg.inv(primaries * scale)


XYZ_TO_REC709 = _rec709_from_xyz()


@dataclass(frozen=True)
class Sky:
    """A Sky Texture's settings (Blender's names and units: radians, metres; ``dust_density`` is 5.x's
    Aerosol Density). ``sun_size`` is the disc's angular diameter; no disc when ``sun_disc`` is False."""

    sun_elevation: float = math.radians(15.0)
    sun_rotation: float = 0.0
    sun_size: float = math.radians(0.545)
    sun_intensity: float = 1.0
    sun_disc: bool = True
    altitude: float = 0.0
    air_density: float = 1.0
    dust_density: float = 1.0
    ozone_density: float = 1.0

    def __post_init__(self):
        for name in ("sun_elevation", "sun_rotation", "sun_size", "sun_intensity", "altitude", "air_density",
                     "dust_density", "ozone_density"):
            value = getattr(self, name)
            if not math.isfinite(float(value)):
                raise ValueError(f"the sky's {name.replace('_', ' ')} is {value}; it must be a finite number")

    @property
    def clamped_altitude(self) -> float:
        return float(np.clip(self.altitude, *ALTITUDE_RANGE))

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit direction toward the sun's centre (texture space: +Z up; rotation 0 toward +Y, growing toward
        +X, as Cycles places it)."""
        e, r = self.sun_elevation, self.sun_rotation
        return np.array([math.cos(e) * math.sin(r), math.cos(e) * math.cos(r), math.sin(e)])


def _geographical(lat, lon) -> np.ndarray:
    lat, lon = np.asarray(lat, np.float64), np.asarray(lon, np.float64)
    return np.stack(np.broadcast_arrays(np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)), -1)


def _exit_distance(pos: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance from points ``pos`` (..., 3) along unit ``d`` (..., 3) to the atmosphere's outer shell."""
    b = np.einsum("...i,...i->...", pos, d)
    c = np.einsum("...i,...i->...", pos, pos) - pos.dtype.type(ATMOSPHERE_RADIUS**2)
    return -b + np.sqrt(np.maximum(b * b - c, 0.0))


def _densities(height: np.ndarray) -> np.ndarray:
    """(..., 3): the air's, the aerosols' and the ozone's density factors at ``height`` metres above sea
    level (ozone: a tent between 10 and 40 km, peaking at 25 km)."""
    ozone = np.where((height >= 10e3) & (height < 25e3), height / 15e3 - 2.0 / 3.0,
                     np.where((height >= 25e3) & (height < 40e3), -(height / 15e3 - 8.0 / 3.0), 0.0))
    return np.stack([np.exp(-height / RAYLEIGH_SCALE), np.exp(-height / MIE_SCALE), ozone], -1)


def _optical_depth(pos: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(..., 3) density factors integrated from ``pos`` along ``d`` (3,) to the atmosphere's edge."""
    length = _exit_distance(pos, np.broadcast_to(d, pos.shape))
    steps = (QUADRATURE_NODES[:, None] * d).astype(pos.dtype)
    points = pos[..., None, :] + steps * length[..., None, None]
    height = np.sqrt(np.einsum("...i,...i->...", points, points)) - pos.dtype.type(EARTH_RADIUS)
    weights = QUADRATURE_WEIGHTS.astype(pos.dtype)
    return np.einsum("...kc,k->...c", _densities(height), weights) * length[..., None]


def _phases(mu: np.ndarray) -> np.ndarray:
    """(..., 2): Rayleigh's and the aerosols' phase functions at cosine ``mu`` to the sun."""
    g2 = MIE_G * MIE_G
    rayleigh = 3.0 / (16.0 * math.pi) * (1.0 + mu * mu)
    mie = (3.0 * (1.0 - g2) * (1.0 + mu * mu)) / (8.0 * math.pi * (2.0 + g2)
                                                  * (1.0 + g2 - 2.0 * MIE_G * mu) ** 1.5)
    return np.stack([rayleigh, mie], -1)


def _spectrum_to_xyz(spectrum: np.ndarray) -> np.ndarray:
    return spectrum @ CMF_XYZ * STEP_LAMBDA


def _single_scattering(dirs: np.ndarray, sun: np.ndarray, sky: Sky) -> np.ndarray:
    """(n, 3) CIE XYZ radiance scattered once toward the camera along unit ``dirs`` (n, 3). In float32 (the
    heights to a metre against scale heights of kilometres; Cycles computes in float32 too)."""
    dirs, sun = dirs.astype(F32), sun.astype(F32)
    cam = np.array([0.0, 0.0, EARTH_RADIUS + sky.clamped_altitude], F32)
    scale = np.array([sky.air_density, sky.dust_density, sky.ozone_density], F32)
    seg = _exit_distance(np.broadcast_to(cam, dirs.shape), dirs) / STEPS  # (n,)
    # segment midpoints (n, STEPS, 3)
    points = cam + dirs[:, None, :] * (seg[:, None] * (np.arange(STEPS, dtype=F32) + F32(0.5)))[..., None]
    height = np.sqrt(np.einsum("...i,...i->...", points, points)) - F32(EARTH_RADIUS)
    density = _densities(height) * scale
    # optical depth from the camera through the end of each segment (the segment's own included)
    depth = np.cumsum(density * seg[:, None, None], axis=1)
    # the sun is seen from a point unless the Earth is in the way
    if sun[2] < 0.0:
        b = 2.0 * (points @ sun)
        c = np.einsum("...i,...i->...", points, points) - F32(EARTH_RADIUS**2)
        lit = b * b - 4.0 * c < 0.0
    else:
        lit = np.ones(height.shape, bool)
    total = depth + _optical_depth(points, sun) * scale
    extinction = np.stack([RAYLEIGH_COEFF, np.full(21, MIE_EXTINCTION * MIE_COEFF), OZONE_COEFF]).astype(F32)
    attenuation = np.exp(-(total @ extinction)) * lit[..., None]  # (n, STEPS, 21)
    phase = _phases(dirs @ sun)  # (n, 2)
    # scattered toward the camera per wavelength: the air's (spectral) plus the aerosols' (grey)
    air = np.einsum("nsw,ns->nw", attenuation, density[..., 0]) * (phase[:, :1] * RAYLEIGH_COEFF.astype(F32))
    aerosols = np.einsum("nsw,ns->nw", attenuation, density[..., 1]) * (phase[:, 1:] * F32(MIE_COEFF))
    spectrum = (air + aerosols).astype(np.float64) * seg[:, None] * SUN_IRRADIANCE
    return _spectrum_to_xyz(spectrum)


def radiance_table(sky: Sky) -> np.ndarray:
    """Cycles' table of the sky's XYZ radiance, (TABLE_SIZE[1], TABLE_SIZE[0], 3) float32, row 0 at the
    horizon: row y at elevation (pi / 2 + half a row) (y / rows)^2 (more rows toward the horizon), column x
    at longitude 2 pi x / columns - pi from the sun's (the sky is symmetric about the sun's meridian: half
    the columns are computed, the rest mirrored)."""
    width, height = TABLE_SIZE
    half = width // 2
    sun = _geographical(sky.sun_elevation, 0.0)
    lat_step = (math.pi / 2) / height
    out = np.zeros((height, width, 3), np.float64)
    lon = TWO_PI / width * np.arange(half) - math.pi
    for y0 in range(0, height, ROWS_PER_CHUNK):
        ys = np.arange(y0, min(y0 + ROWS_PER_CHUNK, height))
        lat = (math.pi / 2 + lat_step / 2) * (ys / height) ** 2
        dirs = _geographical(lat[:, None], lon[None, :]).reshape(-1, 3)
        xyz = _single_scattering(dirs, sun, sky).reshape(len(ys), half, 3)
        out[ys, :half] = xyz
        out[ys, half:] = xyz[:, ::-1]
    return out.astype(F32)


def _sun_pixels(sky: Sky) -> tuple[np.ndarray, np.ndarray]:
    """The XYZ radiance of the sun disc's bottom and top edge (its irradiance through the air there over the
    disc's solid angle; an edge below the horizon is taken at the horizon)."""
    half = sky.sun_size / 2.0
    solid_angle = TWO_PI * (1.0 - math.cos(half))
    cam = np.array([[0.0, 0.0, EARTH_RADIUS + sky.clamped_altitude]])
    out = []
    for elevation in (max(sky.sun_elevation - half, 0.0), max(sky.sun_elevation + half, 0.0)):
        depth = _optical_depth(cam, _geographical(elevation, 0.0))[0]
        tau = RAYLEIGH_COEFF * depth[0] * sky.air_density + MIE_EXTINCTION * MIE_COEFF * depth[1] * sky.dust_density
        out.append(_spectrum_to_xyz(SUN_IRRADIANCE * np.exp(-tau) / max(solid_angle, 1e-30)))
    return out[0], out[1]


def _table_lookup(table: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear lookup at (x, y) in [0, 1] (texel centres at half integers, clamped at the edges, as
    Cycles' linear image interpolation with the Extend extension); x wraps."""
    h, w = table.shape[:2]
    s, t = x * w - 0.5, y * h - 0.5
    i0, j0 = np.floor(s).astype(np.int64), np.floor(t).astype(np.int64)
    fs, ft = (s - i0)[:, None], (t - j0)[:, None]
    i1 = i0 + 1
    i0, i1 = np.mod(i0, w), np.mod(i1, w)
    j1 = np.clip(j0 + 1, 0, h - 1)
    j0 = np.clip(j0, 0, h - 1)
    row0 = table[j0, i0] * (1 - fs) + table[j0, i1] * fs
    row1 = table[j1, i0] * (1 - fs) + table[j1, i1] * fs
    return row0 * (1 - ft) + row1 * ft


def _to_rgb(xyz: np.ndarray) -> np.ndarray:
    return np.maximum(xyz @ XYZ_TO_REC709.T, 0.0)


def sky_radiance(dirs: np.ndarray, sky: Sky, table: np.ndarray | None = None, *, disc: bool = True) -> np.ndarray:
    """(n, 3) linear Rec. 709 radiance of ``sky`` along unit texture-space directions ``dirs`` (n, 3), as
    Cycles' Sky Texture gives it (single scattering): the table's radiance above the horizon, the horizon's
    faded to black over 0.4 below it, and with ``disc`` the sun disc (its edges' radiance interpolated over
    the disc's height, limb-darkened, times the sun intensity) where it is above the horizon."""
    d = np.asarray(dirs, np.float64)
    table = radiance_table(sky) if table is None else table
    phi = np.arctan2(d[:, 0], d[:, 1])  # azimuth as the sun's rotation measures it
    elevation = math.pi / 2 - np.arccos(np.clip(d[:, 2], -1.0, 1.0))
    x = np.mod((phi - sky.sun_rotation + math.pi) / TWO_PI, 1.0)  # the sun's meridian at the table's middle
    above = d[:, 2] >= 0.0
    y = np.where(above, np.sqrt(np.maximum(elevation, 0.0) / (math.pi / 2)), 0.0)
    xyz = _table_lookup(table.astype(np.float64), x, y)
    fade = np.where(above, 1.0, np.where(d[:, 2] < -0.4, 0.0, (1.0 + 2.5 * d[:, 2]) ** 3))
    xyz = xyz * fade[:, None]
    if disc and sky.sun_disc and sky.sun_size > 0.0:
        half = sky.sun_size / 2.0
        angle = np.arccos(np.clip(d @ sky.sun_direction, -1.0, 1.0))
        inside = above & (angle < half)
        if inside.any():
            bottom, top = _sun_pixels(sky)
            if sky.sun_elevation - half > 0.0:
                t = (elevation - sky.sun_elevation) / sky.sun_size + 0.5
            else:
                t = elevation / max(sky.sun_elevation + half, 1e-30)
            sun = bottom + (top - bottom) * t[:, None]
            limb = 1.0 - LIMB_DARKENING * (1.0 - np.sqrt(np.maximum(1.0 - (angle / half) ** 2, 0.0)))
            visible = inside & (sky.sun_elevation + half > 0.0)
            xyz = np.where(visible[:, None], sun * (limb * sky.sun_intensity)[:, None], xyz)
    return _to_rgb(xyz)


def sun_irradiance(sky: Sky, samples: int = 96) -> np.ndarray:
    """(3,) linear Rec. 709 irradiance of the sun disc on a surface facing it: its radiance
    (:func:`sky_radiance`, the disc alone) summed over a ``samples`` x ``samples`` grid across the disc."""
    if not (sky.sun_disc and sky.sun_size > 0.0 and sky.sun_intensity != 0.0):
        return np.zeros(3)
    half = sky.sun_size / 2.0
    centre = sky.sun_direction
    t = np.cross([0.0, 0.0, 1.0], centre) if abs(centre[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(centre, t)
    g = (np.arange(samples) + 0.5) / samples * 2.0 - 1.0
    a, c = np.meshgrid(g, g)
    keep = (a * a + c * c) < 1.0
    off = math.tan(half)
    dirs = centre + off * (a[keep][:, None] * t + c[keep][:, None] * b)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cell = (2.0 * off / samples) ** 2  # solid angle of a grid cell (the disc is small)
    without = sky_radiance(dirs, sky, np.zeros((2, 2, 3)), disc=True)  # a black table: the disc alone
    return without.sum(0) * cell


def _with_disc(image: np.ndarray, dirs: np.ndarray, sky: Sky, sub: int = 16) -> np.ndarray:
    """``image`` (an equirectangular sky without the disc; ``dirs`` its texels' directions, row by row) with
    the sun disc added: each texel near it gets the disc's radiance averaged over ``sub`` x ``sub`` points of
    the texel, so the disc's light is kept however few texels it covers."""
    out = image.copy()
    if not (sky.sun_disc and sky.sun_size > 0.0):
        return out
    h, w = image.shape[:2]
    reach = math.cos(min(sky.sun_size / 2.0 + 2.0 * math.pi / h, math.pi))
    near = np.flatnonzero(dirs @ sky.sun_direction > reach)
    if not len(near):
        return out
    rows, cols = np.divmod(near, w)
    k = (np.arange(sub) + 0.5) / sub - 0.5
    du, dv = np.meshgrid(k / w, k / h)
    points = uv_to_direction_equirect((((cols + 0.5) / w)[:, None] + du.ravel()).ravel(),
                                      (((rows + 0.5) / h)[:, None] + dv.ravel()).ravel())
    disc = sky_radiance(points, sky, np.zeros((2, 2, 3)), disc=True).reshape(len(near), sub * sub, 3).mean(1)
    out[rows, cols, :3] += disc.astype(F32)
    return out


def sky_world(sky: Sky, width: int = SKY_WIDTH) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sky as the renderer takes it: an equirectangular environment image (width / 2, width, 4) float32,
    rows bottom to top, of the sky without the sun disc (what lights the scene besides the sun, and what
    rough surfaces reflect); the same with the disc (what the camera and mirror-like reflections see);
    the sun disc's irradiance (3,), which a sun light along :attr:`Sky.sun_direction` brings."""
    h = width // 2
    dirs, _ = texel_directions((width, h))
    image = np.ones((h, width, 4), F32)
    image[..., :3] = sky_radiance(dirs, sky, radiance_table(sky), disc=False).reshape(h, width, 3)
    return image, _with_disc(image, dirs, sky), sun_irradiance(sky)


# Preetham et al. 1999, "A Practical Analytic Model for Daylight" (Blender's legacy Preetham sky): the
# Perez distribution's coefficients A..E of luminance Y and chromaticities x, y, linear in the turbidity T.
PREETHAM_PEREZ = np.array([
    [[0.1787, -1.4630], [-0.3554, 0.4275], [-0.0227, 5.3251], [0.1206, -2.5771], [-0.0670, 0.3703]],
    [[-0.0193, -0.2592], [-0.0665, 0.0008], [-0.0004, 0.2125], [-0.0641, -0.8989], [-0.0033, 0.0452]],
    [[-0.0167, -0.2608], [-0.0950, 0.0092], [-0.0079, 0.2102], [-0.0441, -1.6537], [-0.0109, 0.0529]]])
# The zenith chromaticities x and y: rows T^2, T, 1; columns theta^3, theta^2, theta, 1 of the sun's angle.
PREETHAM_ZENITH_X = np.array([[0.00166, -0.00375, 0.00209, 0.0], [-0.02903, 0.06377, -0.03202, 0.00394],
                              [0.11693, -0.21196, 0.06052, 0.25886]])
PREETHAM_ZENITH_Y = np.array([[0.00275, -0.00610, 0.00317, 0.0], [-0.04214, 0.08970, -0.04153, 0.00516],
                              [0.15346, -0.26756, 0.06670, 0.26688]])
PREETHAM_LUMINANCE_SCALE = 0.06  # Cycles' scale of the zenith luminance (kcd/m^2) to its radiance


def _perez(coeffs: np.ndarray, theta, gamma) -> np.ndarray:
    a, b, c, d, e = coeffs
    return (1.0 + a * np.exp(b / np.cos(theta))) * (1.0 + c * np.exp(d * gamma) + e * np.cos(gamma) ** 2)


def preetham_radiance(dirs: np.ndarray, sun_direction, turbidity: float) -> np.ndarray:
    """(n, 3) linear Rec. 709 radiance of Blender's Preetham sky along unit texture-space ``dirs`` (n, 3), as
    Cycles evaluates it: the Perez distribution of Y, x and y normalised to the zenith's values, in xyY
    (the view's zenith angle held just above the horizon below it, so the ground shows the horizon)."""
    d = np.asarray(dirs, np.float64)
    s = np.asarray(sun_direction, np.float64)
    s = s / np.linalg.norm(s) if np.linalg.norm(s) > 0 else np.array([0.0, 0.0, 1.0])
    t = float(turbidity)
    theta_s = math.acos(float(np.clip(s[2], -1.0, 1.0)))
    coeffs = PREETHAM_PEREZ @ np.array([t, 1.0])  # (3, 5)
    chi = (4.0 / 9.0 - t / 120.0) * (math.pi - 2.0 * theta_s)
    powers = np.array([theta_s**3, theta_s**2, theta_s, 1.0])
    t_powers = np.array([t * t, t, 1.0])
    zenith = np.array([PREETHAM_LUMINANCE_SCALE * ((4.0453 * t - 4.9710) * math.tan(chi) - 0.2155 * t + 2.4192),
                       t_powers @ PREETHAM_ZENITH_X @ powers, t_powers @ PREETHAM_ZENITH_Y @ powers])
    zenith = zenith / np.array([_perez(coeffs[k], 0.0, theta_s) for k in range(3)])
    gamma = np.arccos(np.clip(d @ s, -1.0, 1.0))
    theta = np.minimum(np.arccos(np.clip(d[:, 2], -1.0, 1.0)), math.pi / 2 - 0.001)
    big_y, x, y = (zenith[k] * _perez(coeffs[k], theta, gamma) for k in range(3))
    safe = np.where(y != 0.0, y, 1.0)
    xyz = np.stack([np.where(y != 0.0, x / safe * big_y, 0.0), np.where(y != 0.0, big_y, 0.0),
                    np.where(y != 0.0, (1.0 - x - y) / safe * big_y, 0.0)], -1)
    return _to_rgb(xyz)


def preetham_world(sun_direction, turbidity: float, width: int = SKY_WIDTH) -> np.ndarray:
    """The Preetham sky as an equirectangular environment image (width / 2, width, 4), rows bottom to top."""
    h = width // 2
    image = np.ones((h, width, 4), F32)
    image[..., :3] = preetham_radiance(texel_directions((width, h))[0], sun_direction, turbidity).reshape(h, width, 3)
    return image
