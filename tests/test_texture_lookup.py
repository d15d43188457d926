"""Image textures as the scene sampler's GLSL looks them up (scene_surface.glsl: texture_lookup), on the
ground of the shading tests' scene: an sRGB byte image is decoded after the interpolation, as Cycles does
(scene/data.py: Texture), a linear one is not.

The albedo a texture gives each pixel is measured from renders of the same scene whose ground's texture is
black, white or under test: with ambient occlusion (no bounce colour) the light does not depend on the
ground's albedo, so (I - I_black) / (I_white - I_black) is that albedo (float32 rounding: within 1e-3)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from test_scene_sampler import DEFAULT, scene

from pyramid.core.colour import srgb_to_linear
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import SceneSampler
from pyramid.scene.data import Texture

W, H = 64, 48


def textured_ground(texels, srgb, interpolation="Linear", textures=None, uv_scale=1.0):
    """The shading tests' scene with its ground (10 x 10, uv 0 to ``uv_scale`` across it) textured by
    ``texels`` (rows of (r, g, b, a)), or by the last of ``textures``, and no emission."""
    sc = scene(W, H, lights=("point", "sun"))
    ground = sc.meshes[2]
    uv = (ground.vertices[ground.triangles][..., :2] + 5.0) / 10.0 * uv_scale
    meshes = [*sc.meshes[:2], replace(ground, uv=uv.astype(np.float32))]
    if textures is None:
        textures = [Texture("ground", np.asarray(texels, np.float32)[None], "EXTEND", interpolation, srgb=srgb)]
    mats = [*sc.materials[:2], replace(sc.materials[2], base_color=(1.0, 1.0, 1.0), emission=(0.0, 0.0, 0.0),
                                       texture=len(textures) - 1)]
    return replace(sc, meshes=meshes, materials=mats, textures=textures)


def render(sc, bvh=None):
    sampler = SceneSampler(sc, indirect="ao", indirect_samples=4, light_samples=2, bvh=bvh)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        return pyr.render_naive(W, H)[0][..., :3], sampler.bvh
    finally:
        pyr.release()
        sampler.release()


def albedo_of(texels, srgb, interpolation="Linear", **ground):
    black, bvh = render(textured_ground([(0, 0, 0, 1)] * 2, False, uv_scale=ground.get("uv_scale", 1.0)))
    white, _ = render(textured_ground([(1, 1, 1, 1)] * 2, False, uv_scale=ground.get("uv_scale", 1.0)), bvh)
    image, _ = render(textured_ground(texels, srgb, interpolation, **ground), bvh)
    lit = (white - black).min(-1) > 0.1
    with np.errstate(divide="ignore", invalid="ignore"):
        return (image - black) / (white - black), lit


def test_srgb_bytes_are_decoded_after_the_interpolation(gl):
    """A black texel and a white one side by side: between their centres the interpolated sRGB value f
    ramps evenly over the ground, and the albedo is its decode, srgb_to_linear(f) (at f = 0.5: 0.214); the
    same texels as linear give f itself. Closest interpolation gives only the two texels."""
    texels = [(0, 0, 0, 1), (1, 1, 1, 1)]
    encoded, lit = albedo_of(texels, srgb=True)
    linear, _ = albedo_of(texels, srgb=False)
    ramp = lit & (linear[..., 0] > 0.05) & (linear[..., 0] < 0.95)
    assert ramp.sum() > 200
    f = linear[..., 0][ramp]
    np.testing.assert_allclose(encoded[..., 0][ramp], srgb_to_linear(f), atol=1e-3)
    assert np.abs(encoded[..., 0][ramp] - f).max() > 0.2  # (not the same lookup: 0.21 against 0.5 midway)
    closest, _ = albedo_of(texels, srgb=True, interpolation="Closest")
    np.testing.assert_allclose(np.minimum(np.abs(closest[lit]), np.abs(closest[lit] - 1)), 0, atol=1e-3)


def test_srgb_decode_is_per_channel_and_leaves_alpha(gl):
    """One texel (0.5, 0.25, 1.0) encoded: every lit ground pixel has the albedo of its decode (0.214,
    0.051, 1.0)."""
    albedo, lit = albedo_of([(0.5, 0.25, 1.0, 1.0)] * 2, srgb=True)
    want = srgb_to_linear(np.array([0.5, 0.25, 1.0], np.float32))
    np.testing.assert_allclose(albedo[lit], np.broadcast_to(want, albedo[lit].shape), atol=1e-3)


def test_udim_tiles_are_read_where_uv_falls(gl):
    """A UDIM texture of tiles 1001, 1002 and 1011 (one colour each), the ground's uv spanning 0 to 2: each
    quarter of the ground takes its tile's colour (u >= 1: 1002; v >= 1: 1011); 1012, which the image does
    not have, is transparent black (albedo 0), as in Cycles."""
    colours = {1001: (0.8, 0.1, 0.1), 1002: (0.1, 0.8, 0.1), 1011: (0.1, 0.1, 0.8)}
    tiles = [Texture(f"tile {n}", np.array([[[*c, 1.0]]], np.float32), "EXTEND", "Closest") for n, c in colours.items()]
    udim = Texture("udim", np.zeros((1, 1, 4), np.float32), tiles=tuple((n, i) for i, n in enumerate(colours)))
    albedo, lit = albedo_of(None, False, textures=[*tiles, udim], uv_scale=2.0)
    want = np.array([*colours.values(), (0.0, 0.0, 0.0)], np.float32)
    dist = np.abs(albedo[lit][:, None, :] - want[None]).max(-1)  # (pixels, colours)
    assert dist.min(1).max() < 1e-3  # every lit ground pixel is one of them
    assert np.all((dist < 1e-3).sum(0) > 20), (dist < 1e-3).sum(0)  # and each quarter shows


def test_a_triangles_mean_of_an_image_is_the_mean_of_the_texels_under_it():
    """What an emissive triangle's image makes of its power (scene/data.py triangle_texture_means; the
    emitters' table picks triangles by it, while the shading reads the image at the point picked, so it
    weighs the picks and biases nothing): over an 8x8 random image's lower-left half, and over a quarter of
    it in two triangles, the mean of the image under them (a dense grid's) within 10% per channel (the
    36 points read a mipmap level at least as coarse as they lie apart, whose texels along the edges reach
    past them: measured within 4.2%, 7.4% for the sRGB image's dark channel); an sRGB image decoded first;
    through a UV transform that scales the square down to one texel, that texel; a UDIM image each tile's
    texels, and nothing off its tiles; a clipped image nothing outside it."""
    from pyramid.scene.data import triangle_texture_means

    rng = np.random.default_rng(3)
    px = np.ones((8, 8, 4), np.float32)
    px[..., :3] = rng.uniform(0.0, 1.0, (8, 8, 3))
    plain = Texture("cells", px)
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)

    def dense_mean(image, inside):  # the image's mean over the UV points (of a 400 x 400 grid) ``inside``
        u, v = np.meshgrid((np.arange(400) + 0.5) / 400, (np.arange(400) + 0.5) / 400)
        keep = inside(u, v)
        return image[(v[keep] * 8).astype(int), (u[keep] * 8).astype(int), :3].mean(axis=0)

    lower_left = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]])
    got = triangle_texture_means([plain], 0, lower_left, identity)[0]
    np.testing.assert_allclose(got, dense_mean(px, lambda u, v: u + v < 1.0), rtol=0.1)
    quarter = np.array([[[0.0, 0.0], [0.5, 0.0], [0.5, 0.5]], [[0.0, 0.0], [0.5, 0.5], [0.0, 0.5]]])
    both = triangle_texture_means([plain], 0, quarter, identity).mean(axis=0)
    in_quarter = lambda u, v: (u < 0.5) & (v < 0.5)  # noqa: E731
    np.testing.assert_allclose(both, dense_mean(px, in_quarter), rtol=0.1)
    encoded = Texture("cells", px, srgb=True)
    np.testing.assert_allclose(triangle_texture_means([encoded], 0, quarter, identity).mean(axis=0),
                               dense_mean(srgb_to_linear(px), in_quarter), rtol=0.1)
    one_texel = (1.0 / 8.0, 0.0, 5.0 / 8.0, 0.0, 1.0 / 8.0, 2.0 / 8.0)  # (a, b, c, d, e, f): texel (5, 2)
    np.testing.assert_allclose(triangle_texture_means([plain], 0, lower_left, one_texel)[0], px[2, 5, :3],
                               rtol=1e-6)
    udim = [Texture("tiles", np.zeros((1, 1, 4), np.float32), tiles=((1001, 1), (1002, 2))), plain,
            Texture("white", np.ones((2, 2, 4), np.float32))]
    np.testing.assert_allclose(triangle_texture_means(udim, 0, lower_left + (1.0, 0.0), identity)[0], 1.0)
    np.testing.assert_allclose(triangle_texture_means(udim, 0, lower_left, identity)[0], got, rtol=1e-12)
    np.testing.assert_array_equal(triangle_texture_means(udim, 0, lower_left + (0.0, 1.0), identity)[0], 0.0)
    clipped = Texture("cells", px, extension="CLIP")
    np.testing.assert_array_equal(triangle_texture_means([clipped], 0, lower_left + (1.0, 0.0), identity)[0], 0.0)


def test_an_emissive_triangle_of_an_image_carries_its_mean_and_its_corners_for_the_shading():
    """scene/data.py emissive_triangles: a triangle whose material's emission reads an image has its
    emission times its mean of the image (here one texel under a UV transform that scales its square down
    to that texel), and its corners' UVs and material in its two lookup rows; a mesh without UVs reads the
    image at (0, 0), as its shading does; a triangle of a plain emissive material keeps its colour and
    material -1 (the shading uses the colour)."""
    from pyramid.scene.data import Material, MeshData, SceneData, World, emissive_triangles

    px = np.zeros((2, 2, 4), np.float32)
    px[..., :3] = [[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]], [[0.7, 0.8, 0.9], [1.0, 0.5, 0.25]]]
    tri = np.array([[0, 1, 2]], np.int32)
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uv = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]], np.float32)
    texel_11 = (0.5, 0.0, 0.5, 0.0, 0.5, 0.5)  # the unit square onto texel (1, 1)'s
    mats = [Material("lit", emission=(2.0, 2.0, 2.0), emission_texture=0, emission_uv_transform=texel_11),
            Material("plain", emission=(1.0, 0.5, 0.0)),
            Material("no uv", emission=(2.0, 2.0, 2.0), emission_texture=0)]
    meshes = [MeshData(verts, tri, np.array([0], np.int32), uv=uv), MeshData(verts, tri, np.array([1], np.int32)),
              MeshData(verts, tri, np.array([2], np.int32))]
    sc = SceneData(meshes, np.arange(3, dtype=np.int32), np.stack([np.eye(4)] * 3), mats, [Texture("px", px)], [],
                   World((0.0, 0.0, 0.0)), None)
    triangles, lookups = emissive_triangles(sc, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(triangles[:, 3], [2.0 * px[1, 1, :3], (1.0, 0.5, 0.0), 2.0 * px[0, 0, :3]], rtol=1e-6)
    np.testing.assert_array_equal(lookups[:, 1, 2].view(np.int32), [0, -1, 2])
    np.testing.assert_array_equal(lookups[0, 0], (0.0, 0.0, 1.0, 0.0))
    np.testing.assert_array_equal(lookups[0, 1, :2], (0.0, 1.0))
