"""The geometry-guided pyramid (core/guide.py): the same-surface rule, the numpy reference on hard cases,
and the GLSL passes against it.

The hard cases are images whose guide is written directly (a sampler with a numpy ``guide``): geometry one
pixel wide that no coarse sample hits, a surface seen at a grazing angle, a depth step between two parallel
planes with the same normal and material, and a scene with alpha-cut leaves. Tolerances: GLSL and numpy
take the same samples (no float32 ties occur in these cases) and agree to 1e-6; where the guided render must
be exact (a pixel it samples, a linear ramp it continues) the tolerance is float32 rounding (1e-5)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_scene_sampler import scene as demo_scene

from pyramid.core.config import DEFAULT, PyramidConfig
from pyramid.core.guide import (
    NONE,
    decode_normal,
    encode_guide,
    encode_normal,
    same_surface,
    surface_ids,
)
from pyramid.core.reference import render_naive, render_reference
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.image import ImageSampler
from pyramid.samplers.scene import SceneSampler
from pyramid.samplers.scene_reference import SceneReferenceSampler
from pyramid.scene.data import Material, MeshData, Texture

PLAIN = DEFAULT.replace(box_correction=False)  # as the engine renders (the correction blurs on purpose)
GUIDED = PLAIN.replace(guide=True)
W, H = 101, 67


def one(sid, dist, plane, normal):
    return encode_guide(np.uint32(sid), np.float32(dist), np.float32(plane), np.asarray(normal, np.float32))


def test_normals_survive_the_octahedral_code():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(5000, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n = np.concatenate([n, np.eye(3, dtype=np.float32), -np.eye(3, dtype=np.float32)])
    back = decode_normal(encode_normal(n))
    angle = np.linalg.norm(n.astype(np.float64) - back, axis=1)  # radians, for small angles
    assert angle.max() < 1e-4  # 16 bits per axis: about 0.005 degrees at worst


def test_same_surface_rule():
    up = (0, 0, 1)
    a = one(7, 10.0, -2.0, up)
    assert same_surface(a, a)
    assert not same_surface(a, one(8, 10.0, -2.0, up))  # another object or material
    assert same_surface(one(NONE, 0, 0, up), one(NONE, 5, 1, (1, 0, 0)))  # background to background
    assert not same_surface(a, one(NONE, 0, 0, up))
    # A plane at a grazing angle: the distance changes a lot, the plane offset not at all.
    assert same_surface(one(7, 10.0, -2.0, up), one(7, 14.0, -2.0, up))
    # Two parallel planes of one mesh (a step): same normal, offsets 5% of the distance apart.
    assert not same_surface(one(7, 10.0, -2.0, up), one(7, 10.0, -2.5, up))
    # A crease of 90 degrees, and one of 30 degrees.
    assert not same_surface(a, one(7, 10.0, -2.0, (1, 0, 0)))
    tilt = (0, math.sin(math.radians(30)), math.cos(math.radians(30)))
    assert not same_surface(a, one(7, 10.0, -2.0, tilt))
    # Neighbours on a sphere of radius 1 seen from 10 units: normals 10 degrees apart, offsets that follow.
    centre = np.array([0, 0, 10.0])
    n1 = np.array([0, 0, -1.0])
    n2 = np.array([math.sin(math.radians(10)), 0, -math.cos(math.radians(10))])
    p1, p2 = centre + n1, centre + n2
    g1 = one(7, np.linalg.norm(p1), n1 @ p1, n1)
    g2 = one(7, np.linalg.norm(p2), n2 @ p2, n2)
    assert same_surface(g1, g2)


def test_surface_ids_pack_instance_and_material():
    ids = surface_ids(np.array([0, 0, 1, -1]), np.array([0, 1, 0, 3]))
    assert ids[0] != ids[1] and ids[0] != ids[2] and ids[1] != ids[2]
    assert ids[3] == NONE


def test_the_guide_needs_the_nested_placement():
    with pytest.raises(ValueError, match="nested"):
        PyramidConfig(placement="centre", guide=True)
    assert "guide=true" in GUIDED.spec()


class GuidedImage(ImageSampler):
    """An image at the output's own resolution (samples at pixel centres are its pixels) with a guide."""

    def __init__(self, image, guide):
        super().__init__(image, image.shape[1], image.shape[0], name="guided")
        self._guide = guide

    def guide(self, width, height):
        return self._guide


def grid():
    y, x = np.mgrid[0:H, 0:W]
    return x.astype(np.float32), y.astype(np.float32)


def flat_guide(sid, dist=None, plane=None):
    x, _ = grid()
    dist = np.full((H, W), 5.0, np.float32) if dist is None else dist
    plane = -dist if plane is None else plane
    n = np.zeros((H, W, 3), np.float32)
    n[..., 2] = 1
    return encode_guide(sid.astype(np.uint32), dist, plane, n)


def thin_line_case():
    """A ramp with a line one pixel wide (column 45, between the coarse samples at 44 and 48) of another
    object whose value is far off the ramp."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    sid[:, 45] = 2
    v = 0.2 + 0.004 * x + 0.003 * y
    v[:, 45] = 0.9
    image = np.stack([v, 0.5 * v, np.full_like(v, 0.3)], -1)
    return GuidedImage(image, flat_guide(sid)), image


def step_case():
    """One mesh and material, one normal, two parallel planes: the rows from 30 on are a step nearer (the
    light there is another linear ramp)."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    near = y >= 30
    dist = np.where(near, 4.0, 5.0).astype(np.float32)
    v = np.where(near, 0.7 - 0.002 * x, 0.1 + 0.003 * x).astype(np.float32)
    image = np.stack([v, v, v], -1)
    return GuidedImage(image, flat_guide(sid, dist)), image


def grazing_case():
    """A floor seen at a grazing angle: distances grow fivefold down the image, the plane is one; the light
    is smooth."""
    x, y = grid()
    sid = np.ones((H, W), np.uint32)
    dist = (2.0 + 8.0 * y / H).astype(np.float32)
    plane = np.full((H, W), -1.0, np.float32)
    v = (0.3 + 0.2 * np.sin(x / 17.0) * np.cos(y / 13.0)).astype(np.float32)
    image = np.stack([v, v, v], -1)
    return GuidedImage(image, flat_guide(sid, dist, plane)), image


def test_thin_geometry_is_sampled_even_when_nothing_refines():
    sampler, image = thin_line_case()
    guided = render_reference(sampler, W, H, GUIDED, float("inf"))
    plain = render_reference(sampler, W, H, PLAIN, float("inf"))
    # The plain pyramid refines nothing and loses the line; the guided one finds no coarse sample on it.
    assert np.abs(plain.image[:, 45] - image[:, 45]).max() > 0.2
    assert guided.sample_mask[::2, 45].all()  # (the rows between are filled from these, on the line)
    np.testing.assert_allclose(guided.image[:, 45], image[:, 45], atol=1e-5)
    # Beside the line the ramp goes on from its own side (exact for a ramp), not pulled towards the line.
    np.testing.assert_allclose(guided.image[:, 44:47:2], image[:, 44:47:2], atol=1e-5)


def test_a_depth_step_with_equal_normals_is_two_surfaces():
    sampler, image = step_case()
    guided = render_reference(sampler, W, H, GUIDED, float("inf"))
    plain = render_reference(sampler, W, H, PLAIN, float("inf"))
    rows = slice(26, 34)
    assert np.abs(plain.image[rows] - image[rows]).max() > 0.1  # blended across the step
    np.testing.assert_allclose(guided.image, image, atol=1e-5)  # each plane's ramp, continued


def test_a_grazing_surface_stays_one_surface():
    sampler, image = grazing_case()
    guided = render_reference(sampler, W, H, GUIDED, float("inf"))
    assert guided.samples_per_level[1:] == [0, 0]  # no pixel lacks a coarse sample on its surface
    plain = render_reference(sampler, W, H, PLAIN, float("inf"))
    np.testing.assert_array_equal(guided.image, plain.image)


@pytest.mark.parametrize("case, fewer", [(thin_line_case, False), (step_case, True), (grazing_case, True)])
def test_guided_metric_spends_samples_where_a_surface_changes(case, fewer):
    """At a small threshold: at most the plain pyramid's error, and fewer samples except where the plain
    one saves them by missing the line altogether."""
    sampler, image = case()
    guided = render_reference(sampler, W, H, GUIDED, 0.01)
    plain = render_reference(sampler, W, H, PLAIN, 0.01)
    assert guided.spp <= plain.spp or not fewer
    err_g = np.abs(guided.image - image).max()
    err_p = np.abs(plain.image - image).max()
    assert err_g <= max(err_p, 0.02), (err_g, err_p)


def test_a_sampler_without_geometry_renders_as_unguided():
    x, y = grid()
    image = np.stack([np.sin(x / 7.0) * np.cos(y / 5.0)] * 3, -1).astype(np.float32)
    s = ImageSampler(image, W, H)
    a = render_reference(s, W, H, GUIDED, 0.05)
    b = render_reference(s, W, H, PLAIN, 0.05)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.sample_mask, b.sample_mask)


@pytest.mark.parametrize("case", [thin_line_case, step_case, grazing_case])
@pytest.mark.parametrize("cfg", [GUIDED, GUIDED.replace(start=8), GUIDED.replace(supersample=1),
                                 GUIDED.replace(metric="P9", stencil=24), GUIDED.replace(metric="contrast")])
@pytest.mark.parametrize("threshold", [0.0, 0.01, 0.2])
def test_gpu_guided_matches_reference(gl, case, cfg, threshold):
    sampler, _ = case()
    ref = render_reference(sampler, W, H, cfg, threshold, keep_levels=True)
    gpu = GPUPyramid(sampler, cfg).render(W, H, threshold, keep_levels=True)
    assert gpu.samples_per_level == ref.samples_per_level
    for a, b in zip(gpu.levels, ref.levels, strict=True):
        np.testing.assert_array_equal(a.sampled, b.sampled)
    np.testing.assert_array_equal(gpu.sample_mask, ref.sample_mask)
    np.testing.assert_allclose(gpu.image, ref.image, atol=1e-6)


def test_scene_guide_and_guided_render_match_numpy(gl):
    sc = demo_scene(120, 90)
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=6, light_samples=3)
    ref = SceneReferenceSampler(sampler)
    pyr = GPUPyramid(sampler, GUIDED)
    gpu = pyr.render(120, 90, 0.05)
    g = np.frombuffer(pyr._tex("guide").read(), np.uint32).reshape(90, 120, 4)
    g_ref = ref.guide(120, 90)
    np.testing.assert_array_equal(g[..., 0], g_ref[..., 0])  # the same object and material everywhere
    assert same_surface(g, g_ref).all()
    num = render_reference(ref, 120, 90, GUIDED, 0.05)
    assert (gpu.sample_mask != num.sample_mask).mean() <= 0.002  # float32 ties of the hits only
    assert np.abs(gpu.image - num.image).mean() < 2e-3
    # Fewer samples than without the guide, for an image as close to the naive render.
    plain = GPUPyramid(sampler, PLAIN).render(120, 90, 0.05)
    naive, _ = pyr.render_naive(120, 90)
    assert gpu.spp < plain.spp
    assert np.abs(gpu.image - naive).mean() <= 1.2 * np.abs(plain.image - naive).mean() + 1e-4
    pyr.release()
    sampler.release()


def leaves_scene():
    """A plane of alpha-cut leaves (a checkerboard alpha texture) in front of the demo scene."""
    sc = demo_scene(96, 72)
    tex = np.ones((8, 8, 4), np.float32)
    tex[..., 3] = (np.add.outer(np.arange(8), np.arange(8)) % 2).astype(np.float32)
    leaf = Material("leaf", (0.2, 0.6, 0.1), texture=0, alpha_from_texture=True)
    v = np.array([[-1.5, -3.0, 0.2], [1.5, -3.0, 0.2], [1.5, -3.0, 1.6], [-1.5, -3.0, 1.6]], np.float32)
    t = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = np.array([[[0, 0], [6, 0], [6, 3]], [[0, 0], [6, 3], [0, 3]]], np.float32)
    leaves = MeshData(v, t, np.full(2, len(sc.materials), np.int32), uv=uv, name="leaves")
    return replace(sc, meshes=[*sc.meshes, leaves], materials=[*sc.materials, leaf],
                   textures=[Texture("leaves", tex, "REPEAT", "Closest")],
                   instance_mesh=np.append(sc.instance_mesh, len(sc.meshes)).astype(np.int32),
                   instance_matrix=np.concatenate([sc.instance_matrix, np.eye(4)[None]]))


def test_alpha_cut_leaves_converge_to_the_naive_render(gl):
    sampler = SceneSampler(leaves_scene(), indirect="ao", indirect_samples=4, light_samples=2)
    assert sampler.scene.features()["alpha"]
    pyr = GPUPyramid(sampler, GUIDED)
    naive, _ = pyr.render_naive(96, 72)
    exact = pyr.render(96, 72, 0.0)
    # At threshold 0 every cell that varies at all refines: the guided render is the naive one.
    np.testing.assert_allclose(exact.image, naive, atol=1e-5)
    # At the default threshold the holes between the leaves are their own surface (the scene behind).
    guided = pyr.render(96, 72, 0.5)
    plain = GPUPyramid(sampler, PLAIN).render(96, 72, 0.5)
    assert np.abs(guided.image - naive).mean() <= np.abs(plain.image - naive).mean() + 1e-3
    pyr.release()
    sampler.release()


def test_naive_reference_is_unchanged_by_the_guide():
    sampler, image = grazing_case()
    np.testing.assert_allclose(render_naive(sampler, W, H), image, atol=1e-6)


def test_continuing_a_steep_falloff_never_goes_negative():
    """Light falling to zero just before an outline: the linear continuation from the last two coarse
    samples would be negative at the outline; it stops at zero."""
    x, _ = grid()
    sid = np.where(x <= 10, 1, 2).astype(np.uint32)
    v = np.where(x <= 10, np.maximum(0.6 - 0.125 * (x - 4), 0.0), 0.5).astype(np.float32)
    image = np.stack([v, v, v], -1)
    sampler = GuidedImage(image, flat_guide(sid))
    for cfg in (GUIDED, GUIDED.replace(start=8)):
        out = render_reference(sampler, W, H, cfg, float("inf")).image
        assert out.min() >= 0.0
        assert np.abs(out[:, 10] - image[:, 10]).max() <= 0.05  # 0 where 1.5 v(8) - 0.5 v(4) is -0.15


def test_a_guided_scene_stepped_in_chunks_renders_the_same(gl):
    """The viewport's way (the guide pass in bands between yields, previews in between) against one go."""
    sampler = SceneSampler(demo_scene(80, 60), indirect="ao", indirect_samples=4, light_samples=2)
    pyr = GPUPyramid(sampler, GUIDED)
    whole = pyr.render(80, 60, 0.1)
    st = pyr.stepper(80, 60, 0.1, sample_chunk=300)
    steps = 0
    while st.step():
        steps += 1
        st.preview()
    assert steps > 10  # the guide came in bands of 300 // 80 = 3 rows
    stepped = st.result()
    np.testing.assert_array_equal(stepped.sample_mask, whole.sample_mask)
    np.testing.assert_allclose(stepped.image, whole.image, atol=1e-6)
    pyr.release()
    sampler.release()


def test_the_solver_counts_with_one_guide_per_view(gl):
    """count_samples (the target-spp solver) draws the guide once per view and gives the counts a render
    would; a new camera draws it again."""
    sampler = SceneSampler(demo_scene(80, 60), indirect="ao", indirect_samples=4, light_samples=2)
    pyr = GPUPyramid(sampler, GUIDED)
    draws = []
    inner = pyr.p_guide.draw
    pyr.p_guide.draw = lambda *a, **k: (draws.append(1), inner(*a, **k))
    counts = [pyr.count_samples(80, 60, t) for t in (0.05, 0.2, 1.0)]
    assert len(draws) == 1
    assert counts[0] == pyr.render(80, 60, 0.05).samples_per_level  # (a render draws its own guide)
    assert len(draws) == 2
    sampler.update_camera(replace(sampler.camera))
    assert pyr.count_samples(80, 60, 0.2) == counts[1]  # the same view through a new camera object
    assert len(draws) == 3
    pyr.release()
    sampler.release()
