"""The scene sampler's GLSL against its numpy twin (samplers/scene_reference.py) on a small scene built
without Blender: instanced meshes with flat and smooth normals, every light type with shadow rays, GGX
specular, ambient occlusion and the world term, metallic and emissive materials.

Tolerance: llvmpipe's sin/cos/sqrt differ from numpy's in the last bits, so a shadow or AO ray that grazes
an edge may flip; at least 98% of pixels agree within 2e-3 + 1e-3 x value per channel, and the mean
absolute difference is below 1e-3."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pyramid.core.config import DEFAULT
from pyramid.core.guide import same_surface
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.gpu.reflection_grid import SPACING as GRID_SPACING
from pyramid.samplers.scene import SceneSampler
from pyramid.samplers.scene_reference import SceneReferenceSampler, valid_specular_normal
from pyramid.scene.data import (
    LIGHT_AREA_RECT,
    LIGHT_POINT,
    LIGHT_SPOT,
    LIGHT_SUN,
    Camera,
    Light,
    Material,
    MeshData,
    SceneData,
    Texture,
    World,
)


def perspective(fov_y, aspect, near, far):
    f = 1.0 / math.tan(fov_y / 2)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)], [0, 0, -1, 0]])


def look_at(eye, target, up=(0, 0, 1)):
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


def box():
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0, 1)], np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    t = np.array([tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))], np.int32)
    return MeshData(v, t, np.zeros(len(t), np.int32), name="box")


def sphere(n=16):
    th, ph = np.meshgrid(np.linspace(0, math.pi, n + 1), np.linspace(0, 2 * math.pi, 2 * n + 1), indexing="ij")
    v = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    idx = np.arange(len(v)).reshape(n + 1, 2 * n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    t = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    t = t[np.abs(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])).sum(-1) > 1e-9].astype(np.int32)
    normals = v[t].astype(np.float32)
    return MeshData(v.astype(np.float32) * 0.6, t, np.full(len(t), 1, np.int32), normals=normals, name="sphere")


def scene(width=40, height=30, lights=("point", "sun", "spot", "area")):
    plane = MeshData(np.array([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.full(2, 2, np.int32), name="ground")
    # (the red one's F0 is water's, IOR 1.33; the ground's has no specular, as a Diffuse BSDF)
    mats = [Material("red", (0.8, 0.1, 0.1), roughness=0.3, specular=0.02),
            Material("gold", (1.0, 0.8, 0.3), metallic=0.8, roughness=0.4),
            Material("grey", (0.6, 0.6, 0.6), emission=(0.05, 0.0, 0.0), specular=0.0)]
    m_box2 = np.eye(4)
    m_box2[:3, :3] = np.diag([0.6, 1.4, 0.8]) @ np.array([[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]])
    m_box2[:3, 3] = (1.3, 0.6, 0.0)
    m_box = np.eye(4)
    m_box[:3, 3] = (-1.2, 0.3, 0.0)
    m_sph = np.eye(4)
    m_sph[:3, 3] = (0.1, -0.4, 0.6)
    all_lights = {
        "point": Light(LIGHT_POINT, np.array([1.5, -2.0, 3.0]), np.array([0, 0, -1.0]), np.array([4.0, 4.0, 3.5]),
                       radius=0.2),
        "sun": Light(LIGHT_SUN, np.zeros(3), -np.array([0.3, 0.4, 0.866]) / np.linalg.norm([0.3, 0.4, 0.866]),
                     np.array([1.5, 1.4, 1.2]), radius=0.02),
        "spot": Light(LIGHT_SPOT, np.array([-2.0, -1.0, 3.0]), -np.array([-0.4, -0.2, 1.0]) / np.linalg.norm(
            [-0.4, -0.2, 1.0]), np.array([6.0, 5.0, 4.0]), spot_cos=math.cos(0.5), spot_smooth=0.05),
        "area": Light(LIGHT_AREA_RECT, np.array([0.0, 1.5, 2.5]), np.array([0.0, -0.5, -0.866]),
                      np.array([2.0, 2.0, 2.0]), axis_u=np.array([0.5, 0, 0]),
                      axis_v=np.array([0, 0.866, -0.5]) * 0.3),
    }
    W, H = width, height
    cam = Camera(look_at((0.5, -6.0, 3.0), (0.0, 0.3, 0.5)), perspective(math.radians(40), W / H, 0.1, 100.0),
                 False, 0.1, 100.0, (W, H), (0, 0, W, H))
    return SceneData([box(), sphere(), plane], np.array([0, 0, 1, 2], np.int32),
                     np.stack([m_box, m_box2, m_sph, np.eye(4)]), mats, [], [all_lights[k] for k in lights],
                     World((0.2, 0.25, 0.3)), cam)


def compare(gpu, ref):
    diff = np.abs(gpu - ref)
    ok = diff <= 2e-3 + 1e-3 * np.abs(ref)
    return ok.all(-1).mean(), diff.mean()


def glsl_and_numpy(sc, w=40, h=30, config=DEFAULT, **options):
    """The naive GLSL render of ``sc`` (SceneSampler ``options``, pyramid ``config``) and the numpy twin's
    image of it, with the twin and the pixel centres (x, y) it sampled, for looking up what lies under them."""
    sampler = SceneSampler(sc, **options)
    pyr = GPUPyramid(sampler, config)
    try:
        image, _ = pyr.render_naive(w, h)
        ref_s = SceneReferenceSampler(sampler)
        y, x = np.mgrid[0:h, 0:w]
        px, py = (x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32)
        ref = ref_s.final(ref_s.sample(px, py).reshape(h, w, 4))
    finally:
        pyr.release()
        sampler.release()
    return image, ref, ref_s, px, py


@pytest.mark.parametrize("indirect, lights", [("none", ("point", "sun")), ("ao", ("spot", "area")),
                                              ("ao", ("point", "sun", "spot", "area"))])
def test_glsl_shading_matches_numpy(gl, indirect, lights):
    sc = scene(lights=lights)
    sampler = SceneSampler(sc, indirect=indirect, indirect_samples=6, light_samples=3, ao_distance=1.5)
    pyr = GPUPyramid(sampler, DEFAULT)
    image, _ = pyr.render_naive(40, 30)
    pyr.release()
    ref_s = SceneReferenceSampler(sampler)
    y, x = np.mgrid[0:30, 0:40]
    values = ref_s.sample((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
    ref = ref_s.final(values.reshape(30, 40, 4))
    frac, mean = compare(image, ref)
    sampler.release()
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    # The scene is actually lit and shadowed: not a constant image.
    assert ref[..., :3].std() > 0.02


def test_aux_passes_are_albedo_and_camera_depth(gl):
    sc = scene(lights=("sun",))
    sampler = SceneSampler(sc, indirect="none")
    pyr = GPUPyramid(sampler, DEFAULT)
    pyr.render(40, 30, 0.05)
    pyr.release()
    albedo, depth = sampler.read_aux()
    sampler.release()
    ref_s = SceneReferenceSampler(sampler)
    y, x = np.mgrid[0:30, 0:40]
    o, d, hit = ref_s._primary((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
    hitm = (hit["instance"] >= 0).reshape(30, 40)
    assert np.all(depth[~hitm] == 1e10)
    # Depth along the view axis: t times cos(ray, axis) plus the near-plane start, for hits.
    h = hitm.ravel()
    p = o[h] + hit["t"][h, None] * d[h]
    assert np.allclose(depth[hitm], p @ sc.camera.forward, rtol=1e-4)
    ground = albedo[hitm & (np.abs(albedo - 0.6).max(-1) < 1e-6)]
    assert len(ground) > 100


def test_without_demultiplexing_the_sample_is_the_colour(gl):
    """SCENE_DEMULTIPLEX 0: the sample is the composited colour (world where nothing is hit) and the final
    pass passes it through; GLSL against numpy with the tolerances of the shading test."""
    sc = scene(lights=("point", "sun"))
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, ao_distance=1.5,
                           demultiplex=False)
    pyr = GPUPyramid(sampler, DEFAULT)
    image, _ = pyr.render_naive(40, 30)
    pyr.release()
    ref_s = SceneReferenceSampler(sampler)
    y, x = np.mgrid[0:30, 0:40]
    values = ref_s.sample((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
    ref = ref_s.final(values.reshape(30, 40, 4))
    assert np.array_equal(ref, values.reshape(30, 40, 4))
    frac, mean = compare(image, ref)
    # The same scene demultiplexed gives the same naive image (one sample per pixel either way), with the
    # reflections traced at every pixel as the undemultiplexed samples trace them (no reflection grid).
    demux = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, ao_distance=1.5, bvh=sampler.bvh,
                         reflection_grid=False)
    pyr = GPUPyramid(demux, DEFAULT)
    image_demux, _ = pyr.render_naive(40, 30)
    pyr.release()
    sampler.release()
    demux.release()
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    assert np.abs(image - image_demux).max() < 1e-4
    assert (ref[..., 3] == 1.0).all() and ref[..., :3].std() > 0.02


def test_step_count_mode_counts_every_ray(gl):
    """count_steps (bench scene --work): each pixel's value is the BVH loop steps of all its rays, a whole
    number; a pixel whose camera ray hits something takes more with AO rays added, one that sees only the
    world takes the same (it casts no secondary rays)."""
    sc = scene(lights=("sun",))
    counts = {}
    for indirect in ("none", "ao"):
        sampler = SceneSampler(sc, indirect=indirect, indirect_samples=6, light_samples=1, count_steps=True)
        pyr = GPUPyramid(sampler, DEFAULT)
        counts[indirect] = pyr.render_naive(40, 30)[0][..., 0]
        pyr.release()
        sampler.release()
    base, ao = counts["none"], counts["ao"]
    assert np.array_equal(base, np.round(base)) and base.min() >= 1
    ref_s = SceneReferenceSampler(SceneSampler(sc, indirect="none"))
    y, x = np.mgrid[0:30, 0:40]
    _, _, hit = ref_s._primary((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
    hitm = (hit["instance"] >= 0).reshape(30, 40)
    assert 0 < hitm.sum() < hitm.size
    assert np.all(ao[hitm] >= base[hitm] + 6)  # six AO rays, at least one step each
    assert np.array_equal(ao[~hitm], base[~hitm])


def orthographic(half_h, aspect, near, far):
    return np.array([[1 / (half_h * aspect), 0, 0, 0], [0, 1 / half_h, 0, 0],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)], [0, 0, 0, 1]])


@pytest.mark.parametrize("camera", ["perspective", "orthographic", "border"])
def test_rasterised_primary_visibility_gives_the_traced_image(gl, camera):
    """primary='raster' (gpu/raster.py) finds the surface under each pixel by rasterising, then hits that
    triangle with the pixel's own ray; the naive image, the Albedo and Depth passes and a pyramid render
    are then bit for bit those of primary='trace', also for an orthographic camera and a border window."""
    sc = scene(48, 36)
    if camera == "orthographic":
        sc.camera.projection = orthographic(2.5, 48 / 36, 0.1, 100.0)
        sc.camera.ortho = True
    if camera == "border":
        sc.camera.window = (7, 5, 30, 22)
    w, h = sc.camera.window[2], sc.camera.window[3]
    out = {}
    for mode in ("trace", "raster"):
        sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, primary=mode)
        pyr = GPUPyramid(sampler, DEFAULT)
        naive, _ = pyr.render_naive(w, h)
        albedo, depth = sampler.read_aux()
        image = pyr.render(w, h, 0.05).image
        pyr.release()
        sampler.release()
        assert sampler.raster_primary == (mode == "raster")
        out[mode] = (naive, albedo, depth, image)
    for a, b in zip(out["trace"], out["raster"], strict=True):
        assert np.array_equal(a, b, equal_nan=True)
    depth = out["raster"][2]
    assert 0.05 < (depth < 1e10).mean() < 0.95  # objects and background both in view


def test_primary_mode_choice():
    """'auto' rasterises only what it can show exactly and cheaply."""
    sc = scene(40, 30)
    assert SceneSampler(sc).raster_primary  # ~700 triangles for 1200 pixels
    assert not SceneSampler(scene(8, 6)).raster_primary  # more triangles than pixels are worth it
    sc.materials[0].alpha = 0.4  # alpha-clipped: rays pass through, a raster would not
    assert not SceneSampler(sc).raster_primary
    with pytest.raises(ValueError, match="alpha"):
        SceneSampler(sc, primary="raster")
    moved = scene(40, 30)  # far from the origin, camera too: camera-relative coordinates stay small
    moved.instance_matrix = moved.instance_matrix.copy()
    moved.instance_matrix[:, :3, 3] += 1e9
    moved.camera.world_from_camera = moved.camera.world_from_camera.copy()
    moved.camera.world_from_camera[:3, 3] += 1e9
    assert SceneSampler(moved).raster_primary
    far = scene(40, 30)  # one object 1e9 from the camera: float32 clip coordinates would lose the pixel
    far.instance_matrix = far.instance_matrix.copy()
    far.instance_matrix[0, :3, 3] += 1e9
    assert not SceneSampler(far).raster_primary
    with pytest.raises(ValueError, match="primary"):
        SceneSampler(scene(40, 30), primary="gbuffer")


def test_visibility_raster_runs_once_per_render(gl):
    """A render's previews (the viewport's progress) and its output share one visibility raster, with the
    same image as a render without previews; every new render (pyramid or naive) rasterises again."""
    sc = scene(40, 30)
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, primary="raster")
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        plain = pyr.render(40, 30, 0.05).image
        vis = sampler._visibility
        assert vis.draws == 1
        st = pyr.stepper(40, 30, 0.05)
        previews = 0
        while st.step():
            st.preview()
            previews += 1
        assert previews >= 2 and np.array_equal(st.result().image, plain, equal_nan=True)
        assert sampler._surfaces_cached == 1  # the output composited from the surfaces the previews found
        assert vis.draws == 2
        pyr.render_naive(40, 30)
        assert vis.draws == 3
        sampler.update_camera(replace(sc.camera))  # a new camera object: drawn again even within a render
        st = pyr.stepper(40, 30, 0.05)
        st.step()
        st.preview()
        sampler.update_camera(replace(sc.camera))
        while st.step():
            pass
        st.result()  # the output pass
        assert vis.draws == 5
    finally:
        pyr.release()
        sampler.release()


class _Drawn:
    """A compiled pass of a GPU pyramid that notes its name in ``drawn`` each time it draws (and draws)."""

    def __init__(self, inner, name, drawn):
        self._inner, self._name, self._drawn = inner, name, drawn

    def __getattr__(self, key):
        return getattr(self._inner, key)

    def draw(self, *a, **k):
        self._drawn.append(self._name)
        return self._inner.draw(*a, **k)


@pytest.mark.parametrize("primary, demultiplex, transparent",
                         [("trace", True, False), ("raster", True, True), ("trace", False, True)])
def test_final_passes_after_the_first_composite_from_the_surfaces_it_found(gl, primary, demultiplex, transparent):
    """The first final pass of a render finds each pixel's surface and keeps its albedo and material; the
    later ones (the previews, then the output) composite from those, so the output of a render with
    previews is the output of one without, bit for bit: metallic, emission, the world behind and a
    transparent film included; a first look (a pass over some pixels only) leaves the kept surfaces as
    they were."""
    sc = replace(scene(48, 36), film_transparent=transparent)
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, primary=primary,
                           demultiplex=demultiplex)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        plain = pyr.render(48, 36, 0.05)
        albedo, depth = sampler.read_aux()
        st = pyr.stepper(48, 36, 0.05, first_look=2)
        cached, drawn = [], []
        for name in ("p_preview", "p_preview_stored", "p_output", "p_output_stored"):
            setattr(pyr, name, _Drawn(getattr(pyr, name), name, drawn))
        while st.step():
            st.preview()
            cached.append(sampler._surfaces_cached)
        out = st.result()
        cached.append(sampler._surfaces_cached)
        assert cached[0] == 0 and cached[-1] == 1 and cached.count(0) <= 2  # the look, then the first full pass
        # the passes after the first full one ran the programs without the tracing code
        assert drawn[-1] == "p_output_stored" and "p_preview_stored" in drawn
        assert [d.endswith("_stored") for d in drawn] == [c == 1 for c in cached]
        np.testing.assert_array_equal(out.image, plain.image)
        a2, d2 = sampler.read_aux()
        np.testing.assert_array_equal(a2, albedo)
        np.testing.assert_array_equal(d2, depth)
    finally:
        pyr.release()
        sampler.release()


def environment_image(w=64, h=32, sun=60.0):
    """A sky with structure in both directions: a horizon gradient, coloured quadrants and a bright sun
    (with the default strength, a peak sampled as a light: scene/environment.py)."""
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    px = np.ones((h, w, 4), np.float32)
    px[..., 0] = 0.2 + 0.6 * v + 0.3 * (u > 0.5)
    px[..., 1] = 0.3 + 0.4 * np.sin(2 * np.pi * u) ** 2
    px[..., 2] = 0.9 - 0.5 * v
    px[..., :3] += sun * np.exp(-((u - 0.3) ** 2 + (v - 0.75) ** 2) / 0.002)[..., None]
    return px


@pytest.mark.parametrize("indirect, projection", [("none", "EQUIRECTANGULAR"), ("ao", "EQUIRECTANGULAR"),
                                                  ("ao", "MIRROR_BALL")])
def test_environment_world_matches_numpy(gl, indirect, projection):
    """An environment image lights the scene: the background the camera sees, its sun as a light with
    shadow rays, the world term (the irradiance map of the rest without an expensive channel, scaled by
    what the AO rays find unblocked), and the reflections in the metallic and the dielectric surfaces: GLSL
    against numpy, same tolerance as above."""
    from pyramid.scene.materials import mapping_direction_matrix

    sc = scene(lights=("sun",))
    sc.world = World((0.8, 0.8, 0.8), "environment", environment=environment_image(), projection=projection,
                     direction_matrix=mapping_direction_matrix("POINT", (0.2, 0.0, 1.1), (1, 1, 1)))
    sampler = SceneSampler(sc, indirect=indirect, indirect_samples=6, light_samples=3, ao_distance=1.5)
    assert sc.world.maps().peak is not None and sampler.gl_defines["SCENE_ENV_PEAK"] == 1
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        image, _ = pyr.render_naive(40, 30)
        ref_s = SceneReferenceSampler(sampler)
        y, x = np.mgrid[0:30, 0:40]
        values = ref_s.sample((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
        ref = ref_s.final(values.reshape(30, 40, 4))
        frac, mean = compare(image, ref)
        assert frac >= 0.98 and mean < 2e-3, (frac, mean)
        # The image shows through: the background varies, and the reflection differs from a uniform world's.
        _, depth = sampler.read_aux()
        sky = depth >= 1e9
        assert sky.any() and image[sky, :3].std() > 0.02
        sc2 = replace(sc, world=World((0.5, 0.5, 0.5)))
        flat = SceneReferenceSampler(SceneSampler(sc2, indirect=indirect, indirect_samples=6, light_samples=3,
                                                  ao_distance=1.5, bvh=sampler.bvh))
        flat_img = flat.final(flat.sample((x.ravel() + 0.5).astype(np.float32),
                                          (y.ravel() + 0.5).astype(np.float32)).reshape(30, 40, 4))
        assert np.abs(flat_img - ref)[~sky].mean() > 0.02
    finally:
        pyr.release()
        sampler.release()


def test_metal_reflects_a_uniform_world(gl):
    """A mirror-like metal under a uniform world and no light shows the world (times its colour), not black:
    where its mirror direction escapes, colour = base * (A + B) * world, A + B close to 1 when smooth."""
    sc = scene(lights=("sun",))
    sc.lights = []
    sc.materials[1] = Material("chrome", (0.9, 0.9, 0.9), metallic=1.0, roughness=0.05)
    sc.world = World((0.5, 0.6, 0.7))
    image, ref, ref_s, px, py = glsl_and_numpy(sc, indirect="none", light_samples=1)
    inst = ref_s._primary(px, py)[2]["instance"].reshape(30, 40)
    sphere_px = inst == 2  # the sphere's instance, chrome (material 1)
    assert sphere_px.sum() > 20
    colour = image[sphere_px, :3]
    # Most of the sphere sees the sky in its mirror direction: near 0.9 x world there.
    top = np.quantile(colour / np.array([0.5, 0.6, 0.7]), 0.75, axis=0)
    assert np.all(top > 0.75) and np.all(top < 1.0), top
    assert compare(image, ref)[0] >= 0.98


def test_a_mirror_shows_the_highlight_of_what_it_reflects(gl):
    """A mirror-like metal ground under a point light reflects a glossy dark sphere, whose highlight is most of
    its brightness: the surface a mirror ray hits is lit by the lights' specular as well as their diffuse (as a
    path tracer's light sample at the hit weighs its whole surface), so the reflected highlight is there, and
    gone when the sphere has no specular layer. GLSL as numpy, both times."""
    brightest = {}
    for specular in (0.0, 0.08):
        sc = scene(lights=("point",))
        sc.materials[1] = Material("glossy", (0.05, 0.05, 0.05), roughness=0.3, specular=specular)
        sc.materials[2] = Material("mirror", (0.9, 0.9, 0.9), metallic=1.0, roughness=0.02)
        image, ref, ref_s, px, py = glsl_and_numpy(sc, indirect="none", light_samples=1)
        o, d, hit = ref_s._primary(px, py)
        # the ground's pixels whose mirror ray (z flipped at the plane z = 0) meets the sphere
        g = np.flatnonzero(hit["instance"] == 3)
        p = (o[g] + d[g] * hit["t"][g, None]).astype(np.float32)
        mirrored = (d[g] * np.array([1, 1, -1], np.float32)).astype(np.float32)
        on_sphere = np.zeros(30 * 40, bool)
        on_sphere[g] = ref_s._trace(p + np.float32(1e-3) * mirrored, mirrored, 0.0, np.inf)["instance"] == 2
        on_sphere = on_sphere.reshape(30, 40)
        assert compare(image, ref)[0] >= 0.98
        assert on_sphere.sum() > 10
        brightest[specular] = float(image[on_sphere, :3].mean(-1).max())
    # the highlight reflected: several times the dark sphere's diffuse (about 0.05 x the light's)
    assert brightest[0.08] > 3 * brightest[0.0] and brightest[0.08] > 0.05, brightest


@pytest.mark.parametrize("specular", [0.0, 0.04, 0.08])
def test_a_dielectrics_specular_follows_its_f0(gl, specular):
    """A plane alone under a uniform world W, no lights, nothing occluding (indirect "none": its irradiance
    is W), seen from above at angles from 27 to 70 degrees off its normal. With no specular layer (F0 0, a
    Diffuse BSDF or Specular IOR Level 0) it shows exactly its albedo times W: no reflection, and the diffuse
    not darkened under a layer. With F0 0.04 and 0.08 the layer reflects W, more towards grazing angles, and
    the sum stays near W where the albedo is 1 (energy the layer takes from the diffuse). GLSL as numpy."""
    plane = MeshData(np.array([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]], np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(2, np.int32), name="plane")
    w, h = 24, 32
    cam = Camera(look_at((0.0, -2.0, 2.0), (0.0, 1.0, 0.0)), perspective(math.radians(50), w / h, 0.1, 200.0),
                 False, 0.1, 200.0, (w, h), (0, 0, w, h))
    images = {}
    for albedo in (0.5, 1.0):
        sc = SceneData([plane], np.array([0], np.int32), np.eye(4)[None],
                       [Material("plane", (albedo,) * 3, roughness=0.3, specular=specular)], [], [],
                       World((1.0, 1.0, 1.0)), cam)
        image, ref = glsl_and_numpy(sc, w, h, indirect="none", light_samples=1)[:2]
        assert compare(image, ref)[0] == 1.0
        images[albedo] = image[..., :3]
    half, white = images[0.5], images[1.0]
    if specular == 0.0:
        assert np.abs(half - 0.5).max() < 1e-5 and np.abs(white - 1.0).max() < 1e-5
        return
    near, far = half[0].mean(), half[-1].mean()  # rows bottom to top: the bottom row looks most steeply down
    assert 0.5 + 0.4 * specular < near < far, (near, far)
    assert far - near > 0.01
    assert np.abs(white - 1.0).max() < 0.06, np.abs(white - 1.0).max()


def test_emissive_triangles_light_the_scene(gl):
    """An emissive panel in a black world is a light: a floor point under a small panel of radiance L and
    area A at height h gets D = E / pi = L A / (pi h^2) (within 3%: the panel subtends 0.3 degrees), the
    panel's shadow falls, GLSL against numpy as above, and a diffuse bounce does not count the panel's
    emission a second time (the same D at the floor as with no bounce, within noise)."""
    h, half = 2.0, 0.1
    floor = MeshData(np.array([[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(2, np.int32), name="floor")
    panel = MeshData(np.array([[-half, -half, h], [half, -half, h], [half, half, h], [-half, half, h]], np.float32),
                     np.array([[0, 2, 1], [0, 3, 2]], np.int32), np.ones(2, np.int32), name="panel")
    mats = [Material("floor", (0.8, 0.8, 0.8)), Material("glow", (0, 0, 0), emission=(50.0, 40.0, 30.0))]
    W, H = 32, 24
    cam = Camera(look_at((0.0, -0.01, 1.2), (0.0, 0.0, 0.0)), perspective(math.radians(30), W / H, 0.05, 50.0),
                 False, 0.05, 50.0, (W, H), (0, 0, W, H))
    sc = SceneData([floor, panel, box()], np.array([0, 1, 2], np.int32),
                   np.stack([np.eye(4), np.eye(4), np.diag([0.3, 0.3, 0.3, 1.0]) @ np.eye(4)]), mats, [], [],
                   World((0.0, 0.0, 0.0)), cam)
    sc.instance_matrix[2, :3, 3] = (0.9, 0.0, 0.0)
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=4)
    assert sampler.emitters is not None and len(sampler.emitters) == 2
    ref_s = SceneReferenceSampler(sampler)
    centre = ref_s.light(np.array([W / 2], np.float32), np.array([H / 2], np.float32))
    area = (2 * half) ** 2
    expected = np.array([50.0, 40.0, 30.0]) * area / (np.pi * h * h)
    np.testing.assert_allclose(centre[0, :3], expected, rtol=0.03)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        image, _ = pyr.render_naive(W, H)
        y, x = np.mgrid[0:H, 0:W]
        ref = ref_s.final(ref_s.sample((x.ravel() + 0.5).astype(np.float32),
                                       (y.ravel() + 0.5).astype(np.float32)).reshape(H, W, 4))
        frac, mean = compare(image, ref)
        assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    finally:
        pyr.release()
        sampler.release()
    # A panel ten times wider (a third of the floor's sky): the bounce rays hit it often; counted again
    # there, its light would double at the floor's centre, where the bounce adds only the box's light.
    wide = replace(sc, instance_matrix=sc.instance_matrix.copy())
    wide.instance_matrix[1] = np.diag([10.0, 10.0, 1.0, 1.0])
    centre = {}
    for mode in ("ao", "diffuse"):
        s2 = SceneSampler(wide, indirect=mode, indirect_samples=16, light_samples=16)
        pyr = GPUPyramid(s2, DEFAULT)
        try:
            centre[mode] = pyr.render_naive(W, H)[0][H // 2 - 1: H // 2 + 1, W // 2 - 1: W // 2 + 1, 0].mean()
        finally:
            pyr.release()
            s2.release()
    assert centre["diffuse"] == pytest.approx(centre["ao"], rel=0.1), centre


def test_an_emitter_lights_what_sees_it_at_a_slant_far_from_the_origin(gl):
    """A small panel facing away from a floor point 2 to its side and 2 below it, the camera (the BVH's
    origin) 40 away: the point's D is L A cos cos / (pi d^2) (within 3%), GLSL against numpy. The shadow
    ray's origin is lifted off the floor by an amount that grows with its distance from the origin, and it
    used to reach the panel's plane before the shadow ray's margin (every ray blocked, D = 0): now the
    emitter's point is lifted toward the floor and the ray's reach counts from its own origin."""
    h, half, side = 2.0, 0.1, 2.0
    floor = MeshData(np.array([[-8, -8, 0], [8, -8, 0], [8, 8, 0], [-8, 8, 0]], np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(2, np.int32), name="floor")
    panel = MeshData(np.array([[-half, -half, h], [half, -half, h], [half, half, h], [-half, half, h]], np.float32),
                     np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.ones(2, np.int32), name="panel")  # (faces up)
    mats = [Material("floor", (0.8, 0.8, 0.8)), Material("glow", (0, 0, 0), emission=(50.0, 40.0, 30.0))]
    W, H = 9, 9
    target = np.array([side, 0.0, 0.0])
    cam = Camera(look_at(target + (0.0, -20.0, 34.6), target), perspective(math.radians(2), 1.0, 1.0, 100.0),
                 False, 1.0, 100.0, (W, H), (0, 0, W, H))
    sc = SceneData([floor, panel], np.array([0, 1], np.int32), np.stack([np.eye(4), np.eye(4)]), mats, [], [],
                   World((0.0, 0.0, 0.0)), cam)
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=64)
    d2 = side * side + h * h
    cos = h / math.sqrt(d2)
    expected = np.array([50.0, 40.0, 30.0]) * (2 * half) ** 2 * cos * cos / (np.pi * d2)
    ref = SceneReferenceSampler(sampler).light(np.array([W / 2], np.float32), np.array([H / 2], np.float32))
    np.testing.assert_allclose(ref[0, :3], expected, rtol=0.03)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        image, _ = pyr.render_naive(W, H)
    finally:
        pyr.release()
        sampler.release()
    np.testing.assert_allclose(image[H // 2, W // 2, :3], 0.8 * expected, rtol=0.03)


def test_vertex_colours_multiply_the_base_colour(gl):
    """A material that reads a colour attribute has its base colour multiplied by the corner colours,
    interpolated across each triangle (the box's corners: a colour per vertex): GLSL against numpy as
    above, and the box's pixels change colour with them while the other materials' do not."""
    sc = scene(lights=("sun", "area"))
    b = sc.meshes[0]
    rng = np.random.default_rng(4)
    per_vertex = np.ones((len(b.vertices), 4), np.float32)
    per_vertex[:, :3] = rng.uniform(0.1, 1.0, (len(b.vertices), 3))
    sc.meshes[0] = replace(b, colors=per_vertex[b.triangles])
    sc.materials[0] = replace(sc.materials[0], base_color=(1.0, 1.0, 1.0), vertex_color="Col")
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2)
    assert sampler.gl_defines["SCENE_HAS_COLORS"] == 1
    plain = SceneSampler(replace(sc, materials=[replace(sc.materials[0], vertex_color=None), *sc.materials[1:]]),
                         indirect="ao", indirect_samples=4, light_samples=2, bvh=sampler.bvh)
    images = []
    for smp in (sampler, plain):
        pyr = GPUPyramid(smp, DEFAULT)
        try:
            images.append(pyr.render_naive(40, 30)[0])
        finally:
            pyr.release()
    ref_s = SceneReferenceSampler(sampler)
    y, x = np.mgrid[0:30, 0:40]
    pos = (x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32)
    ref = ref_s.final(ref_s.sample(*pos).reshape(30, 40, 4))
    frac, mean = compare(images[0], ref)
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    _, _, hit = ref_s._primary(*pos)
    on_box = np.isin(hit["instance"].reshape(30, 40), (0, 1))
    differs = np.abs(images[0] - images[1]).max(-1) > 0.02
    assert on_box.sum() > 30 and differs[on_box].mean() > 0.8
    assert differs[~on_box].mean() < 0.2  # elsewhere only through what the box reflects or bounces
    sampler.release()
    plain.release()


def _naive(sc, bvh=None, **options):
    """The naive render of ``sc`` (its camera window) with the options of the shading tests, and the sampler's
    numpy twin's final image of the same samples."""
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, ao_distance=1.5, bvh=bvh,
                           **options)
    pyr = GPUPyramid(sampler, DEFAULT)
    w, h = sc.camera.window[2], sc.camera.window[3]
    try:
        image, _ = pyr.render_naive(w, h)
        ref_s = SceneReferenceSampler(sampler)
        y, x = np.mgrid[0:h, 0:w]
        values = ref_s.sample((x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32))
        ref = ref_s.final(values.reshape(h, w, 4))
        guide = ref_s.guide(w, h)
        return image, ref, guide, sampler.bvh
    finally:
        pyr.release()
        sampler.release()


def test_a_normal_mapped_rough_surface_traces_its_own_reflections(gl):
    """A Normal Map turns the mirror ray from texel to texel, which the reflection grid's anchors 4 pixels
    apart cannot follow: on a rough metal ground with one (8x8 texels of normals tilted every way) each pixel
    traces its own ray, as without the grid, while the rough boxes beside it still take the grid's."""
    sc = scene(80, 60, lights=("point", "sun"))
    rng = np.random.default_rng(3)
    n = np.concatenate([rng.uniform(-0.5, 0.5, (8, 8, 2)), np.ones((8, 8, 1))], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    tex = np.concatenate([0.5 * n + 0.5, np.ones((8, 8, 1))], -1).astype(np.float32)
    ground = sc.meshes[2]
    uv = ((ground.vertices[ground.triangles][..., :2] + 5.0) / 10.0 * 4.0).astype(np.float32)  # 4 repeats
    sc = replace(sc, meshes=[*sc.meshes[:2], replace(ground, uv=uv)],
                 materials=[*sc.materials[:2], Material("bumpy metal", (0.9, 0.9, 0.9), metallic=1.0,
                                                        roughness=0.3, normal_texture=0)],
                 textures=[Texture("normals", tex, "REPEAT", "Closest")])
    images = []
    for grid in (True, False):
        # (outlines antialiased: the pass draws the guide, which says what lies under each pixel)
        sampler = SceneSampler(sc, indirect="none", light_samples=2, reflection_grid=grid, antialias=True)
        pyr = GPUPyramid(sampler, DEFAULT)
        try:
            images.append(pyr.render_naive(80, 60)[0])
            guide = np.frombuffer(pyr._tex("guide").read(), np.uint32).reshape(60, 80, 4)
        finally:
            pyr.release()
            sampler.release()
    diff = np.abs(images[0] - images[1])[..., :3].max(-1)
    material = guide[..., 0] & 0xFFF
    hit = guide[..., 0] != 0xFFFFFFFF
    on_ground, on_boxes = hit & (material == 2), hit & (material != 2)
    # (the ground's outline pixels antialias with rays that may hit a box)
    inner = on_ground.copy()
    inner[1:-1, 1:-1] &= on_ground[:-2, 1:-1] & on_ground[2:, 1:-1] & on_ground[1:-1, :-2] & on_ground[1:-1, 2:]
    assert inner.sum() > 1000 and diff[inner].max() < 1e-6, diff[inner].max()
    assert (diff[on_boxes] > 1e-5).mean() > 0.2  # the grid is in use on the boxes


def test_valid_specular_normal_turns_only_as_far_as_the_reflection_needs():
    """Cycles' bump map correction (scene_surface.glsl: valid_specular_normal; here the numpy twin's, which
    the GLSL is tested against below): a shading normal whose mirror direction of the view would not rise
    min(0.9 v.ng, 0.01) over the surface is turned toward the geometric normal, in their common plane, until
    it rises exactly that much (the least turn); every other normal is left as it was. Hard cases: views
    within 0.01 degrees of grazing, normals tilted up to 89.9 degrees, a normal equal to ng, a view along
    ng."""
    rng = np.random.default_rng(7)
    n_rows = 20000
    ng = _unit(rng.normal(size=(n_rows, 3)))
    t = _unit(np.cross(ng, rng.normal(size=(n_rows, 3))))
    b = np.cross(ng, t)

    def around(elevation, azimuth):
        return _unit(np.cos(elevation)[:, None] * (np.cos(azimuth)[:, None] * t + np.sin(azimuth)[:, None] * b)
                     + np.sin(elevation)[:, None] * ng)

    v = around(np.radians(rng.uniform(0.01, 90.0, n_rows)), rng.uniform(0, 2 * np.pi, n_rows))
    n = around(np.radians(rng.uniform(0.1, 90.0, n_rows)), rng.uniform(0, 2 * np.pi, n_rows))
    n[:100], v[100:200] = ng[:100], ng[100:200]
    out = valid_specular_normal(ng, v, n)

    def height(normal):
        return _dot(2 * _dot(normal, v)[:, None] * normal - v, ng)

    bound = np.minimum(0.9 * _dot(v, ng), 0.01)
    valid = height(n) >= bound
    assert 0.2 < valid.mean() < 0.9  # (both kinds, many of each)
    np.testing.assert_array_equal(out[valid], n[valid])
    turned = ~valid
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=2e-6)
    np.testing.assert_allclose(height(out)[turned], bound[turned], atol=1e-4)  # rises just to the bound
    assert (_dot(out, ng)[turned] > _dot(n, ng)[turned]).all()  # turned toward ng
    side = _unit(np.cross(n[turned], ng[turned]))
    assert np.abs(_dot(out[turned], side)).max() < 2e-5  # in the plane of n and ng


def _unit(v):
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _dot(a, b):
    return (a * b).sum(-1)


def test_a_normal_map_tilted_away_from_the_viewer_reflects_as_a_tilted_normal_does(gl):
    """A Normal Map's normal and a smooth mesh's interpolated normal are corrected alike (the specular
    lobes' normal, valid_specular_normal, for the mirror ray, the lobe, the highlights and the layer's
    Fresnel; the diffuse keeps the shading normal). A rough metal and a glossy dielectric ground seen at
    grazing angles, a box on it and a sun (no reflection grid: it leaves normal-mapped surfaces to their own
    rays): with a Normal Map of one colour tilting every normal 30 degrees
    away from the camera, the GLSL renders it as a ground whose corners carry that tilted normal, and that
    one as its numpy twin (the shading tests' tolerance). Most of the ground's pixels need the correction
    there: their shading normal faces away from the view."""
    W, H = 60, 40
    tilt = math.radians(30)
    tilted = np.float32([0.0, math.sin(tilt), math.cos(tilt)])
    base = scene(W, H, lights=("sun",))
    ground = base.meshes[2]
    cam = Camera(look_at((0.3, -6.0, 0.9), (0.0, 3.0, 0.2)), perspective(math.radians(40), W / H, 0.1, 100.0),
                 False, 0.1, 100.0, (W, H), (0, 0, W, H))
    tex = np.broadcast_to(np.float32([*(0.5 * tilted + 0.5), 1.0]), (2, 2, 4)).copy()
    for ground_material in (Material("rough metal", (0.9, 0.8, 0.7), metallic=1.0, roughness=0.3),
                            Material("glossy", (0.3, 0.4, 0.6), roughness=0.2)):
        mapped = replace(base, meshes=[*base.meshes[:2], replace(ground, uv=(ground.vertices[ground.triangles][..., :2]
                                                                          / 10.0 + 0.5).astype(np.float32))],
                         materials=[*base.materials[:2], replace(ground_material, normal_texture=0)],
                         textures=[Texture("tilt", tex, "REPEAT", "Closest")], camera=cam)
        smooth = replace(base, meshes=[*base.meshes[:2], replace(ground, normals=np.broadcast_to(
                             tilted, (len(ground.triangles), 3, 3)).copy())],
                         materials=[*base.materials[:2], ground_material], camera=cam)
        options = {"indirect": "none", "light_samples": 2, "antialias": False, "reflection_grid": False}
        image_mapped = glsl_naive(mapped, W, H, **options)
        image, ref, ref_s, px, py = glsl_and_numpy(smooth, W, H, **options)
        o, d, hit = ref_s._primary(px, py)
        on_ground = hit["instance"] == 3
        s = ref_s._surface(o[on_ground], d[on_ground], {k: v[on_ground] for k, v in hit.items()})
        corrected = (np.abs(s["ns"] - s["n"]).max(-1) > 1e-4).mean()
        assert on_ground.mean() > 0.4 and corrected > 0.5, (on_ground.mean(), corrected)
        frac, mean = compare(image, ref)
        assert frac >= 0.98 and mean < 1e-3, (ground_material.name, frac, mean)
        ground_px = on_ground.reshape(H, W)
        diff = np.abs(image_mapped - image)[..., :3].max(-1)
        assert diff[ground_px].max() < 1e-3, (ground_material.name, diff[ground_px].max())


def glsl_naive(sc, w, h, **options):
    """The naive GLSL render of ``sc`` alone (a scene the numpy twin does not model: image textures)."""
    sampler = SceneSampler(sc, **options)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        return pyr.render_naive(w, h)[0]
    finally:
        pyr.release()
        sampler.release()


def test_reflection_grid_interpolates_rough_reflections_on_their_surface(gl):
    """The reflection grid (gpu/reflection_grid.py): rough surfaces take their reflections from the anchors
    around them on the same surface, at anchors the reflection traced there (blurred); a sharp surface (the
    ground at roughness 0.05) traces every pixel as without the grid. GLSL against numpy with the shading
    tests' tolerance, also for a border window starting on odd frame coordinates, whose pixels are the full
    frame's (the anchors lie on frame coordinates)."""
    sc = scene(80, 60, lights=("point", "sun"))
    sc.materials[2] = replace(sc.materials[2], roughness=0.05)
    grid, grid_ref, guide, bvh = _naive(sc)
    plain, plain_ref, _, _ = _naive(sc, bvh=bvh, reflection_grid=False)
    frac, mean = compare(grid, grid_ref)
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    material = guide[..., 0] & 0xFFF
    hit = guide[..., 0] != 0xFFFFFFFF
    sharp, rough = hit & (material == 2), hit & (material != 2)
    assert sharp.sum() > 1000 and rough.sum() > 400
    diff = np.abs(grid - plain)[..., :3].max(-1)
    assert diff[sharp].max() < 1e-6 and diff[~hit].max() == 0
    y, x = np.mgrid[0:60, 0:80]
    anchor = (x % GRID_SPACING == 0) & (y % GRID_SPACING == 0)
    # At anchors, what the ray traced there, but for the grid's blur (tests/test_reflection_blur.py), which
    # at pixels this large barely reaches the next anchor (measured: 9% of them moved, by at most 2e-4).
    assert diff[rough & anchor].max() < 1e-3
    # Between anchors what the mirror rays bring back is interpolated: it differs where they hit something
    # (measured: 0.60 of the pixels), by a fraction of what the image changes from one pixel to the next.
    between = rough & ~anchor
    assert (diff[between] > 1e-5).mean() > 0.3
    step = np.abs(plain[:, 1:] - plain[:, :-1])[..., :3].max(-1)[rough[:, 1:] & rough[:, :-1]].mean()
    assert diff[between].mean() < 0.25 * step, (diff[between].mean(), step)  # (measured: 0.0084 against 0.064)
    # A pixel with no anchor of its footprint on its surface (an outline, a crease) traces its own.
    x0, y0 = x - x % GRID_SPACING, y - y % GRID_SPACING
    xs = np.where(x % GRID_SPACING, x0 + GRID_SPACING, x0)
    ys = np.where(y % GRID_SPACING, y0 + GRID_SPACING, y0)
    inside = (xs < 80) & (ys < 60)  # (the anchors past the window's last column and row are not in the guide)
    xs, ys = np.minimum(xs, 79), np.minimum(ys, 59)
    on_surface = np.zeros_like(rough)
    for ax, ay in ((x0, y0), (xs, y0), (x0, ys), (xs, ys)):
        on_surface |= same_surface(guide, guide[ay, ax])
    alone = between & inside & ~on_surface
    assert alone.sum() >= 10 and diff[alone].max() < 1e-6, (alone.sum(), diff[alone].max())  # (measured: 29)
    # The numpy twin interpolates the same way (and traces without the grid).
    ref_diff = np.abs(grid_ref - plain_ref)[..., :3].max(-1)
    assert ref_diff[sharp].max() < 1e-6 and (ref_diff[between] > 1e-5).mean() > 0.3

    border = replace(sc, camera=replace(sc.camera, window=(7, 5, 50, 40)))
    part, part_ref, _, _ = _naive(border, bvh=bvh)
    frac, mean = compare(part, part_ref)
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    assert np.abs(part - grid[5:45, 7:57]).max() < 1e-5


def test_area_light_specular_needs_few_shadow_rays():
    """A soft light's specular is the unshadowed specular over SPECULAR_SAMPLES points of it times the share
    of the shadow rays' specular that is not blocked (scene_lighting.glsl: direct_light), so a highlight is
    not sampled by the shadow rays alone. The shading tests' scene under its area light alone, the ground
    glossy (roughness 0.3), the numpy twin's specular (the light's fourth channel) against one with 128
    shadow rays, over the pixels it lights: with 4 shadow rays the mean error is under 0.4 of the specular
    and under 8 times the error with 32 (measured 0.26 and 5.2; the estimate over the shadow rays alone,
    before: 0.59 and 11.7). What is left is the share near occluders, where 4 rays rarely fall in the lobe.
    The GLSL computes the same (test_glsl_shading_matches_numpy)."""
    sc = scene(40, 30, lights=("area",))
    sc.materials[2] = replace(sc.materials[2], roughness=0.3, emission=(0.0, 0.0, 0.0))
    y, x = np.mgrid[0:30, 0:40]
    pos = (x.ravel() + 0.5).astype(np.float32), (y.ravel() + 0.5).astype(np.float32)
    spec = {}
    bvh = None
    for n in (4, 32, 128):
        sampler = SceneSampler(sc, indirect="none", light_samples=n, bvh=bvh)
        bvh = sampler.bvh
        spec[n] = SceneReferenceSampler(sampler).sample(*pos)[:, 3]
        sampler.release()
    lit = spec[128] > 0.01 * spec[128].max()
    assert lit.sum() > 50
    err = {n: np.abs(spec[n] - spec[128])[lit].mean() for n in (4, 32)}
    mean = spec[128][lit].mean()
    assert err[4] < 0.4 * mean and err[4] < 8 * err[32], (err, mean)


def _guide_and_surfaces(sc, primary):
    """The guide pass of a guided pyramid (the scenes' default) on ``sc`` (80x60): the guide, the Albedo/Depth
    and shading images, the pixels the pass deferred to pass_guide_deferred.glsl (a mask) and whether it had
    that pass."""
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, primary=primary)
    pyr = GPUPyramid(sampler, DEFAULT.replace(guide=True, box_correction=False))
    try:
        pyr.sampler.begin_frame()
        for _ in pyr._guide(80, 60):
            pass
        guide = np.frombuffer(pyr._tex("guide").read(), np.uint32).reshape(60, 80, 4).copy()
        aux = np.frombuffer(sampler._aux.read(), np.float32).reshape(60, 80, 4).copy()
        shading = np.frombuffer(sampler._shading.read(), np.float32).reshape(60, 80, 4).copy()
        deferred = np.zeros((60, 80), bool)
        if pyr.p_guide_deferred is not None:
            n = int(np.frombuffer(pyr._buffers["counters"].read(4, offset=4 * 31), np.uint32)[0])
            listed = np.frombuffer(pyr._tex("sample_list").read(), np.uint32)[:n]
            deferred[listed >> 16, listed & 0xFFFF] = True
            assert len(np.unique(listed)) == n  # each pixel once
        return guide, aux, shading, deferred, pyr.p_guide_deferred is not None
    finally:
        pyr.release()
        sampler.release()


def test_guide_pass_traces_only_where_a_ray_is_needed(gl):
    """With rasterised visibility the guide pass traces no ray (pyramid_guide_untraced: on llvmpipe a
    fragment runs every branch's code, so a ray traced at a few pixels cost the pass as if every pixel traced
    it); the pixels that need one, the outlines and the sharp ground's mirror rays, are listed and drawn by
    pass_guide_deferred.glsl alone. The guide and the surfaces it stores are those of one pass that traces:
    surface ids exact, the rest within float32 rounding (the two programs round a few sums differently)."""
    sc = scene(80, 60, lights=("point", "sun"))
    sc.materials[2] = replace(sc.materials[2], roughness=0.05)  # the ground: sharper than the grid's
    traced, aux_t, shading_t, none, had_t = _guide_and_surfaces(sc, "trace")
    guide, aux, shading, deferred, had = _guide_and_surfaces(sc, "raster")
    assert had and not had_t and not none.any()
    np.testing.assert_array_equal(guide[..., 0], traced[..., 0])
    for k in (1, 2):  # distance and plane offset from the camera (float32 bits)
        a, b = guide[..., k].view(np.float32), traced[..., k].view(np.float32)
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    for shift in (0, 16):  # the octahedral normal's two 16-bit codes
        a, b = (guide[..., 3] >> shift) & 0xFFFF, (traced[..., 3] >> shift) & 0xFFFF
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
    np.testing.assert_allclose(aux, aux_t, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(shading, shading_t, rtol=1e-5, atol=1e-6)
    ids = guide[..., 0]
    hit = ids != 0xFFFFFFFF
    instance = np.where(hit, (ids >> 12).astype(np.int64), -1)
    padded = np.pad(instance, 1, mode="edge")
    outline = np.zeros_like(hit)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        outline |= padded[dy:dy + 60, dx:dx + 80] != instance
    sharp = hit & ((ids & 0xFFF) == 2)
    assert outline.sum() > 200 and sharp.sum() > 1000
    assert deferred[outline].all() and deferred[sharp].all()
    # Beside those, only rough pixels with no anchor of the reflection grid on their surface trace their
    # own mirror ray (measured: 3 of 435; the deferred pass drew 2771 of the 4800 pixels).
    rough = hit & ~sharp & ~outline
    extra = deferred & rough
    assert extra.sum() < 0.1 * rough.sum(), (extra.sum(), rough.sum())
    assert not deferred[~hit & ~outline].any()  # the world seen past everything needs no ray


def test_a_rough_lobe_beside_an_object_sees_the_world_past_it():
    """The mirror ray of a rough ground's pixel hits a wall 1 in front of it at height 0.5 (scene_lighting.glsl:
    lobe_blocked_share, here the numpy twin's; the GLSL's is tested against it in the shading tests): the
    hit stands for the share of the lobe's 8 directions that the scene blocks, the world for the rest.
    Nothing in front: no share; a wall 100 high: the whole lobe; a wall 0.6 high: part of the lobe passes
    over it, more of the rougher one (measured: 0.75 of it blocked at roughness 0.15, 0.57 at 0.5)."""
    d = np.float32([[0.0, 6.0, -3.0]]) / np.float32(math.hypot(6.0, 3.0))
    up = np.float32([[0, 0, 1], [0, 0, 1]])
    ground = {"p": np.zeros((2, 3), np.float32), "n": up, "ns": up, "ng": up}
    shares = {}
    for height in (None, 100.0, 0.6):
        sc = scene(lights=("sun",))
        if height is None:
            sc = replace(sc, instance_mesh=np.array([2], np.int32), instance_matrix=np.eye(4)[None])
        else:
            wall = np.diag([10.0, 0.1, height, 1.0])
            wall[:3, 3] = (0.0, 1.05, 0.0)  # its face towards the pixel at y = 1
            sc = replace(sc, instance_mesh=np.array([0, 2], np.int32), instance_matrix=np.stack([wall, np.eye(4)]))
        sampler = SceneSampler(sc, indirect="none")
        ref = SceneReferenceSampler(sampler)
        at = dict(ground, p=(ground["p"] - ref.origin).astype(np.float32))  # (traced relative to the camera)
        shares[height] = ref._lobe_blocked_share(at, np.repeat(d, 2, 0), np.float32([0.15, 0.5]))
        sampler.release()
    np.testing.assert_array_equal(shares[None], 0.0)
    np.testing.assert_array_equal(shares[100.0], 1.0)
    assert 0.0 < shares[0.6][1] < shares[0.6][0] < 1.0, shares
