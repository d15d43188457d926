"""A diffuse bounce brings back the bounce point's specular of the lights, not only its diffuse light (the
indirect mode "diffuse", which the numpy twin does not model; scene_lighting.glsl: indirect_light).

Cycles samples the lights at a bounce with the whole surface, its glossy layer included, blurred by its Filter
Glossy (default 1.0: after a ray of density pdf a lobe's alpha is at least 0.5 sqrt(1 - pdf)). Without it a
room's walls lost a few percent of their light, and a metal object lit nothing around it.

The scene has a known answer: a ground of albedo a (no specular layer of its own) at the foot of a tall white
metal wall, under a sun and a black world. The ground's light is the sun's, E cos / pi, plus what the wall
reflects of the sun towards it; for planes this large that depends on the direction alone, so it is an
integral over the ground's cosine-weighted hemisphere, taken here on a 1000 x 1000 grid with the numpy
twin's GGX (``specular_brdf``). Tolerance: 4% of the whole, for 64 rays per sample over the image; the
answers without the bounce's specular and without the blur lie 43% below and 19% above."""

from __future__ import annotations

import numpy as np
from test_world_light import _camera, _render, ground_and_wall

from pyramid.samplers.scene_reference import specular_brdf
from pyramid.scene.data import LIGHT_SUN, Light, Material, SceneData, World

F32 = np.float32


def _hemisphere(n=1000):
    """(n * n, 3) cosine-distributed directions about +Z on a midpoint grid of the unit square (the
    mapping of scene_lighting.glsl cosine_direction)."""
    u1, u2 = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)
    r, phi = np.sqrt(u1.ravel()), 2 * np.pi * u2.ravel()
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1.ravel())], -1).astype(F32)


def _reflected(to_sun, wall_roughness, blur=True):
    """The wall's reflection of a sun of irradiance 1 towards the ground, as the ground's D (E / pi units)."""
    w = _hemisphere()
    wall_normal = np.array([0.0, -1.0, 0.0], F32)  # facing the ground in front of it (y < 0)
    rough = np.full(len(w), wall_roughness, F32)
    if blur:
        rough = np.maximum(rough, np.sqrt(0.5 * np.sqrt(np.maximum(1 - w[:, 2] / np.pi, 0)))).astype(F32)
    brdf = specular_brdf(np.broadcast_to(wall_normal, w.shape).astype(F32), -w,
                         np.broadcast_to(to_sun, w.shape).astype(F32), rough)
    hits_wall = w[:, 1] > 0
    return float(np.where(hits_wall, brdf, 0).mean() * float(to_sun @ wall_normal))


def test_a_metal_wall_reflects_the_sun_onto_the_ground_through_the_bounce(gl):
    w, h = 64, 48
    ground, wall = ground_and_wall()
    albedo, E, roughness = 0.5, 2.0, 0.3
    to_sun = np.array([0.0, -1.0, 1.0], F32) / np.sqrt(F32(2))  # 45 degrees up, on the ground's side
    sun = Light(LIGHT_SUN, np.zeros(3), -to_sun.astype(np.float64), np.full(3, E))
    sc = SceneData([ground, wall], np.array([0, 1], np.int32), np.stack([np.eye(4), np.eye(4)]),
                   [Material("ground", (albedo,) * 3, roughness=1.0, specular=0.0),
                    Material("wall", (1.0, 1.0, 1.0), metallic=1.0, roughness=roughness)],
                   [], [sun], World((0.0, 0.0, 0.0)),
                   _camera((0.0, -0.4, 0.5), (0.0, -0.4, 0.0), w, h, fov=40.0, up=(0, 1, 0)))
    image = _render(sc, w, h, indirect_samples=64)
    assert np.isfinite(image).all()
    direct = float(to_sun[2]) / np.pi
    expected = direct + _reflected(to_sun, roughness)
    d = image[..., :3].mean() / (albedo * E)
    assert abs(d / expected - 1) < 0.04, (d, expected)
    # what the test tells apart: no specular at the bounce, and the specular without Cycles' blur
    for other in (direct, direct + _reflected(to_sun, roughness, blur=False)):
        assert abs(other / expected - 1) > 0.12, (other, expected)
