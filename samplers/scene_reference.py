"""numpy twin of the scene sampler's GLSL (``gpu_shaders/scene_*.glsl``), for tests on small scenes.

Same functions, same order of operations in float32, rays through ``core.bvh.trace_reference`` (the numpy
reference of the GLSL traversal's triangle test, brute force over every triangle): camera rays, surfaces
(geometric and interpolated normals, UVs, materials), point / sun / spot / area lights with shadow rays,
GGX specular, ambient occlusion and the world term, the world's environment image and its reflection
(``scene/environment.py``), the reflection grid (``gpu/reflection_grid.py``), the final composite and its
outline antialiasing. Not modelled here: image textures, alpha clipping and the diffuse bounce (the GLSL has
them; the Blender tests cover them). Of reuse across frames (``samplers/reuse.py``), the rule that picks a
sample's record of the previous frame (:meth:`reuse_lookup`).
Transcendental functions differ in the last bits between numpy and llvmpipe, so comparisons use a
tolerance and allow the rare shadow or AO ray that grazes an edge to flip.
"""

from __future__ import annotations

import numpy as np

from ..core import specular as specular_table
from ..core.bvh import offset_ray_origin, trace_reference
from ..core.guide import NONE, decode_normal, encode_guide, same_surface, same_surface_cos, surface_ids
from ..core.metrics import hash_u32
from ..gpu.reflection_grid import SPACING as GRID_SPACING
from ..gpu.reflection_grid import blur_grid, grid_range, window_origin
from ..scene.data import (
    EMITTER_VEC4,
    LIGHT_AREA_DISK,
    LIGHT_AREA_RECT,
    LIGHT_EMITTERS,
    LIGHT_SPOT,
    LIGHT_SUN,
    LIGHT_VEC4,
    LIGHT_WORLD_PEAK,
    SPECULAR_STEPS,
    pack_materials,
    pack_triangle_attributes,
    pack_triangle_colors,
)
from ..scene.environment import reflection_lookup
from .scene import COARSE_DEFINES, INDIRECT_MODES, OUTLINE_OFFSETS, SPECULAR_SAMPLES, normal_matrices

F32 = np.float32
PI = F32(3.14159265358979)
REFLECTION_SHARP = 0.1  # scene_lighting.glsl: surface_reflection
LOBE_RAYS = 8  # scene_lighting.glsl: lobe_blocked_share
NO_DEPTH = F32(1e10)


def _dot(a, b):
    return (a * b).sum(-1)


TRANSMIT_INSIDE = 3  # scene_lighting.glsl


def _refract(i, n, eta):
    """GLSL's refract(i, n, eta) per row (eta per row or one), float32; zero rows where it cannot refract."""
    eta = np.broadcast_to(np.asarray(eta, F32), (len(i),))
    c = _dot(n, i)
    k = (F32(1) - eta * eta * (F32(1) - c * c)).astype(F32)
    out = (eta[:, None] * i - (eta * c + np.sqrt(np.maximum(k, F32(0))))[:, None] * n).astype(F32)
    out[k < 0] = 0
    return out


def _reflect(i, n):
    """GLSL's reflect(i, n) per row, float32."""
    return (i - F32(2) * _dot(n, i)[:, None] * n).astype(F32)


def _normalize(v):
    return (v / np.sqrt(_dot(v, v))[..., None]).astype(F32)


def valid_specular_normal(ng, v, n):
    """scene_surface.glsl valid_specular_normal per row: shading normals ``n`` turned toward the geometric
    normals ``ng`` just as far as their mirror directions of ``v`` (toward the viewer) need to rise
    min(0.9 v.ng, 0.01) over the surfaces (Cycles' bump map correction of its glossy closures' normal)."""
    vz = _dot(v, ng)
    bound = np.minimum(F32(0.9) * vz, F32(0.01)).astype(F32)
    r = _reflect(-v, n)
    x = (n - _dot(n, ng)[:, None] * ng).astype(F32)
    lx = np.sqrt(_dot(x, x))
    turn = np.flatnonzero((vz > 0) & (_dot(r, ng) < bound) & (lx > 0))
    out = n.copy()
    if len(turn):
        xt = (x[turn] / lx[turn, None]).astype(F32)
        vx, vzt = _dot(v[turn], xt), vz[turn]
        rad = np.sqrt(vx * vx + vzt * vzt)
        th = (F32(0.5) * (np.arctan2(vx, vzt) + np.arccos(np.clip(bound[turn] / rad, -1, 1)))).astype(F32)
        out[turn] = _normalize(np.sin(th)[:, None] * xt + np.cos(th)[:, None] * ng[turn])
    return out


def _u32(x):
    return np.asarray(int(x) & 0xFFFFFFFF, np.uint32)


def bit_reverse(k: np.ndarray) -> np.ndarray:
    """GLSL bitfieldReverse of uint32 values."""
    x = np.asarray(k, np.uint64) & np.uint64(0xFFFFFFFF)
    out = np.zeros_like(x)
    for i in range(32):
        out |= ((x >> np.uint64(i)) & np.uint64(1)) << np.uint64(31 - i)
    return out.astype(np.uint32)


def pattern_point(k, n, r):
    """Hammersley point k of n, rotated by r (vec2): scene_lighting.glsl pattern_point."""
    b = bit_reverse(np.asarray(k))
    u = np.stack(np.broadcast_arrays((np.asarray(k, F32) + F32(0.5)) / F32(n),
                                     b.astype(F32) * F32(2.3283064365386963e-10)), -1)
    v = u + r
    return (v - np.floor(v)).astype(F32)


def pattern_rotation(seed: int, stream: int):
    """The shared pattern's rotation (SCENE_PATTERN_PER_PIXEL 0)."""
    h = hash_u32(_u32(seed + stream))
    h2 = hash_u32(h ^ np.uint32(0x9E3779B9))
    return np.array([float(h >> 8), float(h2 >> 8)], F32) * F32(1.0 / 16777216.0)


def basis(n):
    sgn = np.where(n[..., 2] >= 0, F32(1), F32(-1))
    a = F32(-1) / (sgn + n[..., 2])
    c = n[..., 0] * n[..., 1] * a
    t = np.stack([1 + sgn * n[..., 0] ** 2 * a, sgn * c, -sgn * n[..., 0]], -1)
    b = np.stack([c, sgn + n[..., 1] ** 2 * a, -n[..., 1]], -1)
    return t.astype(F32), b.astype(F32)


def cosine_direction(n, u):
    t, b = basis(n)
    r = np.sqrt(u[..., 0])
    phi = F32(2) * PI * u[..., 1]
    d = (r * np.cos(phi))[..., None] * t + (r * np.sin(phi))[..., None] * b + np.sqrt(
        np.maximum(F32(0), F32(1) - u[..., 0]))[..., None] * n
    return _normalize(d)


def disk_point(u):
    r = np.sqrt(u[..., 0])
    phi = F32(2) * PI * u[..., 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi)], -1).astype(F32)


def luminance(c):
    return (c @ np.array([0.2126, 0.7152, 0.0722], F32)).astype(F32)


def specular_brdf(n, v, lv, roughness):
    a = np.maximum(roughness * roughness, F32(0.002))
    h = _normalize(v + lv)
    nh = np.maximum(_dot(n, h), 0)
    nl = np.maximum(_dot(n, lv), F32(1e-4))
    nv = np.maximum(_dot(n, v), F32(1e-4))
    a2 = a * a
    dd = nh * nh * (a2 - 1) + 1
    D = a2 / (PI * dd * dd)
    gv = nl * np.sqrt(nv * nv * (1 - a2) + a2)
    gl = nv * np.sqrt(nl * nl * (1 - a2) + a2)
    return (D * F32(0.5) / (gv + gl)).astype(F32)


_SPECULAR_TABLE, _SPECULAR_E_AVG, _SPECULAR_BLEND_MEAN = specular_table.read_table()


def _table_position(v):
    """Where values ``v`` in 0..1 fall on the specular table's axis: the point below and the fraction past
    it (specular.glsl's clamp, scale and floor, in float32)."""
    n = len(_SPECULAR_E_AVG)
    x = np.clip(np.asarray(v, F32), 0, 1) * F32(n - 1)
    i = np.minimum(x.astype(np.int32), n - 2)
    return i, x - i.astype(F32)


def env_brdf(roughness, nv):
    """(n, 4): specular.glsl env_brdf, core/specular.py's split sums (a dielectric's A, B, a metal's A,
    B) at each roughness and view cosine, bilinear between the table's points."""
    (i, fx), (j, fy) = _table_position(roughness), _table_position(nv)
    fx, fy = fx[:, None], fy[:, None]
    t = _SPECULAR_TABLE
    lo = t[i, j] * (1 - fy) + t[i, j + 1] * fy
    hi = t[i + 1, j] * (1 - fy) + t[i + 1, j + 1] * fy
    return (lo * (1 - fx) + hi * fx).astype(F32)


def specular_e_avg(roughness):
    """(n,): specular.glsl specular_e_avg, the lobe's mean albedo without Fresnel."""
    i, f = _table_position(roughness)
    return (_SPECULAR_E_AVG[i] * (1 - f) + _SPECULAR_E_AVG[i + 1] * f).astype(F32)


def multiscatter_gain(e, e_avg, f_avg):
    """specular.glsl multiscatter_gain, in float32 with its guard."""
    f_ms = f_avg * e_avg / (1 - f_avg * (1 - e_avg))
    return (1 + f_ms * ((1 - e) / np.maximum(e, F32(1e-4)))).astype(F32)


def specular_grazing(specular):
    """specular.glsl specular_grazing: the share of the split sums' grazing term B a dielectric of F0
    ``specular`` keeps (all from 0.04 up)."""
    return np.minimum(np.asarray(specular, F32) * F32(25), F32(1)).astype(F32)


def layer_f0(base, metallic, specular):
    """(n, 3): the specular layer's F0, the dielectric's ``specular`` mixed towards the base colour by
    metallic (scene_surface.glsl scene_compose)."""
    m = np.asarray(metallic, F32)[:, None]
    return (np.asarray(specular, F32)[:, None] * (1 - m) + base * m).astype(F32)


def dielectric_reflectance(ab, roughness, specular):
    """(n,): specular.glsl dielectric_reflectance, a dielectric layer's reflectance of F0 ``specular``."""
    sp = np.asarray(specular, F32)
    f90 = specular_grazing(sp)
    f_avg = sp * (1 - F32(_SPECULAR_BLEND_MEAN)) + f90 * F32(_SPECULAR_BLEND_MEAN)
    gain = multiscatter_gain(ab[:, 2] + ab[:, 3], specular_e_avg(roughness), f_avg)
    return ((sp * ab[:, 0] + f90 * ab[:, 1]) * gain).astype(F32)


def layer_reflectance(ab, roughness, base, metallic, specular):
    """(n, 3): specular.glsl layer_reflectance, the specular layer's reflectance from env_brdf's split
    sums: the dielectric's mixed by metallic with the metal's."""
    m = np.asarray(metallic, F32)[:, None]
    e = (ab[:, 2] + ab[:, 3])[:, None]
    metal = (base * ab[:, 2:3] + ab[:, 3:]) * multiscatter_gain(e, specular_e_avg(roughness)[:, None],
                                                                 base + (1 - base) / F32(21))
    return (dielectric_reflectance(ab, roughness, specular)[:, None] * (1 - m) + metal * m).astype(F32)


def diffuse_layer(roughness, nv, specular):
    """(n,): specular.glsl diffuse_layer, the share of light the diffuse base gets under the specular
    layer of F0 ``specular``: 1 - dielectric_reflectance."""
    roughness = np.asarray(roughness, F32)
    ab = env_brdf(roughness, np.maximum(nv, F32(1e-4)))
    return (F32(1) - dielectric_reflectance(ab, roughness, specular)).astype(F32)


def surface_shares(layer, metallic, specular):
    """scene_surface.glsl surface_shares: (layer, metallic, specular) on the steps a pixel stores them in
    (1/1023, 1/127, 1/SPECULAR_STEPS up to 127 steps)."""
    ql = np.round(np.clip(layer, 0, 1).astype(F32) * F32(1023))
    qm = np.round(np.clip(metallic, 0, 1).astype(F32) * F32(127))
    qs = np.round(np.clip(np.asarray(specular, F32) * F32(SPECULAR_STEPS), 0, 127))
    return ((ql / F32(1023)).astype(F32), (qm / F32(127)).astype(F32),
            (qs.astype(F32) / F32(SPECULAR_STEPS)).astype(F32))


class SceneReferenceSampler:
    """The scene sampler in numpy (see the module docstring); same constructor options as SceneSampler."""

    channels = 4
    output_channels = 4

    def __init__(self, sampler):
        """Mirror a :class:`~pyramid.samplers.scene.SceneSampler` (its scene, BVH and options)."""
        if sampler.indirect == "diffuse" or sampler.pattern != "shared":
            raise ValueError("the numpy reference models indirect 'none' and 'ao' with the shared pattern")
        f = sampler.scene.features()
        if f["alpha"] or f["textures"]:
            raise ValueError("the numpy reference does not model alpha clipping or image textures")
        self.s = sampler
        self.scene = sampler.scene
        self.bvh = sampler.bvh
        self.origin = sampler.origin
        self.attr = pack_triangle_attributes(self.scene.meshes)
        self.mats = pack_materials(self.scene.materials)
        rows = sampler.packed_lights()
        self.light_entries = sampler.light_entries
        self.lights = rows[: LIGHT_VEC4 * max(self.light_entries, 1)].reshape(-1, LIGHT_VEC4, 4)
        # (a scene without lights has one empty entry)
        self.emitter_rows = rows[LIGHT_VEC4 * max(self.light_entries, 1):].reshape(-1, EMITTER_VEC4, 4)
        self.normal_rows = normal_matrices(self.scene.instance_matrix)
        self.colors = pack_triangle_colors(self.scene.meshes)
        self.has_colors = bool(self.scene.features()["colors"])
        counts = [m.triangle_count for m in self.scene.meshes]
        self.tri_base = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if counts else np.zeros(0)
        self.world = np.asarray(self.scene.world.color[:3], F32)
        self.maps = self.scene.world.maps()
        self.world_matrix = np.asarray(self.scene.world.direction_matrix, F32)
        self.reflections = sampler.reflects
        self.mode = INDIRECT_MODES[sampler.indirect]
        self._coarse = None  # the coarsest level's records of a nested pyramid render (sample_level)

    # -- rays -------------------------------------------------------------------------------------
    def _trace(self, o, d, tmin, tmax):
        return trace_reference(self.bvh, o.astype(np.float64) + self.origin, d, tmin, tmax)

    def _occluded(self, o, d, tmax):
        if len(o) == 0:
            return np.zeros(0, bool)
        return self._trace(o, d, 0.0, tmax)["instance"] >= 0

    def _surface(self, o, d, hit):
        inst = hit["instance"]
        prim = hit["primitive"]
        t = hit["t"]
        p = (o + t[:, None] * d).astype(F32)
        mesh = self.scene.instance_mesh[inst]
        tri = self.tri_base[mesh] + prim
        a = self.attr[tri]
        u, v = hit["u"], hit["v"]
        w = np.stack([1 - u - v, u, v], -1).astype(F32)
        uv = (w[:, 0:1] * np.stack([a[:, 0, 3], a[:, 3, 0]], -1) + w[:, 1:2] * np.stack([a[:, 1, 3], a[:, 3, 1]], -1)
              + w[:, 2:3] * np.stack([a[:, 2, 3], a[:, 3, 2]], -1)).astype(F32)
        material = a[:, 3, 3].view(np.int32)
        # Geometric normal from the mesh in world orientation (the cofactor rows, as the GLSL's transpose).
        md = [self.scene.meshes[k] for k in mesh]
        vs = np.stack([m.vertices[m.triangles[j]] for m, j in zip(md, prim, strict=True)]).astype(np.float64)
        nl = np.cross(vs[:, 1] - vs[:, 0], vs[:, 2] - vs[:, 0])
        rows = self.normal_rows[inst, :, :3].astype(np.float64)
        ng = _normalize(np.einsum("kij,kj->ki", rows, nl).astype(F32))
        n = ng.copy()
        ns = (w[:, 0:1] * a[:, 0, :3] + w[:, 1:2] * a[:, 1, :3] + w[:, 2:3] * a[:, 2, :3]).astype(F32)
        has = _dot(ns, ns) > 0
        if has.any():
            nw = np.einsum("kij,kj->ki", self.normal_rows[inst[has], :, :3], ns[has]).astype(F32)
            ok = _dot(nw, nw) > 0
            nn = n[has]
            nn[ok] = _normalize(nw[ok])
            flip = _dot(nn, ng[has]) < 0
            nn[flip] = -nn[flip]
            n[has] = nn
        back = _dot(ng, d) > 0
        ng[back] = -ng[back]
        n[back] = -n[back]
        colour = np.einsum("kc,kcj->kj", w, self.colors[tri]).astype(F32)
        return {"p": p, "ng": ng, "n": n, "ns": valid_specular_normal(ng, -d, n), "uv": uv, "material": material,
                "t": t, "color": colour, "instance": inst}

    def _base(self, s, m):
        """scene_surface.glsl surface_base: the material's base colour, times the vertex colour where the
        material reads one."""
        base = m[:, 0, :3]
        reads = (m[:, 2, 3] > 0.5)[:, None] & self.has_colors
        return np.where(reads, base * s["color"][:, :3], base).astype(F32)

    # -- shading ----------------------------------------------------------------------------------
    def _light_sample(self, i, p, u):
        a, b, c, ax, ay = self.lights[i]
        kind = int(a[3])
        n = len(p)
        if kind == LIGHT_SUN:
            t, bb = basis(np.broadcast_to(-b[:3], (n, 3)).astype(F32))
            dpt = disk_point(u) * np.tan(c[3])
            lv = _normalize(-b[:3] + dpt[:, :1] * t + dpt[:, 1:2] * bb)
            return lv, np.full(n, np.inf, F32), np.broadcast_to(c[:3], (n, 3)).astype(F32), np.ones(n, bool)
        if kind == LIGHT_EMITTERS:
            return self._emitter_sample(p, u)
        if kind == LIGHT_WORLD_PEAK:
            lv, pdf, radiance = self.maps.sample_peak(u)
            e = self.world * radiance / np.maximum(pdf, F32(1e-30))[:, None]
            return lv, np.full(n, np.inf, F32), e.astype(F32), pdf > 0
        if kind in (LIGHT_AREA_RECT, LIGHT_AREA_DISK):
            q = F32(2) * u - 1 if kind == LIGHT_AREA_RECT else disk_point(u)
            x = a[:3] + q[:, :1] * ax[:3] + q[:, 1:2] * ay[:3]
            dv = (x - p).astype(F32)
            d2 = _dot(dv, dv)
            dist = np.sqrt(d2)
            lv = (dv / dist[:, None]).astype(F32)
            cos_l = _dot(-lv, b[:3])
            area = np.linalg.norm(np.cross(ax[:3], ay[:3])) * (4.0 if kind == LIGHT_AREA_RECT else PI)
            e = c[:3] * (cos_l * F32(area) / d2)[:, None]
            return lv, dist, e.astype(F32), cos_l > 0
        d0 = (a[:3] - p).astype(F32)
        d2 = _dot(d0, d0)
        l0 = (d0 / np.sqrt(d2)[:, None]).astype(F32)
        t, bb = basis(-l0)
        dpt = disk_point(u) * c[3]
        x = a[:3] + dpt[:, :1] * t + dpt[:, 1:2] * bb
        dv = (x - p).astype(F32)
        dist = np.sqrt(_dot(dv, dv))
        lv = (dv / dist[:, None]).astype(F32)
        e = (c[:3] / d2[:, None]).astype(F32)
        ok = np.ones(n, bool)
        if kind == LIGHT_SPOT:
            cs = _dot(-l0, b[:3])
            ok = cs > b[3]
            if ax[3] > 0:
                x_ = np.clip((cs - b[3]) / ax[3], 0, 1)
                e = e * (x_ * x_ * (3 - 2 * x_))[:, None]
        return lv, dist, e, ok

    def _emitter_sample(self, p, u):
        """light_sample's LIGHT_EMITTERS branch."""
        rows = self.emitter_rows
        cdf = rows[:, 0, 3]
        n = len(p)
        k = np.minimum(np.searchsorted(cdf, u[:, 0], side="right"), len(rows) - 1)
        c0 = np.where(k > 0, cdf[np.maximum(k - 1, 0)], F32(0))
        pt = (cdf[k] - c0).astype(F32)
        su = np.sqrt(np.clip((u[:, 0] - c0) / np.maximum(pt, F32(1e-30)), 0, 1)).astype(F32)
        t0, t1, t2, radiance = rows[k, 0, :3], rows[k, 1, :3], rows[k, 2, :3], rows[k, 3, :3]
        x = t0 + t1 * (su * (1 - u[:, 1]))[:, None] + t2 * (su * u[:, 1])[:, None]
        nt = np.cross(t1, t2).astype(F32)
        area2 = np.maximum(np.sqrt(_dot(nt, nt)), F32(1e-30))
        side = (nt / area2[:, None]).astype(F32)
        side = np.where((_dot(nt, (p - x).astype(F32)) >= 0)[:, None], side, -side)
        x = offset_ray_origin(x.astype(F32), side)  # (lifted toward p: the shadow ray ends short of it)
        dv = (x - p).astype(F32)
        d2 = _dot(dv, dv)
        dist = np.sqrt(d2)
        lv = (dv / dist[:, None]).astype(F32)
        cos_l = np.abs(_dot(lv, nt)) / area2
        e = radiance * (cos_l * rows[k, 1, 3] / (d2 * np.maximum(pt, F32(1e-30))))[:, None]
        return lv, dist, e.astype(F32), (pt > 0) & (cos_l > 0) & np.ones(n, bool)

    def _direct(self, s, v, roughness, bounce=-1, bounces=0):
        """direct_light: at a bounce or a mirror ray's hit (``bounce`` >= 0) one shadow ray per light, point
        ``bounce`` of a pattern of ``bounces``."""
        n = len(s["p"])
        D = np.zeros((n, 3), F32)
        S = np.zeros(n, F32)
        for i in range(self.light_entries):
            ns = self._light_points(i) if bounce < 0 else 1
            rot = pattern_rotation(self.s.seed, 16 + i)
            acc = np.zeros((n, 3), F32)
            spec, spec_all = np.zeros(n, F32), np.zeros(n, F32)
            seen = np.zeros(n, np.int32)
            for j in range(ns):
                point = pattern_point(j, ns, rot) if bounce < 0 else pattern_point(bounce, bounces, rot)
                u = np.broadcast_to(point, (n, 2)).astype(F32)
                lv, dist, ei, w, ok = self._light_point(i, s, v, roughness, u)
                spec_all += w
                if self.s.shadows:
                    idx = np.flatnonzero(ok)
                    o = offset_ray_origin(s["p"][idx], s["ng"][idx])
                    reach = dist[idx] * F32(0.9999) - _dot((o - s["p"][idx]).astype(F32), lv[idx])
                    occ = self._occluded(o, lv[idx], reach.astype(F32))
                    ok[idx[occ]] = False
                acc += np.where(ok[:, None], ei, 0)
                spec += np.where(ok, w, 0)
                seen += ok
            D += acc / (PI * F32(ns))
            if ns > 1:  # the ratio estimate (scene_lighting.glsl: direct_light)
                with np.errstate(divide="ignore", invalid="ignore"):
                    share = np.where(spec_all > 0, spec / spec_all, seen.astype(F32) / F32(ns)).astype(F32)
                S += self._unshadowed_specular(i, s, v, roughness, rot, max(SPECULAR_SAMPLES, ns)) * share
            else:
                S += spec
        return D, S

    def _light_points(self, i):
        """scene_lighting.glsl light_samples: the points (shadow rays) of light i at a camera ray's surface."""
        soft = int(self.lights[i, 0, 3]) >= LIGHT_AREA_RECT or self.lights[i, 2, 3] > 0
        return self.s.light_samples if soft else 1

    def _light_point(self, i, s, v, roughness, u):
        """scene_lighting.glsl light_point at points ``u`` of light i: direction, distance, the diffuse's
        irradiance (where ``ok``), the specular (0 where not ``ok``) and ``ok``, whether it reaches either."""
        lv, dist, e, ok = self._light_sample(i, s["p"], u)
        cos_d, cos_s = _dot(s["n"], lv), _dot(s["ns"], lv)  # (the diffuse's normal and the lobe's)
        ok = ok & ((cos_d > 0) | (cos_s > 0)) & (_dot(s["ng"], lv) > 0)
        ei = e * np.maximum(cos_d, F32(0))[:, None]
        w = np.where(ok & (cos_s > 0), luminance(e * cos_s[:, None]) * specular_brdf(s["ns"], v, lv, roughness),
                     F32(0)).astype(F32)
        return lv, dist, ei, w, ok

    def _light_base(self, s, v, roughness):
        """scene_lighting.glsl light_base: the direct light of surfaces ``s`` as if no shadow ray were blocked
        (a soft light's diffuse over its points unrotated; a hard light's specular; a soft light's specular
        stays in the sample)."""
        n = len(s["p"])
        D = np.zeros((n, 3), F32)
        S = np.zeros(n, F32)
        for i in range(self.light_entries):
            ns = self._light_points(i)
            acc = np.zeros((n, 3), F32)
            for j in range(ns):
                u = np.broadcast_to(pattern_point(j, ns, np.zeros(2, F32)), (n, 2)).astype(F32)
                _, _, ei, w, ok = self._light_point(i, s, v, roughness, u)
                acc += np.where(ok[:, None], ei, F32(0))
                if ns == 1:
                    S += w
            D += acc / (PI * F32(ns))
        return D, S

    def light_base(self, width, height):
        """The light base (``_light_base``) under every output pixel centre, (height, width, 4) float32 (D rgb,
        S; 0 where no surface is): what the GLSL passes that find the surfaces store (scene_sampler.glsl:
        store_surface), and what the light filter adds to the values it weighs (core/denoise.py: denoise)."""
        y, x = np.mgrid[0:height, 0:width]
        o, d, hit = self._primary((x.ravel() + 0.5).astype(F32), (y.ravel() + 0.5).astype(F32))
        out = np.zeros((width * height, 4), F32)
        h = np.flatnonzero(hit["instance"] >= 0)
        if self.s.demultiplex and len(h):
            s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
            D, S = self._light_base(s, -d[h], self.mats[s["material"], 2, 1])
            out[h, :3], out[h, 3] = D, S
        return out.reshape(height, width, 4)

    def _unshadowed_specular(self, i, s, v, roughness, rot, points):
        """scene_lighting.glsl unshadowed_specular over ``points`` points."""
        n = len(s["p"])
        spec = np.zeros(n, F32)
        for m in range(points):
            u = np.broadcast_to(pattern_point(m, points, rot), (n, 2)).astype(F32)
            lv, _, e, ok = self._light_sample(i, s["p"], u)
            cos_s = _dot(s["ns"], lv)
            ok = ok & (cos_s > 0) & (_dot(s["ng"], lv) > 0)
            ei = e * cos_s[:, None]
            spec += np.where(ok, luminance(ei) * specular_brdf(s["ns"], v, lv, roughness), F32(0)).astype(F32)
        return (spec / F32(points)).astype(F32)

    def _world_radiance(self, d, lod):
        if self.maps is None:
            return np.broadcast_to(self.world, (len(d), 3)).astype(F32)
        return (self.world * self.maps.radiance((d @ self.world_matrix.T).astype(F32), lod)).astype(F32)

    def _world_diffuse_radiance(self, d):
        if self.maps is None:
            return self._world_radiance(d, 0.0)
        t = self.maps.radiance((d @ self.world_matrix.T).astype(F32), self.maps.diffuse_lod)
        return (self.world * self.maps.rest(t)).astype(F32)

    def _world_irradiance(self, n):
        if self.maps is None:
            return np.broadcast_to(self.world, (len(n), 3)).astype(F32)
        return (self.world * self.maps.irradiance_at(n)).astype(F32)

    def _mirror(self, s, d, base, metallic, roughness):
        """scene_lighting.glsl surface_mirror: (weight, mirror direction, ray origin, blurred world)."""
        nv = np.maximum(_dot(s["ns"], -d), F32(1e-4))
        specular = self.mats[s["material"]][:, 11, 2]
        weight = layer_reflectance(env_brdf(roughness, nv), roughness, base, metallic, specular)
        r = _reflect(d, s["ns"])
        into = _dot(r, s["ng"]) <= 0
        r[into] = _reflect(d[into], s["ng"][into])
        o = offset_ray_origin(s["p"], s["ng"])
        if self.maps is not None:
            look, lod = reflection_lookup(s["ns"], r, roughness, self.maps.width0, len(self.maps.levels))
            sky = self._world_radiance(look, lod)
        else:
            sky = self._world_radiance(r, np.zeros(len(d), F32))
        return weight, r, o, sky

    def _mirror_hit(self, s, d, o, r, roughness):
        """scene_lighting.glsl mirror_hit: the radiance the mirror rays of surfaces ``s`` seen along ``d``
        bring back, where they hit, the share of the lobe the hit stands for (1 below REFLECTION_SHARP, else
        :meth:`_lobe_blocked_share`; 0 where they escape) and how far away (0 where they escape)."""
        colour = np.zeros((len(o), 3), F32)
        found = np.zeros(len(o), bool)
        share = np.zeros(len(o), F32)
        dist = np.zeros(len(o), F32)
        hit = self._trace(o, r, 0.0, np.inf)
        h = np.flatnonzero(hit["instance"] >= 0)
        hit = {k: v[hit["instance"] >= 0] for k, v in hit.items()}
        if len(h):
            colour[h] = self._hit_light(self._surface(o[h], r[h], hit), r[h])
            found[h] = True
            dist[h] = hit["t"]
            share[h] = 1
            lobe = h[roughness[h] >= F32(REFLECTION_SHARP)]
            if len(lobe):
                share[lobe] = self._lobe_blocked_share({k: v[lobe] for k, v in s.items()}, d[lobe], roughness[lobe])
        return colour, found, share, dist

    def _hit_light(self, b, r):
        """scene_lighting.glsl hit_light: what surfaces ``b``, hit by rays along ``r``, send back along them
        (their diffuse and specular light of the lights and their world light, composited)."""
        m = self.mats[b["material"]]
        bm, br = m[:, 2, 0], m[:, 2, 1]
        D, S = self._direct(b, -r, br, bounce=0, bounces=1)
        D = D + self._world_irradiance(b["n"])
        layer = diffuse_layer(br, _dot(b["ns"], -r), m[:, 11, 2])
        base = self._base(b, m)
        return ((base * layer[:, None]) * (1 - bm)[:, None] * D + layer_f0(base, bm, m[:, 11, 2])
                * np.maximum(S, 0)[:, None] + m[:, 1, :3])

    def _transmitted_light(self, s, d):
        """scene_lighting.glsl transmitted_light: (n, 3) the light through transmitting surfaces ``s`` seen
        along ``d`` (refracted in; inside, tinted at every side met and refracted out, or reflected on
        where it cannot, dark after TRANSMIT_INSIDE sides; a sheet's ray goes on refracted), before their
        tint and share at ``s``."""
        ior = self.mats[s["material"], 12, 1]
        o = offset_ray_origin(s["p"], -s["ng"])
        ray = _refract(d, s["ns"], (F32(1) / ior).astype(F32))
        straight = (_dot(ray, ray) == 0) | (_dot(ray, s["ng"]) >= 0)
        ray[straight] = d[straight]
        out = np.zeros((len(d), 3), F32)
        tint = np.ones((len(d), 3), F32)
        shade_o, shade_d = np.zeros_like(o), np.zeros_like(d)  # the rays out of the glass, whose hit brings
        shade = np.zeros(len(d), bool)  # its light
        active = np.arange(len(d))
        for k in range(TRANSMIT_INSIDE + 1):
            if not len(active):
                break
            hit = self._trace(o[active], ray[active], 0.0, np.inf)
            met = hit["instance"] >= 0
            gone = active[~met]
            out[gone] = tint[gone] * self._world_radiance(ray[gone], 0.0)
            h = active[met]
            if not len(h):
                break
            b = self._surface(o[h], ray[h], {key: v[met] for key, v in hit.items()})
            same = (b["instance"] == s["instance"][h]) & (b["material"] == s["material"][h])
            sheet = h[~same]  # a sheet's ray, on refracted: what it hit brings its light
            if len(sheet):
                out[sheet] = tint[sheet] * self._hit_light({key: v[~same] for key, v in b.items()}, ray[sheet])
            j = h[same]
            if k == TRANSMIT_INSIDE or not len(j):
                break  # (rows still inside stay dark)
            bf = {key: v[same] for key, v in b.items()}
            m = self.mats[bf["material"]]
            tint[j] = tint[j] * self._base(bf, m)[:, :3]
            out_ray = _refract(ray[j], bf["ns"], ior[j])
            leaves = _dot(out_ray, out_ray) > 0
            x = j[leaves]
            layer = diffuse_layer(m[leaves, 2, 1], _dot(bf["ns"][leaves], -ray[x]), m[leaves, 11, 2])
            tint[x] = tint[x] * layer[:, None]
            shade[x] = True
            shade_o[x] = offset_ray_origin(bf["p"][leaves], -bf["ng"][leaves])
            shade_d[x] = out_ray[leaves]
            r = j[~leaves]  # total internal reflection: on inside
            ray[r] = _reflect(ray[r], bf["ns"][~leaves])
            o[r] = offset_ray_origin(bf["p"][~leaves], bf["ng"][~leaves])
            active = r
        g = np.flatnonzero(shade)
        hit = self._trace(shade_o[g], shade_d[g], 0.0, np.inf)
        met = hit["instance"] >= 0
        out[g[~met]] = tint[g[~met]] * self._world_radiance(shade_d[g[~met]], 0.0)
        k = g[met]
        if len(k):
            b = self._surface(shade_o[k], shade_d[k], {key: v[met] for key, v in hit.items()})
            out[k] = tint[k] * self._hit_light(b, shade_d[k])
        return out

    def _transmission(self, s, d, base, m):
        """scene_lighting.glsl surface_transmission: what transmitting surfaces add to their composite."""
        out = np.zeros((len(d), 3), F32)
        share = m[:, 12, 0]
        t = np.flatnonzero(share > 0)
        if len(t):
            layer = diffuse_layer(m[t, 2, 1], _dot(s["ns"][t], -d[t]), m[t, 11, 2])
            light = self._transmitted_light({k: v[t] for k, v in s.items()}, d[t])
            out[t] = ((share[t] * layer)[:, None] * base[t] * light).astype(F32)
        return out

    def _lobe_blocked_share(self, s, d, roughness):
        """scene_lighting.glsl lobe_blocked_share: (n,) the share of the GGX lobes' directions (LOBE_RAYS
        of them, half-vectors at the pattern's points) above the surfaces that the scene blocks (1 where
        none is above)."""
        a = (roughness * roughness).astype(F32)
        t, b = basis(s["ns"])
        rot = pattern_rotation(self.s.seed, 4)
        o = offset_ray_origin(s["p"], s["ng"])
        blocked = np.zeros(len(d), F32)
        counted = np.zeros(len(d), F32)
        for k in range(LOBE_RAYS):
            u = pattern_point(k, LOBE_RAYS, rot)
            ct = np.sqrt((F32(1) - u[0]) / (F32(1) + (a * a - F32(1)) * u[0])).astype(F32)
            st = np.sqrt(np.maximum(F32(1) - ct * ct, F32(0)))
            phi = F32(2) * PI * u[1]
            h = ((st * np.cos(phi))[:, None] * t + (st * np.sin(phi))[:, None] * b + ct[:, None] * s["ns"]).astype(F32)
            ray = (d - F32(2) * _dot(h, d)[:, None] * h).astype(F32)
            up = np.flatnonzero((_dot(ray, s["ng"]) > 0) & (_dot(ray, s["ns"]) > 0))
            counted[up] += 1
            blocked[up[self._occluded(o[up], ray[up], np.inf)]] += 1
        return np.where(counted > 0, blocked / np.maximum(counted, F32(1)), F32(1)).astype(F32)

    def _reflection(self, s, d, base, metallic, roughness):
        """scene_lighting.glsl surface_reflection."""
        if not self.reflections:
            return np.zeros((len(d), 3), F32)
        weight, r, o, sky = self._mirror(s, d, base, metallic, roughness)
        out = (weight * sky).astype(F32)
        colour, found, share, _ = self._mirror_hit(s, d, o, r, roughness)
        part = share < 1
        colour[part] = colour[part] * share[part, None] + sky[part] * (1 - share[part])[:, None]
        out[found] = weight[found] * colour[found]
        return out

    def _indirect(self, s):
        n = len(s["p"])
        if self.mode == 0:
            return self._world_irradiance(s["n"])
        rot = pattern_rotation(self.s.seed, 1)
        seen = np.zeros((n, 3), F32)
        every = np.zeros((n, 3), F32)
        o = offset_ray_origin(s["p"], s["ng"])
        N = self.s.indirect_samples
        for k in range(N):
            d = cosine_direction(s["n"], np.broadcast_to(pattern_point(k, N, rot), (n, 2)).astype(F32))
            sky = self._world_diffuse_radiance(d)
            every += sky
            idx = np.flatnonzero(_dot(d, s["ng"]) > 0)
            occ = self._occluded(o[idx], d[idx], F32(self.s.ao_distance))
            free = idx[~occ]
            seen[free] += sky[free]
        ratio = np.divide(seen, every, out=np.zeros_like(seen), where=every > 0)
        return (self._world_irradiance(s["n"]) * ratio).astype(F32)

    def _primary(self, x, y):
        o, d, tmax = self.scene.camera.rays(x, y, self.origin)
        hit = self._trace(o, d, 0.0, tmax)
        return o, d, hit

    def _background(self, out, miss, d):
        if not self.scene.film_transparent:
            out[miss, :3] = self._world_radiance(d[miss], 0.0)
            out[miss, 3] = 1.0

    def _composite(self, s, d, m, light, pixels=None, world_reflection=False):
        """colour = albedo * D + F0 * S + reflection + emission (scene_surface.glsl: scene_compose; the albedo
        the base colour under the specular layer, diffuse_layer), the light
        D, S clamped at 0 (an extrapolated pixel at the frame's edge can overshoot below it); ``pixels``:
        the output pixels (x, y) of a final pass, whose reflections may come from the reflection grid;
        ``world_reflection``: the reflection is the blurred world in the mirror direction alone, and no light
        is transmitted (no ray)."""
        light = np.maximum(light, F32(0))
        base = self._base(s, m)
        metallic = m[:, 2, 0]
        if world_reflection:  # (no ray: neither a mirror ray nor a transmitted one)
            weight, _, _, sky = self._mirror(s, d, base, metallic, m[:, 2, 1])
            reflection = (weight * sky).astype(F32)
        else:
            reflection = (self._reflection(s, d, base, metallic, m[:, 2, 1]) if pixels is None else
                          self._pixel_reflections(pixels, s, d, base, metallic, m[:, 2, 1]))
            reflection = reflection + self._transmission(s, d, base, m)
        specular = m[:, 11, 2]
        layer = diffuse_layer(m[:, 2, 1], _dot(s["ns"], -d), specular) * (F32(1) - m[:, 12, 0])
        layer, metallic, specular = surface_shares(layer, metallic, specular)
        f0 = layer_f0(base, metallic, specular)
        c = base * layer[:, None] * (1 - metallic)[:, None] * light[:, :3] + f0 * light[:, 3:4] + reflection
        return c + m[:, 1, :3]

    def sample(self, x, y):
        """What the pyramid carries for camera rays through output positions (x, y): demultiplexed, their
        light less its base (scene_sampler.glsl: scene_sample)."""
        return self._sample(x, y, less_base=True)

    def light(self, x, y):
        """The light (D rgb, S) of camera rays through output positions (x, y), its base included: what a
        sample stands for once the final pass has added the base back."""
        return self._sample(x, y, less_base=False)

    def sample_level(self, x, y, level, first, threshold):
        """:meth:`sample` for the samples of a nested pyramid's ``level`` (core/sampler.py): the coarsest
        level's (``first``) record their indirect light, the finer levels' take it where
        scene_sampler.glsl's coarse_indirect does (at a threshold above 0)."""
        takes = self.s.takes_coarse(threshold)
        if first:
            shape = (level.height, level.width)
            self._coarse = None if not takes else {
                "spacing": F32(level.spacing), "value": np.zeros((*shape, 3), F32),
                "point": np.zeros((*shape, 3), F32), "id": np.full(shape, NONE, np.uint32),
                "normal": np.zeros((*shape, 3), F32)}
            return self._sample(x, y, less_base=True, record=takes)
        return self._sample(x, y, less_base=True, coarse=self._coarse if takes else None)

    def coarse_indirect(self, x, y, records):
        """Which samples at output positions (x, y) of a finer level take the coarsest level's indirect light
        (scene_sampler.glsl: coarse_indirect, in float32) from ``records`` (the dict :meth:`sample_level`
        keeps), and what they take: (taken, light (N, 3)); samples without a surface take nothing."""
        x, y = np.asarray(x, F32), np.asarray(y, F32)
        o, d, hit = self._primary(x, y)
        h = np.flatnonzero(hit["instance"] >= 0)
        taken, light = np.zeros(len(x), bool), np.zeros((len(x), 3), F32)
        if len(h):
            s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
            taken[h], light[h] = self._coarse_indirect(x[h], y[h], o[h], d[h], s, records)
        return taken, light

    def _coarse_indirect(self, x, y, o, d, s, records):
        radius = int(COARSE_DEFINES["COARSE_RADIUS"])
        plane, cos_n = F32(COARSE_DEFINES["COARSE_PLANE"]), F32(COARSE_DEFINES["COARSE_NORMAL_COS"])
        pos = np.stack([x, y], -1)
        ok = np.all(pos - np.floor(pos) == F32(0.5), -1)
        u = ((pos - F32(0.5)) / records["spacing"]).astype(F32)
        c = np.floor(u).astype(np.int64)
        f = (u - c).astype(F32)
        hgt, wid = records["id"].shape
        foot = self._footprint(pos, o, d, s["p"])
        ids = surface_ids(s["instance"], s["material"])
        light = np.zeros((len(x), 3), F32)
        total = np.zeros(len(x), F32)
        for dy in range(1 - radius, radius + 1):
            for dx in range(1 - radius, radius + 1):
                kx, ky = c[:, 0] + dx, c[:, 1] + dy
                inside = (kx >= 0) & (ky >= 0) & (kx < wid) & (ky < hgt)
                kx, ky = np.clip(kx, 0, wid - 1), np.clip(ky, 0, hgt - 1)
                on = (inside & (records["id"][ky, kx] == ids)
                      & (np.abs(_dot(records["point"][ky, kx] - s["p"], s["n"])) <= plane * foot)
                      & (_dot(records["normal"][ky, kx], s["n"]) >= cos_n))
                if 0 <= dx <= 1 and 0 <= dy <= 1:  # one of the four around the position
                    ok &= on | ~inside
                w = ((F32(1) - np.abs(F32(dx) - f[:, 0]) / F32(radius))
                     * (F32(1) - np.abs(F32(dy) - f[:, 1]) / F32(radius))).astype(F32)
                w = np.where(on, w, F32(0))
                light = (light + w[:, None] * records["value"][ky, kx]).astype(F32)
                total = (total + w).astype(F32)
        ok &= total > 0
        return ok, (light / np.where(total > 0, total, F32(1))[:, None]).astype(F32)

    def _footprint(self, pos, o, d, p):
        """One output pixel's footprint across the camera rays (o, d) through ``pos`` at the depth of points
        ``p`` (scene_sampler.glsl: pixel_footprint)."""
        o1, d1, _t = self.scene.camera.rays(pos[:, 0] + F32(1), pos[:, 1], self.origin)
        t = _dot(p - o, d)
        return np.sqrt(_dot(*(2 * [(o1 + d1 * t[:, None]) - (o + d * t[:, None])])))

    def _sample(self, x, y, less_base, record=False, coarse=None):
        """The samples at (x, y); ``record``: the coarsest level's, which record their indirect light in
        ``self._coarse``; ``coarse``: a finer level's, which take it from those records."""
        o, d, hit = self._primary(x, y)
        out = np.zeros((len(o), 4), F32)
        hitm = hit["instance"] >= 0
        if not self.s.demultiplex:
            self._background(out, ~hitm, d)
        h = np.flatnonzero(hitm)
        if len(h) == 0:
            return out
        s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
        roughness = self.mats[s["material"], 2, 1]
        D, S = self._direct(s, -d[h], roughness)
        if coarse is None:
            indirect = self._indirect(s)
        else:  # (traced only where the records' mean is not taken)
            taken, indirect = self._coarse_indirect(x[h], y[h], o[h], d[h], s, coarse)
            traced = np.flatnonzero(~taken)
            if len(traced):
                indirect[traced] = self._indirect({k: v[traced] for k, v in s.items()})
        if record:
            c = self._coarse
            q = np.rint((np.stack([x[h], y[h]], -1) - F32(0.5)) / c["spacing"]).astype(np.int64)
            c["value"][q[:, 1], q[:, 0]] = indirect
            c["point"][q[:, 1], q[:, 0]] = s["p"]
            c["id"][q[:, 1], q[:, 0]] = surface_ids(s["instance"], s["material"])
            c["normal"][q[:, 1], q[:, 0]] = s["n"].astype(np.float16).astype(F32)  # (an rgba16f image)
        D = D + indirect
        if self.s.demultiplex:
            if less_base:
                BD, BS = self._light_base(s, -d[h], roughness)
                D, S = D - BD, S - BS
            out[h, :3] = D
            out[h, 3] = S
        else:
            out[h, :3] = self._composite(s, d[h], self.mats[s["material"]], np.concatenate([D, S[:, None]], axis=1))
            out[h, 3] = 1.0
        return out

    def reuse_lookup(self, x, y, records, uniforms, defines):
        """Which record of the previous frame the samples at output positions (x, y) take
        (scene_sampler.glsl: reuse_lookup, in float32): ``records`` the previous frame's (value, point,
        normal) images (``FrameReuse.read(previous=True)`` and its normals), ``uniforms`` the ones the render
        ran with (``FrameReuse.uniforms``), ``defines`` the REUSE_ constants. Returns (taken, value with the
        age counted one more, point) per sample; samples without a surface take nothing."""
        value_in, point_in, normal_in = records
        u = {k: np.asarray(v, F32) for k, v in uniforms.items() if not isinstance(v, int)}
        proj = u["reuse_projection"].reshape(4, 4).T
        proj_now = u["reuse_projection_now"].reshape(4, 4).T
        radius, plane, cos_n = (F32(defines[k]) for k in ("REUSE_RADIUS_PX", "REUSE_PLANE", "REUSE_NORMAL_COS"))
        window, block_px = int(defines["REUSE_WINDOW"]), int(defines["REUSE_BLOCK"])
        x, y = np.asarray(x, F32), np.asarray(y, F32)
        n = len(x)
        taken = np.zeros(n, bool)
        value = np.zeros((n, 4), F32)
        point = np.zeros((n, 4), np.uint32)
        o, d, hit = self._primary(x, y)
        h = np.flatnonzero(hit["instance"] >= 0)
        if len(h) == 0 or uniforms["reuse_mode"] != 2:
            return taken, value, point
        s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
        ids = surface_ids(s["instance"], s["material"])
        pos = np.stack([x[h], y[h]], -1)
        lo = u["reuse_box_lo"].reshape(-1, 3)[: uniforms["reuse_box_count"]]
        hi = u["reuse_box_hi"].reshape(-1, 3)[: uniforms["reuse_box_count"]]

        def changed(q):
            return np.any(np.all(q[:, None] >= lo, -1) & np.all(q[:, None] <= hi, -1), -1) if len(lo) else \
                np.zeros(len(q), bool)

        def project(m, size, org, q):
            c = (np.concatenate([q, np.ones((len(q), 1), F32)], -1) @ m.T).astype(F32)
            return ((c[:, :2] / c[:, 3:4] * F32(0.5) + F32(0.5)) * size - org).astype(F32), c[:, 3] > 0

        block = pos.astype(np.uint32) // np.uint32(block_px)
        period = uniforms["reuse_period"]
        ok = ~changed(s["p"])
        if period > 0:
            turn = hash_u32(block[:, 0] ^ hash_u32(block[:, 1])) + np.uint32(uniforms["reuse_phase"])
            ok &= turn % np.uint32(period) != 0
        q, front = project(proj, u["reuse_frame_size"], u["reuse_window_origin"], s["p"])
        hgt, wid = value_in.shape[:2]
        ok &= front & (q[:, 0] > -window) & (q[:, 1] > -window) & (q[:, 0] < wid + window) & (q[:, 1] < hgt + window)
        cam = self.scene.camera
        foot = self._footprint(pos, o[h], d[h], s["p"])
        best = np.full(len(h), radius * radius, F32)
        held = np.zeros(len(h), np.int64)
        q0 = np.floor(q).astype(np.int64)
        size_now = np.asarray(cam.full_size, F32)
        org_now = np.asarray(cam.window[:2], F32)
        for dy in range(-window, window + 1):
            for dx in range(-window, window + 1):
                kx, ky = q0[:, 0] + dx, q0[:, 1] + dy
                inside = ok & (kx >= 0) & (ky >= 0) & (kx < wid) & (ky < hgt)
                kx, ky = np.clip(kx, 0, wid - 1), np.clip(ky, 0, hgt - 1)
                v, r, nr = value_in[ky, kx], point_in[ky, kx], normal_in[ky, kx, :3].astype(F32)
                held += inside & (v[:, 3] >= 0)
                rp = (r[:, :3].view(F32) + u["reuse_shift"]).astype(F32)
                seen, front = project(proj_now, size_now, org_now, rp)
                dq = seen - pos
                d2 = _dot(dq, dq)
                good = (inside & (v[:, 3] >= 0) & (v[:, 3] < u["reuse_max_age"]) & (r[:, 3] == ids) & front
                        & (d2 < best) & (np.abs(_dot(rp - s["p"], s["n"])) <= plane * foot) & ~changed(rp)
                        & (_dot(nr, s["n"]) >= cos_n))
                best[good] = d2[good]
                value[h[good]] = v[good]
                point[h[good], :3] = rp[good].view(np.uint32)
                point[h[good], 3] = ids[good]
                taken[h[good]] = True
        spacing = np.sqrt(F32((2 * window + 1) ** 2) / np.maximum(held, 1).astype(F32)).astype(F32)
        taken[h] &= best <= spacing * spacing
        value[~taken] = 0
        point[~taken] = 0
        value[taken, 3] += 1
        return taken, value, point

    def guide(self, width, height):
        """The geometry guide of every output pixel (scene_sampler.glsl: pyramid_guide; core/guide.py)."""
        y, x = np.mgrid[0:height, 0:width]
        o, d, hit = self._primary((x.ravel() + 0.5).astype(F32), (y.ravel() + 0.5).astype(F32))
        h = np.flatnonzero(hit["instance"] >= 0)
        out = np.zeros((len(o), 4), np.uint32)
        out[:, 0] = NONE
        if len(h):
            out[h] = self._surface_guide(self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()}))
        return out.reshape(height, width, 4)

    def _surface_guide(self, s):
        """The guide texels of surfaces ``s`` (scene_sampler.glsl: surface_guide)."""
        r = (s["p"] - self.s.camera_offset()).astype(F32)
        return encode_guide(surface_ids(s["instance"], s["material"]), np.sqrt(_dot(r, r)), _dot(s["n"], r), s["n"])

    def _reflection_grid(self):
        """The reflection grid of this view (gpu/reflection_grid.py; scene_sampler.glsl: reflection_anchor):
        (rows, columns, 4) the radiance the mirror rays of the rough surfaces at the anchors bring back times
        the share of the lobe that it stands for, and that share (0: the ray escaped to the world), after
        the grid's blur (gpu/reflection_grid.py: blur_grid), and (rows, columns, 4) guide texels (NONE but
        on rough surfaces)."""
        cam = self.scene.camera
        first, (gw, gh) = grid_range(cam.window, cam.full_size, GRID_SPACING)
        origin = window_origin(cam.window)
        gy, gx = np.mgrid[0:gh, 0:gw]
        px = GRID_SPACING * (gx.ravel() + first[0]) - origin[0]
        py = GRID_SPACING * (gy.ravel() + first[1]) - origin[1]
        o, d, hit = self._primary((px + 0.5).astype(F32), (py + 0.5).astype(F32))
        value = np.zeros((len(px), 4), F32)
        lobe = np.zeros((len(px), 4), F32)
        guide = np.zeros((len(px), 4), np.uint32)
        guide[:, 0] = NONE
        h = np.flatnonzero(hit["instance"] >= 0)
        if len(h):
            s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
            m = self.mats[s["material"]]
            rough = m[:, 2, 1] >= F32(REFLECTION_SHARP)
            r = h[rough]
            s = {k: v[rough] for k, v in s.items()}
            m = m[rough]
            _, ray, ro, _ = self._mirror(s, d[r], self._base(s, m), m[:, 2, 0], m[:, 2, 1])
            colour, _, share, dist = self._mirror_hit(s, d[r], ro, ray, m[:, 2, 1])
            value[r, :3] = colour * share[:, None]
            value[r, 3] = share
            guide[r] = self._surface_guide(s)
            o1, d1, _ = self.scene.camera.rays((px[r] + 1.5).astype(F32), (py[r] + 0.5).astype(F32), self.origin)
            lobe[r, 0] = m[:, 2, 1] * m[:, 2, 1]
            lobe[r, 1] = dist
            lobe[r, 2] = np.linalg.norm((o1 - o[r]).astype(F32), axis=-1)
            lobe[r, 3] = np.linalg.norm((d1 - d[r]).astype(F32), axis=-1)
        shape = (gh, gw, 4)
        guide = guide.reshape(shape)
        return blur_grid(value.reshape(shape), guide, lobe.reshape(shape)), guide

    def _pixel_reflections(self, pixels, s, d, base, metallic, roughness):
        """The reflections at output pixels ``pixels`` ((n, 2) x, y) of surfaces ``s`` (scene_sampler.glsl:
        pixel_reflection): on rough surfaces what the mirror ray brings back is the weighted mean of the
        anchors' around the pixel on its surface (the reflection grid), where the sampler uses the grid and
        one is, the lobe's reflectance and the world the pixel's own; else traced."""
        if not self.s.uses_reflection_grid:
            return self._reflection(s, d, base, metallic, roughness)
        grid_value, grid_guide = self._reflection_grid()
        spacing = GRID_SPACING
        cam = self.scene.camera
        origin = window_origin(cam.window)
        f = np.asarray(pixels, np.int64) + origin
        offset = f % spacing
        g0 = f // spacing - np.asarray(grid_range(cam.window, cam.full_size, spacing)[0], np.int64)
        own = self._surface_guide(s)
        own_n = decode_normal(own[:, 3])
        total = np.zeros(len(f), F32)
        hits = np.zeros(len(f), F32)
        acc = np.zeros((len(f), 3), F32)
        for j in range(2):
            for i in range(2):
                active = (np.minimum(offset[:, 0], 1) >= i) & (np.minimum(offset[:, 1], 1) >= j)
                gx = np.minimum(g0[:, 0] + i, grid_value.shape[1] - 1)
                gy = np.minimum(g0[:, 1] + j, grid_value.shape[0] - 1)
                a = grid_guide[gy, gx]
                an = decode_normal(a[:, 3])
                c = (own_n[:, 0] * an[:, 0] + own_n[:, 1] * an[:, 1]) + own_n[:, 2] * an[:, 2]
                ok = active & same_surface_cos(own, a, c)
                w = ((spacing - offset[:, 0] if i == 0 else offset[:, 0])
                     * (spacing - offset[:, 1] if j == 0 else offset[:, 1])).astype(F32)
                v = grid_value[gy[ok], gx[ok]]
                acc[ok] += v[:, :3] * w[ok, None]
                hits[ok] += v[:, 3] * w[ok]
                total[ok] += w[ok]
        use = (roughness >= F32(REFLECTION_SHARP)) & (total > 0)
        traced = ~use  # the pixels that trace their own mirror ray
        out = np.zeros((len(d), 3), F32)
        if use.any():
            weight, _, _, sky = self._mirror({k: v[use] for k, v in s.items()}, d[use], base[use],
                                             metallic[use], roughness[use])
            hit = (acc[use] + (total[use] - hits[use])[:, None] * sky) / total[use, None]
            out[use] = weight * hit
        if traced.any():
            out[traced] = self._reflection({k: v[traced] for k, v in s.items()}, d[traced], base[traced],
                                           metallic[traced], roughness[traced])
        return out

    def final(self, image):
        if not self.s.demultiplex:
            return image.copy()  # the pyramid carried the colour itself
        hgt, wid = image.shape[:2]
        y, x = np.mgrid[0:hgt, 0:wid]
        xs = (x.ravel() + 0.5).astype(F32)
        ys = (y.ravel() + 0.5).astype(F32)
        out = self._final_at(xs, ys, np.stack([x.ravel(), y.ravel()], -1), image.reshape(-1, 4))
        out = out.reshape(hgt, wid, 4)
        if self.s.antialiases:
            self._antialias(out, self.guide(wid, hgt), image)
        return out

    def _own_colour(self, s, d, value):
        """scene_sampler.glsl outline_own_colour: surfaces ``s`` seen along ``d`` with their own base colour,
        light base and emission, the light less its base ``value`` of their outline pixels, and the blurred
        world in their mirror direction."""
        m = self.mats[s["material"]]
        BD, BS = self._light_base(s, -d, m[:, 2, 1])
        light = value + np.concatenate([BD, BS[:, None]], axis=1)
        out = np.ones((len(d), 4), F32)
        out[:, :3] = self._composite(s, d, m, light, world_reflection=True)
        return out

    def _final_at(self, xs, ys, pixels, value):
        """The composite of camera rays through output positions (xs, ys) of output pixels ``pixels``
        ((n, 2) x, y) with the light ``value`` of each."""
        o, d, hit = self._primary(xs, ys)
        out = np.zeros((len(xs), 4), F32)
        hitm = hit["instance"] >= 0
        self._background(out, ~hitm, d)
        h = np.flatnonzero(hitm)
        if len(h):
            s = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
            BD, BS = self._light_base(s, -d[h], self.mats[s["material"], 2, 1])
            light = value[h] + np.concatenate([BD, BS[:, None]], axis=1)  # (the base added back)
            out[h, :3] = self._composite(s, d[h], self.mats[s["material"]], light, pixels[h])
            out[h, 3] = 1.0
        return out

    def _antialias(self, out, guide, values):
        """Outline antialiasing of the final image ``out`` (h, w, 4) in place (pass_outline_list.glsl,
        scene_sampler.glsl: pyramid_antialias), from the geometry guide and the values ``values`` (h, w, 4)
        it was composited from."""
        pad = np.pad(guide, ((1, 1), (1, 1), (0, 0)), mode="edge")
        hgt, wid = guide.shape[:2]
        outline = np.zeros((hgt, wid), bool)
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            outline |= ~same_surface(guide, pad[1 + dy : 1 + dy + hgt, 1 + dx : 1 + dx + wid])
        before = out.copy()
        outline &= np.isfinite(before).all(axis=-1)
        y, x = np.nonzero(outline)
        if len(y) == 0:
            return
        own = guide[y, x]
        acc = before[y, x].astype(F32)
        n = np.ones(len(y), F32)
        for ox, oy in OUTLINE_OFFSETS:
            o, d, hit = self._primary((x + F32(0.5) + F32(ox)).astype(F32), (y + F32(0.5) + F32(oy)).astype(F32))
            c = np.full((len(y), 4), np.nan, F32)
            miss = hit["instance"] < 0
            c[miss] = 0.0
            self._background(c, miss, d)
            h = np.flatnonzero(~miss)
            if len(h):
                surf = self._surface(o[h], d[h], {k: v[h] for k, v in hit.items()})
                g = self._surface_guide(surf)
                mine = same_surface(own[h], g)
                c[h[mine]] = before[y[h[mine]], x[h[mine]]]
                # else the colour of the pixel of the 3x3 around on the hit's surface nearest its distance
                best = np.full(len(h), np.inf, F32)
                dist = g[:, 1].view(F32)
                for j in (-1, 0, 1):
                    for i in (-1, 0, 1):
                        qx = np.clip(x[h] + i, 0, wid - 1)
                        qy = np.clip(y[h] + j, 0, hgt - 1)
                        gq = guide[qy, qx]
                        gap = np.abs(gq[:, 1].view(F32) - dist)
                        take = ~mine & same_surface(gq, g) & (gap < best)
                        best[take] = gap[take]
                        c[h[take]] = before[qy[take], qx[take]]
                lost = ~mine & ~np.isfinite(best)  # no pixel around shows the hit's surface
                if lost.any():
                    c[h[lost]] = self._own_colour({k: v[lost] for k, v in surf.items()}, d[h[lost]],
                                                  values[y[h[lost]], x[h[lost]]])
            ok = np.isfinite(c).all(axis=-1)
            acc[ok] += c[ok]
            n[ok] += 1
        out[y, x] = acc / n[:, None]
