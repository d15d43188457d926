"""The world's environment maps (scene/environment.py), without Blender or GL: Cycles' direction mapping
inverted exactly, the prefiltered chain, and the irradiance map against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from pyramid.scene.environment import (
    IRRADIANCE_SIZE,
    PROJECTIONS,
    direction_to_uv,
    environment_maps,
    luminance,
    reflection_lookup,
    uv_to_direction_equirect,
)
from pyramid.scene.materials import euler_xyz_matrix, mapping_direction_matrix

EQUI = PROJECTIONS["EQUIRECTANGULAR"]


def directions(n=500, seed=1):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def image_of(fn, w=128, h=64):
    """An equirect image whose texel centres hold fn(direction) (rgb)."""
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    d = uv_to_direction_equirect(u.ravel(), v.ravel())
    px = np.ones((h, w, 4), np.float32)
    px[..., :3] = fn(d).reshape(h, w, 3)
    return px


def test_equirect_round_trip_and_cycles_axes():
    d = directions()
    uv = direction_to_uv(d, EQUI)
    assert uv.min() >= 0 and uv.max() <= 1
    np.testing.assert_allclose(uv_to_direction_equirect(uv[:, 0], uv[:, 1]), d, atol=2e-6)
    # +X at the centre column, +Y a quarter to the left, the zenith on the top row.
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], np.float32)
    np.testing.assert_allclose(direction_to_uv(axes, EQUI), [[0.5, 0.5], [0.25, 0.5], [0.75, 0.5], [0.5, 1.0]],
                               atol=1e-6)


def test_mirror_ball_maps_the_view_axis_to_the_centre_and_the_back_to_the_rim():
    mb = PROJECTIONS["MIRROR_BALL"]
    behind = np.array([0.0, 1.0, 0.02])
    uv = direction_to_uv(np.array([[0, -1, 0], behind / np.linalg.norm(behind), [1, 0, 0]], np.float32), mb)
    np.testing.assert_allclose(uv[0], [0.5, 0.5], atol=1e-6)  # towards the viewer (-Y): the ball's centre
    assert np.linalg.norm(uv[1] - 0.5) == pytest.approx(0.5, abs=1e-3)  # almost straight behind: the rim
    # Sideways (+X) reflects at 45 degrees: radius sin(45 deg) / 2 from the centre, to the right.
    np.testing.assert_allclose(uv[2], [0.5 + 0.5 * np.sin(np.pi / 4), 0.5], atol=1e-6)
    d = directions()
    uv = direction_to_uv(d, mb)
    assert (np.linalg.norm(uv - 0.5, axis=1) <= 0.5 + 1e-6).all()


@pytest.mark.parametrize("size", [(64, 32), (100, 50), (4096, 2048)])
def test_levels_halve_down_to_a_few_texels_and_keep_the_mean(size):
    w, h = size
    px = np.random.default_rng(2).random((h, w, 4)).astype(np.float32)
    maps = environment_maps(px, EQUI, np.eye(3))
    widths = [lv.shape[1] for lv in maps.levels]
    assert widths[0] <= 2048 and widths[-1] <= 4
    assert all(b == -(-a // 2) for a, b in zip(widths, widths[1:], strict=False))
    if w % 4096 == 0 or w == 64:
        for lv in maps.levels:
            assert lv[..., :3].mean() == pytest.approx(px[..., :3].mean(), rel=1e-4)
    up = np.tile(np.float32([0, 0, 1]), (11, 1))
    _, lods = reflection_lookup(up, up, np.linspace(0, 1, 11), maps.width0, len(maps.levels))
    assert lods[0] < 1 and np.all(np.diff(lods) >= 0) and lods[-1] <= len(maps.levels) - 1


def test_irradiance_of_a_uniform_world_is_its_radiance():
    maps = environment_maps(image_of(lambda d: np.full((len(d), 3), 0.7)), EQUI, np.eye(3))
    assert maps.irradiance.shape[:2] == (IRRADIANCE_SIZE[1], IRRADIANCE_SIZE[0])
    np.testing.assert_allclose(maps.irradiance_at(directions()), 0.7, rtol=1e-5)


@pytest.mark.parametrize("rotation", [(0, 0, 0), (0.4, -0.3, 1.2)])
def test_irradiance_of_a_linear_sky_is_the_closed_form(rotation):
    """L(w) = a + b . w has E(n) / pi = a + (2/3) b . n (the cosine-weighted mean of w over the hemisphere
    of n is 2n/3), also through a Mapping rotation (the image is looked up along M w). Tolerance 0.02 for
    values near 1 (a 64x32 sum over a bilinear image)."""
    b = np.array([0.2, -0.3, 0.4])
    m = mapping_direction_matrix("POINT", rotation, (1, 1, 1))
    maps = environment_maps(image_of(lambda d: 1.0 + (d @ b)[:, None] * np.ones(3)), EQUI, m)
    n = directions(300, seed=3)
    # The image holds 1 + b . (image direction) = 1 + b . (M n): in world terms b' = M^T b.
    expected = 1.0 + (2.0 / 3.0) * (n @ (m.T @ b))
    np.testing.assert_allclose(maps.irradiance_at(n)[:, 0], expected, atol=0.02)


def test_mapping_matrices_follow_blender():
    r = euler_xyz_matrix((0.3, -0.5, 1.1))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    # A quarter turn about Z takes +X to +Y.
    np.testing.assert_allclose(euler_xyz_matrix((0, 0, np.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # X is applied first (mathutils' Euler "XYZ"): +X stays under X, then turns to +Y about Z (Z first would
    # end at +Z).
    np.testing.assert_allclose(euler_xyz_matrix((np.pi / 2, 0, np.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    p = mapping_direction_matrix("POINT", (0.3, -0.5, 1.1), (2, 1, 0.5))
    t = mapping_direction_matrix("TEXTURE", (0.3, -0.5, 1.1), (2, 1, 0.5))
    np.testing.assert_allclose(t @ p, np.eye(3), atol=1e-12)  # TEXTURE is the inverse of POINT


def test_peak_is_sampled_by_its_power_and_estimates_its_irradiance():
    """A sky of 1 with a small sun of 500: the sun is the peak (the rest is clamped below it), the rest's
    irradiance map holds what is left, and directions drawn from the peak's table land in the sun and
    estimate its irradiance (mean of L cos / pdf) as the sum over its texels does, within 2%."""
    sun_dir = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    px = image_of(lambda d: np.ones((len(d), 3)) + 500.0 * (d @ sun_dir > np.cos(0.06))[:, None])
    maps = environment_maps(px, EQUI, np.eye(3))
    assert maps.peak is not None and maps.clamp < 500
    u = np.stack(np.meshgrid((np.arange(64) + 0.5) / 64, (np.arange(64) + 0.5) / 64), -1).reshape(-1, 2)
    d, pdf, radiance = maps.sample_peak(u.astype(np.float32))
    assert (d @ sun_dir > np.cos(0.25)).mean() > 0.95  # in the sun, blurred by the diffuse level
    n = np.array([0.0, 0.0, 1.0])
    estimate = (radiance[:, 0] * np.maximum(d @ n, 0) / pdf).mean()
    from pyramid.scene.environment import _SOURCE_SIZE, texel_directions
    src, d_omega = texel_directions(_SOURCE_SIZE)
    direct = (maps.peak[..., 0].ravel() * np.maximum(src @ n, 0) * d_omega).sum()
    assert estimate == pytest.approx(direct, rel=0.02)
    # The rest's irradiance: the sky's 1 and what the clamp left of the sun, far below the sun's share.
    up = maps.irradiance_at(n[None].astype(np.float32))[0, 0]
    assert 1.0 <= up < 1.0 + 0.2 * direct / np.pi


def ggx_reflection(maps, n, v, roughness, samples=40000, seed=1):
    """The world that a GGX lobe (with its masking and shadowing, Smith) of a surface of normal n reflects
    towards v, normalised by the lobe's reflectance: importance-sampled from level 0 (float64)."""
    a = roughness**2
    t = np.cross([1.0, 0, 0] if abs(n[2]) > 0.9 else [0, 0, 1.0], n)
    t /= np.linalg.norm(t)
    b = np.cross(n, t)
    u = np.random.default_rng(seed).random((samples, 2))
    ct = np.sqrt((1 - u[:, 0]) / (1 + (a * a - 1) * u[:, 0]))
    st, ph = np.sqrt(1 - ct * ct), 2 * np.pi * u[:, 1]
    h = (st * np.cos(ph))[:, None] * t + (st * np.sin(ph))[:, None] * b + ct[:, None] * n
    vh = h @ v
    l_dir = 2 * vh[:, None] * h - v

    def g1(x):
        return 2 * x / (x + np.sqrt(a * a + (1 - a * a) * x * x))

    nl = l_dir @ n
    w = np.where(nl > 0, g1(np.clip(nl, 1e-6, 1)) * g1(n @ v) * vh / (ct * (n @ v)), 0.0)
    return (maps.radiance(l_dir.astype(np.float32), 0.0) * w[:, None]).sum(0) / w.sum()


@pytest.mark.parametrize(("nv", "roughness"), [(0.2, 0.3), (0.2, 0.5), (0.35, 0.5)])
def test_a_grazing_lobe_reads_what_lies_above_the_surfaces_horizon(nv, roughness):
    """A dim sky (0.05) over a band 100 times as bright from 17 degrees below to 3 degrees above the horizon
    (a sunlit wall behind the floor of a courtyard), seen from a floor at a grazing angle: the lobe reflects
    the sky, as the band lies mostly below the floor's horizon. Read at the mirror direction, the blurred
    levels gave 3 to 10 times the lobe's luminance; the lookup's error is at most 1/3 of that one's and at
    most 0.15 (truth 0.07 to 0.12; importance sampling's own noise about 0.003)."""
    def band(d):  # the sine of the elevation between -0.3 and 0.05
        return np.where(((d[:, 2] > -0.3) & (d[:, 2] < 0.05))[:, None], 5.0, 0.05) * np.ones(3)

    maps = environment_maps(image_of(band, 512, 256), EQUI, np.eye(3))
    n = np.array([0.0, 0.0, 1.0])
    v = np.array([np.sqrt(1 - nv * nv), 0.0, nv])
    r = (2 * nv * n - v)[None].astype(np.float32)
    truth = luminance(ggx_reflection(maps, n, v, roughness)[None].astype(np.float32))[0]
    d, lod = reflection_lookup(n[None], r, np.float32([roughness]), maps.width0, len(maps.levels))
    _, plain_lod = reflection_lookup(n[None], n[None], np.float32([roughness]), maps.width0, len(maps.levels))
    got = luminance(maps.radiance(d, lod))[0]
    plain = luminance(maps.radiance(r, plain_lod))[0]
    assert plain > 3 * truth
    assert abs(got - truth) <= min(abs(plain - truth) / 3, 0.15)
    assert d[0, 2] > r[0, 2] and lod[0] < plain_lod[0]  # read higher up, less blurred


@pytest.mark.parametrize("roughness", [0.0, 0.2, 0.6])
def test_a_lobe_clear_of_the_horizon_reads_at_its_mirror_direction(roughness):
    """Seen along the normal, or with the lobe's reach above the horizon, the lookup is the mirror direction
    itself at the full blur; a mirror's reach (4 x 0.002 radians) is cut only within half a degree of the
    horizon."""
    n = np.tile(np.float32([0, 0, 1]), (3, 1))
    e = np.float32([np.pi / 2, 1.2, 0.05])  # elevations of the mirror direction
    r = np.stack([np.cos(e), np.zeros(3), np.sin(e)], -1).astype(np.float32)
    d, lod = reflection_lookup(n, r, np.full(3, roughness, np.float32), 2048, 12)
    _, full = reflection_lookup(n[:1], n[:1], np.float32([roughness]), 2048, 12)
    clear = 4.0 * max(roughness**2, 0.002) <= e
    np.testing.assert_allclose(d[clear], r[clear], atol=2e-6)
    np.testing.assert_allclose(lod[clear], full[0], atol=1e-5)  # (float32 rounding of the narrowing)
    assert roughness > 0.1 or clear.all()
