"""The world's light where the diffuse bounce and the mirror rays meet other surfaces (the indirect mode
"diffuse", which the numpy twin does not model): what reaches a surface is what the scene lets through,
and light the world puts on one surface reaches the others.

Both on scenes with a known answer: a closed room under a bright world is black inside, and the ground at
the foot of a tall white wall, under a uniform world W, gets D = W (1/2 + 1/2 x 1/2): half its cosine-weighted
hemisphere is sky, half is the wall, which itself sees sky over half of its own (the ground hides the other
half; one bounce). Tolerances below are for 64 rays per sample with per-pixel patterns over the
image (the image's mean has a relative standard error under 1%) and the ground's glossy reflection
(Fresnel 0.04 of the same light: a few percent)."""

from __future__ import annotations

import math

import numpy as np
from test_scene_sampler import box, look_at, perspective

from pyramid.core.config import DEFAULT
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import SceneSampler
from pyramid.scene.data import Camera, Material, MeshData, SceneData, World


def _camera(eye, target, w, h, fov=50.0, up=(0, 0, 1)):
    return Camera(look_at(eye, target, up), perspective(math.radians(fov), w / h, 0.01, 200.0), False, 0.01,
                  200.0, (w, h), (0, 0, w, h))


def _render(sc, w, h, **options):
    sampler = SceneSampler(sc, indirect="diffuse", pattern="per_pixel", **options)
    pyr = GPUPyramid(sampler, DEFAULT)
    try:
        image, _ = pyr.render_naive(w, h)
    finally:
        pyr.release()
        sampler.release()
    return image


def ground_and_wall():
    """A ground plane (z = 0, material 0) and a tall wall standing on it along the x axis (y = 0, material 1),
    both 120 wide: for a camera near their foot, as good as infinite."""
    ground = MeshData(np.array([[-60, -60, 0], [60, -60, 0], [60, 60, 0], [-60, 60, 0]], np.float32),
                      np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(2, np.int32), name="ground")
    wall = MeshData(np.array([[-60, 0, 0], [60, 0, 0], [60, 0, 60], [-60, 0, 60]], np.float32),
                    np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.ones(2, np.int32), name="wall")
    return ground, wall


def test_a_closed_room_under_a_bright_world_is_black(gl):
    """Nothing of the world gets into a closed box: not through the bounce, not in the reflections of its
    glossy walls (the walls a mirror ray hits once counted the world's light as if they stood outside)."""
    w, h = 48, 32
    room = np.diag([8.0, 8.0, 4.0, 1.0])  # box() spans z 0..1: a room 8 x 8 x 4
    cube_at = np.eye(4)
    cube_at[:3, 3] = (0.5, 1.5, 0.6)
    small = box()
    small.material[:] = 1
    sc = SceneData([box(), small], np.array([0, 1], np.int32), np.stack([room, cube_at @ np.diag([1, 1, 1.2, 1])]),
                   [Material("walls", (0.8, 0.8, 0.8), roughness=0.12),  # rough enough for the reflection grid
                    Material("cube", (0.9, 0.5, 0.2), roughness=0.05)],  # sharp: its own mirror rays
                   [], [], World((2.0, 2.0, 2.0)), _camera((0.0, -3.0, 2.5), (0.3, 1.0, 0.8), w, h))
    image = _render(sc, w, h, indirect_samples=16)
    assert np.isfinite(image).all()
    # Every mirror ray and every ray of its lobe hits a wall, so no reflection shows the world (a blend of
    # the rough walls' reflections towards the blurred world kept 6e-4 x their reflectance x W of it).
    # Unoccluded hits gave 0.8 x W x ~0.05 there.
    assert image[..., :3].max() < 1e-6, image[..., :3].max()


def test_the_world_lights_the_ground_through_a_wall_it_lights(gl):
    """At the foot of a tall white wall under a uniform world, the ground's diffuse light is 3/4 of the
    world's: half from the sky, a quarter from the wall (without the world's light at the bounce it was 1/2)."""
    w, h = 64, 48
    ground, wall = ground_and_wall()
    W = 1.5
    albedo = 0.5
    sc = SceneData([ground, wall], np.array([0, 1], np.int32), np.stack([np.eye(4), np.eye(4)]),
                   [Material("ground", (albedo,) * 3, roughness=1.0), Material("wall", (1.0, 1.0, 1.0), roughness=1.0)],
                   [], [], World((W, W, W)),
                   _camera((0.0, -0.4, 0.5), (0.0, -0.4, 0.0), w, h, fov=40.0, up=(0, 1, 0)))
    image = _render(sc, w, h, indirect_samples=64)
    # The camera looks straight down at the ground 0.22 to 0.58 in front of the wall; for planes this large
    # the fractions above hold at any distance. The ground's reflection adds about 0.016 W (split-sum
    # weight of roughness 1 seen head-on, the sky straight up): 0.78 expected.
    d = image[..., :3].mean() / (albedo * W)
    assert 0.74 < d < 0.82, d
