"""Transmitting surfaces (Glass BSDF, a Principled BSDF's Transmission Weight): the light through them is
refracted (scene_lighting.glsl: transmitted_light; samplers/scene_reference.py: _transmitted_light), on a
scene built without Blender: a wall of two colours behind a glass ball, a pane of glass and a box that
transmits half.

Tolerances: the GLSL against its numpy twin as tests/test_scene_sampler.py states them (98% of pixels
within 2e-3 + 1e-3 x value); the physical checks compare colours that differ by far more than that."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_scene_sampler import box, compare, glsl_and_numpy, look_at, perspective, sphere

from pyramid.scene.data import LIGHT_SUN, Camera, Light, Material, MeshData, SceneData, World

W, H = 48, 32
RED, GLASS, BLUE, PANE, HALF = range(5)


def quad(x0, x1, y, z0, z1, material, name):
    v = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], np.float32)
    return MeshData(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.full(2, material, np.int32), name=name)


def glass_scene(ior=1.5, tint=(1.0, 1.0, 1.0), lights=True, pane=False, half=False):
    """A wall at y = 2, red left of x = 0 and blue right of it, seen from y = -4; a glass ball of radius 0.6
    at the origin (``ior``, ``tint``); with ``pane`` a single quad of glass in front of the wall's right
    part, with ``half`` a box that transmits half its light on its left."""
    meshes = [quad(-4, 0, 2, -3, 3, RED, "red"), quad(0, 4, 2, -3, 3, BLUE, "blue")]
    ball = sphere()
    ball.material[:] = GLASS
    meshes.append(ball)
    matrices = [np.eye(4), np.eye(4), np.eye(4)]
    if pane:
        meshes.append(quad(0.9, 1.9, 0.8, -0.6, 0.4, PANE, "pane"))
        matrices.append(np.eye(4))
    if half:
        cube = box()
        cube.material[:] = HALF
        meshes.append(cube)
        m = np.eye(4)
        m[:3, :3] *= 0.6
        m[:3, 3] = (-1.4, 0.0, -0.5)
        matrices.append(m)
    mats = [Material("red", (0.8, 0.1, 0.1), specular=0.0), Material("glass", tint, roughness=0.0,
            specular=((ior - 1) / (ior + 1)) ** 2, transmission=1.0, ior=ior),
            Material("blue", (0.1, 0.2, 0.8), specular=0.0),
            Material("pane", (0.9, 1.0, 0.9), roughness=0.0, specular=0.04, transmission=1.0, ior=1.5),
            Material("half", (0.9, 0.8, 0.2), roughness=0.2, transmission=0.5, ior=1.3)]
    sun = Light(LIGHT_SUN, np.zeros(3), -np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5]),
                np.array([2.0, 2.0, 2.0]), radius=0.02)
    cam = Camera(look_at((0.0, -4.0, 0.0), (0.0, 0.0, 0.0)), perspective(math.radians(40), W / H, 0.1, 100.0),
                 False, 0.1, 100.0, (W, H), (0, 0, W, H))
    return SceneData(meshes, np.arange(len(meshes), dtype=np.int32), np.stack(matrices), mats, [],
                     [sun] if lights else [], World((0.4, 0.45, 0.5)), cam)


def ball_row(image, ref_s, px, py):
    """The ball's pixels on the row through its centre: (x offsets from the centre over the radius in
    pixels, colours)."""
    inst = ref_s._primary(px, py)[2]["instance"].reshape(H, W)
    ball = inst == 2
    y = H // 2
    xs = np.flatnonzero(ball[y])
    centre, radius = xs.mean(), (xs.max() - xs.min() + 1) / 2
    return (xs - centre) / radius, image[y, xs, :3]


@pytest.mark.parametrize("primary", ["trace", "raster"])
def test_transmission_matches_numpy(gl, primary):
    """A glass ball, a pane and a half-transmitting box under a sun and the world: the GLSL image against
    the numpy twin, whether the surfaces come from traced rays or from the visibility raster."""
    image, ref, *_ = glsl_and_numpy(glass_scene(pane=True, half=True), W, H, indirect="none", light_samples=1,
                                    primary=primary)
    ok, mean = compare(image, ref)
    assert ok >= 0.98 and mean < 1e-3, (ok, mean)


def test_a_glass_ball_shows_the_wall_behind_it_upside_down(gl):
    """A solid glass ball (IOR 1.5) is a lens that inverts what lies beyond its focus (0.9 from its centre;
    the wall is 2 away): the left half of the ball shows the blue right half of the wall and its right half
    the red one. With IOR 1 the light goes straight through: the left half shows red."""
    for ior, left_is_blue in ((1.5, True), (1.0, False)):
        image, _, ref_s, px, py = glsl_and_numpy(glass_scene(ior=ior, lights=False), W, H, indirect="none")
        x, colour = ball_row(image, ref_s, px, py)
        left = colour[(x > -0.6) & (x < -0.2)]
        right = colour[(x > 0.2) & (x < 0.6)]
        assert len(left) >= 2 and len(right) >= 2
        blue_left = left[:, 2] > 2 * left[:, 0]
        red_right = right[:, 0] > 2 * right[:, 2]
        assert np.all(blue_left == left_is_blue) and np.all(red_right == left_is_blue), (ior, left, right)


def test_glass_of_ior_1_is_invisible_and_its_tint_filters(gl):
    """Glass of IOR 1 has no reflection and bends nothing: under the world alone (no shadow), the ball's
    inner pixels show the wall as if the ball were not there (within 2%), and a tint multiplies them once
    on the way in and once on the way out (as Cycles tints at every pass through the surface)."""
    clear, _, ref_s, px, py = glsl_and_numpy(glass_scene(ior=1.0, lights=False), W, H, indirect="none")
    tinted = glsl_and_numpy(glass_scene(ior=1.0, tint=(0.5, 1.0, 1.0), lights=False), W, H, indirect="none")[0]
    sc = glass_scene(ior=1.0, lights=False)
    sc.meshes, sc.instance_mesh, sc.instance_matrix = sc.meshes[:2], sc.instance_mesh[:2], sc.instance_matrix[:2]
    bare = glsl_and_numpy(sc, W, H, indirect="none")[0]
    inst = ref_s._primary(px, py)[2]["instance"].reshape(H, W)
    inner = inst == 2
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):  # away from the outline (antialiased)
        inner &= np.roll(inst, (dy, dx), (0, 1)) == 2
    assert inner.sum() > 20
    assert np.allclose(clear[inner, :3], bare[inner, :3], rtol=0.02, atol=2e-3)
    assert np.allclose(tinted[inner, 0], 0.25 * clear[inner, 0], rtol=0.02, atol=2e-3)
    assert np.allclose(tinted[inner, 1:3], clear[inner, 1:3], rtol=0.02, atol=2e-3)


def test_glass_takes_no_diffuse_light(gl):
    """Under a sun from the right, an opaque white ball's row through its centre brightens more than 1.4x
    from its shaded left to its lit right; a glass ball's colour is what comes through and what it reflects
    (the wall, about 0.35 here), less than 0.45 of the opaque ball's lit side."""
    image, ref, ref_s, px, py = glsl_and_numpy(glass_scene(ior=1.5), W, H, indirect="none", light_samples=1)
    sc = glass_scene(ior=1.5)
    sc.materials[GLASS] = Material("white", (1.0, 1.0, 1.0), roughness=0.0, specular=0.04)
    opaque = glsl_and_numpy(sc, W, H, indirect="none", light_samples=1)[0]
    x, colour = ball_row(image, ref_s, px, py)
    _, solid = ball_row(opaque, ref_s, px, py)
    inner = np.abs(x) < 0.8
    glass_l, solid_l = colour[inner].mean(-1), solid[inner].mean(-1)
    assert solid_l.max() > 1.4 * solid_l.min()
    assert glass_l.max() < 0.45 * solid_l.max()
    assert compare(image, ref)[0] >= 0.98

