"""Export from Blender's evaluated depsgraph into :class:`~pyramid.scene.data.SceneData` (numpy).

Every object instance that evaluates to a mesh is taken: mesh objects with their modifiers, curves, text,
surfaces and metaballs (they arrive as evaluated meshes), geometry-nodes and particle instances, collection
instances; point clouds as one small sphere instanced per point (``point_matrices``) and curves (hair)
as tubes (``curve_tubes``); hidden and render-disabled objects are not in a render depsgraph at all. Each
distinct evaluated mesh is read once with bulk ``foreach_get`` into numpy and shared by all its instances
(the two-level BVH keeps one BLAS per mesh). Between frames of an animation a mesh whose evaluated
positions and topology did not change is taken from the previous frame's export (``ExportCache``), so its
BLAS is kept too.
"""

from __future__ import annotations

import time

import numpy as np

from .camera import border_window, export_camera, frame_size
from .data import MeshData, SceneData
from .lights import export_light
from .materials import TextureTable, export_material, export_world


class ExportCache:
    """Meshes of the previous export, by a key that is stable across frames, and the pixels of the images
    it read (see :class:`~pyramid.scene.materials.TextureTable`)."""

    def __init__(self):
        self.meshes: dict = {}  # stable key -> (fingerprint, MeshData)
        self.image_pixels: dict = {}  # (image name, ...) -> (state, pixels) of the file images it used
        self.world = None  # the previous export's World (its environment maps are kept while unchanged)


def _attribute(mesh, name, field, dtype, count, width=1):
    attr = mesh.attributes.get(name)
    if attr is None:
        return None
    buf = np.empty(count * width, dtype)
    attr.data.foreach_get(field, buf)
    return buf.reshape(count, width) if width > 1 else buf


POINT_RADIUS = 0.01  # a point cloud's point without a radius attribute (Blender's default)
POINT_SPHERE_LEVELS = 2  # each point of a point cloud is an icosphere of 20 x 4^levels triangles
MAX_POINTS = 1 << 20  # points read per point cloud (each is an instance of the sphere)


def icosphere(levels: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: (vertices (V, 3) float32, triangles (T, 3) int32, counter-clockwise outside),
    each of the icosahedron's 20 faces split into 4^levels."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
         (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
         (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.asarray(x, np.float64) / np.linalg.norm(x) for x in v]

    def mid(a, b, middle):
        key = (min(a, b), max(a, b))
        if key not in middle:
            m = verts[a] + verts[b]
            verts.append(m / np.linalg.norm(m))
            middle[key] = len(verts) - 1
        return middle[key]

    for _ in range(levels):
        middle: dict = {}
        split = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b, middle), mid(b, c, middle), mid(c, a, middle)
            split += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = split
    return np.asarray(verts, np.float32), np.asarray(f, np.int32)


def point_sphere(material: int) -> MeshData:
    """The mesh each point of a point cloud is an instance of: a smooth unit icosphere of ``material``."""
    verts, tris = icosphere(POINT_SPHERE_LEVELS)
    normals = np.take(verts, tris, axis=0)  # a unit sphere's normal is its position
    return MeshData(verts, tris, np.full(len(tris), material, np.int32), None, normals, "point sphere")


def point_matrices(pointcloud, matrix_world) -> tuple[np.ndarray, int]:
    """(P, 4, 4) float64: each point's sphere instance (its position, scaled by its radius) in world space,
    and how many points were left out (beyond MAX_POINTS, or without a positive finite radius)."""
    n = len(pointcloud.points)
    pos = _attribute(pointcloud, "position", "vector", np.float32, n, 3)
    if pos is None:
        return np.zeros((0, 4, 4)), n
    radius = _attribute(pointcloud, "radius", "value", np.float32, n)
    radius = np.full(n, POINT_RADIUS, np.float32) if radius is None else radius
    keep = np.isfinite(radius) & (radius > 0) & np.isfinite(pos).all(axis=1)
    keep[MAX_POINTS:] = False
    local = np.zeros((int(keep.sum()), 4, 4))
    r = radius[keep].astype(np.float64)
    local[:, 0, 0] = local[:, 1, 1] = local[:, 2, 2] = r
    local[:, :3, 3] = pos[keep]
    local[:, 3, 3] = 1.0
    return np.asarray(matrix_world, np.float64) @ local, n - len(local)


CURVE_RADIUS = 0.01  # a curves object's point without a radius attribute
TUBE_SIDES = 6  # each segment of a curve is a prism of this many sides around it
MAX_CURVE_SEGMENTS = 1 << 20  # segments read per curves object


CURVE_STEPS = 4  # a Catmull-Rom curve's segment between two points is drawn as this many straight pieces
CURVE_POLY = 1  # Blender's curve_type of a polyline (0 is Catmull-Rom, its default)


def _curve_segments(pos, radius, offsets, kinds):
    """The straight pieces (start, end, start radius, end radius) that stand for curves whose points are
    ``pos`` (P, 3) with curve c from ``offsets[c]`` to ``offsets[c + 1]``: polylines as they are, other
    curves (Catmull-Rom, as Blender's hair curves are by default; Bezier and NURBS through their control
    points) sampled CURVE_STEPS times per segment on the uniform Catmull-Rom spline through their points,
    whose ends repeat the end points. Radii are interpolated linearly along each segment."""
    n = len(pos)
    first = np.zeros(n, bool)
    first[offsets[:-1][offsets[:-1] < n]] = True
    last = np.zeros(n, bool)
    last[offsets[1:] - 1] = True
    start = np.nonzero(~last)[0]  # every point but a curve's last starts a segment
    curve = np.searchsorted(offsets, start, side="right") - 1
    poly = np.zeros(len(start), bool) if kinds is None else kinds[curve] == CURVE_POLY
    p1, p2 = pos[start], pos[start + 1]
    p0 = np.where(first[start][:, None], p1, pos[np.maximum(start - 1, 0)])
    p3 = np.where(last[start + 1][:, None], p2, pos[np.minimum(start + 2, n - 1)])
    r1, r2 = radius[start], radius[start + 1]
    steps = np.linspace(0.0, 1.0, CURVE_STEPS + 1)

    def spline(t):  # (S, 3) at parameter t of each segment (a polyline's: straight)
        t2, t3 = t * t, t * t * t
        cr = 0.5 * ((2 * p1) + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 + (3 * p1 - p0 - 3 * p2 + p3) * t3)
        return np.where(poly[:, None], p1 + (p2 - p1) * t, cr)

    points = np.stack([spline(t) for t in steps], 1)  # (S, steps + 1, 3)
    radii = r1[:, None] + (r2 - r1)[:, None] * steps[None]
    return (points[:, :-1].reshape(-1, 3), points[:, 1:].reshape(-1, 3), radii[:, :-1].ravel(),
            radii[:, 1:].ravel())


def curve_tubes(curves, material: int) -> tuple[MeshData | None, int]:
    """A curves object (hair) as one mesh of tubes: each straight piece of a curve (``_curve_segments``) a
    prism of TUBE_SIDES sides around it, its radius at each end the curve's there (smooth normals pointing
    out from the axis). Returns the mesh (None without pieces) and how many pieces were left out (beyond
    MAX_CURVE_SEGMENTS, or not finite)."""
    n = len(curves.points)
    pos = _attribute(curves, "position", "vector", np.float32, n, 3)
    offsets = np.empty(len(curves.curves) + 1, np.int32)
    curves.curve_offset_data.foreach_get("value", offsets)
    if pos is None or n < 2:
        return None, 0
    radius = _attribute(curves, "radius", "value", np.float32, n)
    radius = np.full(n, CURVE_RADIUS, np.float32) if radius is None else radius
    kinds = _attribute(curves, "curve_type", "value", np.int8, len(curves.curves))
    a, b, ra, rb = _curve_segments(pos.astype(np.float64), radius.astype(np.float64), offsets, kinds)
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    ok = (np.isfinite(a).all(1) & np.isfinite(b).all(1) & np.isfinite(ra) & np.isfinite(rb) & (length > 0)
          & (ra >= 0) & (rb >= 0))
    ok[MAX_CURVE_SEGMENTS:] = False
    left_out = len(a) - int(ok.sum())
    a, b, ra, rb, axis, length = a[ok], b[ok], ra[ok], rb[ok], axis[ok], length[ok]
    if not len(a):
        return None, left_out
    t = axis / length[:, None]
    helper = np.where(np.abs(t[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(t, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(t, u)
    ang = 2.0 * np.pi * np.arange(TUBE_SIDES) / TUBE_SIDES
    # A regular k-gon of circumradius R is 2 k R sin(pi / k) / pi wide on average over directions: R is
    # chosen so that the prism is as wide as the curve's diameter, seen from anywhere around it.
    widen = np.pi / (TUBE_SIDES * np.sin(np.pi / TUBE_SIDES))
    ring = widen * (np.cos(ang)[None, :, None] * u[:, None, :] + np.sin(ang)[None, :, None] * v[:, None, :])
    verts = np.concatenate([a[:, None] + ra[:, None, None] * ring, b[:, None] + rb[:, None, None] * ring], 1)
    k, segs = TUBE_SIDES, len(a)
    i = np.arange(k)
    j = (i + 1) % k
    quad = np.stack([np.stack([i, j, k + j], 1), np.stack([i, k + j, k + i], 1)], 1).reshape(-1, 3)  # (2k, 3)
    tris = (quad[None] + (2 * k * np.arange(segs))[:, None, None]).reshape(-1, 3)
    normal = np.concatenate([ring, ring], 1).reshape(-1, 3) / widen
    verts = verts.reshape(-1, 3)
    mesh = MeshData(verts.astype(np.float32), tris.astype(np.int32), np.full(len(tris), material, np.int32),
                    None, np.take(normal, tris, axis=0).astype(np.float32), curves.name)
    return mesh, left_out


def _triangulate(mesh, positions=None, corner_vert=None):
    """(corner indices (M, 3), polygon of each triangle (M,)) in Blender's loop-triangle order.

    Meshes of triangles and quads (almost all) are split in numpy exactly as Blender splits them, which is
    ~20x faster than reading ``loop_triangles`` through RNA: a quad a, b, c, d becomes a, b, c and a, c, d,
    unless that diagonal folds it (Blender's ``is_quad_flip_v3_first_third_fast``: the normals of a, b, c and
    of a, d, c point the same way), then a, b, d and b, c, d. N-gons use Blender's own triangulation.
    """
    npoly = len(mesh.polygons)
    nloop = len(mesh.loops)
    start = np.empty(npoly, np.int32)
    mesh.polygons.foreach_get("loop_start", start)
    size = np.diff(np.append(start, nloop)).astype(np.int32)
    if npoly and size.max() <= 4 and size.min() >= 3:
        ntri = size - 2
        poly = np.repeat(np.arange(npoly, dtype=np.int32), ntri)
        first = np.repeat(start, ntri)
        # k = 0 for the first triangle of a polygon, 1 for a quad's second.
        k = np.arange(len(poly), dtype=np.int32) - np.repeat(np.cumsum(ntri) - ntri, ntri)
        loops = np.stack([first, first + 1 + k, first + 2 + k], axis=1)
        quad = np.flatnonzero(size == 4)
        if len(quad) and positions is not None and corner_vert is not None:
            s0 = start[quad]
            v1, v2, v3, v4 = (positions[corner_vert[s0 + i]] for i in range(4))
            d13 = v3 - v1
            flip = (np.cross(v2 - v1, d13) * np.cross(v4 - v1, d13)).sum(-1, dtype=np.float32) > 0
            if flip.any():
                t0 = (np.cumsum(ntri) - ntri)[quad[flip]]  # the quad's first triangle
                s0 = s0[flip]
                loops[t0] = np.stack([s0, s0 + 1, s0 + 3], axis=1)
                loops[t0 + 1] = np.stack([s0 + 1, s0 + 2, s0 + 3], axis=1)
        return loops, poly
    mesh.calc_loop_triangles()
    nt = len(mesh.loop_triangles)
    loops = np.empty(nt * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", loops)
    poly = np.empty(nt, np.int32)
    mesh.loop_triangle_polygons.foreach_get("value", poly)
    return loops.reshape(nt, 3), poly


def _colour_attribute(mesh, name: str | None):
    """The colour attribute ``name`` of a mesh ("": its render default), or None."""
    if name is None:
        return None
    attrs = mesh.color_attributes
    attr = attrs.get(name) if name else None
    if attr is None and not name and len(attrs):
        index = getattr(attrs, "render_color_index", 0)
        attr = attrs[index if 0 <= index < len(attrs) else 0]
    return attr


def _colour_values(attr) -> np.ndarray:
    """(n, 4) float32 RGBA of a colour attribute (scene-linear for byte and float colours alike)."""
    buf = np.empty(len(attr.data) * 4, np.float32)
    attr.data.foreach_get("color", buf)
    return buf.reshape(-1, 4)


def _corner_colors(mesh, name: str | None, loops, tris):
    """(M, 3, 4) linear RGBA of the colour attribute ``name`` ("": the render default) at each triangle
    corner, or None when the mesh has no such attribute."""
    attr = _colour_attribute(mesh, name)
    if attr is None or attr.domain not in ("POINT", "CORNER"):
        return None
    return np.take(_colour_values(attr), tris if attr.domain == "POINT" else loops, axis=0)


def read_mesh(mesh, material_slots: tuple, color_name: str | None = None) -> MeshData:
    """One evaluated mesh as a :class:`MeshData`: triangles in Blender's loop-triangle order, corner
    normals (vertex normals where the mesh is smooth everywhere), active render UVs, materials.

    Everything is read through the attribute API (a raw copy) where Blender offers it; RNA collections of
    structs cost ~100 ns per element.
    """
    nv = len(mesh.vertices)
    nloop = len(mesh.loops)
    npoly = len(mesh.polygons)
    verts = _attribute(mesh, "position", "vector", np.float32, nv, 3)
    if verts is None:
        verts = np.empty(nv * 3, np.float32)
        mesh.vertices.foreach_get("co", verts)
        verts = verts.reshape(nv, 3)
    corner_vert = _attribute(mesh, ".corner_vert", "value", np.int32, nloop)
    if corner_vert is None:
        corner_vert = np.empty(nloop, np.int32)
        mesh.loops.foreach_get("vertex_index", corner_vert)
    loops, poly = _triangulate(mesh, verts, corner_vert)
    nt = len(loops)
    tris = np.take(corner_vert, loops)
    slots = np.asarray(material_slots or (0,), np.int32)
    poly_mat = _attribute(mesh, "material_index", "value", np.int32, npoly)
    mat = np.take(poly_mat, poly) if poly_mat is not None else np.zeros(nt, np.int32)
    material = slots[np.clip(mat, 0, len(slots) - 1)]
    uv = normals = None
    if nt:
        layer = mesh.uv_layers.active
        for candidate in mesh.uv_layers:
            if candidate.active_render:
                layer = candidate
        if layer is not None:
            corner_uv = _attribute(mesh, layer.name, "vector", np.float32, nloop, 2)
            if corner_uv is None:
                corner_uv = np.empty(nloop * 2, np.float32)
                layer.uv.foreach_get("vector", corner_uv)
                corner_uv = corner_uv.reshape(nloop, 2)
            uv = np.take(corner_uv, loops, axis=0)
        domain = mesh.normals_domain
        if domain == "POINT":
            vn = np.empty(nv * 3, np.float32)
            mesh.vertex_normals.foreach_get("vector", vn)
            normals = np.take(vn.reshape(nv, 3), tris, axis=0)
        elif domain == "CORNER":
            cn = np.empty(nloop * 3, np.float32)
            mesh.corner_normals.foreach_get("vector", cn)
            normals = np.take(cn.reshape(nloop, 3), loops, axis=0)
    colors = _corner_colors(mesh, color_name, loops, tris) if nt else None
    return MeshData(verts, tris.astype(np.int32), material.astype(np.int32), uv, normals, mesh.name, colors)


def _fingerprint(mesh, material_slots, color_name=None):
    """What an evaluated mesh's export depends on, read through fast attribute copies: positions,
    topology (corner vertices), per-face materials, the render UV map, sharpness and custom normals.
    Equal fingerprints mean the export would be equal, so the previous frame's can be kept."""
    nv, nloop, npoly = len(mesh.vertices), len(mesh.loops), len(mesh.polygons)
    verts = _attribute(mesh, "position", "vector", np.float32, nv, 3)
    if verts is None:
        verts = np.empty(nv * 3, np.float32)
        mesh.vertices.foreach_get("co", verts)
    arrays = [verts, _attribute(mesh, ".corner_vert", "value", np.int32, nloop),
              _attribute(mesh, "material_index", "value", np.int32, npoly),
              _attribute(mesh, "sharp_face", "value", bool, npoly),
              _attribute(mesh, "sharp_edge", "value", bool, len(mesh.edges))]
    uv_name = next((layer.name for layer in mesh.uv_layers if layer.active_render), None)
    if uv_name is not None:
        arrays.append(_attribute(mesh, uv_name, "vector", np.float32, nloop, 2))
    attr = _colour_attribute(mesh, color_name)
    if attr is not None:
        arrays.append(_colour_values(attr))
    custom = mesh.attributes.get("custom_normal")
    if custom is not None and custom.data_type == "INT16_2D" and custom.domain == "CORNER":
        arrays.append(_attribute(mesh, "custom_normal", "value", np.int16, nloop, 2))
    elif mesh.has_custom_normals:
        arrays.append(_UNCOMPARABLE)  # custom normals we cannot compare cheaply: never reuse
    return (nv, nloop, npoly, material_slots, mesh.normals_domain, uv_name, color_name), arrays


_UNCOMPARABLE = "uncomparable"


def _same(a, b) -> bool:
    if a[0] != b[0] or len(a[1]) != len(b[1]):
        return False
    for x, y in zip(a[1], b[1], strict=True):
        if isinstance(x, str) or isinstance(y, str) or (x is None) != (y is None):
            return False
        if x is not None and not np.array_equal(x, y):
            return False
    return True


def _object_materials(obj) -> list:
    """An evaluated object's materials: its slots' (object or data links), else its data's own."""
    return [slot.material for slot in obj.material_slots] or list(obj.data.materials)


def export_scene(depsgraph, *, cache: ExportCache | None = None, test_break=None,
                 size: tuple[int, int] | None = None, changed=None, with_camera: bool = True) -> SceneData:
    """Read the evaluated scene of ``depsgraph`` (a render depsgraph inside the engine).

    Parameters
    ----------
    depsgraph : bpy.types.Depsgraph
    cache : ExportCache, optional
        Meshes of the previous frame; unchanged ones are reused (and the cache is updated).
    test_break : callable, optional
        Checked every few hundred instances; when it returns True, :class:`ExportCancelled` is raised.
    size : (int, int), optional
        Frame size for the camera (default: the scene's resolution times percentage).
    changed : set of str, optional
        With ``cache``: names of the objects the depsgraph reported as changed in geometry since the export
        that filled the cache (the viewport's ``view_update``). Meshes of other objects are taken from the
        cache without being read or compared; None compares every mesh.
    with_camera : bool
        Export the scene camera (the viewport renders from its own view and skips it).

    Returns
    -------
    SceneData
        With ``camera`` None when the scene has none (the engine reports that).
    """
    t0 = time.perf_counter()
    scene = depsgraph.scene_eval
    textures = TextureTable(cache.image_pixels if cache is not None else None)
    materials = []
    material_index: dict = {}
    meshes: list[MeshData] = []
    mesh_of_pointer: dict = {}
    stable_count: dict = {}
    instance_mesh: list[int] = []
    matrices: list = []
    lights = []
    warnings = []
    notes: list[str] = []  # what the materials and the world use that is not evaluated
    slots_of: dict = {}
    sphere_of: dict = {}  # material -> the point-sphere mesh of point clouds with that material
    reused = 0
    new_cache = {}

    def colour_of(slots):
        """The colour attribute the mesh's materials read (the first that reads one), or None."""
        return next((materials[i].vertex_color for i in slots if materials[i].vertex_color is not None), None)

    def material_id(mat):
        key = mat.name if mat is not None else None
        idx = material_index.get(key)
        if idx is None:
            idx = len(materials)
            materials.append(export_material(mat, textures, notes))
            material_index[key] = idx
        return idx

    for k, inst in enumerate(depsgraph.object_instances):
        if test_break is not None and k % 256 == 0 and test_break():
            raise ExportCancelled("export cancelled")
        obj = inst.object
        otype = obj.type
        if otype == "LIGHT":
            light = export_light(obj.data, inst.matrix_world, obj.name)
            if light is not None:
                lights.append(light)
            continue
        if otype == "POINTCLOUD" and inst.show_self and obj.data is not None:
            material = material_id(next(iter(_object_materials(obj)), None))
            idx = sphere_of.get(material)
            if idx is None:
                idx = sphere_of[material] = len(meshes)
                meshes.append(point_sphere(material))
            spheres, left_out = point_matrices(obj.data, inst.matrix_world)
            if left_out:
                warnings.append(f"point cloud {obj.name!r}: {left_out} of its {len(obj.data.points)} points were "
                                f"left out (more than {MAX_POINTS}, or no positive finite radius or position)")
            instance_mesh.extend([idx] * len(spheres))
            matrices.extend(spheres)
            continue
        if otype == "CURVES" and inst.show_self and obj.data is not None:
            tubes, left_out = curve_tubes(obj.data, material_id(next(iter(_object_materials(obj)), None)))
            if left_out:
                warnings.append(f"curves {obj.name!r}: {left_out} segment(s) were left out (more than "
                                f"{MAX_CURVE_SEGMENTS}, or not finite)")
            if tubes is not None:
                instance_mesh.append(len(meshes))
                meshes.append(tubes)
                matrices.append(np.array(inst.matrix_world, dtype=np.float64))
            continue
        if otype != "MESH" or not inst.show_self:
            continue
        data = obj.data
        if data is None or len(data.polygons) == 0:
            continue
        owner = obj.original.as_pointer() if obj.original is not None else 0
        skey = (data.as_pointer(), owner)
        slots = slots_of.get(skey)
        if slots is None:
            slots = tuple(material_id(m) for m in _object_materials(obj)) or (material_id(None),)
            slots_of[skey] = slots
        mkey = (data.as_pointer(), slots)
        idx = mesh_of_pointer.get(mkey)
        if idx is None:
            # A key that survives the next frame's new depsgraph: names, and the order of appearance.
            base = (obj.original.name if obj.original is not None else obj.name, data.name, slots)
            n = stable_count.get(base, 0)
            stable_count[base] = n + 1
            stable = (*base, n)
            old = cache.meshes.get(stable) if cache is not None else None
            if old is not None and changed is not None and base[0] not in changed:
                fp, md = old  # the depsgraph says this object's geometry is as it was
                reused += 1
            elif cache is None:
                fp, md = None, read_mesh(data, slots, colour_of(slots))  # nothing to compare with or keep
            else:
                fp = _fingerprint(data, slots, colour_of(slots))
                if old is not None and _same(old[0], fp):
                    md = old[1]
                    reused += 1
                else:
                    md = read_mesh(data, slots, colour_of(slots))
            new_cache[stable] = (fp, md)
            idx = len(meshes)
            meshes.append(md)
            mesh_of_pointer[mkey] = idx
        instance_mesh.append(idx)
        matrices.append(np.array(inst.matrix_world, dtype=np.float64))

    world = export_world(scene.world, notes, textures)
    if world.sun is not None:
        lights.append(world.sun)
    if cache is not None:
        world.keep_maps_of(cache.world)
        cache.world = world
        cache.meshes = new_cache
        cache.image_pixels = textures.kept
    if not materials:
        material_id(None)
    bad = [i for i, m in enumerate(matrices) if not np.isfinite(m).all()]
    if bad:
        warnings.append(f"{len(bad)} object instance(s) with a non-finite transform were skipped")
        keep = np.setdiff1d(np.arange(len(matrices)), bad)
        instance_mesh = [instance_mesh[i] for i in keep]
        matrices = [matrices[i] for i in keep]
    width, height = size or frame_size(scene.render)
    camera = None
    if with_camera and scene.camera is not None:
        camera = export_camera(depsgraph, width, height, border_window(scene.render, width, height))
    warnings.extend(textures.warnings)
    warnings.extend(dict.fromkeys(notes))  # once each, in order
    data = SceneData(
        meshes=meshes,
        instance_mesh=np.asarray(instance_mesh, np.int32),
        instance_matrix=np.asarray(matrices, np.float64).reshape(-1, 4, 4),
        materials=materials,
        textures=textures.textures,
        lights=lights,
        world=world,
        camera=camera,
        film_transparent=bool(scene.render.film_transparent),
        warnings=warnings,
        reused_meshes=reused,
    )
    data.timings_ms["export"] = (time.perf_counter() - t0) * 1000.0
    return data


class ExportCancelled(RuntimeError):
    """The render was cancelled while the scene was being read."""
