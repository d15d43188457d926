"""Scene BVH build time and ray rates: the GLSL tracer against Embree and Blender's BVHTree.

Per test scene (built in numpy: a closed subdivided sphere of ``--triangles`` triangles, a soup of random
triangles, many instanced copies of one mesh, and instanced copies 1e5 away from the origin):

- BVH build ms (``build_scene_bvh``, two-level: a BLAS per mesh and a TLAS);
- rays per second on primary rays (a pinhole camera, ``--width`` x ``--height``) and on incoherent
  ambient-occlusion rays (cosine-distributed over the hemisphere of each primary hit, any-hit queries up to
  ``--ao-distance`` times the scene size) for the GLSL tracer (``gpu/tracer.py``, timed from dispatch to
  ``ctx.finish()`` with the rays already uploaded), Embree (``embreex``, single-ray queries, the same rays in
  the same order, instances flattened to world triangles since embreex has no instancing) and a Python loop
  over ``mathutils.bvhtree.BVHTree.ray_cast`` (on a subset of the rays, in a ``bpy`` subprocess);
- the agreement of each tracer with Embree: the fraction of rays whose hit triangle differs and the largest
  relative difference of hit distances.

Speed is reported as a ratio against Embree measured in the same run (``speedup`` = Embree ms / tracer ms on
the same rays), beside the absolute rays per second and the GL renderer string.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..core.bvh import MeshGeometry, SceneGeometry, build_scene_bvh
from .common import (
    Progress,
    add_output_arguments,
    gl_renderer,
    markdown_table,
    pyplot,
    save_figure,
    timed_cpu,
    write_csv,
    write_json,
)

BENCH_NAME = "rays"
ROOT = Path(__file__).resolve().parents[1]
BVH_SCRIPT = ROOT / "tests" / "blender_scripts" / "bvh_raycast.py"
SCENES = ("sphere", "random", "instanced", "offset")
DEFAULT_FOV = math.radians(50.0)


# --------------------------------------------------------------------------------------------------
# Test scenes (numpy only; also used by tests/test_bvh.py and tests/test_tracer.py)
# --------------------------------------------------------------------------------------------------


def octasphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed unit sphere: an octahedron whose faces are cut into ``subdivisions``^2 triangles each,
    projected onto the sphere (8 n^2 triangles, every edge shared by exactly two, outward winding)."""
    n = int(subdivisions)
    if n < 1:
        raise ValueError(f"subdivisions must be at least 1, not {subdivisions}")
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    inside = i + j <= n
    ii, jj = i[inside], j[inside]
    index = -np.ones((n + 1, n + 1), np.int64)
    index[inside] = np.arange(int(inside.sum()))
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[:-1, 1:], index[1:, 1:]
    s = np.arange(n)[:, None] + np.arange(n)[None, :]
    face = np.concatenate([np.stack([a, b, c], -1)[s <= n - 1], np.stack([b, d, c], -1)[s <= n - 2]])
    verts, tris = [], []
    base = 0
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            for sz in (1.0, -1.0):
                k = n - ii - jj
                p = np.stack([ii * sx, jj * sy, k * sz], axis=1) / n
                p /= np.linalg.norm(p, axis=1, keepdims=True)
                t = face if sx * sy * sz > 0 else face[:, [0, 2, 1]]
                verts.append(p)
                tris.append(t + base)
                base += len(p)
    v = np.concatenate(verts)
    t = np.concatenate(tris)
    # Vertices on the octahedron's edges were made once per face: merge them (same formula, so equal
    # to far below the rounding grid).
    _, first, inverse = np.unique(np.round(v * 1e9).astype(np.int64), axis=0, return_index=True,
                                  return_inverse=True)
    v = v[first]
    t = inverse.reshape(-1)[t]
    return v.astype(np.float32), t.astype(np.int32)


def subdivisions_for(triangles: int) -> int:
    """The octasphere subdivision closest to ``triangles`` triangles."""
    return max(1, round(math.sqrt(triangles / 8)))


def random_triangles(count: int, *, seed: int = 1, size: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``count`` independent triangles of about ``size`` scattered in the cube [-1, 1]^3."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, (count, 1, 3))
    v = (centres + rng.normal(0.0, size, (count, 3, 3))).reshape(-1, 3)
    return v.astype(np.float32), np.arange(3 * count, dtype=np.int32).reshape(-1, 3)


def rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
                     [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
                     [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)]])


def instance_grid(count: int, *, seed: int = 2, spacing: float = 3.0, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``count`` object-to-world matrices on a square grid in the xy plane with random rotations and
    scales (0.5-1.2), centred on ``offset``."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(count))
    m = np.tile(np.eye(4), (count, 1, 1))
    for k in range(count):
        r = rotation(rng.normal(size=3), rng.uniform(0, 2 * math.pi)) * rng.uniform(0.5, 1.2)
        m[k, :3, :3] = r
    gx, gy = np.divmod(np.arange(count), side)
    m[:, 0, 3] = (gx - (side - 1) / 2) * spacing + offset[0]
    m[:, 1, 3] = (gy - (side - 1) / 2) * spacing + offset[1]
    m[:, 2, 3] = rng.uniform(-0.5, 0.5, count) + offset[2]
    return m


class Camera:
    """A pinhole camera: ``position`` (float64 world), looking at ``target``, vertical ``fov`` radians."""

    def __init__(self, position, target, fov=DEFAULT_FOV, up=(0.0, 0.0, 1.0)):
        self.position = np.asarray(position, np.float64)
        forward = np.asarray(target, np.float64) - self.position
        self.forward = forward / np.linalg.norm(forward)
        right = np.cross(self.forward, up)
        if np.linalg.norm(right) < 1e-9:
            right = np.cross(self.forward, (0.0, 1.0, 0.0))
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self.fov = fov

    def rays(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays through pixel centres, rows top to bottom: world origins (float64) and unit
        directions (float32)."""
        y, x = np.mgrid[0:height, 0:width]
        h = math.tan(self.fov / 2)
        px = ((x + 0.5) / width * 2 - 1) * h * width / height
        py = (1 - (y + 0.5) / height * 2) * h
        d = (self.forward + px[..., None] * self.right + py[..., None] * self.up).reshape(-1, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.position, d.shape).copy(), d.astype(np.float32)


def make_scene(name: str, *, triangles: int = 1_000_000) -> tuple[SceneGeometry, Camera, float]:
    """One of :data:`SCENES`: its geometry, a camera framing it and its size (for AO distances)."""
    if name == "sphere":
        v, t = octasphere(subdivisions_for(triangles))
        return SceneGeometry.single(v, t), Camera((0.6, -2.2, 1.0), (0, 0, 0)), 2.0
    if name == "random":
        v, t = random_triangles(max(1, triangles // 5))
        return SceneGeometry.single(v, t), Camera((0.3, -3.4, 0.8), (0, 0, 0)), 2.0
    if name in ("instanced", "offset"):
        offset = (1e5, -2e5, 5e4) if name == "offset" else (0.0, 0.0, 0.0)
        v, t = octasphere(16)  # 2048 triangles per copy
        count = 1024
        mats = instance_grid(count, offset=offset)
        span = math.ceil(math.sqrt(count)) * 3.0
        target = np.asarray(offset)
        cam = Camera(target + (0.15 * span, -0.75 * span, 0.3 * span), target)
        return SceneGeometry([MeshGeometry(v, t)], np.zeros(count, np.int32), mats), cam, span
    raise ValueError(f"unknown scene {name!r}; choose from {', '.join(SCENES)}")


def flatten(geometry: SceneGeometry, origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All instances as world triangles minus ``origin`` (float64 first): vertices (N, 3) float32,
    triangles (M, 3) int32, and the first flattened triangle of each instance (K + 1,)."""
    origin = np.asarray(origin, np.float64)
    verts, tris, firsts = [], [], [0]
    base = 0
    for k, mesh_index in enumerate(geometry.instance_mesh):
        mesh = geometry.meshes[mesh_index]
        m = geometry.instance_matrix[k]
        v = mesh.vertices.astype(np.float64) @ m[:3, :3].T + (m[:3, 3] - origin)
        verts.append(v.astype(np.float32))
        tris.append(mesh.triangles + base)
        base += len(v)
        firsts.append(firsts[-1] + mesh.triangle_count)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros(1, np.int64)
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32), np.asarray(firsts, np.int64)


def hit_normals(geometry: SceneGeometry, instance: np.ndarray, primitive: np.ndarray) -> np.ndarray:
    """World geometric normals (unit, float64) of hits given as (instance, original triangle)."""
    n = np.zeros((len(instance), 3))
    for k in np.unique(instance[instance >= 0]):
        sel = np.flatnonzero(instance == k)
        mesh = geometry.meshes[geometry.instance_mesh[k]]
        tri = mesh.vertices[mesh.triangles[primitive[sel]]].astype(np.float64)
        local = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        inv_t = np.linalg.inv(geometry.instance_matrix[k][:3, :3]).T
        n[sel] = local @ inv_t.T
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(length > 0, length, 1.0)


def ao_rays(origins, directions, t, normals, *, seed: int = 3):
    """One cosine-distributed hemisphere ray per hit (incoherent by construction): world origins lifted off
    the surface by a relative epsilon, unit directions. ``normals`` are flipped to face the camera ray."""
    rng = np.random.default_rng(seed)
    hit = np.isfinite(t)
    o = origins[hit] + directions[hit].astype(np.float64) * t[hit, None]
    n = normals[hit]
    n = np.where((np.sum(n * directions[hit], axis=1) > 0)[:, None], -n, n)
    u1, u2 = rng.random(len(o)), rng.random(len(o))
    r, phi = np.sqrt(u1), 2 * math.pi * u2
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))], axis=1)
    a = np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    tx = np.cross(n, a)
    tx /= np.linalg.norm(tx, axis=1, keepdims=True)
    ty = np.cross(n, tx)
    d = local[:, :1] * tx + local[:, 1:2] * ty + local[:, 2:] * n
    scale = np.maximum(np.abs(o).max(axis=1, keepdims=True), 1.0)
    o = o + n * (1e-5 * scale)
    return o, d.astype(np.float32)


def run_bvhtree(verts, tris, origins, directions, *, timeout: float = 600.0) -> dict:
    """``BVHTree.ray_cast`` over the rays in a ``bpy`` subprocess: t, polygon index, build and cast seconds."""
    with tempfile.TemporaryDirectory(prefix="pyramid-bvh-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, vertices=verts, triangles=tris, origins=origins, directions=directions)
        proc = subprocess.run([sys.executable, str(BVH_SCRIPT), str(src), str(dst)], capture_output=True,
                              text=True, timeout=timeout, check=False, cwd=tmp)
        if proc.returncode != 0 or not dst.is_file():
            raise RuntimeError(f"the BVHTree script failed ({proc.returncode}):\n{proc.stdout[-2000:]}"
                               f"{proc.stderr[-2000:]}")
        out = np.load(dst)
        return {k: out[k] for k in out.files}


# --------------------------------------------------------------------------------------------------
# The benchmark
# --------------------------------------------------------------------------------------------------


def add_arguments(parser):
    add_output_arguments(parser)
    parser.add_argument("--triangles", type=int, default=1_000_000,
                        help="triangles of the sphere scene (the random scene gets a fifth; default 1000000)")
    parser.add_argument("--scenes", default=",".join(SCENES), help=f"comma-separated subset of {','.join(SCENES)}")
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    parser.add_argument("--ao-distance", type=float, default=0.25, help="AO ray length, times the scene size")
    parser.add_argument("--bvhtree-rays", type=int, default=20000,
                        help="rays given to the BVHTree Python loop (a subset; 0 skips it)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per measurement (best kept)")


def _agreement(t_a, p_a, t_b, p_b) -> tuple[float, float]:
    """Fraction of rays whose hit triangle (or hit/miss) differs, and the largest relative t difference
    where both hit."""
    both = np.isfinite(t_a) & np.isfinite(t_b)
    differ = (np.isfinite(t_a) != np.isfinite(t_b)) | (both & (p_a != p_b))
    rel = np.abs(t_a[both] - t_b[both]) / np.maximum(np.abs(t_b[both]), 1e-30)
    return float(differ.mean()) if len(t_a) else 0.0, float(rel.max()) if rel.size else 0.0


def _scene_rows(name, args, progress) -> tuple[list[dict], dict]:
    from embreex import mesh_construction, rtcore_scene

    from ..gpu.tracer import GPUTracer

    geometry, camera, size = make_scene(name, triangles=args.triangles)
    origin = camera.position
    t0 = time.perf_counter()
    bvh = build_scene_bvh(geometry, origin=origin)
    build_ms = (time.perf_counter() - t0) * 1000.0
    stats = bvh.stats()
    progress.step(f"{name}: BVH built in {build_ms:.0f} ms")
    tracer = GPUTracer(bvh)
    o, d = camera.rays(args.width, args.height)

    # Primary rays: GLSL (closest hit). A first small dispatch compiles the kernels (llvmpipe compiles
    # a shader on its first dispatch), so the timed ones measure tracing alone.
    warm = tracer.upload_rays(o[:64], d[:64])
    tracer.dispatch(warm)
    tracer.dispatch(warm, any_hit=True)
    tracer.release_batch(warm)
    batch = tracer.upload_rays(o, d)
    _, glsl_ms, glsl_cpu = timed_cpu(lambda: tracer.dispatch(batch), args.repeats)
    hits = tracer.read(batch)
    tracer.release_batch(batch)
    progress.step(f"{name}: GLSL primary")

    # Embree on the same rays, camera-relative like the BVH (float32 world coordinates would lose
    # precision in the offset scene and make the comparison unfair to Embree).
    verts, tris, firsts = flatten(geometry, origin)
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, verts, tris)
    o_rel = (o - origin).astype(np.float32)
    t0 = time.perf_counter()
    scene.run(o_rel[:1], d[:1])  # commits (builds) the scene
    embree_build_ms = (time.perf_counter() - t0) * 1000.0
    _, embree_ms, embree_cpu = timed_cpu(lambda: scene.run(o_rel, d), args.repeats)
    e = scene.run(o_rel, d, output=1)
    e_prim = np.asarray(e["primID"], np.int64)
    e_t = np.where(e_prim >= 0, np.asarray(e["tfar"], np.float64), np.inf)
    e_inst = np.clip(np.searchsorted(firsts, e_prim, side="right") - 1, 0, None)
    e_local = np.where(e_prim >= 0, e_prim - firsts[e_inst], -1)
    e_key = np.where(e_prim >= 0, e_inst * (1 << 32) + e_local, -1)
    g_key = np.where(hits["instance"] >= 0, hits["instance"].astype(np.int64) * (1 << 32) + hits["primitive"], -1)
    g_differ, g_rel = _agreement(hits["t"].astype(np.float64), g_key, e_t, e_key)
    progress.step(f"{name}: Embree primary")

    # AO rays from the primary hits (any hit within the AO distance).
    normals = hit_normals(geometry, hits["instance"], hits["primitive"])
    ao_o, ao_d = ao_rays(o, d, hits["t"], normals)
    ao_tmax = args.ao_distance * size
    ao_batch = tracer.upload_rays(ao_o, ao_d, 0.0, ao_tmax)
    _, ao_glsl_ms, ao_glsl_cpu = timed_cpu(lambda: tracer.dispatch(ao_batch, any_hit=True), args.repeats)
    ao_glsl = tracer.read(ao_batch, any_hit=True)
    tracer.release_batch(ao_batch)
    ao_o_rel = (ao_o - origin).astype(np.float32)
    ao_dist = np.full(len(ao_o), ao_tmax, np.float32)
    occluded, ao_embree_ms, ao_embree_cpu = timed_cpu(
        lambda: scene.run(ao_o_rel, ao_d, dists=ao_dist, query="OCCLUDED"), args.repeats)
    ao_embree = np.asarray(occluded) >= 0
    ao_differ = float((ao_glsl != ao_embree).mean()) if len(ao_o) else 0.0
    progress.step(f"{name}: AO rays")

    common = {"scene": name, "triangles": stats["triangles"], "instances": stats["instances"],
              "build_ms": build_ms, "baseline": "embree"}
    n_primary, n_ao = len(o), len(ao_o)
    rows = [
        {**common, "tracer": "glsl", "rays": "primary", "count": n_primary, "ms": glsl_ms, "cpu_ms": glsl_cpu,
         "rays_per_s": n_primary / glsl_ms * 1e3, "baseline_ms": embree_ms, "speedup": embree_ms / glsl_ms,
         "differ_vs_embree": g_differ, "max_rel_t_vs_embree": g_rel},
        {**common, "tracer": "embree", "rays": "primary", "count": n_primary, "ms": embree_ms, "cpu_ms": embree_cpu,
         "rays_per_s": n_primary / embree_ms * 1e3, "baseline_ms": embree_ms, "speedup": 1.0,
         "differ_vs_embree": 0.0, "max_rel_t_vs_embree": 0.0, "embree_build_ms": embree_build_ms},
        {**common, "tracer": "glsl", "rays": "ao", "count": n_ao, "ms": ao_glsl_ms, "cpu_ms": ao_glsl_cpu,
         "rays_per_s": n_ao / ao_glsl_ms * 1e3 if n_ao else 0.0, "baseline_ms": ao_embree_ms,
         "speedup": ao_embree_ms / ao_glsl_ms if n_ao else 0.0, "differ_vs_embree": ao_differ},
        {**common, "tracer": "embree", "rays": "ao", "count": n_ao, "ms": ao_embree_ms, "cpu_ms": ao_embree_cpu,
         "rays_per_s": n_ao / ao_embree_ms * 1e3 if n_ao else 0.0, "baseline_ms": ao_embree_ms, "speedup": 1.0,
         "differ_vs_embree": 0.0},
    ]
    for r in rows:
        r["rays_per_cpu_s"] = r["count"] / r["cpu_ms"] * 1e3 if r["count"] and r["cpu_ms"] > 0 else 0.0
    if args.bvhtree_rays > 0:
        rng = np.random.default_rng(7)
        pick = np.sort(rng.choice(len(o), size=min(args.bvhtree_rays, len(o)), replace=False))
        bt = run_bvhtree(verts, tris, o_rel[pick], d[pick])
        bt_key = np.where(bt["index"] >= 0, np.clip(np.searchsorted(firsts, bt["index"], side="right") - 1, 0, None)
                          * (1 << 32) + bt["index"] - firsts[np.clip(np.searchsorted(firsts, bt["index"],
                                                                                      side="right") - 1, 0, None)], -1)
        b_differ, b_rel = _agreement(bt["t"], bt_key, e_t[pick], e_key[pick])
        cast_ms = float(bt["cast_s"]) * 1000.0
        # Embree and GLSL on the same subset, for a ratio on identical rays.
        rows.append({**common, "tracer": "bvhtree", "rays": "primary", "count": len(pick), "ms": cast_ms,
                     "cpu_ms": float(bt["cast_cpu_s"]) * 1000.0,
                     "rays_per_s": len(pick) / cast_ms * 1e3, "baseline_ms": embree_ms * len(pick) / n_primary,
                     "speedup": embree_ms * len(pick) / n_primary / cast_ms, "differ_vs_embree": b_differ,
                     "max_rel_t_vs_embree": b_rel, "bvhtree_build_ms": float(bt["build_s"]) * 1000.0})
        rows[-1]["rays_per_cpu_s"] = len(pick) / max(rows[-1]["cpu_ms"], 1e-9) * 1e3
        progress.step(f"{name}: BVHTree")
    else:
        progress.step(f"{name}: BVHTree skipped")
    tracer.release()
    info = {"scene": name, "stats": stats, "timings_ms": bvh.timings_ms, "camera": camera.position.tolist()}
    return rows, info


def run(args) -> int:
    names = [s.strip() for s in args.scenes.split(",") if s.strip()]
    for s in names:
        if s not in SCENES:
            raise SystemExit(f"unknown scene {s!r}; choose from {', '.join(SCENES)}")
    try:
        import embreex  # noqa: F401
    except ImportError as exc:
        raise SystemExit(f"bench rays needs the embreex package (a benchmark-only dependency): {exc}") from exc
    progress = Progress(5 * len(names), "bench rays")
    load_before = os.getloadavg()
    rows, scenes = [], []
    for s in names:
        r, info = _scene_rows(s, args, progress)
        rows += r
        scenes.append(info)
    glsl_primary = [r for r in rows if r["tracer"] == "glsl" and r["rays"] == "primary"]
    payload = {
        "bench": BENCH_NAME,
        "gl_renderer": gl_renderer(),
        "config": {"triangles": args.triangles, "width": args.width, "height": args.height,
                   "ao_distance": args.ao_distance, "bvhtree_rays": args.bvhtree_rays, "repeats": args.repeats},
        "rows": rows,
        "scenes": scenes,
        "load_average": {"before": list(load_before), "after": list(os.getloadavg()), "cpus": os.cpu_count()},
        "summary": {
            "largest_build_ms": max((r["build_ms"] for r in glsl_primary), default=0.0),
            "largest_triangles": max((r["triangles"] for r in glsl_primary), default=0),
            "primary_speedup_min": min((r["speedup"] for r in glsl_primary), default=0.0),
            "primary_at_least_embree": all(r["speedup"] >= 1.0 for r in glsl_primary),
        },
    }
    _print_table(rows)
    if args.json:
        write_json(args.json, payload)
    if args.report:
        _report(Path(args.report), payload)
    return 0


COLUMNS = [("scene", "scene", ""), ("triangles", "triangles", ""), ("build_ms", "BVH build ms", ".0f"),
           ("tracer", "tracer", ""), ("rays", "rays", ""), ("count", "count", ""), ("ms", "ms", ".1f"),
           ("cpu_ms", "CPU ms", ".0f"), ("rays_per_s", "rays/s", ".3g"), ("rays_per_cpu_s", "rays/CPU-s", ".3g"),
           ("speedup", "vs Embree", ".2f"), ("differ_vs_embree", "differ vs Embree", ".2e")]


def _print_table(rows):
    print(markdown_table(rows, COLUMNS))


def _report(folder: Path, payload: dict):
    from .common import atomic_write

    rows = payload["rows"]
    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "rays.csv", rows)
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, kind in zip(axes, ("primary", "ao"), strict=True):
        sub = [r for r in rows if r["rays"] == kind or (kind == "primary" and r["tracer"] == "bvhtree")]
        scenes = list(dict.fromkeys(r["scene"] for r in sub))
        tracers = [t for t in ("glsl", "embree", "bvhtree") if any(r["tracer"] == t for r in sub)]
        width = 0.8 / max(1, len(tracers))
        for k, tr in enumerate(tracers):
            vals = [next((r["rays_per_s"] for r in sub if r["scene"] == s and r["tracer"] == tr), 0.0)
                    for s in scenes]
            ax.bar(np.arange(len(scenes)) + k * width, vals, width, label=tr)
        ax.set_xticks(np.arange(len(scenes)) + width * (len(tracers) - 1) / 2, scenes)
        ax.set_yscale("log")
        ax.set_ylabel("rays per second")
        ax.set_title(f"{kind} rays")
        ax.legend()
    fig.suptitle(f"Scene BVH ray rates ({payload['gl_renderer']})", fontsize=9)
    save_figure(fig, folder / "rays.png")
    plt.close(fig)
    s = payload["summary"]
    text = [
        "# bench rays: scene BVH build and ray rates",
        "",
        f"GL renderer: `{payload['gl_renderer']}`. Configuration: `{payload['config']}`. Load average "
        f"(1, 5, 15 min) before and after: {payload['load_average']['before']}, "
        f"{payload['load_average']['after']} on {payload['load_average']['cpus']} CPUs (the machine is shared).",
        "",
        "GLSL ms: dispatch to `ctx.finish()` with the rays uploaded; Embree ms: `EmbreeScene.run` (single-ray "
        "queries, instances flattened); BVHTree: a Python loop over `ray_cast` on a subset of the primary rays. "
        "`vs Embree` = Embree ms / tracer ms on the same rays, in this run. CPU ms counts all threads of the "
        "process (llvmpipe runs a dispatch on up to one thread per CPU; embreex's queries are single-threaded), "
        "so CPU ms / ms is the number of cores a tracer actually got.",
        "",
        markdown_table(rows, COLUMNS),
        "",
        f"Largest scene: {s['largest_triangles']} triangles, BVH build {s['largest_build_ms']:.0f} ms. "
        f"Smallest GLSL/Embree primary-ray ratio: {s['primary_speedup_min']:.2f}.",
        "",
        "![ray rates](rays.png)",
        "",
    ]
    atomic_write(folder / "rays.md", "\n".join(text))
