"""A Blender scene as a sampler: camera rays through the two-level BVH, shading, lights, shadows, AO or a
diffuse bounce (``gpu_shaders/scene_sampler.glsl`` and the files it includes).

The pyramid carries the light (4 channels: diffuse light D rgb and specular light S), which needs rays and
is smooth; ``pyramid_final`` applies albedo, textures, metallic and emission per output pixel (paper
section "Channel Demultiplexing") and writes the Albedo and Depth passes into an rgba32f image read by
:meth:`SceneSampler.read_aux`. Only the features the scene uses are compiled in (``gl_defines``).
``samplers/scene_reference.py`` is the numpy twin used by the tests.
"""

from __future__ import annotations

import numpy as np

from ..core import guide as guide_rule
from ..core.denoise import STEPS as DENOISE_STEPS
from ..gpu.raster import raster_suitable
from ..gpu.reflection_grid import GUIDE_UNIT as GRID_GUIDE_UNIT
from ..gpu.reflection_grid import SPACING as GRID_SPACING
from ..gpu.reflection_grid import VALUE_UNIT as GRID_VALUE_UNIT
from ..gpu.reflection_grid import ReflectionGrid, grid_range
from ..scene.data import (
    EMITTER_VEC4,
    LIGHT_VEC4,
    LIGHT_WORLD_PEAK,
    MATERIAL_VEC4,
    TRIANGLE_ATTR_VEC4,
    SceneData,
    Texture,
    emissive_triangles,
    light_entry,
    pack_emitters,
    pack_lights,
    pack_materials,
    pack_textures,
    pack_triangle_attributes,
    pack_triangle_colors,
)
from .reuse import read_records, record_images

INDIRECT_MODES = {"none": 0, "ao": 1, "diffuse": 2}
PATTERNS = ("shared", "per_pixel")
PRIMARY_MODES = ("auto", "trace", "raster")
# The points of a soft light whose unshadowed specular a shading point sums (scene_lighting.glsl:
# direct_light's ratio estimate), besides its shadow rays.
SPECULAR_SAMPLES = 32
VISIBILITY_UNIT = 7  # texture unit of the rasterised visibility in the final pass (samplers own 0-7)
ALBEDO_UNIT, SHADING_UNIT = 5, 6  # texture units of the Albedo/Depth and shading images, read back
# Image unit of the Albedo/Depth image (the pyramid takes units 0-7, the BVH records 8). An image, not a
# storage buffer: a buffer holds at most GL_MAX_SHADER_STORAGE_BLOCK_SIZE (128 MiB on llvmpipe, 8.4 million
# pixels at 16 bytes), an image 16384 pixels per side, so 8K frames (7680x4320) fit in one piece.
AUX_IMAGE_UNIT = 9
# Outline antialiasing (scene_sampler.glsl: pyramid_antialias): the rotated-grid offsets of an outline
# pixel's extra camera rays.
OUTLINE_OFFSETS = ((0.125, 0.375), (0.375, -0.125), (-0.125, -0.375), (-0.375, 0.125))
SHADING_IMAGE_UNIT = 10  # the material and the world's reflection under each output pixel, beside the
# Albedo/Depth image (the final passes after the first of a render composite from these two instead of
# finding the surfaces again)
# The light base under each output pixel (scene_lighting.glsl: light_base): the image unit the passes that
# find the surfaces store it at, and the texture unit the final passes and the light filter read it from
# (above the pyramid's units: the light filter is a pyramid pass that reads it too).
LIGHT_BASE_IMAGE_UNIT = 14
LIGHT_BASE_UNIT = 16
# The coarsest level's records of indirect light (scene_sampler.glsl: coarse_indirect): image units free in
# the two passes that declare them (pass_grid.glsl, pass_sample.glsl), and how a finer sample takes them.
COARSE_VALUE_IMAGE_UNIT, COARSE_POINT_IMAGE_UNIT, COARSE_NORMAL_IMAGE_UNIT = 6, 7, 15
COARSE_DEFINES = {
    # Coarse pixels (each way) whose records a finer sample's mean reaches, tent-weighted: with the coarse
    # grid's spacing of 4, a mean over about 36 records' worth of weight. The interior at 640x400 against
    # Cycles (a /tmp script, threshold 1): FLIP 0.0640 with 1 (the four around it, bilinear: their noise
    # shows as blotches), 0.0613 with 3, 0.0606 with 4, 0.0599 with 6; tracing every sample 0.0602.
    "COARSE_RADIUS": 4,
    "COARSE_PLANE": "1.0",  # a record's point off the sample's tangent plane, in pixel footprints
    "COARSE_NORMAL_COS": "0.95",  # and its normal from the sample's (18 degrees)
}
BINDINGS = {"attributes": 10, "materials": 11, "lights": 12, "texels": 13, "texture_headers": 14,
            "normal_matrices": 15, "colors": 16}
NORMAL_MATRIX_VEC4 = 3  # vec4 per instance in the normal-matrix buffer (normal_matrices)


def normal_matrices(instance_matrix: np.ndarray) -> np.ndarray:
    """(K, 3, 4) float32 rows of each instance's normal matrix: the cofactor matrix of its 3x3 part (the
    inverse transpose times the determinant: the same directions, and defined for singular scales)."""
    m = np.asarray(instance_matrix, np.float64).reshape(-1, 4, 4)[:, :3, :3]
    cof = np.empty_like(m)
    cof[:, 0] = np.cross(m[:, :, 1], m[:, :, 2])
    cof[:, 1] = np.cross(m[:, :, 2], m[:, :, 0])
    cof[:, 2] = np.cross(m[:, :, 0], m[:, :, 1])
    # cof[:, i] = det * (row i of the inverse), so its transpose is det * the inverse transpose.
    out = np.zeros((max(len(m), 1), NORMAL_MATRIX_VEC4, 4), np.float32)
    out[: len(m), :, :3] = np.transpose(cof, (0, 2, 1))
    return out


def _check_options(indirect, indirect_samples, light_samples, ao_distance, pattern):
    if indirect not in INDIRECT_MODES:
        raise ValueError(f"indirect must be one of {sorted(INDIRECT_MODES)}, not {indirect!r}")
    if pattern not in PATTERNS:
        raise ValueError(f"sample pattern must be one of {PATTERNS}, not {pattern!r}")
    for name, v, hi in (("indirect_samples", indirect_samples, 4096), ("light_samples", light_samples, 4096)):
        if int(v) != v or not 1 <= int(v) <= hi:
            raise ValueError(f"{name} must be a whole number from 1 to {hi}, not {v!r}")
    if not (np.isfinite(ao_distance) and ao_distance > 0):
        raise ValueError(f"ao_distance must be a positive distance, not {ao_distance!r}")


class SceneSampler:
    """Samples of an exported scene's camera view (see the module docstring).

    Parameters
    ----------
    scene : SceneData
        From :func:`pyramid.scene.export.export_scene` (or built directly); needs a camera.
    indirect : str
        ``"none"``, ``"ao"`` (ambient occlusion of the world light) or ``"diffuse"`` (one bounce).
    indirect_samples : int
        Rays per sample for the indirect light (the sample is their mean).
    light_samples : int
        Shadow rays per sample for soft lights (area lights, lights with a radius, a sun with an angle).
    ao_distance : float
        Occluders farther than this do not darken (AO).
    pattern : str
        ``"shared"``: every pixel uses the same stratified directions (no noise; a fixed pattern whose error
        the pyramid interpolates smoothly, seen as faint copies of objects and soft shadows drawn as a few
        hard ones); ``"per_pixel"``: rotated by a hash of the sample position (decorrelated: noise instead,
        which the light filter of :mod:`pyramid.core.denoise` removes before the output, when demultiplexed).
    shadows : bool
    demultiplex : bool
        True: the pyramid carries the light and albedo is applied per output pixel (paper section "Channel
        Demultiplexing"); False: the sample is the finished colour and the pyramid interpolates that.
    seed : int
        Rotation of the pattern, shared or per pixel (a new seed is a new, equally valid pattern).
    bvh : SceneBVH, optional
        A BVH already built for ``scene`` with the camera position as origin (frames of an animation).
    count_steps : bool
        A cost model instead of an image (benchmarks): each sample's value is the number of BVH traversal
        steps its rays took (channel 0), and the final pass passes it through.
    reuse : FrameReuse, optional
        Reuse across frames (``samplers/reuse.py``): the samples of each pyramid render record their
        indirect light there, and take the previous render's where it saw the same surface points. Several
        samplers (one per export of a changing scene) may share one, on one GL context.
    primary : str
        How the final pass finds the surface under each output pixel: ``"trace"`` (a camera ray through
        the BVH), ``"raster"`` (``gpu/raster.py``: rasterised, then that one triangle hit by the pixel's
        ray) or ``"auto"``: raster where it pays and is exact (at most a few triangles per pixel, modest
        coordinates, no alpha-clipped materials, which let rays through), else trace.
    reflection_grid : bool
        Rough surfaces' mirror rays traced at the reflection grid's anchors (one pixel in 16) and what
        they bring back interpolated on each surface (``gpu/reflection_grid.py``); False: traced at every
        pixel.
    coarse_indirect : bool
        The finer levels' samples take the indirect light from the coarsest level's records on their own
        surface instead of tracing it, where the four records around them are on that surface
        (``scene_sampler.glsl``: coarse_indirect; a pyramid render with nested placement); False: every
        sample traces its own.
    antialias : bool
        Outline antialiasing in the output (demultiplexed renders): at the output pixels that do not lie on
        the same surface as a neighbour (the geometry guide's rule; the background counts as one), 4 more
        camera rays, each bringing the colour of the pixel around that shows the surface it hits, or the
        background (``scene_sampler.glsl``: pyramid_antialias).
    """

    glsl_file = "scene_sampler.glsl"
    channels = 4
    output_channels = 4

    def __init__(self, scene: SceneData, *, indirect: str = "ao", indirect_samples: int = 16,
                 light_samples: int = 8, ao_distance: float = 1.0, pattern: str = "shared",
                 shadows: bool = True, demultiplex: bool = True, seed: int = 0, bvh=None, ctx=None,
                 count_steps: bool = False, primary: str = "auto", reuse=None, reflection_grid: bool = True,
                 antialias: bool = False, coarse_indirect: bool = True):
        _check_options(indirect, indirect_samples, light_samples, ao_distance, pattern)
        if scene.camera is None:
            raise ValueError("the scene has no camera to render from")
        self.scene = scene
        self.camera = scene.camera
        self.indirect = indirect
        self.indirect_samples = int(indirect_samples)
        self.light_samples = int(light_samples)
        self.ao_distance = float(ao_distance)
        self.pattern = pattern
        self.shadows = bool(shadows)
        self.demultiplex = bool(demultiplex)
        self.seed = int(seed) & 0xFFFFFFFF
        self.count_steps = bool(count_steps)
        self.reuse = reuse
        self.coarse_indirect = bool(coarse_indirect) and indirect != "none"
        self._coarse = None  # the coarsest level's record images (gl_before_coarsest)
        self._coarse_for = None  # (render number, spacing) of what they hold
        self._frame = None  # the render under way (gl_begin_frame, gl_resume_frame)
        self._reuse_modes: dict = {}  # render number -> the reuse mode its samples run in (the last few)
        if primary not in PRIMARY_MODES:
            raise ValueError(f"primary must be one of {PRIMARY_MODES}, not {primary!r}")
        self.width, self.height = int(self.camera.window[2]), int(self.camera.window[3])
        if self.width < 1 or self.height < 1:
            raise ValueError(f"the render window is {self.width}x{self.height} pixels; it needs at least 1x1")
        if bvh is None:
            from ..core.bvh import build_scene_bvh

            bvh = build_scene_bvh(scene.geometry(), origin=self.camera.position)
        self.bvh = bvh
        # Rays, lights and hits are relative to the BVH's origin (the camera position it was built for).
        self.origin = np.asarray(bvh.origin, np.float64).copy()
        alpha = scene.features()["alpha"]
        if primary == "raster" and alpha:
            raise ValueError("primary='raster' cannot show alpha-clipped materials (rays pass through them)")
        # Emissive triangles light the scene as one light sampled by power (scene_lighting.glsl).
        triangles, self.emitter_lookups = (emissive_triangles(scene, self.origin) if not bvh.empty
                                           else (np.zeros((0, 4, 3)), np.zeros((0, 2, 4), np.float32)))
        self.emitters = triangles if len(triangles) else None
        self.raster_primary = primary == "raster" or (
            primary == "auto" and not bvh.empty and not alpha and not self.count_steps
            and raster_suitable(scene, bvh, self.width, self.height))
        self._visibility = None
        self._visibility_for = None  # (render number, camera) the visibility target was drawn for
        self._visibility_texture = None
        self._ctx = ctx
        self._tracer = None
        self._buffers: dict = {}
        self._aux = self._shading = self._light_base = None  # the Albedo/Depth, shading and light base images
        self._surfaces_for = None  # (render number, camera) whose surfaces the three images hold
        self._surfaces_cached = 0
        self.reflection_grid = bool(reflection_grid)
        self.antialias = bool(antialias)
        self._grid = None  # gpu/reflection_grid.py ReflectionGrid, made on first use
        self._grid_ready = False  # whether the next final or guide pass may read the grid

    @property
    def uses_reflection_grid(self) -> bool:
        """Whether the surfaces' pass takes rough reflections from the reflection grid: asked for, and there
        are reflections, composited after the pyramid."""
        return self.reflection_grid and self.demultiplex and self.reflects

    @property
    def antialiases(self) -> bool:
        """Whether the output antialiases outlines: asked for, on a demultiplexed image of a scene."""
        return self.antialias and self.demultiplex and not self.count_steps and not self.bvh.empty

    @property
    def denoise_steps(self) -> tuple:
        """The light filter's a-trous steps (core/denoise.py) the pyramid runs before the output: with the
        per-pixel pattern's decorrelated noise, on the demultiplexed light; else none."""
        return DENOISE_STEPS if self.pattern == "per_pixel" and self.demultiplex and not self.count_steps else ()

    # -- GPU --------------------------------------------------------------------------------------
    @property
    def tracer(self):
        if self._tracer is None:
            from ..gpu.context import get_context
            from ..gpu.tracer import GPUTracer

            self._ctx = self._ctx or get_context()
            self._tracer = GPUTracer(self.bvh, self._ctx)
        return self._tracer

    @property
    def gl_defines(self) -> dict:
        f = self.scene.features()
        empty = self.bvh.empty
        return {
            **self.tracer.glsl_defines,
            "PYRAMID_HAS_FINAL": 1,
            "PYRAMID_HAS_GUIDE": 1,
            "PYRAMID_GUIDE_UNTRACED": int(self.raster_primary),  # (scene_sampler.glsl: pyramid_guide_untraced)
            "SCENE_AUX_UNIT": AUX_IMAGE_UNIT,
            "SCENE_SHADING_UNIT": SHADING_IMAGE_UNIT,
            "SCENE_LIGHT_BASE_IMAGE_UNIT": LIGHT_BASE_IMAGE_UNIT,
            "PYRAMID_LIGHT_BASE": int(self.demultiplex and not self.count_steps),
            "PYRAMID_LIGHT_BASE_UNIT": LIGHT_BASE_UNIT,
            **{f"SCENE_{name.upper()}_BINDING": binding for name, binding in BINDINGS.items()},
            "SCENE_TRIANGLE_VEC4": TRIANGLE_ATTR_VEC4,
            "SCENE_MATERIAL_VEC4": MATERIAL_VEC4,
            "SCENE_LIGHT_VEC4": LIGHT_VEC4,
            "SCENE_EMITTER_VEC4": EMITTER_VEC4,
            "SCENE_NORMAL_MATRIX_VEC4": NORMAL_MATRIX_VEC4,
            "SCENE_HAS_POINT": int(f["point"]),
            "SCENE_HAS_SUN": int(f["sun"]),
            "SCENE_HAS_SPOT": int(f["spot"]),
            "SCENE_HAS_AREA": int(f["area"]),
            "SCENE_HAS_TEXTURES": int(f["textures"] and f["uv"]),
            **self._world_defines(empty),
            "SCENE_HAS_ALPHA": int(f["alpha"]),
            "SCENE_HAS_EMISSION": int(f["emission"]),
            "SCENE_HAS_TRANSMISSION": int(f["transmission"] and not empty),
            "SCENE_HAS_EMITTERS": int(self.emitters is not None),
            "SCENE_HAS_COLORS": int(f["colors"]),
            "SCENE_HAS_SMOOTH": int(f["smooth"]),
            "SCENE_HAS_NORMAL_MAP": int(f["normal_map"]),
            "SCENE_EMPTY": int(empty),
            "SCENE_SHADOWS": int(self.shadows and not empty),
            "SCENE_LIGHT_SAMPLES": self.light_samples,
            "SPECULAR_SAMPLES": SPECULAR_SAMPLES,
            "SCENE_INDIRECT": INDIRECT_MODES[self.indirect] if not empty else 0,
            "SCENE_INDIRECT_SAMPLES": self.indirect_samples,
            "SCENE_PATTERN_PER_PIXEL": int(self.pattern == "per_pixel"),
            "SCENE_DEMULTIPLEX": int(self.demultiplex),
            "BVH_COUNT_STEPS": int(self.count_steps),
            "SCENE_RASTER_PRIMARY": int(self.raster_primary),
            "SCENE_REFLECTION_GRID": int(self.uses_reflection_grid),
            "PYRAMID_HAS_ANTIALIAS": int(self.antialiases),
            "OUTLINE_SAMPLES": len(OUTLINE_OFFSETS),
            "OUTLINE_OFFSET_LIST": ", ".join(f"vec2({x!r}, {y!r})" for x, y in OUTLINE_OFFSETS),
            "REFLECTION_GRID_SPACING": GRID_SPACING,
            **(guide_rule.GLSL_DEFINES if self.uses_reflection_grid or self.takes_coarse_indirect else {}),
            **self._reuse_defines(empty),
            **self._coarse_defines(),
        }

    @property
    def reuses(self) -> bool:
        """Whether the samples take part in reuse across frames (they have indirect light to reuse)."""
        return (self.reuse is not None and self.indirect != "none" and not self.bvh.empty
                and not self.count_steps)

    def _reuse_defines(self, empty: bool) -> dict:
        from .reuse import DEFINES, NORMAL_IMAGE_UNIT, POINT_IMAGE_UNIT, VALUE_IMAGE_UNIT

        if not self.reuses:
            return {"SCENE_REUSE": 0}
        return {"SCENE_REUSE": 1, "SCENE_REUSE_VALUE_UNIT": VALUE_IMAGE_UNIT,
                "SCENE_REUSE_POINT_UNIT": POINT_IMAGE_UNIT, "SCENE_REUSE_NORMAL_UNIT": NORMAL_IMAGE_UNIT, **DEFINES}

    @property
    def takes_coarse_indirect(self) -> bool:
        """Whether the finer levels' samples may take the coarsest level's indirect light (scene_sampler.glsl:
        coarse_indirect): asked for, and there is indirect light to take."""
        return self.coarse_indirect and not self.bvh.empty

    def takes_coarse(self, threshold) -> bool:
        """Whether they take it in a pyramid render at ``threshold`` (not at 0: the naive image)."""
        return self.takes_coarse_indirect and float(threshold) > 0

    def _coarse_defines(self) -> dict:
        if not self.takes_coarse_indirect:
            return {"SCENE_COARSE_INDIRECT": 0}
        return {"SCENE_COARSE_INDIRECT": 1, "SCENE_COARSE_VALUE_UNIT": COARSE_VALUE_IMAGE_UNIT,
                "SCENE_COARSE_POINT_UNIT": COARSE_POINT_IMAGE_UNIT,
                "SCENE_COARSE_NORMAL_UNIT": COARSE_NORMAL_IMAGE_UNIT, **COARSE_DEFINES}

    def gl_before_coarsest(self, ctx, frame, level, threshold):
        """Render ``frame`` samples its coarsest ``level`` (nested placement): its samples record their
        indirect light for the finer levels' (scene_sampler.glsl: coarse_indirect), but at threshold 0,
        where the pyramid takes every sample there is and so renders the naive image."""
        self._coarse_for = None
        if not self.takes_coarse(threshold):
            return
        size = (int(level.width), int(level.height))
        if self._coarse is None or self._coarse[0].size != size:
            self._release_coarse()
            self._coarse = record_images(ctx, size)
        self._coarse_for = (frame, float(level.spacing))

    def read_coarse_records(self) -> dict:
        """The coarsest level's records of the last render that made any, as the numpy twin keeps them
        (samplers/scene_reference.py: sample_level; tests): the spacing, and per coarse pixel the indirect
        light (h, w, 3) float32, the point (h, w, 3), the surface id (h, w) uint32, the normal (h, w, 3)
        and the age across frames (h, w)."""
        if self._coarse is None or self._coarse_for is None:
            raise RuntimeError("no render has sampled a coarsest level with records yet")
        value, point, normal = read_records(self._coarse)
        return {"spacing": np.float32(self._coarse_for[1]), "value": value[..., :3], "age": value[..., 3],
                "point": point[..., :3].copy().view(np.float32), "id": point[..., 3].copy(),
                "normal": normal[..., :3].astype(np.float32)}

    def _release_coarse(self):
        for tex in self._coarse or ():
            tex.release()
        self._coarse = self._coarse_for = None

    def gl_begin_frame(self, frame, reuse: bool):
        """A render begins (``frame``): with ``reuse`` (a pyramid render, not a naive one or the solver's
        counting), the last render's reuse records become the previous frame's."""
        self._frame = frame
        if self.reuses:
            self._reuse_modes[frame] = self.reuse.begin(self.camera, self.origin, (self.width, self.height), reuse)
            while len(self._reuse_modes) > 8:
                self._reuse_modes.pop(next(iter(self._reuse_modes)))

    def gl_resume_frame(self, frame):
        """Render ``frame`` goes on after another began (a naive one, which neither reads nor writes records):
        its samples run in its own reuse mode again."""
        self._frame = frame
        if self.reuses:
            self.reuse.resume(self._reuse_modes.get(frame, 0))

    def _textures(self) -> list:
        """The textures the shaders look up: the materials', then the environment's levels and irradiance
        map (scene_world.glsl: SCENE_ENV_FIRST)."""
        maps = self.scene.world.maps()
        if maps is None:
            return list(self.scene.textures)
        ext = "PANORAMA" if maps.wrap_u else "EXTEND"
        env = [Texture(f"world level {k}", px, ext) for k, px in enumerate(maps.levels)]
        env.append(Texture("world irradiance", maps.irradiance, "PANORAMA"))
        if maps.peak is not None:  # nearest texels: tables, not images
            env += [Texture("world peak", maps.peak, "EXTEND", "Closest"),
                    Texture("world peak rows", maps.peak_rows, "EXTEND", "Closest")]
        return [*self.scene.textures, *env]

    @property
    def reflects(self) -> bool:
        """Whether surfaces reflect anything: the world, or surfaces that lights or emission make visible
        (scene_lighting.glsl: surface_reflection)."""
        return not self.bvh.empty and not self.count_steps and (
            not self.scene.world.black or bool(self.scene.lights) or self.scene.features()["emission"])

    @property
    def world_peak(self) -> bool:
        """Whether the environment has a peak (a sun in the HDRI) sampled as a light of the loop."""
        maps = self.scene.world.maps()
        return maps is not None and maps.peak is not None

    @property
    def light_entries(self) -> int:
        """Entries of the light loop: the scene's lights, the environment's peak, the emitters."""
        return len(self.scene.lights) + int(self.world_peak) + int(self.emitters is not None)

    def packed_lights(self) -> np.ndarray:
        """(N, 4) float32 rows of the light buffer: LIGHT_VEC4 rows per entry (the scene's lights, the
        environment's peak, the emitters), then the emitters' rows (scene/data.py pack_lights,
        pack_emitters)."""
        n = len(self.scene.lights)
        entries = [pack_lights(self.scene.lights, self.origin)[:n]]
        if self.world_peak:
            entries.append(light_entry(LIGHT_WORLD_PEAK)[None])
        rows = []
        if self.emitters is not None:
            entry, table = pack_emitters(self.emitters, self.emitter_lookups, LIGHT_VEC4 * self.light_entries)
            entries.append(entry[None])
            rows.append(table.reshape(-1, 4))
        head = np.concatenate(entries).reshape(-1, 4)
        return np.concatenate([head, *rows]) if len(head) else pack_lights([], self.origin).reshape(-1, 4)

    def _world_defines(self, empty: bool) -> dict:
        world = self.scene.world
        maps = world.maps()
        out = {"SCENE_HAS_ENVIRONMENT": int(maps is not None), "SCENE_ENV_PEAK": 0,
               "SCENE_REFLECTIONS": int(self.reflects), "SCENE_WORLD_LIT": int(not world.black)}
        if maps is not None:
            out.update(SCENE_ENV_PROJECTION=maps.projection, SCENE_ENV_FIRST=len(self.scene.textures),
                       SCENE_ENV_LEVELS=len(maps.levels), SCENE_ENV_WIDTH=repr(maps.width0),
                       SCENE_ENV_DIFFUSE_LOD=repr(maps.diffuse_lod), SCENE_ENV_PEAK=int(self.world_peak))
            if self.world_peak:
                out.update(SCENE_ENV_PEAK_W=maps.peak.shape[1], SCENE_ENV_PEAK_H=maps.peak.shape[0],
                           SCENE_ENV_CLAMP=repr(float(maps.clamp)))
        return out

    def _upload(self, ctx):
        s = self.scene
        texels, headers = pack_textures(self._textures())
        arrays = {
            "attributes": pack_triangle_attributes(s.meshes),
            "materials": pack_materials(s.materials),
            "lights": self.packed_lights(),
            "texels": texels,
            "texture_headers": headers,
            "normal_matrices": normal_matrices(s.instance_matrix),
            "colors": pack_triangle_colors(s.meshes) if s.features()["colors"] else np.ones((1, 3, 4), np.float32),
        }
        limit = int(ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27))
        for name, a in arrays.items():
            if a.nbytes > limit:
                raise ValueError(f"the scene's {name.replace('_', ' ')} take {a.nbytes / 2**20:.0f} MiB, more than "
                                 f"the {limit / 2**20:.0f} MiB one GPU buffer may hold here")
            self._buffers[name] = ctx.buffer(np.ascontiguousarray(a).tobytes())

    def gl_bind(self, ctx, program):
        """Upload the scene once; bind the BVH and scene buffers and set the uniforms on ``program``."""
        if not self._buffers:
            self._upload(ctx)
        self._images(ctx)
        self.tracer.bind()
        for name, binding in BINDINGS.items():
            self._buffers[name].bind_to_storage_buffer(binding)
        self._aux.bind_to_image(AUX_IMAGE_UNIT, read=True, write=True)
        self._shading.bind_to_image(SHADING_IMAGE_UNIT, read=True, write=True)
        self._light_base.bind_to_image(LIGHT_BASE_IMAGE_UNIT, read=False, write=True)
        cam = self.camera
        values = {
            "camera_matrix": tuple(cam.ray_matrix(self.origin).T.ravel().tolist()),
            "camera_position": tuple(float(v) for v in self.camera_offset()),
            "frame_size": tuple(float(v) for v in cam.full_size),
            "window_origin": (float(cam.window[0]), float(cam.window[1])),
            "view_axis": tuple(float(v) for v in cam.forward),
            "world_color": tuple(float(v) for v in self.scene.world.color[:3]),
            "world_direction_matrix": tuple(np.asarray(self.scene.world.direction_matrix, float).T.ravel().tolist()),
            "light_count": self.light_entries,
            "ao_distance": self.ao_distance,
            "pattern_seed": self.seed,
            "film_transparent": int(self.scene.film_transparent),
            "scene_visibility": VISIBILITY_UNIT,
            "scene_albedo_in": ALBEDO_UNIT,
            "scene_shading_in": SHADING_UNIT,
            "reflection_grid_value": GRID_VALUE_UNIT,
            "reflection_grid_guide": GRID_GUIDE_UNIT,
            "reflection_grid_ready": int(self._grid_ready),
            "reflection_grid_first": grid_range(cam.window, cam.full_size)[0],
        }
        if self.reuses:
            values.update(self.reuse.uniforms(self.origin))
            self.reuse.bind((self.width, self.height))
        if self._coarse is not None:
            for tex, unit in zip(self._coarse, (COARSE_VALUE_IMAGE_UNIT, COARSE_POINT_IMAGE_UNIT,
                                                COARSE_NORMAL_IMAGE_UNIT), strict=True):
                tex.bind_to_image(unit, read=True, write=True)
        held = self._coarse_for
        values["coarse_spacing"] = held[1] if held is not None and held[0] == self._frame else 0.0
        for name, value in values.items():
            u = program.get(name, None)
            if u is not None:
                u.value = value

    def gl_before_final(self, ctx, frame, every_pixel=True, pace=None):
        """Before a pass that runs pyramid_final. The first such pass of a render (``frame``) and camera finds
        the surface under every output pixel (rasterising the primary visibility first when
        ``raster_primary``) and keeps what the composite needs (albedo, material, the world's reflection and
        the light base) in three images; the later ones (a viewport's previews, then the output) composite
        from those images. Every new render
        (a frame of an animation, a benchmark's repeat) finds the surfaces again. A pass on only some pixels
        (``every_pixel`` False) finds its own and leaves the images as complete as they were (it writes the
        same values a whole pass would). True when the images hold the surfaces of every pixel for this
        pass: its program may be the one compiled with ``PYRAMID_FINAL_STORED``, which composites from them.
        A pass that finds the surfaces of every pixel draws the render's reflection grid first (``pace``: the
        pyramid's, for that draw); one on some pixels reads it where it holds this render's view, and
        traces each pixel's reflection otherwise."""
        self._images(ctx)  # (a new size releases the images, and with them what they held)
        same = self._for_this_render(self._surfaces_for, frame)
        fresh = every_pixel and same
        self._surfaces_cached = int(fresh)
        if every_pixel:
            self._surfaces_found(frame)
        elif not same:
            self._surfaces_for = None
        # Bound for every final pass, read only when cached: llvmpipe compiles a variant of a program per set
        # of bound texture formats (about a second for this shader), so the set stays the same.
        self._aux.use(ALBEDO_UNIT)
        self._shading.use(SHADING_UNIT)
        self._light_base.use(LIGHT_BASE_UNIT)
        if fresh:
            ctx.memory_barrier()  # the image stores of the first pass, before texel fetches read them
            return True
        self._primary_visibility(ctx, frame)
        self._reflection_grid(ctx, frame, pace, draw=every_pixel)
        return False

    def gl_before_guide(self, ctx, frame, pace=None):
        """Before the guided pyramid's guide pass, which finds the surfaces as the first final pass would:
        the images it stores them in, the primary visibility and the reflection grid (whose anchors read
        the visibility). True when it drew the grid, a pass about as long as a viewport's redraw (about
        100 ms at 960x540 on llvmpipe; the hook's return, gpu/sampler.py)."""
        self._images(ctx)
        self._primary_visibility(ctx, frame)
        return self._reflection_grid(ctx, frame, pace)

    def _reflection_grid(self, ctx, frame, pace, draw=True) -> bool:
        """The reflection grid of render ``frame`` and this camera, drawn once per render and camera (unless
        not ``draw``), bound for the pass that finds the surfaces; whether that pass may read it is
        ``_grid_ready``. True when this call drew it."""
        self._grid_ready = False
        if not self.uses_reflection_grid:
            return False
        if self._grid is None:
            self._grid = ReflectionGrid(ctx, self.gl_defines)
        drew = False
        if not self._for_this_render(self._grid.drawn_for, frame):
            if not draw:
                return False
            self._grid.draw(self.camera, lambda program: self.gl_bind(ctx, program), pace)
            self._grid.drawn_for = (frame, self.camera)
            drew = True
        self._grid.use()
        self._grid_ready = True
        return drew

    def gl_before_filter(self, ctx):
        """Before a pass of the light filter, which reads the light base that the guide pass stored."""
        self._light_base.use(LIGHT_BASE_UNIT)

    def gl_after_guide(self, ctx, frame):
        """After the guide pass, which stored every pixel's surface (scene_sampler.glsl: pyramid_guide): the
        final passes of render ``frame`` composite from them."""
        self._surfaces_found(frame)

    def _surfaces_found(self, frame):
        """The three images now hold the surfaces of render ``frame`` (0: of no render) and this camera."""
        self._surfaces_for = (frame, self.camera) if frame != 0 else None

    def _primary_visibility(self, ctx, frame):
        """The primary visibility of render ``frame``, rasterised once per render and camera when
        ``raster_primary``, bound for the pass that finds the surfaces."""
        if not self.raster_primary:
            return
        if self._visibility is None:
            from ..gpu.raster import PrimaryVisibility

            self._visibility = PrimaryVisibility(ctx, self.scene, self.origin)
        if not self._for_this_render(self._visibility_for, frame):
            self._visibility_texture = self._visibility.draw(self.camera)
            self._visibility_for = (frame, self.camera)
        self._visibility_texture.use(VISIBILITY_UNIT)

    def guide_key(self):
        """What this sampler's guide depends on besides the output size, compared by identity: the view (its
        camera; the geometry of a sampler never changes)."""
        return self.camera

    def camera_offset(self) -> np.ndarray:
        """The camera's position relative to the BVH's origin (float32), where the guide measures from."""
        return (np.asarray(self.camera.position, np.float64) - self.origin).astype(np.float32)

    def _for_this_render(self, held, frame) -> bool:
        """Whether ``held`` ((render number, camera) or None) was made for render ``frame`` (0: none) and the
        current camera (by identity: a new camera object is a new view)."""
        return frame != 0 and held is not None and held[0] == frame and held[1] is self.camera

    def read_aux(self) -> tuple[np.ndarray, np.ndarray]:
        """Albedo (h, w, 3) and depth (h, w) written by the last final pass (rows bottom to top)."""
        if self._aux is None:
            raise RuntimeError("no render has run with this sampler yet")
        aux = np.empty((self.height, self.width, 4), np.float32)
        self._aux.read_into(aux)
        return aux[:, :, :3].copy(), aux[:, :, 3].copy()

    def update_camera(self, camera):
        """A new camera for the same geometry (the BVH origin stays; rays are relative to it). A new window
        size (the viewport was resized) takes effect at the next bind."""
        w, h = int(camera.window[2]), int(camera.window[3])
        if w < 1 or h < 1:
            raise ValueError(f"the render window is {w}x{h} pixels; it needs at least 1x1")
        self.camera = camera
        self.scene.camera = camera
        if (w, h) != (self.width, self.height):
            self.width, self.height = w, h
            self._release_images()

    def _images(self, ctx):
        """The Albedo/Depth and material images at the current size (made when missing; a new one holds no
        surfaces)."""
        if self._aux is None:
            self._aux = ctx.texture((self.width, self.height), 4, dtype="f4")
            self._shading = ctx.texture((self.width, self.height), 4, dtype="f4")
            self._light_base = ctx.texture((self.width, self.height), 4, dtype="f4")
            self._surfaces_for = None

    def _release_images(self):
        for tex in (self._aux, self._shading, self._light_base):
            if tex is not None:
                tex.release()
        self._aux = self._shading = self._light_base = self._surfaces_for = None

    def release(self):
        for b in self._buffers.values():
            b.release()
        self._buffers.clear()
        self._release_images()
        self._release_coarse()
        if self._tracer is not None:
            self._tracer.release()
            self._tracer = None
        if self._grid is not None:
            self._grid.release()
            self._grid = None
        if self._visibility is not None:
            self._visibility.release()
            self._visibility = None
            self._visibility_for = self._visibility_texture = None
