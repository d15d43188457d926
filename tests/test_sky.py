"""The Sky Texture's model (scene/sky.py) on cases with a known answer; tests/test_scene.py compares it with
Cycles' own render of the same sky."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pyramid.scene import sky as sk
from pyramid.scene.environment import PROJECTIONS, direction_to_uv


@pytest.fixture(scope="module")
def default_sky():
    s = sk.Sky()
    return s, sk.radiance_table(s)


def test_the_table_is_finite_positive_and_symmetric_about_the_suns_meridian(default_sky):
    _, table = default_sky
    assert table.shape == (sk.TABLE_SIZE[1], sk.TABLE_SIZE[0], 3)
    assert np.isfinite(table).all() and (table >= 0).all() and table.max() > 1.0
    np.testing.assert_array_equal(table, table[:, ::-1])


def test_without_air_and_dust_the_sky_is_black_and_the_sun_arrives_whole():
    """Nothing scatters: the table is zero, and the disc's irradiance is the sun's spectrum above the
    atmosphere in XYZ (ozone absorbs only where light is scattered toward the camera) times the limb
    darkening's mean over the disc, 1 - 0.6 / 3 = 0.8 (to 0.5%: the disc sampled on a 96 x 96 grid)."""
    s = sk.Sky(air_density=0.0, dust_density=0.0, sun_elevation=math.radians(40.0))
    assert not sk.radiance_table(s).any()
    expected = 0.8 * (sk.SUN_IRRADIANCE @ sk.CMF_XYZ * sk.STEP_LAMBDA) @ sk.XYZ_TO_REC709.T
    np.testing.assert_allclose(sk.sun_irradiance(s), expected, rtol=5e-3)


def test_the_air_reddens_a_low_sun_and_a_sun_below_the_horizon_gives_nothing():
    high = sk.sun_irradiance(sk.Sky(sun_elevation=math.radians(60.0)))
    low = sk.sun_irradiance(sk.Sky(sun_elevation=math.radians(3.0)))
    assert (low < high).all() and low[0] / low[2] > 1.5 * high[0] / high[2]
    assert not sk.sun_irradiance(sk.Sky(sun_elevation=math.radians(-5.0))).any()
    assert not sk.sun_irradiance(sk.Sky(sun_disc=False)).any()


def test_the_ground_fades_to_black_below_the_horizon(default_sky):
    """Cycles' fade: the horizon's radiance times (1 + 2.5 z)^3 down to z = -0.4, black below."""
    s, table = default_sky
    az = np.radians([0.0, 70.0, 180.0])
    def at(z):
        c = math.sqrt(1 - z * z)
        return sk.sky_radiance(np.stack([c * np.sin(az), c * np.cos(az), np.full(3, z)], -1), s, table)
    horizon = at(0.0)
    assert (horizon > 0).all()
    np.testing.assert_allclose(at(-0.1), horizon * 0.75**3, rtol=1e-6)
    assert not at(-0.41).any()


def test_the_disc_is_limb_darkened_and_the_sky_brightest_around_it(default_sky):
    s, table = default_sky
    centre = s.sun_direction
    inner = sk.sky_radiance(centre[None], s, table)[0]
    assert inner.sum() > 1e4 * sk.sky_radiance(np.array([[0.0, 0.0, 1.0]]), s, table).sum()
    side = np.cross(centre, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    edge = centre + math.tan(0.45 * s.sun_size) * side  # 90% of the way to the rim: 1 - 0.6 (1 - 0.44)
    edge = sk.sky_radiance((edge / np.linalg.norm(edge))[None], s, table)[0]
    np.testing.assert_allclose(edge / inner, 1 - 0.6 * (1 - math.sqrt(1 - 0.9**2)), rtol=0.02)
    without = sk.sky_radiance(centre[None], s, table, disc=False)[0]
    assert without.sum() < 1e-3 * inner.sum()


@pytest.mark.parametrize("rotation", [0.0, 25.0, 200.0])
def test_the_environment_image_has_the_sky_where_the_environment_lookup_looks(rotation):
    """The image is laid out for scene/environment.py (Cycles' equirectangular axes, rows bottom to top): its
    brightest texel is in the sun's azimuth, between the horizon and the sun (single scattering is brightest
    low under the sun, where the path through the air is long); the rows below 24 degrees under the horizon
    are black (z < -0.4)."""
    s = sk.Sky(sun_elevation=math.radians(20.0), sun_rotation=math.radians(rotation))
    image, seen, irradiance = sk.sky_world(s, width=256)
    h, w = image.shape[:2]
    assert image.shape == (128, 256, 4) and (image[..., 3] == 1).all() and (irradiance > 0).all()
    lum = image[..., :3].sum(-1)
    row, col = np.unravel_index(np.argmax(lum), lum.shape)
    uv = direction_to_uv(s.sun_direction[None], PROJECTIONS["EQUIRECTANGULAR"])[0]
    assert abs((col + 0.5) / w - uv[0]) < 2.0 / w or abs(abs((col + 0.5) / w - uv[0]) - 1) < 2.0 / w
    assert 0.5 <= (row + 0.5) / h <= uv[1] + 1.0 / h
    below = (np.arange(h) + 0.5) / h < 0.5 + math.asin(-0.41) / math.pi
    assert not lum[below].any() and lum[~below].min() >= 0


def test_the_image_the_camera_sees_holds_the_discs_light():
    """The disc added to the camera's image (a few texels of 0.7 degrees) brings what the sun light brings:
    its radiance times the texels' solid angles sums to the disc's irradiance (to 1%: sampled 16 x 16 per
    texel); elsewhere the two images are the same."""
    s = sk.Sky(sun_elevation=math.radians(35.0), sun_rotation=math.radians(-60.0))
    image, seen, irradiance = sk.sky_world(s, width=512)
    h, w = image.shape[:2]
    extra = (seen - image)[..., :3].astype(np.float64)
    changed = np.abs(extra).sum(-1) > 0
    assert 0 < changed.sum() < 40
    lat = ((np.arange(h) + 0.5) / h - 0.5) * math.pi
    d_omega = (2 * math.pi / w) * (math.pi / h) * np.cos(lat)[:, None]
    np.testing.assert_allclose((extra * d_omega[..., None]).sum((0, 1)), irradiance, rtol=0.01)


@pytest.mark.parametrize("turbidity", [2.2, 6.0])
def test_the_preetham_sky_has_the_zenith_colour_of_its_formulas(turbidity):
    """At the zenith the Perez distribution is normalised away: xyY there is the paper's zenith luminance
    (times Cycles' 0.06) and chromaticities for the sun's zenith angle and the turbidity; toward the sun it
    brightens, and below the horizon it holds the horizon's colour."""
    sun = np.array([0.3, 0.5, 0.6])
    t, theta = turbidity, math.acos(0.6 / np.linalg.norm(sun))
    rgb = sk.preetham_radiance(np.array([[0.0, 0.0, 1.0]]), sun, t)[0]
    xyz = np.linalg.solve(sk.XYZ_TO_REC709, rgb)
    chi = (4 / 9 - t / 120) * (math.pi - 2 * theta)
    big_y = 0.06 * ((4.0453 * t - 4.9710) * math.tan(chi) - 0.2155 * t + 2.4192)
    powers = np.array([theta**3, theta**2, theta, 1.0])
    x = np.array([t * t, t, 1.0]) @ sk.PREETHAM_ZENITH_X @ powers
    y = np.array([t * t, t, 1.0]) @ sk.PREETHAM_ZENITH_Y @ powers
    np.testing.assert_allclose([xyz[1], xyz[0] / xyz.sum(), xyz[1] / xyz.sum()], [big_y, x, y], rtol=1e-6)
    s = sun / np.linalg.norm(sun)
    assert sk.preetham_radiance(s[None], sun, t).sum() > 2 * rgb.sum()
    horizon = sk.preetham_radiance(np.array([[1.0, 0.0, 0.0], [0.999, 0.0, -0.04]]), sun, t)
    np.testing.assert_allclose(horizon[1], horizon[0], rtol=0.05)


def test_settings_that_are_not_numbers_are_refused():
    with pytest.raises(ValueError, match="sun elevation is nan"):
        sk.Sky(sun_elevation=float("nan"))
