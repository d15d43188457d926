"""Blender's own BVH (``mathutils.bvhtree.BVHTree``) as the reference ray caster for the scene BVH.

Run in a fresh Python with ``bpy`` (bpy in the test process can interfere with other tests)::

    python bvh_raycast.py IN.npz OUT.npz [--time]

IN.npz holds ``vertices`` (N, 3) and ``triangles`` (M, 3) in one space (the caller flattens instances and
makes coordinates camera-relative), ``origins`` and ``directions`` (R, 3). OUT.npz gets ``t`` (distance in
units of each direction's length, inf on a miss), ``index`` (polygon index, -1 on a miss), ``build_s``
(BVHTree build), ``cast_s`` and ``cast_cpu_s`` (wall and CPU time of the Python loop over ``ray_cast``,
what ``bench rays`` reports).
"""

import sys
import time

import bpy  # noqa: F401  (mathutils comes with bpy)
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree


def main(argv):
    src, dst = argv[0], argv[1]
    data = np.load(src)
    verts = data["vertices"].astype(np.float64)
    tris = data["triangles"].astype(np.int64)
    origins = data["origins"].astype(np.float64)
    directions = data["directions"].astype(np.float64)
    t0 = time.perf_counter()
    tree = BVHTree.FromPolygons(verts.tolist(), tris.tolist(), all_triangles=True)
    build_s = time.perf_counter() - t0
    n = len(origins)
    t = np.full(n, np.inf)
    index = np.full(n, -1, np.int64)
    o_list = [Vector(o) for o in origins]
    d_list = [Vector(d) for d in directions]
    cast = tree.ray_cast
    t0, c0 = time.perf_counter(), time.process_time()
    hits = [cast(o, d) for o, d in zip(o_list, d_list, strict=True)]
    cast_s, cast_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    lengths = np.linalg.norm(directions, axis=1)
    for i, (_loc, _normal, idx, dist) in enumerate(hits):
        if idx is not None:
            # ray_cast normalises the direction: its distance is in world units.
            t[i] = dist / lengths[i]
            index[i] = idx
    np.savez(dst, t=t, index=index, build_s=build_s, cast_s=cast_s, cast_cpu_s=cast_cpu_s)


if __name__ == "__main__":
    main(sys.argv[1:])
