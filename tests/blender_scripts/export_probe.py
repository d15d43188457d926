"""Build a scene with bpy and export it with the repository's scene/export.py (no engine); report numbers.

argv[1]: which scene ("kinds", "instances", "materials", "texture_cache", "lights", "camera")."""

import math
import sys
import tempfile
from pathlib import Path

import _common
import numpy as np

bpy = _common.start()
import _scenes  # noqa: E402
from mathutils import Vector  # noqa: E402

from pyramid.scene.export import ExportCache, export_scene  # noqa: E402

kind = sys.argv[1]
scene = bpy.context.scene
out = {}


def dump(data):
    return {
        "meshes": [{"name": m.name, "triangles": int(m.triangle_count), "uv": m.uv is not None,
                    "normals": m.normals is not None, "materials": sorted(set(m.material.tolist()))}
                   for m in data.meshes],
        "instance_mesh": data.instance_mesh.tolist(),
        "instance_matrix": data.instance_matrix.tolist(),
        "materials": [m.__dict__ for m in data.materials],
        "lights": [{k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in lt.__dict__.items()}
                   for lt in data.lights],
        "world": list(data.world.color),
        "triangles": data.triangle_count,
        "export_ms": data.timings_ms["export"],
        "warnings": list(data.warnings),
    }


def top_view(w, h, width):
    """A w x h frame looking straight down at the origin through an orthographic camera ``width`` wide."""
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    _scenes.camera(location=(0, 0, 5), rotation=(0, 0, 0), ortho=True).data.ortho_scale = width


def sun_alone(rotation):
    """A black world and a hard sun (energy 2) of ``rotation``: the only light, for shading checks."""
    scene.world = _scenes.world((0.0, 0.0, 0.0))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy, sun.data.angle = 2.0, 0.0
    sun.rotation_euler = rotation
    scene.collection.objects.link(sun)
    bpy.context.view_layer.update()
    return sun


def naive_render(data, w, h):
    """The Pyramid's naive render of exported ``data`` at w x h: (h, w, 4), rows bottom to top."""
    from pyramid.core.config import DEFAULT
    from pyramid.gpu.pyramid import GPUPyramid
    from pyramid.samplers.scene import SceneSampler

    sampler = SceneSampler(data)
    pyr = GPUPyramid(sampler, DEFAULT)
    img, _ = pyr.render_naive(w, h)
    pyr.release()
    sampler.release()
    return img


def cycles_render(samples: int = 1, denoise: bool = True):
    """The scene rendered by Cycles through pixel centres (``denoise``: with Cycles' default denoiser):
    (h, w, 4) float, rows bottom to top."""
    import tempfile

    import OpenImageIO as oiio

    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = denoise
    scene.cycles.filter_width = 0.01  # rays through the pixel centres, as the sampler's
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = str(Path(tempfile.mkdtemp()) / "cycles.exr")
    bpy.ops.render.render(write_still=True)
    return oiio.ImageBuf(scene.render.filepath).get_pixels(oiio.FLOAT)[::-1]


def cycles_diffuse_colour():
    """Cycles' Diffuse Color pass of the scene through pixel centres (1 sample): (h, w, 3), rows top to
    bottom (the base colour where metallic is 0)."""
    import tempfile

    import OpenImageIO as oiio

    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.filter_width = 0.01  # rays through the pixel centres, as the sampler's
    scene.view_layers[0].use_pass_diffuse_color = True
    _common.compat().set_multilayer_exr(scene.render.image_settings)
    scene.render.filepath = str(Path(tempfile.mkdtemp()) / "cycles.exr")
    bpy.ops.render.render(write_still=True)
    for part in range(oiio.ImageBuf(scene.render.filepath).nsubimages):  # 5.x writes one part per pass
        buf = oiio.ImageBuf(scene.render.filepath, part, 0)
        names = list(buf.spec().channelnames)
        picked = [i for i, n in enumerate(names) if ".DiffCol." in n or ".Diffuse Color." in n]  # 4.x, 5.x
        if picked:
            pixels = buf.get_pixels(oiio.FLOAT)  # rows top to bottom
            return np.stack([pixels[..., i] for i in picked[:3]], axis=-1)
    raise RuntimeError("Cycles wrote no Diffuse Color pass")


def cells_plane(w, h, seed):
    """A w x h frame looking straight down at a plane 2 wide, and an 8x8 float image of random colours
    (``seed``): (its pixels (8, 8, 4), rows bottom to top, the image)."""
    top_view(w, h, 2.0)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = np.random.default_rng(seed).uniform(0.05, 0.95, (8, 8, 3))
    image = bpy.data.images.new("Cells", 8, 8, float_buffer=True)
    image.pixels.foreach_set(px.ravel())
    return px, image


def coverage(w, h):
    """The scene as it is, on a transparent film under a grey world: (the export, its dump with the
    Pyramid's and Cycles' alpha at w x h, rows bottom to top)."""
    scene.world = _scenes.world((0.5, 0.5, 0.5))
    scene.render.film_transparent = True
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
    out["pyramid_alpha"] = naive_render(data, w, h)[..., 3].tolist()
    out["cycles_alpha"] = cycles_render()[..., 3].tolist()
    return data, out


def channel_math(nt, image, channel, operation, value):
    """In tree ``nt``: an Image Texture of ``image`` (Closest), a Separate Color of it, and a Math node
    ``operation`` of its ``channel`` output by ``value``: (the three nodes)."""
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = image, "Closest"
    sep = nt.nodes.new("ShaderNodeSeparateColor")
    nt.links.new(tex.outputs["Color"], sep.inputs["Color"])
    math_node = nt.nodes.new("ShaderNodeMath")
    math_node.operation = operation
    math_node.inputs[1].default_value = value
    nt.links.new(sep.outputs[channel], math_node.inputs[0])
    return tex, sep, math_node


def albedo(w, h):
    """The Pyramid's albedo of the scene as exported now (a naive render's Albedo pass): ((h, w, 3) rows top
    to bottom, the export)."""
    from pyramid.core.config import DEFAULT
    from pyramid.gpu.pyramid import GPUPyramid
    from pyramid.samplers.scene import SceneSampler

    data = export_scene(bpy.context.evaluated_depsgraph_get())
    sampler = SceneSampler(data)
    pyr = GPUPyramid(sampler, DEFAULT)
    pyr.render_naive(w, h)
    a, _ = sampler.read_aux()
    pyr.release()
    sampler.release()
    return a[::-1], data


if kind == "kinds":
    _scenes.camera()
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 0))
    bpy.context.object.modifiers.new("sub", "SUBSURF").levels = 2
    bpy.ops.curve.primitive_bezier_circle_add(location=(3, 0, 0))
    bpy.context.object.data.bevel_depth = 0.1
    bpy.ops.object.text_add(location=(-3, 0, 0))
    bpy.ops.surface.primitive_nurbs_surface_sphere_add(location=(0, 3, 0))
    bpy.ops.object.metaball_add(location=(0, -3, 0))
    bpy.ops.object.empty_add(location=(5, 5, 5))  # no geometry
    out = dump(export_scene(bpy.context.evaluated_depsgraph_get()))
    out["names"] = [m["name"] for m in out["meshes"]]
elif kind == "instances":
    _scenes.camera()
    # Geometry nodes: an ico sphere instanced on the 9 points of a 3x3 grid.
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=3, y_subdivisions=3, size=2, location=(0, -4, 0))
    g = bpy.context.object
    tree = bpy.data.node_groups.new("inst", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    iop, ico = tree.nodes.new("GeometryNodeInstanceOnPoints"), tree.nodes.new("GeometryNodeMeshIcoSphere")
    tree.links.new(gi.outputs[0], iop.inputs["Points"])
    tree.links.new(ico.outputs[0], iop.inputs["Instance"])
    tree.links.new(iop.outputs[0], go.inputs[0])
    g.modifiers.new("gn", "NODES").node_group = tree
    # A collection instance of a scaled cube, placed by an empty.
    coll = bpy.data.collections.new("C")
    cube = bpy.data.objects.new("InC", bpy.data.meshes.new("CubeMesh"))
    import bmesh

    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=1.0)
    bm.to_mesh(cube.data)
    bm.free()
    cube.location = (1.0, 0.0, 0.0)
    cube.scale = (2.0, 1.0, 1.0)
    coll.objects.link(cube)
    empty = bpy.data.objects.new("CI", None)
    empty.instance_type = "COLLECTION"
    empty.instance_collection = coll
    empty.location = (0.0, 5.0, 0.0)
    empty.rotation_euler = (0.0, 0.0, math.radians(90))
    scene.collection.objects.link(empty)
    # Particles: 7 copies of a monkey on a plane's surface.
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, -30))
    monkey = bpy.context.object
    bpy.ops.mesh.primitive_plane_add(size=4, location=(6, 0, 0))
    emitter = bpy.context.object
    psys = emitter.modifiers.new("p", "PARTICLE_SYSTEM").particle_system
    psys.settings.count = 7
    psys.settings.frame_end = 1
    psys.settings.render_type = "OBJECT"
    psys.settings.instance_object = monkey
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
    out["expected_ci_matrix"] = (np.array(empty.matrix_world) @ np.array(cube.matrix_world)).tolist()
    out["mesh_names"] = [m.name for m in data.meshes]
elif kind == "materials":
    _scenes.camera()
    img = bpy.data.images.new("Checker", 4, 2, alpha=True)
    px = np.zeros((2, 4, 4), np.float32)
    px[..., :3] = np.array([[0.0, 0.5, 1.0, 0.25]] * 2)[..., None]
    px[..., 3] = 0.5
    img.pixels.foreach_set(px.ravel())
    mat = _scenes.principled("Tex", (1, 1, 1), Metallic=0.25, Roughness=0.75)
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    emit = _scenes.principled("Glow", (0.1, 0.2, 0.3), **{"Emission Color": (1.0, 0.5, 0.25, 1.0),
                                                         "Emission Strength": 4.0, "Alpha": 0.3})
    other = bpy.data.materials.new("Held")
    nt2 = _common.compat().enable_nodes(other)
    held = nt2.nodes.new("ShaderNodeHoldout")
    nt2.links.new(held.outputs[0], nt2.nodes["Material Output"].inputs["Surface"])
    other.diffuse_color = (0.2, 0.9, 0.4, 1.0)
    # Nodes the engine does not evaluate: a Mix node into Base Color, a Normal Map into Normal, and an image
    # behind a Mapping node; each must be named in the export's warnings.
    mixed = _scenes.principled("Mixed", (0.5, 0.5, 0.5))
    nt3 = mixed.node_tree
    bsdf3 = nt3.nodes["Principled BSDF"]
    noise = nt3.nodes.new("ShaderNodeTexNoise")
    nt3.links.new(noise.outputs["Color"], bsdf3.inputs["Base Color"])
    nmap = nt3.nodes.new("ShaderNodeNormalMap")
    nt3.links.new(nmap.outputs["Normal"], bsdf3.inputs["Normal"])
    mapped = _scenes.principled("Mapped", (1, 1, 1))
    nt4 = mapped.node_tree
    tex4 = nt4.nodes.new("ShaderNodeTexImage")
    tex4.image = img
    mapping = nt4.nodes.new("ShaderNodeMapping")
    nt4.links.new(mapping.outputs["Vector"], tex4.inputs["Vector"])
    nt4.links.new(tex4.outputs["Color"], nt4.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.ops.mesh.primitive_cube_add()
    for m in (mat, emit, other, mixed, mapped):
        bpy.context.object.data.materials.append(m)
    faces = bpy.context.object.data.polygons
    mi = np.array([0, 0, 1, 1, 2, 3], np.int32)
    faces.foreach_set("material_index", mi)
    _scenes.world((0.2, 0.3, 0.4), 2.0)
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
    out["texture"] = data.textures[0].pixels.tolist() if data.textures else None
    out["texture_srgb"] = data.textures[0].srgb if data.textures else None
elif kind == "texture_cache":
    import tempfile

    _scenes.camera()
    img = bpy.data.images.new("Stone", 4, 2)
    img.pixels.foreach_set(np.linspace(0, 1, 32, dtype=np.float32))
    img.filepath_raw = str(Path(tempfile.mkdtemp()) / "stone.png")
    img.file_format = "PNG"
    img.save()  # a file image now, as a user's texture is
    mat = _scenes.principled("Tex", (1, 1, 1))
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.ops.mesh.primitive_cube_add()
    bpy.context.object.data.materials.append(mat)
    cache = ExportCache()
    exports = []
    for step in ("first", "again", "scaled", "painted", "painted again"):
        if step == "scaled":
            img.scale(8, 4)
            img.save()
        if step == "painted":
            img.pixels[0] = 0.5  # unsaved changes
        texture = export_scene(bpy.context.evaluated_depsgraph_get(), cache=cache).textures[0]
        exports.append(texture.pixels)
        if step == "again":
            cached_after_again = sorted(key[0] for key in cache.image_pixels)
    out = {"source": img.source, "dirty": img.is_dirty, "cached_after_again": cached_after_again,
           "cached_at_end": sorted(key[0] for key in cache.image_pixels), "srgb": texture.srgb,
           "same": [exports[i] is exports[i - 1] for i in range(1, len(exports))],
           "shapes": [list(e.shape) for e in exports],
           "equal_again": bool(np.array_equal(exports[0], exports[1])),
           "painted_value": float(exports[3][0, 0, 0])}
elif kind == "lights":
    _scenes.camera()
    for kind_, energy, extra in (("POINT", 100.0, {"shadow_soft_size": 0.25}), ("SUN", 3.0, {"angle": 0.1}),
                                 ("SPOT", 50.0, {"spot_size": math.radians(60), "spot_blend": 0.2}),
                                 ("AREA", 200.0, {"shape": "RECTANGLE", "size": 2.0, "size_y": 0.5})):
        bpy.ops.object.light_add(type=kind_, location=(1.0, 2.0, 3.0))
        lt = bpy.context.object
        lt.data.energy = energy
        lt.data.color = (1.0, 0.5, 0.25)
        for k, v in extra.items():
            setattr(lt.data, k, v)
        if kind_ == "AREA":
            lt.scale = (3.0, 1.0, 1.0)
    out = dump(export_scene(bpy.context.evaluated_depsgraph_get()))
elif kind == "camera":
    from bpy_extras.object_utils import world_to_camera_view

    results = []
    rng = np.random.default_rng(1)
    for spec in ({}, {"sensor_fit": "VERTICAL", "shift_x": 0.2, "shift_y": -0.1, "lens": 35.0},
                    {"ortho": True, "shift_x": 0.1}, {"sensor_fit": "HORIZONTAL", "clip_start": 0.5}):
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        variant = dict(spec)
        ortho = variant.pop("ortho", False)
        cam = _scenes.camera(location=(0.5, -6.0, 2.0), rotation=(math.radians(70), 0.0, math.radians(10)),
                             ortho=ortho, **variant)
        scene.render.resolution_x, scene.render.resolution_y = 160, 90
        scene.render.pixel_aspect_x = 1.0
        data = export_scene(bpy.context.evaluated_depsgraph_get())
        pts = rng.uniform(-2, 2, (50, 3)) + np.array([0.0, 0.0, 1.0])
        errs = []
        for p in pts:
            v = world_to_camera_view(scene, cam, __import__("mathutils").Vector(p))
            x, y = v.x * 160, v.y * 90
            o, d, length = data.camera.rays(np.array([x], np.float32), np.array([y], np.float32),
                                            data.camera.position)
            o = o[0] + data.camera.position
            # Distance from the point to the ray, relative to its distance along the ray.
            rel = p - o
            along = float(rel @ d[0])
            errs.append(float(np.linalg.norm(rel - along * d[0]) / max(along, 1e-9)))
        results.append({"variant": variant, "ortho": ortho, "max_rel_error": max(errs)})
    out = {"cameras": results}
elif kind == "triangulation":
    from pyramid.scene.export import read_mesh

    bpy.ops.mesh.primitive_monkey_add()  # triangles and quads: the numpy split
    monkey = bpy.context.object
    bpy.ops.mesh.primitive_circle_add(vertices=7, fill_type="NGON", location=(3, 0, 0))  # an n-gon: Blender's
    ngon = bpy.context.object
    res = {}
    for obj in (monkey, ngon):
        mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        md = read_mesh(mesh, (0,))
        mesh.calc_loop_triangles()
        ref = np.empty(len(mesh.loop_triangles) * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", ref)
        uv_ref = np.empty(len(mesh.loop_triangles) * 3, np.int32)
        mesh.loop_triangles.foreach_get("loops", uv_ref)
        corner_uv = np.empty(len(mesh.loops) * 2, np.float32)
        mesh.uv_layers.active.uv.foreach_get("vector", corner_uv)
        res[obj.name] = {"same_triangles": bool(np.array_equal(md.triangles.ravel(), ref)),
                         "same_uv": bool(np.array_equal(md.uv.reshape(-1, 2), corner_uv.reshape(-1, 2)[uv_ref])),
                         "triangles": int(md.triangle_count)}
    out = res
elif kind == "environment":
    # The world seen by the camera, Cycles against the exported world looked up by the scene sampler: an
    # Environment Texture (equirectangular, then mirror ball) behind a Mapping node's rotation.
    import tempfile

    from pyramid.core.config import DEFAULT
    from pyramid.gpu.pyramid import GPUPyramid
    from pyramid.samplers.scene import SceneSampler

    w, h = 48, 32
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    _scenes.camera(location=(0, 0, 0), rotation=(math.radians(70), 0, math.radians(35)), lens=12)
    iw, ih = 128, 64
    v, u = np.meshgrid((np.arange(ih) + 0.5) / ih, (np.arange(iw) + 0.5) / iw, indexing="ij")
    px = np.ones((ih, iw, 4), np.float32)
    px[..., 0] = 0.5 + 0.5 * np.sin(2 * np.pi * u)
    px[..., 1] = v
    px[..., 2] = 0.5 + 0.4 * np.cos(2 * np.pi * u) * v
    image = bpy.data.images.new("Env", iw, ih, float_buffer=True)
    image.pixels.foreach_set(px.ravel())
    world = bpy.data.worlds.new("EnvWorld")
    nt = _common.compat().enable_nodes(world)
    bg = nt.nodes["Background"]
    bg.inputs["Strength"].default_value = 1.5
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.3, -0.2, 0.9)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 4
    scene.cycles.filter_width = 0.01  # rays through the pixel centres, as the sampler's
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.film_transparent = False
    tmp = Path(tempfile.mkdtemp())
    for projection in ("EQUIRECTANGULAR", "MIRROR_BALL"):
        env.projection = projection
        scene.render.filepath = str(tmp / f"{projection}.exr")
        bpy.ops.render.render(write_still=True)
        cyc = bpy.data.images.load(scene.render.filepath)
        ref = np.empty(w * h * 4, np.float32)
        cyc.pixels.foreach_get(ref)
        data = export_scene(bpy.context.evaluated_depsgraph_get())
        sampler = SceneSampler(data, indirect="none")
        pyr = GPUPyramid(sampler, DEFAULT)
        img, _ = pyr.render_naive(w, h)
        pyr.release()
        sampler.release()
        out[projection] = {"cycles": ref.reshape(h, w, 4)[..., :3].tolist(), "pyramid": img[..., :3].tolist(),
                           "source": data.world.source, "warnings": list(data.warnings)}
elif kind == "node_graphs":
    # Materials that route and compute their values: a Principled BSDF inside a group inside a group, fed
    # through group inputs, reroutes and a muted node, with values from Math, Mix, Color Ramp, Invert and
    # Combine Color nodes; an image reaching Base Color through a group input.
    _scenes.camera()
    img = bpy.data.images.new("Grid", 2, 2)

    def group(name):
        tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
        tree.interface.new_socket("Colour", in_out="INPUT", socket_type="NodeSocketColor")
        tree.interface.new_socket("Rough", in_out="INPUT", socket_type="NodeSocketFloat")
        tree.interface.new_socket("BSDF", in_out="OUTPUT", socket_type="NodeSocketShader")
        return tree, tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")

    inner, gi, go = group("Inner")
    bsdf = inner.nodes.new("ShaderNodeBsdfPrincipled")
    reroute = inner.nodes.new("NodeReroute")
    inner.links.new(gi.outputs["Colour"], reroute.inputs[0])
    inner.links.new(reroute.outputs[0], bsdf.inputs["Base Color"])
    ramp = inner.nodes.new("ShaderNodeValToRGB")  # black to white: 0.25 gives grey 0.25
    ramp.inputs["Fac"].default_value = 0.25
    inner.links.new(ramp.outputs["Color"], bsdf.inputs["Metallic"])
    inner.links.new(gi.outputs["Rough"], bsdf.inputs["Roughness"])
    inner.links.new(bsdf.outputs[0], go.inputs["BSDF"])
    outer, gi2, go2 = group("Outer")
    node = outer.nodes.new("ShaderNodeGroup")
    node.node_tree = inner
    muted = outer.nodes.new("ShaderNodeInvert")  # muted: passes its Color input through
    muted.mute = True
    outer.links.new(gi2.outputs["Colour"], muted.inputs["Color"])
    outer.links.new(muted.outputs["Color"], node.inputs["Colour"])
    outer.links.new(gi2.outputs["Rough"], node.inputs["Rough"])
    outer.links.new(node.outputs["BSDF"], go2.inputs["BSDF"])

    from pyramid.bench.fidelity_corpus import bare_material

    def material(name, colour_node):
        mat, nt, _ = bare_material(name)
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = outer
        math_node = nt.nodes.new("ShaderNodeMath")
        math_node.operation = "MULTIPLY"
        math_node.inputs[0].default_value = 0.3
        math_node.inputs[1].default_value = 2.0
        nt.links.new(math_node.outputs[0], g.inputs["Rough"])
        nt.links.new(colour_node(nt), g.inputs["Colour"])
        nt.links.new(g.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])
        return mat

    def ident(sockets, identifier):
        return next(s for s in sockets if s.identifier == identifier)

    def mixed_colour(nt):
        mix = nt.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        mix.blend_type = "MULTIPLY"
        ident(mix.inputs, "Factor_Float").default_value = 1.0
        combine = nt.nodes.new("ShaderNodeCombineColor")
        combine.inputs["Red"].default_value, combine.inputs["Green"].default_value = 0.5, 1.0
        combine.inputs["Blue"].default_value = 0.25
        nt.links.new(combine.outputs["Color"], ident(mix.inputs, "A_Color"))
        inv = nt.nodes.new("ShaderNodeInvert")
        inv.inputs["Color"].default_value = (0.2, 0.2, 0.6, 1.0)
        nt.links.new(inv.outputs["Color"], ident(mix.inputs, "B_Color"))
        return ident(mix.outputs, "Result_Color")

    def image_colour(nt):
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = img
        uv = nt.nodes.new("ShaderNodeUVMap")
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
        return tex.outputs["Color"]

    bpy.ops.mesh.primitive_cube_add()
    for m in (material("Computed", mixed_colour), material("Imaged", image_colour)):
        bpy.context.object.data.materials.append(m)
    bpy.context.object.data.polygons.foreach_set("material_index", np.array([0, 0, 0, 1, 1, 1], np.int32))
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
elif kind == "shaders":
    # Materials whose surface is not one Principled BSDF: Mix and Add Shader over Diffuse, Glossy,
    # Transparent, Emission, Glass and Sheen shaders (see test_scene.py for what each should give).
    _scenes.camera()
    img = bpy.data.images.new("Leaf", 2, 2, alpha=True)

    from pyramid.bench.fidelity_corpus import bare_material, mix_shader
    from pyramid.bench.fidelity_corpus import shader_node as bsdf

    def shader_material(name, build):
        mat, nt, surface = bare_material(name)
        nt.links.new(build(nt), surface)
        return mat

    def mix(nt, a, b, fac=None):
        return mix_shader(nt, fac, a, b).outputs[0]

    def mix_const(nt):
        return mix(nt, bsdf(nt, "ShaderNodeBsdfDiffuse", Color=(1.0, 0.0, 0.0, 1.0)),
                   bsdf(nt, "ShaderNodeBsdfGlossy", Color=(0.0, 0.0, 1.0, 1.0), Roughness=0.2), 0.25)

    def cutout(nt):
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = img
        p = bsdf(nt, "ShaderNodeBsdfPrincipled")
        nt.links.new(tex.outputs["Color"], p.inputs["Base Color"])
        return mix(nt, bsdf(nt, "ShaderNodeBsdfTransparent"), p, tex.outputs["Alpha"])

    def glass(nt):
        return bsdf(nt, "ShaderNodeBsdfGlass", Roughness=0.0).outputs[0]

    def glow(nt):
        add = nt.nodes.new("ShaderNodeAddShader")
        nt.links.new(bsdf(nt, "ShaderNodeBsdfDiffuse", Color=(0.0, 1.0, 0.0, 1.0)).outputs[0], add.inputs[0])
        nt.links.new(bsdf(nt, "ShaderNodeEmission", Color=(1.0, 1.0, 1.0, 1.0), Strength=3.0).outputs[0],
                     add.inputs[1])
        return add.outputs[0]

    def fresnel(nt):
        f = nt.nodes.new("ShaderNodeFresnel")
        f.inputs["IOR"].default_value = 1.33
        return mix(nt, bsdf(nt, "ShaderNodeBsdfDiffuse", Color=(0.2, 0.4, 0.6, 1.0)),
                   bsdf(nt, "ShaderNodeBsdfGlossy", Roughness=0.3), f.outputs[0])

    def half(nt):
        return mix(nt, bsdf(nt, "ShaderNodeBsdfTransparent"),
                   bsdf(nt, "ShaderNodeBsdfPrincipled", Base_Color=(0.5, 0.5, 0.5, 1.0)), 0.75)

    def transmitting(weight, metallic=0.0):
        def build(nt):
            return bsdf(nt, "ShaderNodeBsdfPrincipled", Base_Color=(0.9, 0.9, 0.9, 1.0), Metallic=metallic,
                        Roughness=0.0, Transmission_Weight=weight).outputs[0]
        return build

    def specular(**inputs):
        def build(nt):
            return bsdf(nt, "ShaderNodeBsdfPrincipled", **inputs).outputs[0]
        return build

    def velvet(nt):
        return bsdf(nt, "ShaderNodeBsdfSheen", Color=(0.3, 0.1, 0.1, 1.0)).outputs[0]

    def holdout(nt):
        return mix(nt, bsdf(nt, "ShaderNodeHoldout"), bsdf(nt, "ShaderNodeBsdfDiffuse", Color=(0.1, 0.2, 0.3, 1.0)),
                   0.5)

    def multiplied(blend="MULTIPLY", fac=1.0, b=(0.5, 0.25, 1.0, 1.0), legacy=False, attribute=False):
        def build(nt):
            tex = nt.nodes.new("ShaderNodeTexImage")
            tex.image = img
            if legacy:
                m = nt.nodes.new("ShaderNodeMixRGB")
                m.blend_type = blend
                m.inputs["Fac"].default_value = fac
                a_in, b_in, out_socket = m.inputs["Color1"], m.inputs["Color2"], m.outputs["Color"]
            else:
                m = nt.nodes.new("ShaderNodeMix")
                m.data_type, m.blend_type = "RGBA", blend
                ids = {x.identifier: x for x in m.inputs}
                ids["Factor_Float"].default_value = fac
                a_in, b_in = ids["A_Color"], ids["B_Color"]
                out_socket = next(x for x in m.outputs if x.identifier == "Result_Color")
            nt.links.new(tex.outputs["Color"], a_in)
            if attribute:
                col = nt.nodes.new("ShaderNodeVertexColor")
                col.layer_name = "Col"
                nt.links.new(col.outputs["Color"], b_in)
            else:
                b_in.default_value = b
            p = bsdf(nt, "ShaderNodeBsdfPrincipled")
            nt.links.new(out_socket, p.inputs["Base Color"])
            return p.outputs[0]
        return build

    bpy.ops.mesh.primitive_cube_add()
    builds = {"MixConst": mix_const, "Cutout": cutout, "Glass": glass, "Glow": glow, "Fresnel": fresnel,
              "Half": half, "Velvet": velvet, "Holdout": holdout, "Tinted": multiplied(),
              "Faded": multiplied(fac=0.5), "Legacy": multiplied(legacy=True, b=(0.2, 0.4, 0.6, 1.0)),
              "Painted": multiplied(attribute=True), "Screened": multiplied(blend="SCREEN"),
              "Clear": transmitting(1.0), "Frosted": transmitting(0.3), "Plated": transmitting(1.0, 1.0),
              "Water": specular(IOR=1.33), "Matte": specular(Specular_IOR_Level=0.0),
              "Shiny": specular(Specular_IOR_Level=1.0), "Rosy": specular(Specular_Tint=(1.0, 0.5, 0.5, 1.0)),
              "Coated": specular(Coat_Weight=0.8, Sheen_Weight=0.5, Coat_Tint=(1.0, 0.9, 0.8, 1.0)),
              "CoatedMetal": specular(Metallic=1.0, Coat_Weight=1.0)}
    for name, build in builds.items():
        bpy.context.object.data.materials.append(shader_material(name, build))
    bpy.context.object.data.polygons.foreach_set("material_index", np.arange(6, dtype=np.int32) % len(builds))
    bpy.ops.mesh.primitive_plane_add(location=(0, 0, 3))
    for name in list(builds)[6:]:
        bpy.context.object.data.materials.append(bpy.data.materials[name])
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
elif kind == "uv_mapping":
    # An 8x8 checker of random colours on a plane through a Mapping node (Point: location, a rotation about
    # z and a non-uniform scale), seen straight down by an orthographic camera: the Pyramid's albedo beside
    # Cycles' Diffuse Color pass (the base colour where metallic is 0), and the same without the Mapping.
    w, h = 96, 96
    top_view(w, h, 2.0)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    rng = np.random.default_rng(7)
    cells = rng.uniform(0.05, 0.95, (8, 8, 3))
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = cells
    image = bpy.data.images.new("Cells", 8, 8, float_buffer=True)
    image.pixels.foreach_set(px.ravel())
    mat = _scenes.principled("Mapped", (1.0, 1.0, 1.0), **{"Specular IOR Level": 0.0})  # DiffCol: the base
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = sys.argv[2] if len(sys.argv) > 2 else "POINT"
    if "Location" in mapping.inputs:  # (a Vector mapping has none in 5.x)
        mapping.inputs["Location"].default_value = (0.1, -0.2, 0.0)
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, 0.4)
    mapping.inputs["Scale"].default_value = (1.5, 0.75, 1.0)
    uvmap = nt.nodes.new("ShaderNodeUVMap")
    nt.links.new(uvmap.outputs["UV"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.context.object.data.materials.append(mat)
    scene.world = _scenes.world((1.0, 1.0, 1.0))
    mapped, data = albedo(w, h)
    out = {"cycles": cycles_diffuse_colour().tolist(), "pyramid": mapped.tolist(), "warnings": list(data.warnings),
           "uv_transform": list(data.materials[0].uv_transform)}
    nt.links.new(uvmap.outputs["UV"], tex.inputs["Vector"])
    out["unmapped"] = albedo(w, h)[0].tolist()
elif kind == "texels":
    # An 8x8 image of random colours (Closest) whose colour reaches Base Color through nodes that act on each
    # texel: a Hue/Saturation/Value of it, multiplied by a Color Ramp of its green, with a factor of one
    # minus its blue; seen straight down, beside Cycles' Diffuse Color pass.
    w, h = 64, 64
    px, made = cells_plane(w, h, 11)
    made.filepath_raw = str(Path(tempfile.mkdtemp()) / "cells.exr")  # a file image, which the cache keeps
    made.file_format = "OPEN_EXR"
    made.save()
    image = bpy.data.images.load(made.filepath_raw)
    mat = _scenes.principled("Graded", (1.0, 1.0, 1.0), **{"Specular IOR Level": 0.0})
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    hsv = nt.nodes.new("ShaderNodeHueSaturation")
    hsv.inputs["Hue"].default_value, hsv.inputs["Saturation"].default_value = 0.6, 0.8
    nt.links.new(tex.outputs["Color"], hsv.inputs["Color"])
    sep = nt.nodes.new("ShaderNodeSeparateColor")
    nt.links.new(tex.outputs["Color"], sep.inputs["Color"])
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.9, 0.2, 0.1, 1.0)
    ramp.color_ramp.elements[1].color = (0.1, 0.3, 0.9, 1.0)
    ramp.color_ramp.elements.new(0.5).color = (0.2, 0.9, 0.3, 1.0)
    nt.links.new(sep.outputs["Green"], ramp.inputs["Fac"])
    one_minus = nt.nodes.new("ShaderNodeMath")
    one_minus.operation = "SUBTRACT"
    one_minus.inputs[0].default_value = 1.0
    nt.links.new(sep.outputs["Blue"], one_minus.inputs[1])
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
    ids = {x.identifier: x for x in mix.inputs}
    nt.links.new(one_minus.outputs[0], ids["Factor_Float"])
    nt.links.new(hsv.outputs["Color"], ids["A_Color"])
    nt.links.new(ramp.outputs["Color"], ids["B_Color"])
    nt.links.new(mix.outputs[2], nt.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.context.object.data.materials.append(mat)
    scene.world = _scenes.world((1.0, 1.0, 1.0))
    graded, data = albedo(w, h)
    out = {"cycles": cycles_diffuse_colour().tolist(), "pyramid": graded.tolist(), "warnings": list(data.warnings),
           "textures": [t.name for t in data.textures]}
    # Across exports (a viewport's): the same result while nothing on the way changes, a new one when it does.
    cache = ExportCache()
    first = export_scene(bpy.context.evaluated_depsgraph_get(), cache=cache).textures[0].pixels
    again = export_scene(bpy.context.evaluated_depsgraph_get(), cache=cache).textures[0].pixels
    ramp.color_ramp.elements[0].color = (0.0, 0.0, 0.0, 1.0)
    changed = export_scene(bpy.context.evaluated_depsgraph_get(), cache=cache).textures[0].pixels
    out["kept"], out["renewed"] = again is first, not np.array_equal(changed, first)
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    out["plain"] = albedo(w, h)[0].tolist()
elif kind == "texel_alpha":
    # A cut-out mask made by nodes: an 8x8 image of random colours (Closest) into Base Color, and its red
    # channel above 0.5 (Separate Color, Math Greater Than) into Alpha, on a plane seen straight down on a
    # transparent film: the Pyramid's coverage beside Cycles'.
    w, h = 64, 64
    px, image = cells_plane(w, h, 5)
    mat = _scenes.principled("Masked", (1.0, 1.0, 1.0))
    nt = mat.node_tree
    tex, _sep, above = channel_math(nt, image, "Red", "GREATER_THAN", 0.5)
    bsdf = nt.nodes["Principled BSDF"]
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(above.outputs[0], bsdf.inputs["Alpha"])
    bpy.context.object.data.materials.append(mat)
    data, out = coverage(w, h)
    out["texture_alpha"] = data.textures[0].pixels[..., 3].tolist() if data.textures else None
    out["red"] = px[..., 0].tolist()
elif kind == "emission_texture":
    # An 8x8 image of random colours (Closest) times a colour (a Multiply node, as Blender's glTF importer
    # writes an emissive factor) into a black Principled BSDF's Emission Color at strength 3, on a plane seen
    # straight down under a black world: the Pyramid's naive render beside Cycles'. Then the plane raised
    # to 1 above a white diffuse floor, seen from farther up: the floor's light from it in both.
    from pyramid.core.config import DEFAULT
    from pyramid.gpu.pyramid import GPUPyramid
    from pyramid.samplers.scene import SceneSampler

    w, h = 64, 64
    px, image = cells_plane(w, h, 13)
    panel = bpy.context.object
    mat = _scenes.principled("Glowing", (0.0, 0.0, 0.0), **{"Specular IOR Level": 0.0, "Emission Strength": 3.0})
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = image, "Closest"
    tint = nt.nodes.new("ShaderNodeMix")
    tint.data_type, tint.blend_type = "RGBA", "MULTIPLY"
    ids = {x.identifier: x for x in tint.inputs}
    ids["Factor_Float"].default_value = 1.0
    ids["B_Color"].default_value = (0.5, 1.0, 2.0, 1.0)
    nt.links.new(tex.outputs["Color"], ids["A_Color"])
    nt.links.new(tint.outputs[2], nt.nodes["Principled BSDF"].inputs["Emission Color"])
    panel.data.materials.append(mat)
    scene.world = _scenes.world((0.0, 0.0, 0.0))
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
    out["pyramid"] = naive_render(data, w, h)[..., :3].tolist()
    out["cycles"] = cycles_render(denoise=False)[..., :3].tolist()
    out["texels"] = px[..., :3].tolist()

    def floor_light():
        # the floor's pixels the panel leaves in view (rows bottom to top): Pyramid's naive render with 64
        # light samples, per pixel, and Cycles' direct light at 256 samples
        exported = export_scene(bpy.context.evaluated_depsgraph_get())
        sampler = SceneSampler(exported, light_samples=64, pattern="per_pixel")
        pyr = GPUPyramid(sampler, DEFAULT)
        ours, _ = pyr.render_naive(w, h)
        pyr.release()
        sampler.release()
        return ours[..., :3]

    panel.location = (0.0, 0.0, 1.0)
    bpy.ops.mesh.primitive_plane_add(size=20.0)
    bpy.context.object.data.materials.append(_scenes.principled("Floor", (0.8, 0.8, 0.8),
                                                                **{"Specular IOR Level": 0.0, "Roughness": 1.0}))
    scene.camera.data.ortho_scale = 6.0
    bpy.context.view_layer.update()
    out["floor_pyramid"] = floor_light().tolist()
    scene.cycles.max_bounces = 0  # direct light only
    out["floor_cycles"] = cycles_render(256, denoise=False)[..., :3].tolist()
    nt.links.remove(nt.nodes["Principled BSDF"].inputs["Emission Color"].links[0])
    nt.nodes["Principled BSDF"].inputs["Emission Color"].default_value = (0.5, 1.0, 2.0, 1.0)
    out["floor_flat"] = floor_light().tolist()
elif kind == "orm":
    # Metallic and roughness read per pixel from an image (an occlusion-roughness-metallic map through a
    # Separate Color node, roughness scaled by a Math node): a plane of two faces whose left texel is
    # metallic 1 at roughness 0.4 (0.5 x 0.8) and right texel dielectric at roughness 0.8 (1.0 x 0.8),
    # beside the same plane with one constant material per face. Both rendered naive and by the pyramid.
    from pyramid.core.config import DEFAULT
    from pyramid.gpu.pyramid import GPUPyramid
    from pyramid.samplers.scene import SceneSampler

    w, h = 64, 48
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    _scenes.camera(location=(0, -0.8, 5), rotation=(0.15, 0, 0), ortho=True).data.ortho_scale = 2.2
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=2, y_subdivisions=1, size=2.0)
    plane = bpy.context.object
    scene.world = _scenes.world((0.4, 0.45, 0.5))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.5, 0.3, 0.0)
    scene.collection.objects.link(sun)
    px = np.ones((1, 2, 4), np.float32)
    px[0, 0, :3], px[0, 1, :3] = (1.0, 0.5, 1.0), (1.0, 1.0, 0.0)
    image = bpy.data.images.new("ORM", 2, 1, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"  # (before the pixels: a change of colour space clears them)
    image.pixels.foreach_set(px.ravel())
    mat = _scenes.principled("Textured", (0.8, 0.5, 0.3))
    nt = mat.node_tree
    tex, sep, scale = channel_math(nt, image, "Green", "MULTIPLY", 0.8)
    bsdf = nt.nodes["Principled BSDF"]
    nt.links.new(scale.outputs[0], bsdf.inputs["Roughness"])
    nt.links.new(sep.outputs["Blue"], bsdf.inputs["Metallic"])

    def render():
        data = export_scene(bpy.context.evaluated_depsgraph_get())
        sampler = SceneSampler(data)
        pyr = GPUPyramid(sampler, DEFAULT)
        naive, _ = pyr.render_naive(w, h)
        img = pyr.render(w, h, 0.5).image
        pyr.release()
        sampler.release()
        return naive[..., :3].tolist(), img[..., :3].tolist(), data

    plane.data.materials.append(mat)
    out["textured"], out["textured_pyramid"], data = render()
    out["material"] = data.materials[0].__dict__
    out["warnings"] = list(data.warnings)
    plane.data.materials.clear()
    plane.data.materials.append(_scenes.principled("Left", (0.8, 0.5, 0.3), Metallic=1.0, Roughness=0.4))
    plane.data.materials.append(_scenes.principled("Right", (0.8, 0.5, 0.3), Metallic=0.0, Roughness=0.8))
    xs = [p.center.x for p in plane.data.polygons]
    plane.data.polygons.foreach_set("material_index", np.array([0 if x < 0 else 1 for x in xs], np.int32))
    out["faces"] = len(xs)
    out["constant"], out["constant_pyramid"], _ = render()
elif kind == "udim":
    # A UDIM image of two tiles written as files (1001 red, 1002 blue; 4 x 4 sRGB bytes), on a plane seen
    # straight down whose uv spans u 0 to 2 (1001 on the left half, 1002 on the right), lit by a sun alone:
    # Cycles' Combined beside the Pyramid's naive render; then with a third tile that has no file; then the
    # image packed, its files deleted.
    import tempfile

    w, h = 64, 16
    top_view(w, h, 2.0)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.object
    plane.scale = (1.0, 0.25, 1.0)
    uv = plane.data.uv_layers.active.data
    for loop in uv:
        loop.uv = (2.0 * loop.uv[0], loop.uv[1])
    folder = Path(tempfile.mkdtemp())
    for number, colour in ((1001, (0.8, 0.2, 0.1, 1.0)), (1002, (0.1, 0.3, 0.9, 1.0))):
        tile = bpy.data.images.new(f"tile{number}", 4, 4)
        tile.pixels.foreach_set(np.tile(np.array(colour, np.float32), 16))
        tile.filepath_raw, tile.file_format = str(folder / f"paint.{number}.png"), "PNG"
        tile.save()
        bpy.data.images.remove(tile)
    image = bpy.data.images.load(str(folder / "paint.1001.png"))
    image.source = "TILED"  # finds paint.1002.png beside it, and takes paint.<UDIM>.png as its path
    mat = _scenes.principled("Tiled", (1.0, 1.0, 1.0), Roughness=1.0, **{"Specular IOR Level": 0.0})
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = image, "Closest"
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    plane.data.materials.append(mat)
    sun_alone((0.0, 0.0, 0.0))

    def naive():
        data = export_scene(bpy.context.evaluated_depsgraph_get())
        return naive_render(data, w, h)[..., :3].tolist(), data

    out = {"tiles": [t.number for t in image.tiles], "path": image.filepath_raw}
    out["pyramid"], data = naive()
    out["warnings"] = list(data.warnings)
    out["textures"] = [{"name": t.name, "tiles": [list(p) for p in t.tiles], "srgb": t.srgb} for t in data.textures]
    out["cycles"] = cycles_render(4)[..., :3].tolist()
    extra = image.tiles.new(tile_number=1003)  # no file
    out["missing"], data = naive()
    out["missing_warnings"] = list(data.warnings)
    image.tiles.remove(extra)
    image.pack()
    for f in folder.iterdir():
        f.unlink()  # the packed data alone
    out["packed"], data = naive()
    out["packed_warnings"] = list(data.warnings)
elif kind == "normal_map":
    # A tangent-space Normal Map on a plane seen straight down through pixel centres, lit by a sun alone:
    # four texels (Closest), each a normal tilted another way (flat; 30 degrees towards +u; 30 degrees
    # towards +v; 45 degrees towards -u). Cycles' Combined (diffuse only: Specular IOR Level 0) beside the
    # Pyramid's naive render, and the Pyramid's without the Normal Map.
    w, h = 64, 16
    top_view(w, h, 2.0)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.object.scale = (1.0, 0.25, 1.0)  # 2 x 0.5, what the frame shows: a non-uniform scale
    normals = np.array([(0.0, 0.0, 1.0), (0.5, 0.0, 0.866), (0.0, 0.5, 0.866), (-0.7071, 0.0, 0.7071)])
    px = np.ones((1, 4, 4), np.float32)
    px[0, :, :3] = 0.5 * normals + 0.5
    image = bpy.data.images.new("Bumps", 4, 1, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"
    image.pixels.foreach_set(px.ravel())
    mat = _scenes.principled("Bumpy", (0.8, 0.8, 0.8), Roughness=1.0, **{"Specular IOR Level": 0.0})
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation = image, "Closest"
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    nt.links.new(tex.outputs["Color"], nmap.inputs["Color"])
    nt.links.new(nmap.outputs["Normal"], nt.nodes["Principled BSDF"].inputs["Normal"])
    bpy.context.object.data.materials.append(mat)
    sun = sun_alone((0.35, -0.45, 0.0))
    cycles = cycles_render(16)[..., :3]

    def naive():
        data = export_scene(bpy.context.evaluated_depsgraph_get())
        return naive_render(data, w, h)[..., :3], data

    mapped, data = naive()
    out = {"cycles": cycles.tolist(), "pyramid": mapped.tolist(), "warnings": list(data.warnings),
           "material": data.materials[0].__dict__, "normals": normals.tolist(),
           "to_sun": list(sun.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))}
    nt.links.remove(nmap.outputs["Normal"].links[0])
    out["flat"] = naive()[0].tolist()
elif kind == "gltf_pbr":
    # The corpus's PBR-map scene written as glTF and read back through Blender's bundled importer: the node
    # trees the importer builds (base colour factor, metallic-roughness image, normal map) as exported.
    import tempfile

    from pyramid.bench import fidelity_corpus

    fidelity_corpus.pbr_maps()
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "pbr.glb")
        bpy.ops.export_scene.gltf(filepath=path, export_format="GLB")
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.gltf(filepath=path)
    scene = bpy.context.scene
    _scenes.camera()
    out = dump(export_scene(bpy.context.evaluated_depsgraph_get()))
elif kind == "bump":
    # A Bump node whose Height is an image: a ramp in u (64 x 1 texels, linear), on a plane seen straight
    # down and lit by a sun alone; left half of the plane's ramp rising, right half falling (two images, two
    # faces). Cycles' Combined (diffuse only) beside the Pyramid's naive render, and without the bump.
    w, h = 64, 16
    top_view(w, h, 2.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=2, y_subdivisions=1, size=2.0)
    plane = bpy.context.object
    ramp = np.ones((1, 64, 4), np.float32)
    ramp[0, :, :3] = (np.arange(64) / 63.0)[:, None]

    def bumped(name, invert):
        image = bpy.data.images.new(name + "Height", 64, 1, float_buffer=True)
        image.colorspace_settings.name = "Non-Color"
        image.pixels.foreach_set(ramp.ravel())
        mat = _scenes.principled(name, (0.8, 0.8, 0.8), Roughness=1.0, **{"Specular IOR Level": 0.0})
        nt = mat.node_tree
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image, tex.extension = image, "EXTEND"
        bump = nt.nodes.new("ShaderNodeBump")
        bump.invert = invert
        bump.inputs["Distance"].default_value = 0.5
        nt.links.new(tex.outputs["Color"], bump.inputs["Height"])
        nt.links.new(bump.outputs["Normal"], nt.nodes["Principled BSDF"].inputs["Normal"])
        return mat, bump

    (rise, rise_bump), (fall, fall_bump) = bumped("Rise", False), bumped("Fall", True)
    plane.data.materials.append(rise)
    plane.data.materials.append(fall)
    xs = [q.center.x for q in plane.data.polygons]
    plane.data.polygons.foreach_set("material_index", np.array([0 if x < 0 else 1 for x in xs], np.int32))
    sun = sun_alone((0.0, -0.5, 0.0))
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = {"pyramid": naive_render(data, w, h)[..., :3].tolist(), "warnings": list(data.warnings),
           "materials": [m.__dict__ for m in data.materials],
           "to_sun": list(sun.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))}
    out["cycles"] = cycles_render(16)[..., :3].tolist()
    for b in (rise_bump, fall_bump):
        b.inputs["Distance"].default_value = 0.0
    out["flat"] = naive_render(export_scene(bpy.context.evaluated_depsgraph_get()), w, h)[..., :3].tolist()
elif kind == "pointcloud":
    # A 3x3 grid turned into a point cloud by geometry nodes (Mesh to Points, radius 0.3), seen by an
    # orthographic camera on a transparent film: the export (one sphere instanced per point), and the
    # Pyramid's coverage beside Cycles', which renders the points as exact spheres.
    w, h = 96, 96
    top_view(w, h, 3.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=3, y_subdivisions=3, size=2.0)
    grid = bpy.context.object
    tree = bpy.data.node_groups.new("points", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    to_points = tree.nodes.new("GeometryNodeMeshToPoints")
    to_points.inputs["Radius"].default_value = 0.3
    tree.links.new(gi.outputs["Geometry"], to_points.inputs["Mesh"])
    tree.links.new(to_points.outputs["Points"], go.inputs["Geometry"])
    grid.modifiers.new("points", "NODES").node_group = tree
    grid.data.materials.append(_scenes.principled("Dots", (0.8, 0.2, 0.1)))
    scene.world = _scenes.world((0.5, 0.5, 0.5))
    scene.render.film_transparent = True
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out = dump(data)
    out["sphere_scale"] = [float(np.linalg.norm(m[:3, 0])) for m in data.instance_matrix]
    out["pyramid_alpha"] = naive_render(data, w, h)[..., 3].tolist()
    out["cycles_alpha"] = cycles_render()[..., 3].tolist()
elif kind == "hair":
    # A curves object (hair) of five curves of four points lying in the ground plane, radius 0.06, seen from
    # above by an orthographic camera on a transparent film: the export (one mesh of tubes) and the
    # Pyramid's coverage beside Cycles'.
    w, h = 96, 96
    top_view(w, h, 3.0)
    curves = bpy.data.hair_curves.new("Hair")
    curves.add_curves([4] * 5)
    t = np.linspace(-1.0, 1.0, 4)
    pts = np.array([(x, 0.5 * np.sin(2.0 * x + c), 0.0) for c in range(5) for x in t], np.float32)
    pts[:, 1] += np.repeat(np.linspace(-1.0, 1.0, 5), 4)
    curves.attributes["position"].data.foreach_set("vector", pts.ravel())
    radius = curves.attributes.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(len(pts), 0.06, np.float32))
    hair = bpy.data.objects.new("Hair", curves)
    scene.collection.objects.link(hair)
    curves.materials.append(_scenes.principled("Strands", (0.3, 0.2, 0.1)))
    data, out = coverage(w, h)
elif kind == "world_notes":
    # What the world export reads of an Environment Texture's vector, and what it names instead.
    _scenes.camera()
    bpy.ops.mesh.primitive_cube_add()
    image = bpy.data.images.new("Sky", 8, 4, float_buffer=True)
    world = bpy.data.worlds.new("W")
    nt = _common.compat().enable_nodes(world)
    bg = nt.nodes["Background"]
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    env.projection = "MIRROR_BALL"
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "TEXTURE"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, 0.5)
    mapping.inputs["Scale"].default_value = (1.0, 2.0, 1.0)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coord.outputs["Window"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 2.0
    scene.world = world
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out["window"] = {"source": data.world.source, "projection": data.world.projection,
                     "matrix": np.asarray(data.world.direction_matrix).tolist(), "color": list(data.world.color),
                     "warnings": list(data.warnings)}
    sky = nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "HOSEK_WILKIE"  # (a sky type the export does not compute, in every release)
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out["sky"] = {"source": data.world.source, "warnings": list(data.warnings)}
    env.image = None
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    data = export_scene(bpy.context.evaluated_depsgraph_get())
    out["no_image"] = {"source": data.world.source, "warnings": list(data.warnings)}
elif kind == "sky":
    # A single-scattering Sky Texture (4.x: Nishita) over a white diffuse ground, seen with the sun off to
    # the side: the export (an environment image and a sun light), and Pyramid's naive render beside Cycles'.
    w, h = 120, 80
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    _scenes.camera(location=(0.0, 0.0, 1.5), rotation=(math.radians(84), 0.0, math.radians(-40)), lens=16)
    bpy.ops.mesh.primitive_plane_add(size=400.0)
    ground = bpy.data.materials.new("Ground")
    mt = _common.compat().enable_nodes(ground)
    mt.nodes.clear()
    diffuse = mt.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    mt.links.new(diffuse.outputs[0], mt.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    bpy.context.object.data.materials.append(ground)
    world = bpy.data.worlds.new("Sky")
    nt = _common.compat().enable_nodes(world)
    bg = nt.nodes["Background"]
    sky = nt.nodes.new("ShaderNodeTexSky")
    types = [e.identifier for e in sky.bl_rna.properties["sky_type"].enum_items]
    sky.sky_type = "NISHITA" if "NISHITA" in types else "SINGLE_SCATTERING"
    sky.sun_elevation, sky.sun_rotation = math.radians(12.0), math.radians(25.0)
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 0.05
    scene.world = world
    dg = bpy.context.evaluated_depsgraph_get()
    cache = ExportCache()  # (as the engine's exports: the sky computed once for the same settings)
    data = export_scene(dg, cache=cache)
    out = dump(data)
    out["source"] = data.world.source
    out["cached"] = export_scene(dg, cache=cache).world.environment is data.world.environment
    out["pyramid"] = naive_render(data, w, h)[..., :3].tolist()
    out["cycles"] = cycles_render(16)[..., :3].tolist()
    if "MULTIPLE_SCATTERING" in types:
        sky.sky_type = "MULTIPLE_SCATTERING"
        again = export_scene(bpy.context.evaluated_depsgraph_get())
        out["multiple"] = {"source": again.world.source, "warnings": list(again.warnings)}
    sky.sky_type = "PREETHAM"
    sky.sun_direction = (0.5, 0.7, 0.4)
    sky.turbidity = 3.0
    preetham = export_scene(bpy.context.evaluated_depsgraph_get())
    out["preetham"] = {"source": preetham.world.source, "warnings": list(preetham.warnings),
                       "lights": len(preetham.lights), "pyramid": naive_render(preetham, w, h)[..., :3].tolist(),
                       "cycles": cycles_render(4)[..., :3].tolist()}
_common.report(out)
