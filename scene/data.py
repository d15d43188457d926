"""Plain numpy structures of an exported scene (no ``bpy``): what the scene sampler and the BVH consume.

``scene/export.py`` fills them from Blender's evaluated depsgraph; tests and benchmarks can also build them
directly. Packed layouts (``pack_*``) are what the scene shaders read from SSBOs (``gpu_shaders/scene_*.glsl``);
each comment names the vec4 slots.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

F32 = np.float32

# Light types (the same constants appear in gpu_shaders/scene_lighting.glsl).
LIGHT_POINT, LIGHT_SUN, LIGHT_SPOT, LIGHT_AREA_RECT, LIGHT_AREA_DISK = 0, 1, 2, 3, 4
LIGHT_EMITTERS = 5  # the emissive triangles of the scene, one light sampled by power (pack_emitters)
LIGHT_WORLD_PEAK = 6  # the environment's peak, sampled from its power table (scene/environment.py)
LIGHT_VEC4 = 5  # (scene_lighting.glsl reads them into its struct Light)
EMITTER_VEC4 = 6
MATERIAL_VEC4 = 15
TRIANGLE_ATTR_VEC4 = 4
NO_TEXTURE = -1
# Material.mr_channels: which channel of its image a value reads (0-2 r, g, b; scene_surface.glsl:
# texel_channel), or none (the value itself)
CHANNEL_ALPHA, CHANNEL_LUMINANCE, CHANNEL_NONE = 3, 4, 7


@dataclass
class MeshData:
    """One exported mesh in object space, triangles in Blender's loop-triangle order.

    ``uv`` (M, 3, 2) per triangle corner or None; ``normals`` (M, 3, 3) per corner (Blender's corner
    normals: smooth, flat or custom) or None when every face is flat; ``material`` (M,) int32 index into
    :attr:`SceneData.materials`; ``colors`` (M, 3, 4) per corner, scene-linear RGBA, the colour attribute
    its materials' Color Attribute nodes read, or None.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    material: np.ndarray
    uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    name: str = ""
    colors: np.ndarray | None = None

    @property
    def triangle_count(self) -> int:
        return len(self.triangles)


@dataclass
class Material:
    """What the shading uses of a material (paper-independent; Principled BSDF subset)."""

    name: str = "default"
    base_color: tuple = (0.8, 0.8, 0.8)
    alpha: float = 1.0
    metallic: float = 0.0
    roughness: float = 0.5
    emission: tuple = (0.0, 0.0, 0.0)  # colour times strength
    specular: float = 0.04  # a dielectric's reflectance at normal incidence, F0 (Principled BSDF: from IOR and
    # Specular IOR Level; 0.04 at their defaults 1.5 and 0.5; 0 for a Diffuse BSDF, which has no specular)
    texture: int = NO_TEXTURE  # base colour texture (index into SceneData.textures)
    alpha_from_texture: bool = False
    vertex_color: str | None = None  # the colour attribute that multiplies the base colour ("": the default)
    uv_transform: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # the texture's lookup: (a, b, c, d, e, f) maps the
    # mesh's UV (u, v) to (a u + b v + c, d u + e v + f) (a Mapping node between the UVs and the image)
    mr_texture: int = NO_TEXTURE  # an image that metallic and/or roughness read (an ORM map), or none
    mr_channels: tuple = (CHANNEL_NONE, CHANNEL_NONE)  # its channel (CHANNEL_*) for (roughness, metallic)
    mr_scale: tuple = (1.0, 1.0)  # (roughness, metallic) = scale x channel where a channel is read
    mr_uv_transform: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # that image's lookup (as uv_transform)
    normal_texture: int = NO_TEXTURE  # a tangent-space Normal Map's image, or none
    normal_strength: float = 1.0  # the Normal Map node's Strength
    normal_uv_transform: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # that image's lookup (as uv_transform)
    bump_texture: int = NO_TEXTURE  # a Bump node's height image, or none
    bump_channel: int = CHANNEL_LUMINANCE  # the height's channel of it (CHANNEL_*)
    bump_distance: float = 0.0  # height units to world units: the node's Distance (negative: Invert) times
    # the scale of the height's Math multiply
    bump_strength: float = 1.0
    bump_uv_transform: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # that image's lookup (as uv_transform)
    transmission: float = 0.0  # the share of the surface that lets light through, refracted (a Glass BSDF: 1;
    # a Principled BSDF: Transmission Weight under its metallic layer), tinted by the base colour
    ior: float = 1.5  # the index of refraction of what transmits
    emission_texture: int = NO_TEXTURE  # an image whose colour multiplies ``emission`` (Emission Color from an
    # image), or none
    emission_uv_transform: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # that image's lookup (as uv_transform)
    source: str = "default"  # "principled", "emission", "viewport" (fallback) or "default"


@dataclass
class Texture:
    """An RGBA float32 image (rows bottom to top, as Blender stores them) and how it repeats.

    ``srgb``: the colour is sRGB-encoded (a byte image in the sRGB colour space, as Blender holds it), and the
    lookup decodes it after interpolating, as Cycles does for such images (its ``svm_image_texture``): a
    magnified edge between two texels then ramps evenly on screen, where interpolating decoded texels
    ramps quickly out of the dark one (FLIP against Cycles along every edge of a texture). Else the colour
    is scene-linear."""

    name: str
    pixels: np.ndarray  # (h, w, 4) float32, scene-linear or (srgb) sRGB-encoded colour; alpha linear
    extension: str = "REPEAT"  # REPEAT, EXTEND or CLIP
    interpolation: str = "Linear"  # Linear or Closest
    srgb: bool = False
    # A UDIM image: ((tile number, index of that tile's Texture), ...), pixels unused. Its lookup at uv
    # reads tile 1001 + floor(u) + 10 floor(v) at the fraction of uv, as Cycles does (u in [0, 10), v >= 0;
    # elsewhere, or where no tile is, transparent black).
    tiles: tuple = ()


@dataclass
class Light:
    """One light in world space with Blender's power units converted to what the shading integrates.

    ``intensity``: W/sr per colour channel for point and spot lights (power / 4 pi), W/m^2 irradiance
    for the sun, W/(m^2 sr) radiance for area lights (power / (pi area)).
    """

    type: int
    position: np.ndarray  # (3,) float64 world
    direction: np.ndarray  # (3,) unit, the light's -Z axis
    intensity: np.ndarray  # (3,)
    radius: float = 0.0  # point/spot soft radius; sun: half the angular diameter (radians)
    spot_cos: float = -1.0  # cos(spot_size / 2)
    spot_smooth: float = 0.0  # (1 - spot_cos) * spot_blend
    axis_u: np.ndarray = field(default_factory=lambda: np.zeros(3))  # area: half size along local X
    axis_v: np.ndarray = field(default_factory=lambda: np.zeros(3))  # area: half size along local Y
    name: str = ""


@dataclass
class Camera:
    """The render camera: Blender's own projection (``calc_matrix_camera``: sensor fit, shift, clipping,
    orthographic scale) and the frame the pyramid renders.

    ``full_size`` (W, H) is the whole frame in pixels (resolution times percentage); ``window``
    (x0, y0, w, h) the part rendered (the border region; the whole frame without a border). Pixel rows run
    bottom to top, as in Blender's render result.
    """

    world_from_camera: np.ndarray  # (4, 4) float64
    projection: np.ndarray  # (4, 4) float64
    ortho: bool
    clip_start: float
    clip_end: float
    full_size: tuple
    window: tuple

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.world_from_camera, np.float64)[:3, 3].copy()

    @property
    def forward(self) -> np.ndarray:
        f = -np.asarray(self.world_from_camera, np.float64)[:3, 2]
        return f / np.linalg.norm(f)

    def ray_matrix(self, origin, dtype=F32) -> np.ndarray:
        """(4, 4): homogeneous NDC (x, y, z, 1) to origin-relative world (divide by w); composed in float64,
        returned as ``dtype`` (float32 for the shaders)."""
        m = np.array(self.world_from_camera, np.float64)
        m[:3, 3] -= np.asarray(origin, np.float64)
        return (m @ np.linalg.inv(np.asarray(self.projection, np.float64))).astype(dtype)

    def rays(self, x, y, origin):
        """Primary rays through output positions (x, y) of the window (pixel units, float32 arrays).

        Returns origin-relative ray starts on the near clipping plane, unit directions and the distance
        to the far plane, in float32 with the arithmetic of ``scene_camera.glsl``.
        """
        m = self.ray_matrix(origin)
        W, H = self.full_size
        x0, y0 = self.window[0], self.window[1]
        nx = (F32(2) * (np.asarray(x, F32) + F32(x0)) / F32(W) - F32(1)).astype(F32)
        ny = (F32(2) * (np.asarray(y, F32) + F32(y0)) / F32(H) - F32(1)).astype(F32)
        one = np.ones_like(nx)
        near = np.stack([nx, ny, -one, one], -1) @ m.T
        far = np.stack([nx, ny, one, one], -1) @ m.T
        near = near[:, :3] / near[:, 3:4]
        far = far[:, :3] / far[:, 3:4]
        d = far - near
        length = np.sqrt((d * d).sum(-1))
        return near.astype(F32), (d / length[:, None]).astype(F32), length.astype(F32)


@dataclass
class World:
    """The world's radiance in every direction: ``color`` alone (a uniform world), or ``color`` times an
    environment image (Blender's Environment Texture) looked up along ``direction_matrix @ direction``."""

    color: tuple = (0.05, 0.05, 0.05)  # radiance (colour times strength), or the image's multiplier
    source: str = "default"
    environment: np.ndarray | None = None  # (h, w, 4) float32 scene-linear, rows bottom to top
    projection: str = "EQUIRECTANGULAR"  # or "MIRROR_BALL" (scene/environment.py PROJECTIONS)
    direction_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))  # world -> image directions
    sun: Light | None = None  # a sky's sun disc, as a sun light (scene/sky.py)
    seen: np.ndarray | None = None  # the environment as the camera sees it (with the sun disc), or None
    _maps: object = field(default=None, repr=False, compare=False)

    @property
    def black(self) -> bool:
        """Whether the world emits nothing (then nothing reflects it)."""
        return not any(float(c) > 0.0 for c in self.color[:3]) or (
            self.environment is not None and not np.any(self.environment[..., :3] > 0))

    def keep_maps_of(self, previous):
        """Take ``previous``'s environment maps when it had the same image (the very pixels an export's image
        cache kept), projection and mapping: re-export makes them only for what changed."""
        if (previous is not None and previous._maps is not None and self.environment is not None
                and previous.environment is self.environment and previous.seen is self.seen
                and previous.projection == self.projection
                and np.array_equal(previous.direction_matrix, self.direction_matrix)):
            self._maps = previous._maps

    def maps(self):
        """The environment's prefiltered levels and irradiance map (scene/environment.py), made once; None
        for a uniform world."""
        if self.environment is None:
            return None
        if self._maps is None:
            from .environment import PROJECTIONS, environment_maps

            self._maps = environment_maps(self.environment, PROJECTIONS[self.projection], self.direction_matrix,
                                          seen=self.seen)
        return self._maps


@dataclass
class SceneData:
    """An exported scene: unique meshes, their instances, materials, textures, lights, world, camera."""

    meshes: list
    instance_mesh: np.ndarray  # (K,) int32
    instance_matrix: np.ndarray  # (K, 4, 4) float64
    materials: list
    textures: list
    lights: list
    world: World
    camera: Camera | None
    film_transparent: bool = False
    warnings: list = field(default_factory=list)
    timings_ms: dict = field(default_factory=dict)
    reused_meshes: int = 0  # meshes taken from the previous frame's export unchanged

    @property
    def triangle_count(self) -> int:
        """Triangles as rendered (instances counted)."""
        counts = np.array([m.triangle_count for m in self.meshes] or [0])
        return int(counts[self.instance_mesh].sum()) if len(self.instance_mesh) else 0

    @property
    def unique_triangle_count(self) -> int:
        return int(sum(m.triangle_count for m in self.meshes))

    def geometry(self):
        """The BVH input (:class:`pyramid.core.bvh.SceneGeometry`)."""
        from ..core.bvh import MeshGeometry, SceneGeometry

        return SceneGeometry([MeshGeometry(m.vertices, m.triangles) for m in self.meshes],
                             self.instance_mesh, self.instance_matrix)

    def features(self) -> dict:
        """Which shader features this scene uses (only those are compiled in)."""
        types = {lt.type for lt in self.lights}
        mats = self.materials
        return {
            "point": LIGHT_POINT in types,
            "sun": LIGHT_SUN in types,
            "spot": LIGHT_SPOT in types,
            "area": bool(types & {LIGHT_AREA_RECT, LIGHT_AREA_DISK}),
            "textures": any(t != NO_TEXTURE for m in mats
                            for t in (m.texture, m.mr_texture, m.normal_texture, m.bump_texture, m.emission_texture))
            and bool(self.textures),
            "normal_map": any(t != NO_TEXTURE for m in mats for t in (m.normal_texture, m.bump_texture)),
            "alpha": any(m.alpha < 1.0 or m.alpha_from_texture for m in mats),
            "emission": any(max(m.emission) > 0.0 for m in mats),
            "transmission": any(m.transmission > 0.0 for m in mats),
            "metallic": any(m.metallic > 0.0 or m.mr_channels[1] != CHANNEL_NONE for m in mats),
            "smooth": any(m.normals is not None for m in self.meshes),
            "uv": any(m.uv is not None for m in self.meshes),
            "colors": any(m.vertex_color is not None for m in mats) and any(m.colors is not None for m in self.meshes),
        }


# ------------------------------------------------------------------------------------------------------
# Packing for the GPU (std430 arrays of vec4)
# ------------------------------------------------------------------------------------------------------


def int_bits(index) -> np.float32:
    """An int32 index as the float32 with its bits (floatBitsToInt reads it back in GLSL)."""
    return np.array([index], np.int32).view(F32)[0]


def pack_triangle_attributes(meshes: list) -> np.ndarray:
    """(T, 4, 4) float32 per triangle of every mesh in mesh order (index = mesh_triangle_base + primitive).

    vec4 0..2: corner normal k (xyz) and uv.x of corner k (w); vec4 3: uv.y of corners 0, 1, 2 and the
    material index (int bits). Meshes without corner normals store zero normals (the shader then uses
    the geometric normal); meshes without UVs store zero UVs.
    """
    total = sum(m.triangle_count for m in meshes)
    out = np.zeros((max(total, 1), TRIANGLE_ATTR_VEC4, 4), F32)
    base = 0
    for m in meshes:
        n = m.triangle_count
        if n == 0:
            continue
        block = out[base:base + n]
        if m.normals is not None:
            block[:, 0:3, 0:3] = m.normals
        if m.uv is not None:
            block[:, 0:3, 3] = m.uv[:, :, 0]
            block[:, 3, 0:3] = m.uv[:, :, 1]
        block[:, 3, 3] = np.asarray(m.material, np.int32).view(F32)
        base += n
    return out


def pack_materials(materials: list) -> np.ndarray:
    """(N, 15, 4) float32: (base rgb, alpha), (emission rgb, texture index bits), (metallic, roughness,
    alpha from texture, base times the vertex colour), the texture's UV transform (a, b, d, e) and (c, f, 0,
    0) (``Material.uv_transform``); the metallic/roughness image (``c, f, mr_texture`` index bits, channels
    ``roughness + 8 metallic``), its UV transform (a, b, d, e) and (c, f, roughness scale, metallic
    scale); the Normal Map's UV transform (a, b, d, e) and (c, f, image index bits, strength); the Bump's
    UV transform (a, b, d, e), (c, f, distance, strength) and (image index bits, channel, specular, 0)
    (``specular`` on the steps a pixel stores it in: :func:`stored_specular`); (transmission, IOR, 0, 0); the
    emission image's UV transform (a, b, d, e) and (c, f, image index bits, 0)."""
    mats = materials or [Material()]
    out = np.zeros((len(mats), MATERIAL_VEC4, 4), F32)

    def uv(k, transform):  # a UV transform (a, b, c, d, e, f) as (a, b, d, e) in vec4 k and (c, f) in k + 1
        a, b, c, d, e, f = transform
        out[i, k] = (a, b, d, e)
        out[i, k + 1, :2] = (c, f)

    for i, m in enumerate(mats):
        out[i, 0] = (*m.base_color[:3], m.alpha)
        out[i, 1, :3] = m.emission[:3]
        out[i, 1, 3] = int_bits(m.texture)
        out[i, 2] = (m.metallic, m.roughness, 1.0 if m.alpha_from_texture else 0.0,
                     1.0 if m.vertex_color is not None else 0.0)
        uv(3, m.uv_transform)
        out[i, 4, 2:] = (int_bits(m.mr_texture), m.mr_channels[0] + 8 * m.mr_channels[1])
        uv(5, m.mr_uv_transform)
        out[i, 6, 2:] = m.mr_scale
        uv(7, m.normal_uv_transform)
        out[i, 8, 2:] = (int_bits(m.normal_texture), m.normal_strength)
        uv(9, m.bump_uv_transform)
        out[i, 10, 2:] = (m.bump_distance, m.bump_strength)
        out[i, 11, :3] = (int_bits(m.bump_texture), m.bump_channel, stored_specular(m.specular))
        out[i, 12, :2] = (min(max(m.transmission, 0.0), 1.0), max(m.ior, 1.0))
        uv(13, m.emission_uv_transform)
        out[i, 14, 2] = int_bits(m.emission_texture)
    return out


SPECULAR_STEPS = 500  # a stored pixel's dielectric F0 steps per unit (scene_surface.glsl: encode_surface)


def stored_specular(specular: float) -> float:
    """A dielectric F0 on the 1/SPECULAR_STEPS steps (at most 127 of them, F0 0.254: IOR 3) that a stored
    pixel keeps it in, so a surface found again and one read back stored composite alike."""
    return float(np.float32(min(max(round(float(specular) * SPECULAR_STEPS), 0), 127)) / np.float32(SPECULAR_STEPS))


def pack_triangle_colors(meshes: list) -> np.ndarray:
    """(T, 3, 4) float32: each triangle's corner colours in mesh order (white for meshes without)."""
    total = sum(m.triangle_count for m in meshes)
    out = np.ones((max(total, 1), 3, 4), F32)
    base = 0
    for m in meshes:
        if m.colors is not None:
            out[base:base + m.triangle_count] = m.colors
        base += m.triangle_count
    return out


def pack_lights(lights: list, origin) -> np.ndarray:
    """(L, 5, 4) float32: (position - origin, type), (direction, spot_cos), (intensity, radius),
    (axis_u, spot_smooth), (axis_v, 0)."""
    out = np.zeros((max(len(lights), 1), LIGHT_VEC4, 4), F32)
    o = np.asarray(origin, np.float64)
    for i, lt in enumerate(lights):
        out[i, 0] = (*(np.asarray(lt.position, np.float64) - o), lt.type)
        out[i, 1] = (*lt.direction, lt.spot_cos)
        out[i, 2] = (*lt.intensity, lt.radius)
        out[i, 3] = (*lt.axis_u, lt.spot_smooth)
        out[i, 4, :3] = lt.axis_v
    return out


def emissive_triangles(scene: SceneData, origin) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle of an emissive material: ((E, 4, 3) float64: in world space, relative to ``origin``,
    its first vertex, its two edges, and its emission (radiance, both sides, as Blender's emission shader;
    times its mean of the material's emission image, :func:`triangle_texture_means`, where it reads one);
    (E, 2, 4) float32: where it reads an image, its corners' UVs (u0, v0, u1, v1), (u2, v2) and its material
    (int bits), which the shading reads the image with at a point it picks; material -1 elsewhere)."""
    emissive = np.array([max(m.emission) > 0.0 for m in scene.materials] or [False])
    if not emissive.any():
        return np.zeros((0, 4, 3)), np.zeros((0, 2, 4), F32)
    o = np.asarray(origin, np.float64)
    # Each mesh's emissive triangles once (instances share meshes: thousands of them in a scattered scene).
    chosen = []
    mips: dict = {}  # (an image's mipmap, made once for every mesh that emits it)
    for mesh in scene.meshes:
        mats = np.asarray(mesh.material, np.int64)
        sel = np.flatnonzero(emissive[np.clip(mats, 0, len(emissive) - 1)])
        le = np.array([scene.materials[int(j)].emission for j in mats[sel]], np.float64).reshape(-1, 3)
        lookup = np.zeros((len(sel), 2, 4), F32)
        lookup[:, 1, 2] = int_bits(NO_TEXTURE)
        for j in np.unique(mats[sel]):
            m = scene.materials[int(j)]
            if m.emission_texture != NO_TEXTURE and m.emission_texture < len(scene.textures):
                rows = np.flatnonzero(mats[sel] == j)
                # (a mesh without UVs reads the image at (0, 0), as the shading and Cycles do)
                uv = mesh.uv[sel[rows]] if mesh.uv is not None else np.zeros((len(rows), 3, 2))
                le[rows] *= triangle_texture_means(scene.textures, m.emission_texture, uv, m.emission_uv_transform,
                                                   mips)
                lookup[rows, 0] = uv[:, :2].reshape(-1, 4)
                lookup[rows, 1, :2] = uv[:, 2]
                lookup[rows, 1, 2] = int_bits(j)
        chosen.append((sel, le, lookup))
    out, lookups = [], []
    for k, mi in enumerate(np.asarray(scene.instance_mesh)):
        sel, le, lookup = chosen[mi]
        if not len(sel):
            continue
        mesh = scene.meshes[mi]
        m = np.asarray(scene.instance_matrix[k], np.float64)
        v = np.asarray(mesh.vertices, np.float64)[mesh.triangles[sel]] @ m[:3, :3].T + (m[:3, 3] - o)
        out.append(np.stack([v[:, 0], v[:, 1] - v[:, 0], v[:, 2] - v[:, 0], le], 1))
        lookups.append(lookup)
    if not out:
        return np.zeros((0, 4, 3)), np.zeros((0, 2, 4), F32)
    return np.concatenate(out), np.concatenate(lookups)


# triangle_texture_means reads an image at the centroids of the LATTICE^2 equal triangles that cut each
# triangle's edges into LATTICE parts (36 points), in the level of the image's box-filtered mipmap whose
# texels are at least as wide as the points lie apart, so that they stand for every texel under it.
LATTICE = 6


def triangle_texture_means(textures: list, index: int, uv: np.ndarray, transform,
                           mips: dict | None = None) -> np.ndarray:
    """(M, 3) float64: the mean colour (scene-linear) of texture ``index`` of ``textures`` over each of M
    triangles of corner UVs ``uv`` (M, 3, 2), looked up through UV transform ``transform`` (as
    ``Material.uv_transform``): what an emissive triangle's image makes of its power, for the emitters'
    light table (the shading reads the image itself at every point). ``mips``: the images' mipmaps made so
    far (kept across calls by the caller)."""
    a, b, c, d, e, f = (float(x) for x in transform)
    corners = np.asarray(uv, np.float64)
    corners = np.stack([a * corners[..., 0] + b * corners[..., 1] + c,
                        d * corners[..., 0] + e * corners[..., 1] + f], -1)
    i, j = (k.ravel() for k in np.meshgrid(np.arange(LATTICE), np.arange(LATTICE), indexing="ij"))
    up, down = i + j <= LATTICE - 1, i + j <= LATTICE - 2  # the small triangles pointing up and down
    b = np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], -1),
                        np.stack([i[down] + 2 / 3, j[down] + 2 / 3], -1)]) / LATTICE
    w = np.stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], -1)  # (P, 3) barycentric
    points = np.einsum("pk,mkc->mpc", w, corners)  # (M, P, 2)
    spacing = np.max(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=-1), axis=1) / LATTICE
    values = _texels_at(textures, index, points.reshape(-1, 2), np.repeat(spacing, len(w)),
                        {} if mips is None else mips)
    return values.reshape(len(corners), len(w), 3).mean(axis=1)


def _texels_at(textures: list, index: int, uv: np.ndarray, spacing: np.ndarray, mips: dict) -> np.ndarray:
    """(N, 3): texture ``index``'s scene-linear colour at points ``uv`` (N, 2), each from the level of its
    mipmap whose texels are about ``spacing`` (N,) wide in UV (nearest texel, the image's extension; a UDIM
    image's tile under the point, as scene_surface.glsl texture_lookup reads it; transparent black off its
    tiles)."""
    t = textures[index]
    out = np.zeros((len(uv), 3))
    if t.tiles:
        tile = np.floor(uv).astype(np.int64)
        number = 1001 + tile[:, 0] + 10 * tile[:, 1]
        inside = (tile[:, 0] >= 0) & (tile[:, 0] < 10) & (tile[:, 1] >= 0)
        for tile_number, tile_index in t.tiles:
            at = np.flatnonzero(inside & (number == tile_number))
            if len(at):
                out[at] = _texels_at(textures, tile_index, uv[at] - tile[at], spacing[at], mips)
        return out
    if id(t) not in mips:
        from ..core.colour import srgb_to_linear
        from .environment import halve

        level = np.asarray(t.pixels[..., :3], F32)
        if t.srgb:
            level = srgb_to_linear(np.maximum(level, 0.0))
        chain = [level]
        while max(chain[-1].shape[:2]) > 1:
            chain.append(halve(chain[-1]))
        mips[id(t)] = chain
    chain = mips[id(t)]
    h, w = chain[0].shape[:2]
    wanted = np.log2(np.maximum(spacing * max(w, h), 1e-30))
    levels = np.clip(np.ceil(wanted), 0, len(chain) - 1).astype(np.int64)
    for k in np.unique(levels):
        at = np.flatnonzero(levels == k)
        img = chain[k]
        lh, lw = img.shape[:2]
        s = uv[at] * (lw, lh)
        x, y = np.floor(s[:, 0]).astype(np.int64), np.floor(s[:, 1]).astype(np.int64)
        ok = np.ones(len(at), bool)
        if t.extension == "CLIP":
            ok = (x >= 0) & (x < lw) & (y >= 0) & (y < lh)
        if t.extension in ("EXTEND", "CLIP"):
            x, y = np.clip(x, 0, lw - 1), np.clip(y, 0, lh - 1)
        else:  # REPEAT (and MIRROR, read as repeat as pack_textures reads it)
            x, y = np.mod(x, lw), np.mod(y, lh)
        out[at] = np.where(ok[:, None], img[y, x], 0.0)
    return out


def light_entry(kind: int) -> np.ndarray:
    """(LIGHT_VEC4, 4) float32: the light entry of a light whose data lies elsewhere (its type alone)."""
    entry = np.zeros((LIGHT_VEC4, 4), F32)
    entry[0, 3] = kind
    return entry


def pack_emitters(triangles: np.ndarray, lookups: np.ndarray, first_row: int) -> tuple[np.ndarray, np.ndarray]:
    """The emitters' light entry ((LIGHT_VEC4, 4) float32: (first_row, count, 0, LIGHT_EMITTERS), rest 0)
    and their rows ((E, EMITTER_VEC4, 4) float32: (vertex, cumulative power), (edge 1, area), (edge 2, 0),
    (emission, 0), and the two rows of ``lookups`` (:func:`emissive_triangles`)): a triangle is picked with
    probability in proportion to its luminance times its area. ``first_row``: the vec4 index where the
    rows will start in the light buffer."""
    t = np.asarray(triangles, np.float64)
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1], t[:, 2]), axis=1)
    power = (t[:, 3] @ np.array([0.2126, 0.7152, 0.0722])) * area
    rows = np.zeros((len(t), EMITTER_VEC4, 4), F32)
    rows[:, 0, :3], rows[:, 1, :3], rows[:, 2, :3], rows[:, 3, :3] = t[:, 0], t[:, 1], t[:, 2], t[:, 3]
    total = power.sum()
    rows[:, 0, 3] = np.cumsum(power) / total if total > 0 else 0.0
    rows[-1:, 0, 3] = 1.0 if total > 0 else 0.0
    rows[:, 1, 3] = area
    rows[:, 4:6] = lookups
    entry = light_entry(LIGHT_EMITTERS)
    entry[0, :3] = (first_row, len(t), 0.0)
    return entry, rows


def pack_textures(textures: list) -> tuple[np.ndarray, np.ndarray]:
    """All texels in one array and a header per texture.

    Returns (texels (N, 4) float32, headers (T', 4) int32: first texel, width, height, flags) where flags
    bit 0-1 is the extension (0 repeat, 1 extend, 2 clip, 3 "PANORAMA": repeat in u, extend in v), bit 2
    set for closest interpolation and bit 3 for sRGB-encoded colour (:class:`Texture`). Header i is
    texture i's; a UDIM texture's (flags bit 4) is (first row, tiles, 0, flags) instead, its rows after
    every texture's header holding (tile number, its texture's index) two to a row.
    """
    ext_code = {"REPEAT": 0, "EXTEND": 1, "CLIP": 2, "MIRROR": 0, "PANORAMA": 3}
    headers = np.zeros((max(len(textures), 1), 4), np.int32)
    rows = []
    chunks = []
    base = 0
    for i, t in enumerate(textures):
        if t.tiles:
            pairs = np.asarray(t.tiles, np.int32).reshape(-1, 2)
            headers[i] = (len(headers) + len(rows), len(pairs), 0, 16)
            padded = np.concatenate([pairs, np.full((len(pairs) % 2, 2), -1, np.int32)])
            rows.extend(padded.reshape(-1, 4))
            continue
        h, w = t.pixels.shape[:2]
        flags = ext_code.get(t.extension, 0) | (4 if t.interpolation == "Closest" else 0) | (8 if t.srgb else 0)
        headers[i] = (base, w, h, flags)
        chunks.append(np.ascontiguousarray(t.pixels, F32).reshape(-1, 4))
        base += w * h
    if rows:
        headers = np.concatenate([headers, np.asarray(rows, np.int32)])
    texels = np.concatenate(chunks) if chunks else np.zeros((1, 4), F32)
    return texels, headers
