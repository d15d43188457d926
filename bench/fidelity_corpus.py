"""The embedded corpus of ``bin/pyramid bench fidelity``: one small scene per feature group of issue 12,
built with ``bpy`` (no files from outside; worlds from the studio HDRIs Blender ships in its data files).

Each builder starts from an empty file and leaves a scene with a camera; ``build_corpus(folder)`` saves
them as ``<name>.blend``. Scenes the engine cannot render faithfully yet are in the corpus on purpose: the
benchmark's figure is over all of them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np


def _bpy():
    import bpy

    return bpy


def _start():
    bpy = _bpy()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _camera(location, target, lens=40.0):
    bpy = _bpy()
    from mathutils import Vector

    data = bpy.data.cameras.new("Camera")
    data.lens = lens
    cam = bpy.data.objects.new("Camera", data)
    bpy.context.scene.collection.objects.link(cam)
    cam.location = location
    direction = Vector(target) - Vector(location)
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = cam
    return cam


def _material(name, colour, **inputs):
    bpy = _bpy()
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    return mat


def _object(add, material=None, smooth=False, **kwargs):
    bpy = _bpy()
    add(**kwargs)
    obj = bpy.context.object
    if material is not None:
        obj.data.materials.append(material)
    if smooth:
        for p in obj.data.polygons:
            p.use_smooth = True
    return obj


def _floor(colour=(0.6, 0.6, 0.6), size=20.0, **inputs):
    bpy = _bpy()
    return _object(bpy.ops.mesh.primitive_plane_add, _material("Floor", colour, **inputs), size=size)


def _uniform_world(colour, strength=1.0):
    bpy = _bpy()
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (*colour, 1.0)
    bg.inputs["Strength"].default_value = strength
    bpy.context.scene.world = world
    return world


def studio_hdri(name: str) -> str:
    """The path of one of Blender's bundled studio-light HDRIs (``forest.exr``, ``courtyard.exr``, ...)."""
    bpy = _bpy()
    return os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world", name)


def _hdri_world(name, strength=1.0, rotation_z=0.0):
    bpy = _bpy()
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    nt = world.node_tree
    bg = nt.nodes["Background"]
    bg.inputs["Strength"].default_value = strength
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(studio_hdri(name), check_existing=True)
    if rotation_z:
        mapping = nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = (0.0, 0.0, rotation_z)
        coord = nt.nodes.new("ShaderNodeTexCoord")
        nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
        nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bpy.context.scene.world = world
    return world


def _sun(energy=3.0, rotation=(0.6, 0.2, 0.8), angle=0.05):
    bpy = _bpy()
    data = bpy.data.lights.new("Sun", "SUN")
    data.energy = energy
    data.angle = angle
    sun = bpy.data.objects.new("Sun", data)
    bpy.context.scene.collection.objects.link(sun)
    sun.rotation_euler = rotation
    return sun


def _checker_image(name="Checker", n=64, cells=8):
    bpy = _bpy()
    y, x = np.mgrid[0:n, 0:n]
    on = ((x * cells // n) + (y * cells // n)) % 2 == 0
    px = np.ones((n, n, 4), np.float32)
    px[..., :3] = np.where(on[..., None], (0.85, 0.8, 0.7), (0.15, 0.25, 0.45))
    image = bpy.data.images.new(name, n, n, alpha=True)
    image.pixels.foreach_set(px.ravel())
    image.pack()
    return image


def bare_material(name):
    """A new material whose node tree holds only its Material Output: (material, tree, the output's Surface)."""
    from .. import compat

    mat = _bpy().data.materials.new(name)
    nt = compat.enable_nodes(mat)
    for n in list(nt.nodes):
        if n.bl_idname != "ShaderNodeOutputMaterial":
            nt.nodes.remove(n)
    return mat, nt, nt.nodes["Material Output"].inputs["Surface"]


def shader_node(nt, kind, **inputs):
    """A new node of ``kind`` in tree ``nt`` with input defaults (``Base_Color`` names "Base Color")."""
    n = nt.nodes.new(kind)
    for key, value in inputs.items():
        n.inputs[key.replace("_", " ")].default_value = value
    return n


def mix_shader(nt, fac, a, b):
    """A Mix Shader from node ``a`` to node ``b``: ``fac`` a value, an output socket, or None (its default)."""
    m = nt.nodes.new("ShaderNodeMixShader")
    if isinstance(fac, float):
        m.inputs[0].default_value = fac
    elif fac is not None:
        nt.links.new(fac, m.inputs[0])
    nt.links.new(a.outputs[0], m.inputs[1])
    nt.links.new(b.outputs[0], m.inputs[2])
    return m


def _tiled_floor(rotation_z=0.0):
    """A floor of 10 m tiled 4x4 by a checker image through a Mapping node (turned by ``rotation_z``)."""
    bpy = _bpy()
    floor = _material("Tiled", (1, 1, 1), Roughness=0.7)
    nt = floor.node_tree
    tex = shader_node(nt, "ShaderNodeTexImage")
    tex.image = _checker_image("Tiles")
    mapping = shader_node(nt, "ShaderNodeMapping", Rotation=(0.0, 0.0, rotation_z), Scale=(4.0, 4.0, 1.0))
    nt.links.new(shader_node(nt, "ShaderNodeTexCoord").outputs["UV"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    _object(bpy.ops.mesh.primitive_plane_add, floor, size=10)


# -- the scenes ------------------------------------------------------------------------------------

def hdri_metal():
    """A studio HDRI world (forest) lighting a chrome sphere and a clay monkey: the world seen, reflected
    and as the only light."""
    bpy = _bpy()
    _start()
    _hdri_world("forest.exr")
    _floor(Roughness=0.8)
    _object(bpy.ops.mesh.primitive_uv_sphere_add, _material("Chrome", (0.9, 0.9, 0.9), Metallic=1.0,
                                                           Roughness=0.15),
            smooth=True, radius=1.0, location=(-1.3, 0, 1), segments=48, ring_count=24)
    _object(bpy.ops.mesh.primitive_monkey_add, _material("Clay", (0.8, 0.45, 0.3)), smooth=True,
            location=(1.3, 0, 1))
    _camera((0, -7, 2.5), (0, 0, 0.9))


def hdri_sun():
    """A sunny HDRI (courtyard) behind a rotating Mapping node: the sun's shadow, a gold cube, a glossy
    plastic torus."""
    bpy = _bpy()
    _start()
    _hdri_world("courtyard.exr", rotation_z=1.2)
    _floor(Roughness=0.6)
    _object(bpy.ops.mesh.primitive_cube_add, _material("Gold", (1.0, 0.75, 0.3), Metallic=1.0, Roughness=0.3),
            size=1.4, location=(-1.2, 0.4, 0.7), rotation=(0, 0, 0.5))
    _object(bpy.ops.mesh.primitive_torus_add, _material("Plastic", (0.1, 0.35, 0.8), Roughness=0.2),
            smooth=True, location=(1.3, -0.3, 0.45), major_radius=0.8, minor_radius=0.3)
    _camera((1.0, -6.5, 3.0), (0, 0, 0.5))


def lamps():
    """Point, spot and area lights with soft shadows in a dim uniform world: what the engine models best."""
    bpy = _bpy()
    _start()
    _uniform_world((0.05, 0.06, 0.08))
    _floor((0.7, 0.7, 0.7), Roughness=0.7)
    _object(bpy.ops.mesh.primitive_cube_add, _material("Red", (0.7, 0.1, 0.08), Roughness=0.4),
            size=1.2, location=(-1.0, 0.5, 0.6))
    _object(bpy.ops.mesh.primitive_cylinder_add, _material("White", (0.85, 0.85, 0.85), Roughness=0.5),
            smooth=True, radius=0.5, depth=1.8, location=(1.2, 0.2, 0.9))
    for kind, loc, energy, extra in (("POINT", (2.5, -2.0, 3.0), 400.0, {"shadow_soft_size": 0.3}),
                                     ("SPOT", (-3.0, -2.0, 4.0), 900.0, {"spot_size": 0.9}),
                                     ("AREA", (0.0, 2.5, 3.0), 300.0, {"size": 2.0})):
        data = bpy.data.lights.new(kind.title(), kind)
        data.energy = energy
        for key, value in extra.items():
            setattr(data, key, value)
        light = bpy.data.objects.new(kind.title(), data)
        bpy.context.scene.collection.objects.link(light)
        light.location = loc
        from mathutils import Vector

        light.rotation_euler = (Vector((0, 0, 0.5)) - Vector(loc)).to_track_quat("-Z", "Y").to_euler()
    _camera((0, -6.5, 2.8), (0, 0, 0.7))


def node_groups():
    """A Principled BSDF inside a node group, its colour and roughness computed by Mix, Math and Color Ramp
    nodes outside it, through a reroute and a muted node."""
    bpy = _bpy()
    _start()
    _uniform_world((0.4, 0.45, 0.5), 0.8)
    _sun()
    tree = bpy.data.node_groups.new("Surface", "ShaderNodeTree")
    tree.interface.new_socket("Colour", in_out="INPUT", socket_type="NodeSocketColor")
    tree.interface.new_socket("Rough", in_out="INPUT", socket_type="NodeSocketFloat")
    tree.interface.new_socket("BSDF", in_out="OUTPUT", socket_type="NodeSocketShader")
    gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    reroute = tree.nodes.new("NodeReroute")
    tree.links.new(gi.outputs["Colour"], reroute.inputs[0])
    tree.links.new(reroute.outputs[0], bsdf.inputs["Base Color"])
    tree.links.new(gi.outputs["Rough"], bsdf.inputs["Roughness"])
    tree.links.new(bsdf.outputs[0], go.inputs["BSDF"])
    objects = []
    for k, (a, b) in enumerate((((0.8, 0.2, 0.1), (1.0, 0.9, 0.3)), ((0.1, 0.4, 0.9), (0.2, 0.9, 0.6)))):
        mat = bpy.data.materials.new(f"Grouped{k}")
        mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.remove(nt.nodes["Principled BSDF"])
        g = nt.nodes.new("ShaderNodeGroup")
        g.node_tree = tree
        mix = nt.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        sockets = {s.identifier: s for s in mix.inputs}
        sockets["Factor_Float"].default_value = 0.35
        sockets["A_Color"].default_value = (*a, 1.0)
        sockets["B_Color"].default_value = (*b, 1.0)
        muted = nt.nodes.new("ShaderNodeGamma")
        muted.mute = True
        nt.links.new({s.identifier: s for s in mix.outputs}["Result_Color"], muted.inputs["Color"])
        nt.links.new(muted.outputs["Color"], g.inputs["Colour"])
        maths = nt.nodes.new("ShaderNodeMath")
        maths.operation = "MULTIPLY"
        maths.inputs[0].default_value, maths.inputs[1].default_value = 0.25, 1.0 + k
        nt.links.new(maths.outputs[0], g.inputs["Rough"])
        nt.links.new(g.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])
        objects.append(mat)
    _floor(Roughness=0.9)
    _object(bpy.ops.mesh.primitive_uv_sphere_add, objects[0], smooth=True, radius=0.9, location=(-1.1, 0, 0.9))
    _object(bpy.ops.mesh.primitive_monkey_add, objects[1], smooth=True, location=(1.1, 0, 0.9))
    _camera((0, -6, 2.2), (0, 0, 0.8))


def textures():
    """Image textures through a UV Map node on a floor and a cube, lit by a sun."""
    bpy = _bpy()
    _start()
    _uniform_world((0.45, 0.55, 0.7), 0.7)
    _sun(energy=2.5)
    image = _checker_image()
    mat = _material("Checker", (1, 1, 1), Roughness=0.6)
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    uv = nt.nodes.new("ShaderNodeUVMap")
    nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    _object(bpy.ops.mesh.primitive_plane_add, mat, size=8)
    _object(bpy.ops.mesh.primitive_cube_add, mat, size=1.5, location=(0.3, 0.5, 0.75), rotation=(0, 0, 0.6))
    _camera((0, -6, 3.2), (0, 0, 0.4))


def emission():
    """An emissive panel and an emissive sphere as the light of a dark scene (the expensive channel)."""
    bpy = _bpy()
    _start()
    _uniform_world((0.01, 0.01, 0.015))
    _floor((0.7, 0.7, 0.7), Roughness=0.8)
    glow = _material("Glow", (0.0, 0.0, 0.0), **{"Emission Color": (1.0, 0.85, 0.6, 1.0), "Emission Strength": 8.0})
    _object(bpy.ops.mesh.primitive_plane_add, glow, size=2.0, location=(0, 1.5, 1.5), rotation=(math.pi / 2, 0, 0))
    _object(bpy.ops.mesh.primitive_uv_sphere_add, _material("Blue", (0.2, 0.4, 0.9), Roughness=0.5), smooth=True,
            radius=0.6, location=(-1.0, 0, 0.6))
    _object(bpy.ops.mesh.primitive_cube_add, _material("Grey", (0.6, 0.6, 0.6)), size=0.9, location=(1.0, 0.2, 0.45))
    _camera((0, -5.5, 2.0), (0, 0.5, 0.8))


def gltf():
    """A textured cube, a metallic sphere and a screen that emits an image written as glTF and read back
    through Blender's glTF importer (its node trees, its units), under a sun."""
    bpy = _bpy()
    import tempfile

    _start()
    image = _checker_image("GltfChecker")
    mat = _material("GltfTextured", (1, 1, 1), Roughness=0.5)
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    _object(bpy.ops.mesh.primitive_cube_add, mat, size=1.4, location=(-0.9, 0, 0.7), rotation=(0, 0, 0.4))
    _object(bpy.ops.mesh.primitive_uv_sphere_add, _material("GltfMetal", (0.95, 0.6, 0.4), Metallic=1.0,
                                                           Roughness=0.25),
            smooth=True, radius=0.7, location=(1.0, 0, 0.7))
    _object(bpy.ops.mesh.primitive_plane_add, _material("GltfFloor", (0.5, 0.55, 0.5), Roughness=0.9), size=10)
    screen = _material("GltfScreen", (0.0, 0.0, 0.0), **{"Emission Strength": 1.0})
    glow = screen.node_tree.nodes.new("ShaderNodeTexImage")
    glow.image = image
    bsdf = screen.node_tree.nodes["Principled BSDF"]
    screen.node_tree.links.new(glow.outputs["Color"], bsdf.inputs["Emission Color"])
    _object(bpy.ops.mesh.primitive_plane_add, screen, size=1.2, location=(0.1, 1.6, 1.0), rotation=(math.pi / 2, 0, 0))
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "corpus.glb")
        bpy.ops.export_scene.gltf(filepath=path, export_format="GLB")
        _start()
        bpy.ops.import_scene.gltf(filepath=path)
        for im in bpy.data.images:
            if im.source == "FILE" and not im.packed_file:
                im.pack()
    _uniform_world((0.5, 0.55, 0.6), 0.8)
    _sun(energy=3.0)
    _camera((0, -6, 2.6), (0, 0, 0.6))


def vertex_colours():
    """A colour attribute (vertex colours) feeding Base Color through a Color Attribute node."""
    bpy = _bpy()
    _start()
    _uniform_world((0.5, 0.5, 0.55), 0.8)
    _sun()
    obj = _object(bpy.ops.mesh.primitive_ico_sphere_add, None, smooth=True, subdivisions=4, radius=1.0,
                  location=(0, 0, 1.0))
    mesh = obj.data
    attr = mesh.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    rgba = np.ones((len(co), 4), np.float32)
    rgba[:, :3] = 0.5 + 0.5 * co
    attr.data.foreach_set("color", rgba.ravel())
    mat = _material("Painted", (1, 1, 1), Roughness=0.5)
    node = mat.node_tree.nodes.new("ShaderNodeVertexColor")
    node.layer_name = "Col"
    mat.node_tree.links.new(node.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    mesh.materials.append(mat)
    _floor(Roughness=0.8)
    _camera((0, -5, 2.0), (0, 0, 0.9))


def shader_mixes():
    """Surfaces built from shaders other than one Principled BSDF, as scenes made by others often are: a
    floor tiled through a Mapping node, a Fresnel Mix Shader from Diffuse to Glossy, a leaf cut out by its
    image's alpha through a Mix Shader onto Transparent, an Add Shader of a surface and an emission, and a
    Mix Shader of two Principled BSDFs, under a sun."""
    bpy = _bpy()
    _start()
    _uniform_world((0.5, 0.55, 0.65), 0.8)
    _sun(energy=2.5, rotation=(0.5, 0.3, 2.2))

    _tiled_floor(rotation_z=0.35)

    mat, nt, surface = bare_material("FresnelMix")
    m = mix_shader(nt, shader_node(nt, "ShaderNodeFresnel", IOR=1.5).outputs[0],
                   shader_node(nt, "ShaderNodeBsdfDiffuse", Color=(0.8, 0.35, 0.1, 1.0)),
                   shader_node(nt, "ShaderNodeBsdfGlossy", Roughness=0.2))
    nt.links.new(m.outputs[0], surface)
    _object(bpy.ops.mesh.primitive_uv_sphere_add, mat, smooth=True, radius=0.7, location=(-1.4, 0.3, 0.7))

    n = 64
    y, x = np.mgrid[0:n, 0:n]
    r = np.hypot(x - n / 2 + 0.5, (y - n / 2 + 0.5) * 1.6) / (n / 2)
    px = np.ones((n, n, 4), np.float32)
    px[..., 0], px[..., 1], px[..., 2] = 0.2 + 0.2 * (x / n), 0.55, 0.15
    px[..., 3] = (r < 0.9).astype(np.float32)
    leaf_image = bpy.data.images.new("Leaf", n, n, alpha=True)
    leaf_image.pixels.foreach_set(px.ravel())
    leaf_image.pack()
    mat, nt, surface = bare_material("Leaf")
    leaf_tex = shader_node(nt, "ShaderNodeTexImage")
    leaf_tex.image = leaf_image
    bsdf = shader_node(nt, "ShaderNodeBsdfPrincipled", Roughness=0.6)
    nt.links.new(leaf_tex.outputs["Color"], bsdf.inputs["Base Color"])
    cut = mix_shader(nt, leaf_tex.outputs["Alpha"], shader_node(nt, "ShaderNodeBsdfTransparent"), bsdf)
    nt.links.new(cut.outputs[0], surface)
    _object(bpy.ops.mesh.primitive_plane_add, mat, size=1.6, location=(0.1, 0.6, 1.0), rotation=(1.3, 0.0, 0.3))

    mat, nt, surface = bare_material("Lit")
    add = nt.nodes.new("ShaderNodeAddShader")
    glow = shader_node(nt, "ShaderNodeEmission", Color=(0.3, 0.5, 1.0, 1.0), Strength=0.6)
    nt.links.new(shader_node(nt, "ShaderNodeBsdfDiffuse", Color=(0.2, 0.3, 0.8, 1.0)).outputs[0], add.inputs[0])
    nt.links.new(glow.outputs[0], add.inputs[1])
    nt.links.new(add.outputs[0], surface)
    _object(bpy.ops.mesh.primitive_cube_add, mat, size=1.0, location=(1.5, 0.2, 0.5), rotation=(0, 0, 0.5))

    mat, nt, surface = bare_material("TwoLayers")
    m = mix_shader(nt, 0.3,
                   shader_node(nt, "ShaderNodeBsdfPrincipled", Base_Color=(0.9, 0.9, 0.85, 1.0), Roughness=0.8),
                   shader_node(nt, "ShaderNodeBsdfPrincipled", Base_Color=(0.9, 0.7, 0.3, 1.0), Metallic=1.0,
                               Roughness=0.3))
    nt.links.new(m.outputs[0], surface)
    _object(bpy.ops.mesh.primitive_cylinder_add, mat, radius=0.4, depth=1.2, location=(0.3, -0.8, 0.6))
    _camera((0, -6, 2.8), (0, 0, 0.6))


def _data_image(name, px):
    """A float image of ``px`` ((h, w, 4), rows bottom to top) read as data (Non-Color), packed."""
    bpy = _bpy()
    h, w = px.shape[:2]
    image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"  # (before the pixels: a change of colour space clears them)
    image.pixels.foreach_set(np.ascontiguousarray(px, np.float32).ravel())
    image.pack()
    return image


def pbr_maps():
    """Materials as texture libraries and glTF imports make them: a base colour image tinted by a Multiply,
    an occlusion-roughness-metallic image split by Separate Color (roughness scaled by a Math node), and a
    tangent-space Normal Map of bumps, on a floor, a sphere and a cube under a sun and a sky colour."""
    bpy = _bpy()
    _start()
    _uniform_world((0.5, 0.6, 0.75), 0.7)
    _sun(energy=3.0, rotation=(0.7, 0.2, 2.6))
    n = 128
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / n
    # bumps: height sin(2 pi 6 x) sin(2 pi 6 y) / 24; the normal from its slope, in tangent space
    k = 2 * np.pi * 6
    hx, hy = np.cos(k * x) * np.sin(k * y) * k / 24, np.sin(k * x) * np.cos(k * y) * k / 24
    nrm = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    normal_px = np.ones((n, n, 4))
    normal_px[..., :3] = 0.5 * nrm + 0.5
    orm_px = np.ones((n, n, 4))
    orm_px[..., 1] = 0.25 + 0.7 * (np.floor(x * 4) % 2)  # roughness stripes (before the Math node's 0.9)
    orm_px[..., 2] = (np.floor(x * 2) + np.floor(y * 2)) % 2  # metallic in a 2x2 checker
    normal_image, orm_image = _data_image("Bumps", normal_px), _data_image("ORM", orm_px)
    colour_image = _checker_image("Albedo", cells=4)

    def pbr(name, tint):
        mat = _material(name, (1, 1, 1))
        nt = mat.node_tree
        bsdf = nt.nodes["Principled BSDF"]
        colour = shader_node(nt, "ShaderNodeTexImage")
        colour.image = colour_image
        tinted = shader_node(nt, "ShaderNodeMix")
        tinted.data_type, tinted.blend_type = "RGBA", "MULTIPLY"
        ids = {s.identifier: s for s in tinted.inputs}
        ids["Factor_Float"].default_value = 1.0
        ids["B_Color"].default_value = (*tint, 1.0)
        nt.links.new(colour.outputs["Color"], ids["A_Color"])
        nt.links.new(next(s for s in tinted.outputs if s.identifier == "Result_Color"), bsdf.inputs["Base Color"])
        orm = shader_node(nt, "ShaderNodeTexImage")
        orm.image = orm_image
        split = shader_node(nt, "ShaderNodeSeparateColor")
        nt.links.new(orm.outputs["Color"], split.inputs["Color"])
        scale = shader_node(nt, "ShaderNodeMath")
        scale.operation = "MULTIPLY"
        scale.inputs[1].default_value = 0.9
        nt.links.new(split.outputs["Green"], scale.inputs[0])
        nt.links.new(scale.outputs[0], bsdf.inputs["Roughness"])
        nt.links.new(split.outputs["Blue"], bsdf.inputs["Metallic"])
        bumps = shader_node(nt, "ShaderNodeTexImage")
        bumps.image = normal_image
        nmap = shader_node(nt, "ShaderNodeNormalMap", Strength=1.0)
        nt.links.new(bumps.outputs["Color"], nmap.inputs["Color"])
        nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
        return mat

    _object(bpy.ops.mesh.primitive_plane_add, pbr("PbrFloor", (0.9, 0.85, 0.8)), size=8)
    _object(bpy.ops.mesh.primitive_uv_sphere_add, pbr("PbrBall", (0.9, 0.6, 0.4)), smooth=True, radius=0.8,
            location=(-1.0, 0.3, 0.8))
    _object(bpy.ops.mesh.primitive_cube_add, pbr("PbrBox", (0.5, 0.7, 0.9)), size=1.2, location=(1.2, 0.0, 0.6),
            rotation=(0, 0, 0.5))
    _camera((0, -6, 2.8), (0, 0, 0.6))


def glass():
    """Surfaces that let light through, as scenes made by others have them: a ball of Glass BSDF, a block of
    Principled BSDF at Transmission Weight 1 tinted blue (what Blender's glTF importer makes of
    KHR_materials_transmission) and a pane of glass (one plane), in front of coloured boxes on a tiled floor,
    under a sun and a sky colour."""
    bpy = _bpy()
    _start()
    _uniform_world((0.5, 0.6, 0.75), 0.8)
    _sun(energy=3.0, rotation=(0.6, 0.2, 2.4))
    _tiled_floor()
    for x, colour in ((-1.6, (0.8, 0.15, 0.1)), (0.0, (0.15, 0.7, 0.2)), (1.6, (0.9, 0.7, 0.1))):
        _object(bpy.ops.mesh.primitive_cube_add, _material(f"Box {x:g}", colour, Roughness=0.5), size=0.9,
                location=(x, 1.6, 0.45))
    mat, nt, surface = bare_material("Glass")
    nt.links.new(shader_node(nt, "ShaderNodeBsdfGlass", IOR=1.45, Roughness=0.0).outputs[0], surface)
    _object(bpy.ops.mesh.primitive_uv_sphere_add, mat, smooth=True, radius=0.6, location=(-0.9, -0.2, 0.6))
    block = _material("Tinted glass", (0.6, 0.8, 1.0), Roughness=0.0, IOR=1.5, **{"Transmission Weight": 1.0})
    _object(bpy.ops.mesh.primitive_cube_add, block, size=0.8, location=(0.9, -0.3, 0.4))
    _object(bpy.ops.mesh.primitive_plane_add, mat, size=1.0, location=(0.1, -1.2, 0.9), rotation=(1.5708, 0, 0.3))
    _camera((0, -6, 2.2), (0, 0, 0.6))


def coated():
    """Principled BSDFs with a coat under a studio HDRI (city): a red paint (a sharp coat over a rough base), a
    coated metal and a half coat on a blue plastic."""
    bpy = _bpy()
    _start()
    _hdri_world("city.exr")
    _floor(Roughness=0.8)
    _object(bpy.ops.mesh.primitive_uv_sphere_add,
            _material("Paint", (0.6, 0.05, 0.04), Roughness=0.5, **{"Coat Weight": 1.0, "Coat Roughness": 0.03}),
            smooth=True, radius=0.8, location=(-1.6, 0, 0.8), segments=48, ring_count=24)
    _object(bpy.ops.mesh.primitive_uv_sphere_add,
            _material("CoatedMetal", (0.9, 0.7, 0.3), Metallic=1.0, Roughness=0.4,
                      **{"Coat Weight": 1.0, "Coat Roughness": 0.05}),
            smooth=True, radius=0.8, location=(0.1, 0.3, 0.8), segments=48, ring_count=24)
    _object(bpy.ops.mesh.primitive_monkey_add,
            _material("HalfCoat", (0.1, 0.25, 0.7), Roughness=0.35, **{"Coat Weight": 0.5, "Coat Roughness": 0.1}),
            smooth=True, location=(1.7, 0, 0.8))
    _camera((0, -6.5, 2.4), (0, 0, 0.7))


def sky():
    """Blender's Sky Texture as the world (single scattering: Nishita in 4.x, Single Scattering in 5.x) with
    its sun disc low in the afternoon: the sky's light and the sun's sharp shadows on a floor, a white cube, a
    red sphere and a glossy metal cylinder."""
    bpy = _bpy()
    _start()
    world = bpy.data.worlds.new("Sky")
    world.use_nodes = True
    nt = world.node_tree
    bg = nt.nodes["Background"]
    bg.inputs["Strength"].default_value = 0.04
    tex = nt.nodes.new("ShaderNodeTexSky")
    types = [e.identifier for e in tex.bl_rna.properties["sky_type"].enum_items]
    tex.sky_type = "NISHITA" if "NISHITA" in types else "SINGLE_SCATTERING"
    tex.sun_elevation, tex.sun_rotation = math.radians(24.0), math.radians(-130.0)
    nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
    bpy.context.scene.world = world
    _floor((0.6, 0.6, 0.6), Roughness=0.7)
    _object(bpy.ops.mesh.primitive_cube_add, _material("White", (0.85, 0.85, 0.85), Roughness=0.5),
            size=1.2, location=(-1.3, 0.5, 0.6), rotation=(0, 0, 0.4))
    _object(bpy.ops.mesh.primitive_uv_sphere_add, _material("Red", (0.7, 0.1, 0.08), Roughness=0.35),
            smooth=True, radius=0.6, location=(0.6, -0.2, 0.6))
    _object(bpy.ops.mesh.primitive_cylinder_add, _material("Steel", (0.8, 0.8, 0.85), Metallic=1.0, Roughness=0.25),
            smooth=True, radius=0.35, depth=1.6, location=(1.9, 1.0, 0.8))
    _camera((0.5, -7.0, 2.6), (0.2, 0.3, 0.6))


SCENES = {f.__name__: f for f in (hdri_metal, hdri_sun, lamps, node_groups, textures, emission, gltf,
                                  vertex_colours, shader_mixes, pbr_maps, glass, sky, coated)}


def build_corpus(folder, names=None) -> list[Path]:
    """Build the corpus scenes (all, or ``names``) and save them as ``folder/<name>.blend``."""
    bpy = _bpy()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names or SCENES:
        if name not in SCENES:
            raise ValueError(f"unknown corpus scene {name!r}: use one of {', '.join(SCENES)}")
        SCENES[name]()
        path = folder / f"{name}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False, compress=True)
        paths.append(path)
    return paths
