"""Built-in demo scenes, made with ``bpy`` alone (no downloaded assets): benchmarks.md section 4.

- ``interior``: a room open on one side, lit by an area light (soft shadows) and the sky through the
  opening; the expensive channel is one diffuse bounce.
- ``outdoor``: a sun, a ground with an image texture made here (procedural pixels, packed in the .blend)
  and more than 10,000 geometry-nodes instances of two small plants (one mesh each, shared).
- ``highpoly``: Suzanne subdivided five times (about a million triangles) on a floor, lit by a spot and
  a point light.

Each builder empties the current file, builds the scene, points the camera at it and stores the engine's
recommended settings in ``scene.pyramid`` when the extension is registered.
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from .. import compat

SCENES = ("interior", "outdoor", "highpoly")


def _material(name, colour, **inputs):
    mat = bpy.data.materials.new(name)
    bsdf = compat.enable_nodes(mat).nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    mat.diffuse_color = (*colour, 1.0)
    return mat


def _add(obj_op, material=None, smooth=False, **kwargs):
    obj_op(**kwargs)
    obj = bpy.context.object
    if smooth:
        obj.data.shade_smooth()
    if material is not None:
        obj.data.materials.append(material)
    return obj


def _world(colour, strength):
    world = bpy.data.worlds.new("World")
    bg = compat.enable_nodes(world).nodes["Background"]
    bg.inputs["Color"].default_value = (*colour, 1.0)
    bg.inputs["Strength"].default_value = strength
    world.color = colour
    bpy.context.scene.world = world


def _camera(location, target, lens=35.0):
    data = bpy.data.cameras.new("Camera")
    data.lens = lens
    cam = bpy.data.objects.new("Camera", data)
    bpy.context.scene.collection.objects.link(cam)
    cam.location = location
    direction = np.asarray(target, float) - np.asarray(location, float)
    from mathutils import Vector

    cam.rotation_euler = Vector(direction).to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = cam
    return cam


def _settings(scene, **values):
    settings = getattr(scene, "pyramid", None)
    if settings is None:
        return
    for key, value in values.items():
        setattr(settings, key, value)


def _start(width, height):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = int(width), int(height)
    scene.render.resolution_percentage = 100
    # Standard view transform: the PNGs written from the linear passes use the plain sRGB curve too.
    scene.view_settings.view_transform = "Standard"
    return scene


def interior(width=640, height=400):
    """A lit interior with soft shadows; the diffuse bounce is the expensive channel."""
    scene = _start(width, height)
    _world((0.55, 0.7, 1.0), 1.0)
    wall = _material("Wall", (0.75, 0.72, 0.68))
    floor = _material("Floor", (0.45, 0.3, 0.2), Roughness=0.4)
    ceiling = _material("Ceiling", (0.85, 0.85, 0.85))
    # The room: floor, ceiling, back and side walls; open towards -Y (the camera looks in from there).
    _add(bpy.ops.mesh.primitive_plane_add, floor, size=8, location=(0, 0, 0))
    _add(bpy.ops.mesh.primitive_plane_add, ceiling, size=8, location=(0, 0, 4), rotation=(math.pi, 0, 0))
    _add(bpy.ops.mesh.primitive_plane_add, wall, size=8, location=(0, 4, 2), rotation=(math.pi / 2, 0, 0))
    _add(bpy.ops.mesh.primitive_plane_add, wall, size=8, location=(-4, 0, 2), rotation=(0, math.pi / 2, 0))
    side = _add(bpy.ops.mesh.primitive_plane_add, wall, size=8, location=(4, 0, 2), rotation=(0, -math.pi / 2, 0))
    # A window in the right wall: the sky comes in there.
    bpy.ops.object.select_all(action="DESELECT")
    hole = _add(bpy.ops.mesh.primitive_cube_add, None, size=1.0, location=(4, 1, 2.2))
    hole.scale = (1.0, 1.2, 0.8)
    mod = side.modifiers.new("window", "BOOLEAN")
    mod.object = hole
    mod.operation = "DIFFERENCE"
    hole.hide_render = True
    hole.hide_viewport = True
    # Furniture.
    red = _material("Red", (0.7, 0.08, 0.06), Roughness=0.3)
    blue = _material("Blue", (0.1, 0.2, 0.6), Roughness=0.5)
    white = _material("White", (0.9, 0.9, 0.9), Roughness=0.2)
    gold = _material("Gold", (0.9, 0.65, 0.25), Metallic=0.3, Roughness=0.35)
    _add(bpy.ops.mesh.primitive_uv_sphere_add, red, smooth=True, radius=0.7, location=(-1.4, 1.2, 0.7),
         segments=48, ring_count=24)
    _add(bpy.ops.mesh.primitive_cube_add, blue, size=1.4, location=(1.3, 1.8, 0.7), rotation=(0, 0, 0.5))
    _add(bpy.ops.mesh.primitive_cylinder_add, white, smooth=False, radius=0.35, depth=2.2,
         location=(0.2, 2.6, 1.1), vertices=48)
    monkey = _add(bpy.ops.mesh.primitive_monkey_add, gold, smooth=True, size=0.9, location=(0.0, 0.6, 0.55),
                  rotation=(0.3, 0, 0.3))
    monkey.modifiers.new("sub", "SUBSURF").levels = 2
    monkey.modifiers["sub"].render_levels = 2
    # Soft light: an area light under the ceiling.
    bpy.ops.object.light_add(type="AREA", location=(0.0, 1.0, 3.9))
    light = bpy.context.object
    light.data.energy = 120.0
    light.data.size = 1.5
    light.data.color = (1.0, 0.93, 0.85)
    _camera((0.3, -5.2, 2.3), (0.0, 1.4, 1.0), lens=30.0)
    _settings(scene, indirect="diffuse", indirect_samples=32, light_samples=4, threshold=1.0)
    return scene


def ground_texture(size=512, seed=7) -> np.ndarray:
    """A grass-and-soil texture as (size, size, 4) float32 in [0, 1] (sRGB values), made from noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    noise = np.zeros((size, size))
    for octave in range(5):
        n = 4 * 2**octave
        grid = rng.random((n + 1, n + 1))
        gx, gy = x * n, y * n
        i, j = gx.astype(int), gy.astype(int)
        fx, fy = gx - i, gy - j
        fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
        v = (grid[j, i] * (1 - fx) * (1 - fy) + grid[j, i + 1] * fx * (1 - fy)
             + grid[j + 1, i] * (1 - fx) * fy + grid[j + 1, i + 1] * fx * fy)
        noise += v / 2**octave
    noise /= noise.max()
    tiles = ((np.floor(x * 8) + np.floor(y * 8)) % 2) * 0.08
    grass = np.array([0.30, 0.45, 0.16])
    soil = np.array([0.45, 0.34, 0.22])
    t = np.clip(noise * 1.6 - 0.4 + tiles, 0, 1)[..., None]
    rgb = grass * t + soil * (1 - t)
    out = np.ones((size, size, 4), np.float32)
    out[..., :3] = rgb
    return out


def outdoor(width=640, height=400, *, instances=12000):
    """Sun, textured ground and ``instances`` geometry-nodes instances (two plant meshes, shared)."""
    scene = _start(width, height)
    _world((0.45, 0.6, 0.9), 1.2)
    pixels = ground_texture()
    image = bpy.data.images.new("GroundTexture", pixels.shape[1], pixels.shape[0], alpha=True)
    image.pixels.foreach_set(pixels.ravel())
    image.pack()
    ground_mat = _material("Ground", (1, 1, 1), Roughness=0.9)
    nt = ground_mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.extension = "REPEAT"
    mapping = nt.nodes.new("ShaderNodeMapping")
    coords = nt.nodes.new("ShaderNodeTexCoord")
    nt.links.new(coords.outputs["UV"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    ground = _add(bpy.ops.mesh.primitive_plane_add, ground_mat, size=60, location=(0, 0, 0))
    # UVs repeat the texture 6 times across the ground (the UVs themselves, since the mapping node is not
    # read by the engine).
    uv = np.empty(len(ground.data.loops) * 2, np.float32)
    ground.data.uv_layers.active.uv.foreach_get("vector", uv)
    ground.data.uv_layers.active.uv.foreach_set("vector", uv * 6.0)
    # Two plant meshes in a collection that geometry nodes picks from.
    plants = bpy.data.collections.new("Plants")
    green = _material("Leaves", (0.12, 0.35, 0.08), Roughness=0.7)
    flower = _material("Flower", (0.8, 0.7, 0.1), Roughness=0.4)
    for name, mat, op, kwargs in (("Bush", green, bpy.ops.mesh.primitive_ico_sphere_add,
                                   {"subdivisions": 2, "radius": 0.2}),
                                  ("Stalk", flower, bpy.ops.mesh.primitive_cone_add,
                                   {"vertices": 8, "radius1": 0.08, "depth": 0.6})):
        obj = _add(op, mat, **kwargs)
        obj.name = name
        bpy.context.scene.collection.objects.unlink(obj)
        plants.objects.link(obj)
    tree = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n = tree.nodes
    gi, go = n.new("NodeGroupInput"), n.new("NodeGroupOutput")
    dist = n.new("GeometryNodeDistributePointsOnFaces")
    dist.distribute_method = "RANDOM"
    dist.inputs["Density"].default_value = instances / (60.0 * 60.0)
    dist.inputs["Seed"].default_value = 3
    info = n.new("GeometryNodeCollectionInfo")
    info.inputs["Collection"].default_value = plants
    info.inputs["Separate Children"].default_value = True
    info.inputs["Reset Children"].default_value = True
    iop = n.new("GeometryNodeInstanceOnPoints")
    iop.inputs["Pick Instance"].default_value = True
    rnd_scale = n.new("FunctionNodeRandomValue")
    rnd_scale.data_type = "FLOAT"
    rnd_scale.inputs["Min"].default_value = 0.6
    rnd_scale.inputs["Max"].default_value = 1.6
    rnd_rot = n.new("FunctionNodeRandomValue")
    rnd_rot.data_type = "FLOAT_VECTOR"
    rnd_rot.inputs["Min"].default_value = (0.0, 0.0, 0.0)
    rnd_rot.inputs["Max"].default_value = (0.0, 0.0, 6.28)
    join = n.new("GeometryNodeJoinGeometry")
    links = tree.links
    links.new(gi.outputs[0], dist.inputs["Mesh"])
    links.new(dist.outputs["Points"], iop.inputs["Points"])
    links.new(info.outputs[0], iop.inputs["Instance"])
    links.new(rnd_scale.outputs["Value"], iop.inputs["Scale"])
    links.new(rnd_rot.outputs["Value"], iop.inputs["Rotation"])
    links.new(gi.outputs[0], join.inputs[0])
    links.new(iop.outputs[0], join.inputs[0])
    links.new(join.outputs[0], go.inputs[0])
    ground.modifiers.new("scatter", "NODES").node_group = tree
    bpy.ops.object.light_add(type="SUN", rotation=(math.radians(50), 0.0, math.radians(35)))
    sun = bpy.context.object
    sun.data.energy = 4.0
    sun.data.angle = math.radians(2.0)
    _camera((0.0, -22.0, 4.0), (0.0, 0.0, 0.0), lens=35.0)
    _settings(scene, indirect="diffuse", indirect_samples=16, light_samples=2, threshold=1.0)
    return scene


def highpoly(width=640, height=400, *, levels=5):
    """Suzanne subdivided ``levels`` times (5: about a million triangles) on a floor."""
    scene = _start(width, height)
    _world((0.3, 0.32, 0.35), 1.0)
    _add(bpy.ops.mesh.primitive_plane_add, _material("Floor", (0.6, 0.6, 0.6)), size=10)
    monkey = _add(bpy.ops.mesh.primitive_monkey_add, _material("Clay", (0.8, 0.45, 0.3), Roughness=0.45),
                  smooth=True, size=2.0, location=(0, 0, 1.2), rotation=(0.4, 0, 0))
    sub = monkey.modifiers.new("sub", "SUBSURF")
    sub.levels = sub.render_levels = int(levels)
    bpy.ops.object.light_add(type="SPOT", location=(3.0, -3.0, 5.0))
    spot = bpy.context.object
    spot.data.energy = 1500.0
    spot.data.spot_size = math.radians(50)
    spot.data.spot_blend = 0.3
    spot.data.shadow_soft_size = 0.3
    spot.rotation_euler = (math.radians(40), 0.0, math.radians(45))
    bpy.ops.object.light_add(type="POINT", location=(-3.0, -2.0, 3.0))
    bpy.context.object.data.energy = 300.0
    _camera((0.0, -6.5, 2.6), (0.0, 0.0, 1.1), lens=45.0)
    _settings(scene, indirect="diffuse", indirect_samples=16, light_samples=4, threshold=1.0)
    return scene


def build(name: str, width: int = 640, height: int = 400):
    """Build demo scene ``name`` (one of :data:`SCENES`) in the current Blender session."""
    builders = {"interior": interior, "outdoor": outdoor, "highpoly": highpoly}
    if name not in builders:
        raise ValueError(f"unknown demo scene {name!r}: use one of {', '.join(SCENES)}")
    return builders[name](width, height)
