"""The aurora volume renderer of the paper (section "Interactive Aurora Renderer") as a pyramid sampler.

Per pixel, the camera ray is marched through a shell of emissive auroral curtains (80-300 km altitude) above
a unit-radius planet; a closed-form integral of an exponential atmosphere gives the air's transmittance and
glow; stars are composited only in the final pass, after the pyramid (section "Channel Demultiplexing": the
aurora is smooth but expensive, the stars cheap but they interpolate badly).

The scene, in planet radii (1 km = 1/6371):

- *Curtains*: a top-down brightness map of the auroral oval, indexed by the ray point's direction from the
  planet centre projected onto the equatorial plane (map coordinate (n.x, n.y) of the unit vector n, the map
  seen from above the north pole), extruded radially; emission = brightness x deposition(altitude), the energy
  deposited by precipitating electrons (a table against altitude, stored as the square root, as in the
  authors' data). A distance field over the same map (closeness v; distance to the nearest curtain
  ``(offset - v) * scale`` radii, the data's encoding) lets the march jump through empty space: a step of
  length s moves the map point by at most s, so a jump by the decoded distance cannot pass a curtain.
- *March*: steps of ``step_km`` where the distance field says a curtain is within one step, jumps elsewhere;
  the plain march (``skip=False``) takes every step. Emission summed times step length, over 30 km.
- *Atmosphere*: density 100 per radius at the surface, scale height 8 km; its integral along a ray segment is
  the exact integral of a parabola fitted to the radius along the ray (through the segment's lowest point and
  the point 2 scale heights higher), written with the scaled complementary error function so that no branch
  of the formula cancels. Transmittance T = exp(-air mass) dims the aurora and stars behind the air; (1 - T)
  times a blue air colour is the glow.
- *Tone map*: c * |c|^(1/2.2 - 1) (a gamma on the colour's length, so hues keep their ratios). The pyramid
  stores the tone-mapped aurora and air (3 channels); the final pass adds T * stars from a cube map
  (0.1 * rgb * |rgb|^4, a contrast that keeps point stars and drops the sky's background haze).

Inputs: ``../shared/data/aurora`` (``aurora_4096.jpg``, ``aurora_distance.jpg``, ``deposition.ppm``,
``stars/{X,Y,Z}{p,m}.jpg``, read through OpenImageIO) when present, else a procedural oval of curtains, its
distance field, an analytic deposition profile and a random star field, generated here. The numpy code and
``gpu_shaders/aurora_sampler.glsl`` do the same float32 arithmetic on the same tables (texelFetch and manual
bilinear filtering, no GL filtering), and are tested against each other.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .image import load_image

F32 = np.float32
KM = 1.0 / 6371.0                      # planet radii per kilometre
AIR_TOP = 1.0 + 75.0 * KM              # the air mass integral stops here (density there is e^-9.4 of surface)
AIR_SCALE_HEIGHT = 8.0 * KM
AIR_OPACITY = 100.0                    # optical depth per planet radius at the surface
AIR_COLOUR = (0.05 * 0.4, 0.05 * 0.5, 0.05 * 0.7)
AURORA_BOTTOM = 1.0 + 80.0 * KM        # curtain shell (the deposition is zero below about 90 km)
AURORA_TOP = 1.0 + 300.0 * KM
DEPOSITION_TOP_KM = 300.0              # the deposition table spans 0..300 km
BRIGHTNESS_KM = 30.0                   # 30 km of unit emission make colour 1 before tone mapping
STAR_GAIN = 0.1
MAX_STEPS = 4096                       # march iterations per ray segment, a safety bound
DIST_OFFSET = 0.99                     # distance field encoding: (offset - v) * scale radii
DIST_SCALE = 0.2
DEFAULT_STEP_KM = 1.0
TONEMAP_EPS = 1e-6

DATA_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "aurora"
STAR_FACES = ("Xp", "Xm", "Yp", "Ym", "Zp", "Zm")  # GL cube map face order +X -X +Y -Y +Z -Z


# -- camera ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Camera:
    """A pinhole camera in planet radii: ``position``, view direction ``forward``, ``up`` (made orthogonal
    to forward), vertical field of view ``fov_y`` in degrees."""

    position: tuple
    forward: tuple
    up: tuple
    fov_y: float = 70.0

    def __post_init__(self):
        p, f, u = (np.asarray(v, np.float64) for v in (self.position, self.forward, self.up))
        if p.shape != (3,) or f.shape != (3,) or u.shape != (3,):
            raise ValueError("camera position, forward and up must be 3-vectors")
        if not (np.isfinite(p).all() and np.isfinite(f).all() and np.isfinite(u).all()):
            raise ValueError("camera vectors must be finite")
        if np.linalg.norm(p) <= 1.0:
            raise ValueError("the camera must be above the planet surface (|position| > 1), "
                             f"got {np.linalg.norm(p):.6f}")
        if np.linalg.norm(f) == 0 or np.linalg.norm(np.cross(f, u)) < 1e-9 * np.linalg.norm(f) * np.linalg.norm(u):
            raise ValueError("camera forward must be non-zero and not parallel to up")
        if not 1.0 <= float(self.fov_y) <= 170.0:
            raise ValueError(f"fov_y must be between 1 and 170 degrees, got {self.fov_y!r}")

    def basis(self, width: int, height: int):
        """(position, forward, right, up) as float32 3-vectors; right and up are scaled so that the image
        corners are at forward +- right +- up (the ray through output position (x, y) is
        ``forward + (2x/W - 1) right + (1 - 2y/H) up``, normalised)."""
        f = np.asarray(self.forward, np.float64)
        f = f / np.linalg.norm(f)
        r = np.cross(f, np.asarray(self.up, np.float64))
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        ty = math.tan(math.radians(float(self.fov_y)) / 2.0)
        tx = ty * width / height
        return (np.asarray(self.position, F32), f.astype(F32), (r * tx).astype(F32), (u * ty).astype(F32))


# The benchmark path (benchmarks.md section 3): 60 frames flying at 70 km altitude (the authors' benchmark
# height, below the curtains) towards a folded stretch of the oval, from about 1300 km (thin curtains low on
# the horizon) to about 300 km (curtains filling the upper half of the view), turning slowly.
PATH_FRAMES = 60
_PATH_START = (0.40, -0.02)       # map coordinate (n.x, n.y) of the first camera position
_PATH_HEADING = -25.0             # degrees, map-plane heading (0 = +x, 90 = +y) at frame 0
_PATH_TURN = -0.6                 # degrees per frame
_PATH_SPEED_KM = 19.5             # km per frame, along the ground
_PATH_ALTITUDE_KM = 70.0
_PATH_PITCH = 15.0                # degrees above the local horizontal


def camera_path(frame: int, frames: int = PATH_FRAMES, fov_y: float = 70.0) -> Camera:
    """The camera of frame ``frame`` (0-based) of the fixed benchmark path.

    Frames past ``frames`` continue the same motion, so the path may be made longer.
    """
    if frame < 0:
        raise ValueError(f"frame must be >= 0, got {frame}")
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    x, y = _PATH_START
    up = np.array([x, y, math.sqrt(1.0 - x * x - y * y)])
    h = math.radians(_PATH_HEADING)
    along = np.array([math.cos(h), math.sin(h), 0.0])
    along -= up * along.dot(up)
    along /= np.linalg.norm(along)
    a = _PATH_SPEED_KM * KM  # great-circle angle per frame
    turn = math.radians(_PATH_TURN)
    for _ in range(int(frame)):  # along a great circle, the heading turning gently about the vertical
        up, along = up * math.cos(a) + along * math.sin(a), along * math.cos(a) - up * math.sin(a)
        along = along * math.cos(turn) + np.cross(up, along) * math.sin(turn)
    pos = up * (1.0 + _PATH_ALTITUDE_KM * KM)
    pitch = math.radians(_PATH_PITCH)
    forward = along * math.cos(pitch) + up * math.sin(pitch)
    return Camera(tuple(pos), tuple(forward), tuple(up), fov_y)


# -- the scene's tables ---------------------------------------------------------------------------------
@dataclass
class AuroraScene:
    """What the sampler reads: ``curtain_map`` (N, N, 2) uint8 (curtain brightness, distance-field
    closeness), ``deposition`` (rows, 3) float32 (square root of emission against altitude, 0..300 km),
    ``stars`` (6, S, S, 3) uint8 cube map faces (+X -X +Y -Y +Z -Z, first row on top) and ``source``."""

    curtain_map: np.ndarray
    deposition: np.ndarray
    stars: np.ndarray
    source: str
    dist_offset: float = DIST_OFFSET
    dist_scale: float = DIST_SCALE

    def __post_init__(self):
        m = self.curtain_map
        if m.ndim != 3 or m.shape[2] != 2 or m.shape[0] != m.shape[1] or m.dtype != np.uint8:
            raise ValueError(f"curtain_map must be (N, N, 2) uint8, got {m.shape} {m.dtype}")
        d = self.deposition
        if d.ndim != 2 or d.shape[1] != 3 or d.shape[0] < 2:
            raise ValueError(f"deposition must be (rows, 3), got {d.shape}")
        self.deposition = np.ascontiguousarray(d, dtype=F32)
        s = self.stars
        if s.ndim != 4 or s.shape[0] != 6 or s.shape[1] != s.shape[2] or s.shape[3] != 3 or s.dtype != np.uint8:
            raise ValueError(f"stars must be (6, S, S, 3) uint8, got {s.shape} {s.dtype}")
        self._gl = {}

    @property
    def map_size(self) -> int:
        return int(self.curtain_map.shape[0])

    @property
    def star_size(self) -> int:
        return int(self.stars.shape[1])

    def gl_textures(self, ctx):
        """The scene's textures in ``ctx``, uploaded once: (curtain map RG8, deposition RGB32F, stars)."""
        tex = self._gl.get(id(ctx))
        if tex is not None and tex[0] is ctx:
            return tex[1]
        import moderngl

        n = self.map_size
        cmap = ctx.texture((n, n), 2, data=np.ascontiguousarray(self.curtain_map).tobytes(), dtype="f1")
        dep = ctx.texture((self.deposition.shape[0], 1), 3, data=self.deposition.tobytes(), dtype="f4")
        s = self.star_size
        stars = ctx.texture_array((s, s, 6), 3, data=np.ascontiguousarray(self.stars).tobytes(), dtype="f1")
        for t in (cmap, dep, stars):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
            t.repeat_x = t.repeat_y = False
        self._gl[id(ctx)] = (ctx, (cmap, dep, stars))
        return cmap, dep, stars

    def gl_release(self):
        for _ctx, texs in self._gl.values():
            for t in texs:
                t.release()
        self._gl.clear()


_scene_cache: dict = {}
_scene_lock = threading.Lock()


def default_data_dir() -> Path | None:
    """``../shared/data/aurora`` next to the project, when it holds the curtain map; else None."""
    return DATA_DIR if (DATA_DIR / "aurora_4096.jpg").is_file() else None


def load_scene(source: str = "auto", data_dir=None) -> AuroraScene:
    """The scene tables, cached per process.

    Parameters
    ----------
    source : str
        ``"data"``: the authors' maps from ``data_dir`` (default ``../shared/data/aurora``); ``"procedural"``:
        generated here; ``"auto"``: the data when present, else procedural.
    data_dir : path, optional
    """
    if source not in ("auto", "data", "procedural"):
        raise ValueError(f"source must be 'auto', 'data' or 'procedural', got {source!r}")
    folder = Path(data_dir) if data_dir is not None else default_data_dir()
    if source == "auto":
        source = "data" if folder is not None and (folder / "aurora_4096.jpg").is_file() else "procedural"
    if source == "data":
        if folder is None or not (folder / "aurora_4096.jpg").is_file():
            raise ValueError(f"no aurora data at {folder or DATA_DIR} (aurora_4096.jpg missing); "
                             "use source='procedural'")
        key = ("data", str(folder.resolve()))
    else:
        key = ("procedural",)
    with _scene_lock:
        scene = _scene_cache.get(key)
        if scene is None:
            scene = _load_data(folder) if source == "data" else procedural_scene()
            _scene_cache[key] = scene
    return scene


def _to_u8(img: np.ndarray) -> np.ndarray:
    """load_image gives k/255 for 8-bit files; back to the bytes exactly."""
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def _load_data(folder: Path) -> AuroraScene:
    curtain = load_image(folder / "aurora_4096.jpg", 1)[:, :, 0]
    n = curtain.shape[0]
    if curtain.shape != (n, n):
        raise ValueError(f"{folder / 'aurora_4096.jpg'} must be square, got {curtain.shape}")
    dist_path = folder / "aurora_distance.jpg"
    if dist_path.is_file():
        closeness = load_image(dist_path, 1)[:, :, 0]
        if closeness.shape != (n, n):
            raise ValueError(f"{dist_path} is {closeness.shape}, the curtain map {curtain.shape}")
        closeness = _to_u8(closeness)
    else:
        closeness = _distance_field(_to_u8(curtain))
    cmap = np.stack([_to_u8(curtain), closeness], axis=-1)
    dep_path = folder / "deposition.ppm"
    deposition = _deposition_from_image(load_image(dep_path, 3)) if dep_path.is_file() else procedural_deposition()
    stars_dir = folder / "stars"
    if all((stars_dir / f"{f}.jpg").is_file() for f in STAR_FACES):
        faces = [_to_u8(load_image(stars_dir / f"{f}.jpg", 3)) for f in STAR_FACES]
        if any(f.shape != faces[0].shape or f.shape[0] != f.shape[1] for f in faces):
            raise ValueError(f"the star cube map faces in {stars_dir} must be square and of one size")
        stars = np.stack(faces)
    else:
        stars = procedural_stars()
    return AuroraScene(cmap, deposition, stars, source=f"data:{folder}")


def _deposition_from_image(img: np.ndarray) -> np.ndarray:
    """The deposition image's column at u = 0.4 (bilinear across columns), top row = 0 km."""
    w = img.shape[1]
    x = 0.4 * w - 0.5
    x0 = int(math.floor(x))
    fr = F32(x - x0)
    a, b = img[:, min(max(x0, 0), w - 1)], img[:, min(max(x0 + 1, 0), w - 1)]
    return ((F32(1) - fr) * a + fr * b).astype(F32)


# -- procedural fallback --------------------------------------------------------------------------------
PROCEDURAL_MAP_SIZE = 2048


def procedural_deposition(rows: int = 1024) -> np.ndarray:
    """An analytic emission profile against altitude (square root stored, as the data): green oxygen light
    peaking near 105 km with a long upper tail, red oxygen light above 200 km, a violet lower edge."""
    h = (np.arange(rows) + 0.5) / rows * DEPOSITION_TOP_KM
    z = np.where(h < 105.0, (h - 105.0) / 6.0, (h - 105.0) / 30.0)
    green = np.exp(1.0 - z - np.exp(-z))
    z2 = (h - 230.0) / 45.0
    red = 0.12 * np.exp(1.0 - z2 - np.exp(-z2))
    violet = 0.25 * np.exp(-(((h - 97.0) / 6.0) ** 2))
    emission = np.stack([0.55 * green + red + 0.6 * violet, green, 0.45 * green + violet], axis=-1)
    emission /= emission.max()
    return np.sqrt(emission).astype(F32)


def procedural_curtains(size: int = PROCEDURAL_MAP_SIZE, seed: int = 7) -> np.ndarray:
    """Brightness map (size, size) uint8 of an auroral oval: folded arcs around a centre near the pole.

    Each arc is a radius r(theta) about the oval's centre (a sum of sines, the folds), a width and a
    brightness along it (rays); these are tabulated against theta and interpolated, so the map costs a few
    array operations per arc.
    """
    rng = np.random.default_rng(seed)
    c = ((np.arange(size, dtype=np.float32) + 0.5) / size * 2.0 - 1.0).astype(np.float32)
    cx, cy = 0.0, -0.05  # the benchmark path starts 0.22 radii inside the main arc and flies towards it
    dx = c[None, :] - F32(cx)
    dy = -c[:, None] - F32(cy)  # rows from the top: +y up, as the data
    rho = np.sqrt(dx * dx + dy * dy)
    theta = np.arctan2(dy, dx)
    texel = 2.0 / size
    table = np.linspace(-np.pi, np.pi, 8193)
    out = np.zeros((size, size), np.float32)
    arcs = [(0.62, -0.3, 3.0, 0.6), (0.58, 0.6, 2.4, 0.5), (0.66, -1.0, 2.0, 0.4), (0.54, 0.0, 1.6, 0.3)]
    for base, mid, span, gain in arcs:
        r_arc = np.full_like(table, base)
        for m, amp in ((2, 0.012), (5, 0.006), (11, 0.003), (23, 0.0015), (47, 0.0007)):
            r_arc += amp * np.sin(m * table + rng.uniform(0, 2 * np.pi))
        width = texel * (1.2 + 0.6 * (0.5 + 0.5 * np.sin(3 * table + rng.uniform(0, 2 * np.pi))))
        dtheta = np.mod(table - mid + np.pi, 2 * np.pi) - np.pi  # angle from the arc's middle
        envelope = np.clip((span / 2 - np.abs(dtheta)) / 0.35, 0, 1) ** 2
        rays = 0.3 + 0.7 * np.abs(np.sin(61 * table + rng.uniform(0, 2 * np.pi)) * np.sin(17 * table + 1.0))
        near = np.abs(rho - F32(base)) < 0.05  # the folds stay within 0.03 of the base radius
        th = theta[near]
        z = (rho[near] - np.interp(th, table, r_arc)) / np.interp(th, table, width)
        out[near] += (gain * np.interp(th, table, envelope * rays) * np.exp(-z * z)).astype(np.float32)
    return np.clip(np.rint(np.clip(out, 0, 1) * 255), 0, 255).astype(np.uint8)


def _distance_field(curtain_u8: np.ndarray, margin_texels: float = 2.0) -> np.ndarray:
    """Closeness (uint8) of every texel to the nearest lit one, in the data's encoding, made conservative:
    the distance is shortened by ``margin_texels`` (bilinear lookups of both maps reach one texel further)
    and rounded down when quantised."""
    from scipy import ndimage

    n = curtain_u8.shape[0]
    dist = ndimage.distance_transform_edt(curtain_u8 == 0)
    dist = np.maximum(dist - margin_texels, 0.0) * (2.0 / n)  # radii in the map plane
    v = DIST_OFFSET - dist / DIST_SCALE
    return np.clip(np.ceil(v * 255.0 - 1e-9), 0, 255).astype(np.uint8)


def procedural_stars(size: int = 512, count: int = 20000, seed: int = 11) -> np.ndarray:
    """Cube map faces (6, size, size, 3) uint8 with ``count`` one-texel stars of random brightness and tint
    (a texel is about two pixels at 1280x720 with a 70 degree field of view)."""
    rng = np.random.default_rng(seed)
    faces = np.zeros((6, size, size, 3), np.uint8)
    face = rng.integers(0, 6, count)
    row = rng.integers(0, size, count)
    col = rng.integers(0, size, count)
    bright = 0.5 + 0.5 * rng.random(count) ** 2
    tint = np.stack([1 + 0.15 * rng.standard_normal(count), np.ones(count), 1 + 0.2 * rng.standard_normal(count)], -1)
    rgb = np.clip(bright[:, None] * tint / tint.max(axis=1, keepdims=True), 0, 1)
    faces[face, row, col] = np.rint(rgb * 255).astype(np.uint8)
    return faces


def procedural_scene(size: int = PROCEDURAL_MAP_SIZE) -> AuroraScene:
    """The embedded default: procedural curtains, their distance field, deposition profile and stars."""
    curtain = procedural_curtains(size)
    cmap = np.stack([curtain, _distance_field(curtain)], axis=-1)
    return AuroraScene(cmap, procedural_deposition(), procedural_stars(), source="procedural")


# -- the sampler ----------------------------------------------------------------------------------------
class AuroraSampler:
    """The aurora renderer as a pyramid sampler: 3 channels (tone-mapped aurora and air glow) in the pyramid,
    stars composited by ``final`` / ``pyramid_final``.

    Parameters
    ----------
    width, height : int
        Output size (the camera's aspect ratio and the pixel grid of ``final``).
    scene : AuroraScene, optional
        Defaults to :func:`load_scene` ("auto": the shared data when present, else procedural).
    camera : Camera, optional
        Defaults to frame 0 of :func:`camera_path`.
    step_km : float
        March step near curtains (and everywhere when ``skip`` is False).
    skip : bool
        Jump through empty space with the distance field (False: plain march at ``step_km``).
    stars : bool
        Composite stars in the final pass.
    """

    glsl_file = "aurora_sampler.glsl"
    channels = 3

    def __init__(self, width: int, height: int, scene: AuroraScene | None = None, camera: Camera | None = None,
                 *, step_km: float = DEFAULT_STEP_KM, skip: bool = True, stars: bool = True,
                 frames: int = PATH_FRAMES):
        if int(width) < 1 or int(height) < 1:
            raise ValueError(f"output size must be at least 1x1, got {width}x{height}")
        if not (0.05 <= float(step_km) <= 50.0):
            raise ValueError(f"step_km must be between 0.05 and 50 km, got {step_km!r}")
        self.width, self.height = int(width), int(height)
        self.scene = scene if scene is not None else load_scene()
        self.step = F32(float(step_km) * KM)
        self.skip = bool(skip)
        self.stars = bool(stars)
        self.frames = int(frames)
        self.set_camera(camera if camera is not None else camera_path(0, self.frames))

    # -- camera ------------------------------------------------------------------------------------------
    def set_camera(self, camera: Camera) -> AuroraSampler:
        """Use ``camera`` from now on (returns self)."""
        if not isinstance(camera, Camera):
            raise ValueError(f"set_camera takes a Camera, got {type(camera).__name__}")
        self.camera = camera
        self._basis = camera.basis(self.width, self.height)
        return self

    def at_frame(self, frame: int) -> AuroraSampler:
        """Put the camera at frame ``frame`` of the benchmark path (returns self)."""
        return self.set_camera(camera_path(frame, self.frames, self.camera.fov_y))

    @property
    def gl_defines(self) -> dict:
        return {"PYRAMID_HAS_FINAL": 1, "AURORA_SKIP": int(self.skip), "AURORA_STARS": int(self.stars),
                "AURORA_MAX_STEPS": MAX_STEPS}

    # -- numpy ---------------------------------------------------------------------------------------------
    def rays(self, x, y) -> np.ndarray:
        """Unit ray directions (N, 3) float32 through output positions (x, y)."""
        _, f, r, u = self._basis
        x = np.asarray(x, F32)[:, None]
        y = np.asarray(y, F32)[:, None]
        sx = F32(2) * x / F32(self.width) - F32(1)
        sy = F32(1) - F32(2) * y / F32(self.height)
        d = f[None, :] + sx * r[None, :] + sy * u[None, :]
        return _normalize(d)

    def sample(self, x, y) -> np.ndarray:
        """Tone-mapped aurora and air glow at output positions: (N, 3) float32."""
        d = self.rays(x, y)
        return tonemap(self.radiance(d))

    def radiance(self, d: np.ndarray) -> np.ndarray:
        """Aurora plus air glow (before tone mapping) along unit rays ``d`` from the camera: (N, 3)."""
        s = self._basis[0]
        t_planet = _planet_hit(s, d)
        trans = _transmittance(s, d, t_planet)
        (s1_l, s1_h), (s2_l, s2_h) = _shell_segments(s, d, t_planet)
        a1 = self._march(s, d, s1_l, s1_h)
        a2 = self._march(s, d, s2_l, s2_h)
        scale = self.step * F32(1.0 / (BRIGHTNESS_KM * KM))
        aurora = (a1 + trans[:, None] * a2) * scale
        glow = (F32(1) - trans)[:, None] * np.asarray(AIR_COLOUR, F32)[None, :]
        return (aurora + glow).astype(F32)

    def march_steps(self, x, y) -> np.ndarray:
        """Iterations of the march per ray (both segments): the per-sample cost, for reports."""
        d = self.rays(x, y)
        s = self._basis[0]
        counts = np.zeros(d.shape[0], np.int64)
        for lo, hi in _shell_segments(s, d, _planet_hit(s, d)):
            self._march(s, d, lo, hi, counts)
        return counts

    def _march(self, s, d, t0, t1, counts=None) -> np.ndarray:
        """Sum of emission at the march points of each ray over [t0, t1) (not yet times the step)."""
        n = d.shape[0]
        out = np.zeros((n, 3), F32)
        t = t0.astype(F32, copy=True)
        steps = np.zeros(n, np.int32)
        idx = np.nonzero(t0 < t1)[0]
        scene = self.scene
        step = self.step
        off, scl = F32(scene.dist_offset), F32(scene.dist_scale)
        while idx.size:
            dd = d[idx]
            p = s[None, :] + dd * t[idx, None]
            r = np.sqrt(_dot(p, p))
            q = p / r[:, None]
            cg = _map_lookup(scene.curtain_map, q[:, 0], q[:, 1])
            if self.skip:  # a step of length L moves the map point by at most L: nothing emits within dist
                dist = (off - cg[:, 1]) * scl
                emit = dist <= step
                adv = np.where(emit, step, dist)
                out[idx[emit]] += cg[emit, 0:1] * _deposition_lookup(scene.deposition, r[emit] - F32(1))
            else:
                adv = step
                out[idx] += cg[:, 0:1] * _deposition_lookup(scene.deposition, r - F32(1))
            t[idx] = t[idx] + adv
            steps[idx] += 1
            keep = (t[idx] < t1[idx]) & (steps[idx] < MAX_STEPS)
            idx = idx[keep]
        if counts is not None:
            counts += steps
        return out

    def star_light(self, x, y) -> np.ndarray:
        """What the final pass adds at output positions: transmittance times stars, (N, 3) float32
        (zero where the ray hits the planet)."""
        d = self.rays(x, y)
        s = self._basis[0]
        t_planet = _planet_hit(s, d)
        trans = _transmittance(s, d, t_planet)
        star = _star_lookup(self.scene.stars, d)
        s2 = _dot(star, star)
        star = star * (F32(STAR_GAIN) * s2 * s2)[:, None]
        sky = ~np.isfinite(t_planet)
        return np.where(sky[:, None], trans[:, None] * star, F32(0)).astype(F32)

    def final(self, image: np.ndarray) -> np.ndarray:
        """The final pass: the pyramid's (H, W, 3) image plus the stars (paper, "Channel Demultiplexing")."""
        if not self.stars:
            return image
        h, w = image.shape[:2]
        if (h, w) != (self.height, self.width):
            raise ValueError(f"final got a {w}x{h} image; this sampler renders {self.width}x{self.height}")
        yy, xx = np.mgrid[0:h, 0:w].astype(F32)
        light = self.star_light((xx + F32(0.5)).ravel(), (yy + F32(0.5)).ravel()).reshape(h, w, 3)
        return (image + light).astype(F32)

    # -- GL ----------------------------------------------------------------------------------------------
    def gl_bind(self, ctx, program):
        """Bind the scene's textures (uploaded once per context) and set the camera and march uniforms."""
        cmap, dep, stars = self.scene.gl_textures(ctx)
        cmap.use(location=0)
        dep.use(location=1)
        stars.use(location=2)
        pos, f, r, u = self._basis
        values = {
            "aurora_map": 0, "aurora_deposition": 1, "aurora_stars": 2,
            "aurora_cam_pos": tuple(map(float, pos)), "aurora_cam_forward": tuple(map(float, f)),
            "aurora_cam_right": tuple(map(float, r)), "aurora_cam_up": tuple(map(float, u)),
            "aurora_out_size": (float(self.width), float(self.height)),
            "aurora_step": float(self.step),
            "aurora_dist_offset": float(self.scene.dist_offset), "aurora_dist_scale": float(self.scene.dist_scale),
        }
        for name, value in values.items():
            uni = program.get(name, None)
            if uni is not None:
                uni.value = value


# -- shared arithmetic (gpu_shaders/aurora_common.glsl does the same) -------------------------------------
def _dot(a, b):
    return (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]).astype(F32)


def _normalize(v):
    return (v / np.sqrt(_dot(v, v))[:, None]).astype(F32)


def tonemap(c: np.ndarray) -> np.ndarray:
    """c * |c|^(1/2.2 - 1): a display gamma on the colour's length (hue ratios kept)."""
    length = np.sqrt(_dot(c, c)) + F32(TONEMAP_EPS)
    return (c * np.power(length, F32(1.0 / 2.2 - 1.0))[:, None]).astype(F32)


def _span(s, d, radius):
    """Ray parameters (near, far) where the rays from s along unit d cross the sphere; (inf, inf) on a miss."""
    b = _dot(np.broadcast_to(s, d.shape), d)
    c = _dot(s[None, :], s[None, :])[0] - radius * radius
    disc = b * b - c
    hit = disc >= 0
    root = np.sqrt(np.where(hit, disc, F32(0)))
    near = np.where(hit, -b - root, F32(np.inf))
    far = np.where(hit, -b + root, F32(np.inf))
    return near.astype(F32), far.astype(F32)


def _planet_hit(s, d):
    near, _ = _span(s, d, F32(1))
    return np.where(near > 0, near, F32(np.inf)).astype(F32)


def _transmittance(s, d, t_planet):
    """Transmittance of the air between the camera and the end of each ray (the planet, or space)."""
    air_l, air_h = _span(s, d, F32(AIR_TOP))
    air_l = np.maximum(air_l, F32(0))
    air_h = np.minimum(air_h, t_planet)
    trans = np.ones(d.shape[0], F32)
    has_air = air_h > air_l
    if has_air.any():
        trans[has_air] = np.exp(-air_mass(s, d[has_air], air_l[has_air], air_h[has_air]))
    return trans


def _shell_segments(s, d, t_planet):
    """The two ray segments inside the curtain shell: entering it down to the bottom sphere (or out the far
    side), before any air; and from leaving the bottom sphere out of the shell, behind the air."""
    top_l, top_h = _span(s, d, F32(AURORA_TOP))
    bot_l, bot_h = _span(s, d, F32(AURORA_BOTTOM))
    hit_bot = bot_h > bot_l
    s1 = (np.maximum(top_l, F32(0)), np.minimum(np.where(hit_bot, bot_l, top_h), t_planet))
    s2 = (np.where(hit_bot, np.maximum(bot_h, F32(0)), F32(0)), np.where(hit_bot, np.minimum(top_h, t_planet), F32(0)))
    return s1, s2


def erfcx(z: np.ndarray) -> np.ndarray:
    """exp(z²)·erfc(z) for z >= 0, relative error below 1.2e-7 (the Chebyshev fit of Numerical Recipes'
    erfcc with its exp(-z²) factor left out, so large z do not underflow)."""
    t = F32(1) / (F32(1) + F32(0.5) * z)
    poly = F32(0.17087277)
    for c in (-0.82215223, 1.48851587, -1.13520398, 0.27886807, -0.18628806, 0.09678418, 0.37409196,
              1.00002368):
        poly = F32(c) + t * poly
    return (t * np.exp(F32(-1.26551223) + t * poly)).astype(F32)


def air_mass(s, d, t0, t1) -> np.ndarray:
    """Optical depth of the exponential atmosphere along rays s + t d, t in [t0, t1] (closed form).

    The radius along the ray, r(x) = sqrt(y² + x²) with x measured from the closest approach, is replaced by
    the parabola A + C x² through the segment's lowest point and the point 2 scale heights higher; the
    integral of exp(-(A + C x² - 1)/H) is then exact with error functions. Near-side terms are written as
    exp(-(r - 1)/H)·erfcx(x/s), so neither an underflowing exponential nor a cancelling difference of erf
    values near 1 occurs.
    """
    H = F32(AIR_SCALE_HEIGHT)
    tc = -_dot(np.broadcast_to(s, d.shape), d)
    q = s[None, :] + d * tc[:, None]
    y2 = _dot(q, q)
    xl = t0 - tc
    xh = t1 - tc
    cross = (xl < 0) & (xh > 0)
    near = np.where(cross, F32(0), np.minimum(np.abs(xl), np.abs(xh)))
    far_l = np.abs(xl)
    far_h = np.abs(xh)
    r1 = np.sqrt(y2 + near * near)
    delta = F32(2) * H
    C = F32(1) / (F32(2) * r1 + delta)
    A = r1 - C * near * near
    sc = np.sqrt(H / C)
    half_sqrt_pi = F32(0.5 * math.sqrt(math.pi))
    # Crossing: the lowest point is inside; the integral is the two halves from x = 0 outwards.
    # Not crossing: from the near end to the far end on one side.
    far = np.maximum(far_l, far_h)

    def tail(x):  # integral of exp(-(A + C u² - 1)/H) du from x to infinity, over s·sqrt(pi)/2
        return np.exp(-(A + C * x * x - F32(1)) / H) * erfcx(x / sc)

    with np.errstate(over="ignore", invalid="ignore"):  # the branch not taken may overflow (GLSL branches)
        both = tail(F32(0)) * F32(2) - tail(far_l) - tail(far_h)
        one = tail(near) - tail(far)
        return (F32(AIR_OPACITY) * sc * half_sqrt_pi * np.where(cross, both, one)).astype(F32)


def _bilinear_setup(coord, n):
    f0 = np.floor(coord)
    fr = coord - f0
    i0 = f0.astype(np.int64)
    return np.clip(i0, 0, n - 1), np.clip(i0 + 1, 0, n - 1), fr


def _map_lookup(cmap, nx, ny) -> np.ndarray:
    """Bilinear (curtain, closeness) at map coordinate (nx, ny): (N, 2) float32 in 0..1."""
    n = cmap.shape[0]
    col = (F32(0.5) + F32(0.5) * nx) * F32(n) - F32(0.5)
    row = (F32(0.5) - F32(0.5) * ny) * F32(n) - F32(0.5)
    c0, c1, fx = _bilinear_setup(col, n)
    r0, r1, fy = _bilinear_setup(row, n)
    scale = F32(1.0 / 255.0)
    v00 = cmap[r0, c0].astype(F32) * scale
    v10 = cmap[r0, c1].astype(F32) * scale
    v01 = cmap[r1, c0].astype(F32) * scale
    v11 = cmap[r1, c1].astype(F32) * scale
    fx, fy = fx[:, None], fy[:, None]
    h0 = (F32(1) - fx) * v00 + fx * v10
    h1 = (F32(1) - fx) * v01 + fx * v11
    return ((F32(1) - fy) * h0 + fy * h1).astype(F32)


def _deposition_lookup(table, altitude) -> np.ndarray:
    """Emission colour at ``altitude`` (planet radii): the table interpolated linearly, squared."""
    n = table.shape[0]
    coord = altitude * F32(n / (DEPOSITION_TOP_KM * KM)) - F32(0.5)
    i0, i1, fr = _bilinear_setup(coord, n)
    fr = fr[:, None]
    v = (F32(1) - fr) * table[i0] + fr * table[i1]
    return (v * v).astype(F32)


def _star_lookup(stars, d) -> np.ndarray:
    """Bilinear cube map lookup (within a face, clamped at its edges) along -x-mirrored directions (the
    sky seen from inside): (N, 3) float32 in 0..1."""
    x, y, z = -d[:, 0], d[:, 1], d[:, 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    use_x = (ax >= ay) & (ax >= az)
    use_y = ~use_x & (ay >= az)
    face = np.where(use_x, np.where(x > 0, 0, 1), np.where(use_y, np.where(y > 0, 2, 3), np.where(z > 0, 4, 5)))
    ma = np.where(use_x, ax, np.where(use_y, ay, az))
    sc = np.where(use_x, np.where(x > 0, -z, z), np.where(use_y, x, np.where(z > 0, x, -x)))
    tc = np.where(use_x, -y, np.where(use_y, np.where(y > 0, z, -z), -y))
    size = stars.shape[1]
    u = (F32(0.5) * (sc / ma) + F32(0.5)) * F32(size) - F32(0.5)
    v = (F32(0.5) * (tc / ma) + F32(0.5)) * F32(size) - F32(0.5)
    c0, c1, fx = _bilinear_setup(u.astype(F32), size)
    r0, r1, fy = _bilinear_setup(v.astype(F32), size)
    scale = F32(1.0 / 255.0)
    v00 = stars[face, r0, c0].astype(F32) * scale
    v10 = stars[face, r0, c1].astype(F32) * scale
    v01 = stars[face, r1, c0].astype(F32) * scale
    v11 = stars[face, r1, c1].astype(F32) * scale
    fx, fy = fx[:, None], fy[:, None]
    h0 = (F32(1) - fx) * v00 + fx * v10
    h1 = (F32(1) - fx) * v01 + fx * v11
    return ((F32(1) - fy) * h0 + fy * h1).astype(F32)


# -- the API the Blender extension calls --------------------------------------------------------------------
_pyramids: dict = {}


def render_aurora_frame(frame: int, width: int, height: int, config, threshold: float, *,
                        scene: AuroraScene | None = None, step_km: float = DEFAULT_STEP_KM,
                        implementation: str = "glsl", camera: Camera | None = None):
    """Render one frame of the aurora (frame ``frame`` of the benchmark path, or ``camera``) with the pyramid.

    Parameters
    ----------
    frame : int
        Frame of :func:`camera_path` (ignored when ``camera`` is given).
    width, height : int
    config : PyramidConfig
    threshold : float
        The pyramid's threshold (``inf``: coarsest level only; 0: refine everything that varies).
    scene, step_km
        See :class:`AuroraSampler`.
    implementation : str
        ``"glsl"`` (compute passes, compiled once per configuration and reused) or ``"numpy"`` (reference).
    camera : Camera, optional

    Returns
    -------
    (rgb, PyramidResult)
        ``rgb``: (height, width, 3) float32 final colours (stars composited), clipped to 0..1 for display.
    """
    if implementation not in ("glsl", "numpy"):
        raise ValueError(f"implementation must be 'glsl' or 'numpy', got {implementation!r}")
    scene = scene if scene is not None else load_scene()
    if implementation == "numpy":
        from ..core.reference import render_reference

        sampler = AuroraSampler(width, height, scene, camera, step_km=step_km)
        if camera is None:
            sampler.at_frame(frame)
        result = render_reference(sampler, width, height, config, threshold)
    else:
        from ..gpu.context import get_context
        from ..gpu.pyramid import GPUPyramid

        ctx = get_context()
        key = (id(ctx), id(scene), config, float(step_km), int(width), int(height))
        entry = _pyramids.get(key)
        if entry is None:
            sampler = AuroraSampler(width, height, scene, step_km=step_km)
            entry = (sampler, GPUPyramid(sampler, config, ctx))
            _pyramids[key] = entry
        sampler, pyr = entry
        if camera is not None:
            sampler.set_camera(camera)
        else:
            sampler.at_frame(frame)
        result = pyr.render(width, height, threshold)
    return np.clip(result.image, 0.0, 1.0), result


def scene_with(scene: AuroraScene, **changes) -> AuroraScene:
    """A copy of ``scene`` with fields replaced (tests: e.g. a blanked curtain map)."""
    return replace(scene, **changes)
