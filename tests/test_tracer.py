"""The GLSL tracer (gpu/tracer.py, gpu_shaders/bvh_traverse.glsl) on llvmpipe: against the numpy
reference of the same arithmetic, watertightness, the shader-side helpers, and Blender's BVHTree.

Tolerances: GLSL and numpy run the same float32 operations (``precise``), so hit/miss and triangle must
agree except for ties (the other triangle is hit at the same distance to 1e-6), distances to 1e-6
relative. Against ``mathutils.bvhtree.BVHTree.ray_cast`` (its own float32 code): distances to 1e-4
relative, and every disagreement explained as a tie or an edge graze.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pyramid.bench.rays import flatten, instance_grid, make_scene, octasphere, random_triangles, rotation, run_bvhtree
from pyramid.core import bvh
from pyramid.core.bvh import MeshGeometry, SceneGeometry, build_scene_bvh, trace_reference


@pytest.fixture
def tracer_for(gl):
    made = []

    def make(scene):
        from pyramid.gpu.tracer import GPUTracer

        t = GPUTracer(scene, gl)
        made.append(t)
        return t

    yield make
    for t in made:
        t.release()


def scenes():
    """Small test scenes: (name, geometry, camera position, target)."""
    out = []
    v, t = octasphere(12)
    out.append(("sphere", SceneGeometry.single(v, t), (0.4, -3.0, 0.8), (0, 0, 0)))
    v, t = random_triangles(3000, size=0.08)
    out.append(("random", SceneGeometry.single(v, t), (0.2, -3.0, 0.5), (0, 0, 0)))
    v, t = octasphere(6)
    mats = instance_grid(16, spacing=2.5)
    out.append(("instanced", SceneGeometry([MeshGeometry(v, t)], np.zeros(16, np.int32), mats),
                (1.0, -12.0, 4.0), (0, 0, 0)))
    off = np.array([1.0e5, -2.0e5, 5.0e4])
    out.append(("offset", SceneGeometry([MeshGeometry(v, t)], np.zeros(16, np.int32),
                                        instance_grid(16, spacing=2.5, offset=off)),
                tuple(off + [1.0, -12.0, 4.0]), tuple(off)))
    return out


SCENES = scenes()


def camera_rays(cam, target, n, seed=0, spread=0.35):
    rng = np.random.default_rng(seed)
    cam = np.asarray(cam, np.float64)
    fwd = np.asarray(target, np.float64) - cam
    fwd /= np.linalg.norm(fwd)
    d = fwd + rng.uniform(-spread, spread, (n, 3))
    return np.tile(cam, (n, 1)), d / np.linalg.norm(d, axis=1, keepdims=True)


def assert_same_hits(a, b, scene, o, d, rel=1e-6):
    """a, b: trace dicts. Same hit/miss; same (instance, triangle) unless b's triangle is hit by the ray
    at a's distance too (a tie); distances equal to ``rel``."""
    ha, hb = np.isfinite(a["t"]), np.isfinite(b["t"])
    assert np.array_equal(ha, hb)
    np.testing.assert_allclose(a["t"][ha], b["t"][hb], rtol=rel)
    differ = np.flatnonzero(ha & ((a["instance"] != b["instance"]) | (a["primitive"] != b["primitive"])))
    for k in differ:  # each must be a tie: b's triangle at (nearly) the same distance
        t_b = hit_distance(scene, o[k], d[k], b["instance"][k], b["primitive"][k])
        assert abs(t_b - a["t"][k]) <= 1e-5 * a["t"][k]
    assert len(differ) <= max(2, 0.002 * ha.sum())
    return len(differ)


def hit_distance(scene, o, d, instance, primitive):
    """float64 distance at which the ray meets the plane of (instance, primitive), inside it or not."""
    geo = scene.geometry
    m = geo.instance_matrix[instance]
    mesh = geo.meshes[geo.instance_mesh[instance]]
    p = mesh.vertices[mesh.triangles[primitive]].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    n = np.cross(p[1] - p[0], p[2] - p[0])
    return float(np.dot(p[0] - o, n) / np.dot(d, n))


@pytest.mark.parametrize(("name", "geo", "cam", "target"), SCENES, ids=[s[0] for s in SCENES])
def test_glsl_matches_numpy_reference(tracer_for, name, geo, cam, target):
    scene = build_scene_bvh(geo, origin=cam)
    o, d = camera_rays(cam, target, 1500)
    gpu = tracer_for(scene).trace(o, d)
    ref = trace_reference(scene, o, d)
    assert np.isfinite(ref["t"]).mean() > 0.2
    assert_same_hits(gpu, ref, scene, o, d)
    both = np.isfinite(gpu["t"]) & (gpu["primitive"] == ref["primitive"])
    np.testing.assert_allclose(gpu["u"][both], ref["u"][both], atol=1e-6)
    np.testing.assert_allclose(gpu["v"][both], ref["v"][both], atol=1e-6)


@pytest.mark.parametrize(("name", "geo", "cam", "target"), SCENES[:3], ids=[s[0] for s in SCENES[:3]])
def test_occluded_matches_reference(tracer_for, name, geo, cam, target):
    scene = build_scene_bvh(geo, origin=cam)
    o, d = camera_rays(cam, target, 1000, seed=1)
    ref = trace_reference(scene, o, d)
    tracer = tracer_for(scene)
    finite = np.isfinite(ref["t"])
    # tmax just beyond / just before the closest hit
    tmax = np.where(finite, ref["t"] * 1.001, 10.0)
    assert np.array_equal(tracer.occluded(o, d, tmax), finite)
    tmax = np.where(finite, ref["t"] * 0.999, 10.0)
    assert not tracer.occluded(o, d, tmax)[finite].any()


def test_tmin_tmax(tracer_for):
    """tmin skips the front of a sphere (the back is hit); tmax before the front misses; both open."""
    v, t = octasphere(10)
    tracer = tracer_for(build_scene_bvh(SceneGeometry.single(v, t)))
    o = np.array([[0.0, 0.0, 3.0]] * 3)
    d = np.array([[0.0, 0.0, -1.0]] * 3)
    out = tracer.trace(o, d, tmin=np.array([0.0, 2.5, 0.0]), tmax=np.array([np.inf, np.inf, 1.9]))
    assert out["t"][0] == pytest.approx(2.0, abs=1e-6)
    assert out["t"][1] == pytest.approx(4.0, abs=1e-6)
    assert np.isinf(out["t"][2]) and out["instance"][2] == -1 and out["primitive"][2] == -1


def test_empty_scene_misses(tracer_for):
    geo = SceneGeometry([MeshGeometry(np.zeros((0, 3)), np.zeros((0, 3), np.int32))], [0], np.eye(4)[None])
    tracer = tracer_for(build_scene_bvh(geo))
    o, d = camera_rays((0, -3, 0), (0, 0, 0), 100)
    assert np.all(np.isinf(tracer.trace(o, d)["t"]))
    assert not tracer.occluded(o, d, 100.0).any()
    assert tracer.trace(np.zeros((0, 3)), np.zeros((0, 3)))["t"].shape == (0,)


@pytest.mark.parametrize("transform", ["identity", "rotated", "far"])
def test_watertight_shared_edges_and_vertices(tracer_for, transform):
    """Rays from inside a closed mesh aimed exactly at each of its vertices and edge midpoints (and from
    outside at the vertices) never miss, through instance transforms too."""
    v, t = octasphere(9)
    m = np.eye(4)
    if transform != "identity":
        m[:3, :3] = rotation([1.0, 2.0, 0.5], 0.9) * 1.7
        m[:3, 3] = [1e5, -3e4, 2e4] if transform == "far" else [0.3, -0.2, 0.1]
    geo = SceneGeometry([MeshGeometry(v, t)], [0], m[None])
    edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)
    local = np.concatenate([v.astype(np.float64), v[edges].astype(np.float64).mean(axis=1)])
    targets = local @ m[:3, :3].T + m[:3, 3]
    centre = m[:3, 3] + m[:3, :3] @ [0.05, -0.1, 0.02]
    scene = build_scene_bvh(geo, origin=centre)
    tracer = tracer_for(scene)
    inside = tracer.trace(np.tile(centre, (len(targets), 1)), targets - centre)
    assert np.isfinite(inside["t"]).all()
    outside = centre + (targets[:len(v)] - centre) * 3.0
    out = tracer.trace(outside, targets[:len(v)] - outside)
    assert np.isfinite(out["t"]).all()
    # from outside, the first hit is at (or, by rounding, a hair before) the targeted vertex
    assert np.all(out["t"] <= 1.0 + 1e-5)


def test_update_instances_on_gpu(tracer_for):
    v, t = octasphere(6)
    mats = instance_grid(8, spacing=2.5)
    geo = SceneGeometry([MeshGeometry(v, t)], np.zeros(8, np.int32), mats)
    tracer = tracer_for(build_scene_bvh(geo))
    moved = mats.copy()
    moved[:, :3, 3] *= 1.3
    moved[3, :3, :3] = rotation([0, 0, 1], 1.0) * 0.5
    changed = tracer.update_instances(moved, origin=(0.0, -10.0, 1.0))
    fresh = tracer_for(build_scene_bvh(SceneGeometry([MeshGeometry(v, t)], np.zeros(8, np.int32), moved),
                                       origin=(0.0, -10.0, 1.0)))
    assert isinstance(changed, bool)
    o, d = camera_rays((0.0, -10.0, 1.0), (0, 0, 0), 2000, spread=0.5)
    a, b = tracer.trace(o, d), fresh.trace(o, d)
    assert np.array_equal(a["t"], b["t"]) and np.array_equal(a["primitive"], b["primitive"])


def test_surface_helpers(tracer_for):
    """hit_geometric_normal (world space, winding-oriented, through a mirrored and scaled instance),
    instance_mesh and mesh_triangle_base + primitive as the GLSL returns them."""
    v0, t0 = octasphere(4)
    v1, t1 = random_triangles(50, size=0.3)
    mirror = np.diag([-1.0, 2.0, 1.0, 1.0])
    mirror[:3, 3] = [0.0, 4.0, 0.0]
    mats = np.stack([np.eye(4), mirror, np.eye(4)])
    mats[2, :3, 3] = [0.0, -4.0, 0.0]
    geo = SceneGeometry([MeshGeometry(v1, t1), MeshGeometry(v0, t0)], [1, 1, 0], mats)
    scene = build_scene_bvh(geo, origin=(3.0, 0.0, 0.5))
    tracer = tracer_for(scene)
    rng = np.random.default_rng(4)
    targets = rng.uniform(-1, 1, (3000, 3)) * [0.8, 5.0, 0.8]
    o = np.tile([3.0, 0.0, 0.5], (3000, 1))
    out = tracer.trace(o, targets - o, surface=True)
    hit = np.flatnonzero(np.isfinite(out["t"]))
    assert len(hit) > 500 and set(np.unique(out["instance"][hit])) == {0, 1, 2}
    inst, prim = out["instance"][hit], out["primitive"][hit]
    mesh = geo.instance_mesh[inst]
    assert np.array_equal(out["mesh"][hit], mesh)
    assert np.array_equal(out["attribute"][hit], scene.meshes[mesh, 0] + prim)
    for k, i, p in zip(hit, inst, prim, strict=True):
        m = geo.instance_matrix[i]
        mm = geo.meshes[geo.instance_mesh[i]]
        tri = mm.vertices[mm.triangles[p]].astype(np.float64)
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0]) @ np.linalg.inv(m[:3, :3])
        n /= np.linalg.norm(n)
        assert np.dot(out["normal"][k], n) > 1 - 1e-5


def test_offset_ray_origin_glsl_and_self_intersection(tracer_for):
    """offset_ray_origin matches its numpy reference bit for bit; secondary rays leaving a sphere from
    offset hit points (outward hemisphere) never hit the sphere again, near the origin or 1e4 away."""
    v, t = octasphere(12)
    for shift in (0.0, 1e4):
        m = np.eye(4)
        m[:3, 3] = shift
        geo = SceneGeometry([MeshGeometry(v, t)], [0], m[None])
        scene = build_scene_bvh(geo)  # origin at 0: hit points carry the magnitude of the shift
        tracer = tracer_for(scene)
        o, d = camera_rays(np.full(3, shift) + [0.2, -3.0, 0.4], np.full(3, shift), 4000, spread=0.25)
        out = tracer.trace(o, d, surface=True)
        hit = np.isfinite(out["t"])
        p = (o[hit] - scene.origin + out["t"][hit, None] * d[hit]).astype(np.float32)
        n = out["normal"][hit].astype(np.float32)
        gpu = tracer.offset_ray_origin(p, n)
        np.testing.assert_array_equal(gpu, bvh.offset_ray_origin(p, n))
        rng = np.random.default_rng(1)
        r = rng.normal(size=n.shape)
        r = np.where(np.sum(r * n, 1, keepdims=True) < 0, -r, r)  # outward hemisphere
        again = tracer.trace(gpu.astype(np.float64) + scene.origin, r)
        assert not np.isfinite(again["t"]).any()


def test_stack_size_define_and_bindings(tracer_for):
    v, t = octasphere(8)
    scene = build_scene_bvh(SceneGeometry.single(v, t))
    tracer = tracer_for(scene)
    defs = tracer.glsl_defines
    assert defs["BVH_STACK_SIZE"] == scene.stack_size >= 3
    assert defs["BVH_SINGLE_INSTANCE"] == 1
    assert defs["BVH_RECORD_IMAGE_UNIT"] == 8
    assert {defs["BVH_INSTANCE_BINDING"], defs["BVH_MESH_BINDING"], defs["BVH_TRIANGLE_INDEX_BINDING"]} <= set(
        range(4, 10))


# -- against Blender's BVHTree -----------------------------------------------------------------------


def explain_disagreements(ours, theirs_t, theirs_index, tris, firsts, o, d):
    """Classify each ray where the GLSL tracer and BVHTree disagree. Returns (counts, unexplained rays).

    - tie: both hit, different triangles, the same distance (1e-4 relative), and the ray meets both
      triangles there (float64 barycentrics within 1e-5 of the triangle): a shared edge or vertex, or
      coplanar overlap;
    - graze: the ray passes within 1e-5 (barycentric) of an edge of the triangle one of them hit first,
      and the other missed it (it hit nothing, or a triangle behind): the two float32 tests round the
      edge differently.
    """
    def bary(k, tri_index):
        p = tris[tri_index].astype(np.float64)
        e1, e2 = p[1] - p[0], p[2] - p[0]
        q = np.cross(d[k], e2)
        det = np.dot(e1, q)
        s = o[k] - p[0]
        u = np.dot(s, q) / det
        w = np.dot(d[k], np.cross(s, e1)) / det
        return min(u, w, 1 - u - w)

    ours_index = np.where(ours["instance"] >= 0, firsts[np.maximum(ours["instance"], 0)] + ours["primitive"], -1)
    h_ours, h_theirs = np.isfinite(ours["t"]), np.isfinite(theirs_t)
    counts = {"rays": len(o), "hits": int(h_ours.sum()), "agree": 0, "tie": 0, "graze": 0, "distance": 0}
    bad = []
    rel = np.full(len(o), np.inf)
    both = h_ours & h_theirs
    rel[both] = np.abs(ours["t"][both] - theirs_t[both]) / theirs_t[both]
    same = both & (ours_index == theirs_index)
    counts["max_rel_t"] = float(rel[same].max()) if same.any() else 0.0
    for k in range(len(o)):
        if h_ours[k] and h_theirs[k]:
            if ours_index[k] == theirs_index[k]:
                if rel[k] < 1e-4:
                    counts["agree"] += 1
                else:
                    counts["distance"] += 1
                    bad.append(k)
            elif rel[k] < 1e-4 and bary(k, ours_index[k]) > -1e-5 and bary(k, theirs_index[k]) > -1e-5:
                counts["tie"] += 1
            else:
                near, far = ((ours_index[k], theirs_index[k]) if ours["t"][k] < theirs_t[k]
                             else (theirs_index[k], ours_index[k]))
                if abs(bary(k, near)) < 1e-5 and bary(k, far) > -1e-5:
                    counts["graze"] += 1
                else:
                    bad.append(k)
        elif h_ours[k] != h_theirs[k]:
            hit_index = ours_index[k] if h_ours[k] else theirs_index[k]
            if abs(bary(k, hit_index)) < 1e-5:
                counts["graze"] += 1
            else:
                bad.append(k)
        else:
            counts["agree"] += 1
    return counts, bad


@pytest.mark.blender
@pytest.mark.parametrize("name", ["sphere", "random", "instanced", "offset"])
def test_agrees_with_blender_bvhtree(tracer_for, name):
    """At least 10,000 camera rays per scene: hit distance within 1e-4 relative of
    ``mathutils.bvhtree.BVHTree.ray_cast`` on the same triangles (flattened to camera-relative world
    coordinates in float64, as the engine's BVH sees them) and the same triangle, except ties and edge
    grazes, which are counted."""
    geo, camera, _ = make_scene(name, triangles=20000)
    if name in ("instanced", "offset"):  # an 8 x 8 grid (not 32 x 32) keeps BVHTree's build short
        target = np.array([1e5, -2e5, 5e4]) if name == "offset" else np.zeros(3)
        geo = SceneGeometry(geo.meshes, np.zeros(64, np.int32), instance_grid(64, offset=target))
        camera = type(camera)(target + (3.6, -18.0, 7.2), target)
    scene = build_scene_bvh(geo, origin=camera.position)
    o, d = camera.rays(128, 96)  # 12288 rays
    ours = tracer_for(scene).trace(o, d)
    verts, tris, firsts = flatten(geo, camera.position)
    o_rel = (o - camera.position).astype(np.float32)
    ref = run_bvhtree(verts, tris, o_rel, d, timeout=300)
    counts, bad = explain_disagreements(ours, ref["t"], ref["index"], verts[tris], firsts, o_rel.astype(np.float64),
                                        d.astype(np.float64))
    print(f"\n{name}: {counts}")
    assert counts["rays"] >= 10000
    assert np.isfinite(ours["t"]).mean() > 0.2
    assert not bad, f"unexplained disagreements at rays {bad[:10]} ({len(bad)} of {len(o)}): {counts}"
    assert counts["tie"] + counts["graze"] <= 0.005 * counts["rays"]
    assert math.isfinite(float(ref["cast_s"]))
