"""Outline antialiasing in the output (samplers/scene.py ``antialias``; scene_sampler.glsl: pyramid_antialias;
pass_outline_list.glsl, pass_outline.glsl): the GLSL against its numpy twin, and the outlines against a
render at 4x4 the pixels, box-filtered."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from test_scene_sampler import compare, glsl_and_numpy, scene

from pyramid.core.config import DEFAULT
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import SceneSampler

# The engine's output has no box correction (engine/options.py); the numpy twin's final pass has none either.
PLAIN = DEFAULT.replace(box_correction=False)
SHARP = {"indirect": "none", "light_samples": 2}  # no noise: what differs is the outlines alone


def _naive(sc, w, h, **options):
    sampler = SceneSampler(sc, **options)
    pyr = GPUPyramid(sampler, PLAIN)
    try:
        image, _ = pyr.render_naive(w, h)
        return image, pyr.outline_pixels
    finally:
        pyr.release()
        sampler.release()


def test_glsl_antialiasing_matches_numpy(gl):
    sc = scene(lights=("sun", "point"))
    image, ref, *_ = glsl_and_numpy(sc, config=PLAIN, indirect="ao", indirect_samples=4, light_samples=2,
                                    antialias=True)
    plain, _, *_ = glsl_and_numpy(sc, config=PLAIN, indirect="ao", indirect_samples=4, light_samples=2)
    frac, mean = compare(image, ref)
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    changed = np.abs(image - plain).max(-1) > 1e-3
    assert 50 < changed.sum() < 0.5 * changed.size, changed.sum()  # (measured: 98 of 1200)


def test_outlines_come_closer_to_a_supersampled_render(gl):
    """Where the antialiasing changed a pixel (the objects' outlines against the ground, the world and each
    other: depth steps with equal normals on the boxes' faces), it moves it towards the mean of 4x4
    sub-pixels: the mean error there falls by at least 40% (5 rays per pixel; measured 70%, and 79% where
    the colour is emission alone)."""
    k = 4
    fine = scene(40 * k, 30 * k, lights=("sun", "point"))
    truth, _ = _naive(fine, 40 * k, 30 * k, **SHARP)
    truth = truth.reshape(30, k, 40, k, 4).mean(axis=(1, 3))
    sc = scene(lights=("sun", "point"))
    plain, _ = _naive(sc, 40, 30, **SHARP)
    aa, listed = _naive(sc, 40, 30, antialias=True, **SHARP)
    changed = np.abs(aa - plain).max(-1) > 1e-4
    assert changed.sum() > 50 and listed >= changed.sum(), (changed.sum(), listed)
    err_plain = np.abs(plain - truth)[changed].mean()
    err_aa = np.abs(aa - truth)[changed].mean()
    assert err_aa < 0.6 * err_plain, (err_aa, err_plain)
    # and the whole image's (every pixel counted) by at least a quarter (measured 43%)
    assert np.abs(aa - truth).mean() < 0.75 * np.abs(plain - truth).mean()


def test_a_transparent_film_gets_the_outlines_coverage_as_alpha(gl):
    sc = replace(scene(lights=("sun",)), film_transparent=True)
    aa, _ = _naive(sc, 40, 30, antialias=True, **SHARP)
    plain, _ = _naive(sc, 40, 30, **SHARP)
    assert set(np.unique(plain[..., 3])) <= {0.0, 1.0}
    partial = (aa[..., 3] > 0.1) & (aa[..., 3] < 0.9)
    assert partial.sum() >= 10, partial.sum()
    # only at the edge of what the film shows: every partial pixel has a background neighbour or is one
    shown = np.pad(plain[..., 3] > 0.5, 1, mode="edge")
    edge = np.zeros_like(partial)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        edge |= shown[1 + dy : 31 + dy, 1 + dx : 41 + dx] != shown[1:31, 1:41]
    assert edge[partial].all()


def test_tiny_outputs_and_a_pyramid_render_antialias_too(gl):
    image, _ = _naive(scene(1, 1), 1, 1, antialias=True, **SHARP)
    assert image.shape == (1, 1, 4) and np.isfinite(image).all()
    sc = scene(lights=("sun",))
    sampler = SceneSampler(sc, antialias=True, **SHARP)
    pyr = GPUPyramid(sampler, PLAIN)
    try:
        res = pyr.render(40, 30, 0.05)
        assert pyr.outline_pixels > 50 and np.isfinite(res.image).all()
    finally:
        pyr.release()
        sampler.release()


def specks(width=40, height=30, count=120, size=0.08, seed=3):
    """scene() with ``count`` small cubes (``size`` wide: a third of a pixel at 40x30) strewn over the ground in
    view, red ones on its grey: many of them lie between the pixels' centres, where only an outline pixel's
    rays see them."""
    sc = scene(width, height, lights=("sun", "point"))
    rng = np.random.default_rng(seed)
    transforms = [m for m in sc.instance_matrix]
    for x, y in rng.uniform((-2.5, -2.0), (2.5, 2.0), (count, 2)):
        m = np.eye(4)
        m[:3, :3] *= size
        m[:3, 3] = (x, y, 0.0)
        transforms.append(m)
    return replace(sc, instance_mesh=np.concatenate([sc.instance_mesh, np.zeros(count, np.int32)]),
                   instance_matrix=np.stack(transforms))


def test_rays_on_surfaces_no_pixel_around_shows_are_shaded_on_their_own(gl):
    """A ray whose surface no pixel of the 3x3 around shows (a speck between the pixels' centres) brings its
    own base colour and light base with the pixel's light less its base (scene_sampler.glsl:
    outline_own_colour), GLSL as numpy. The specks' coverage (the sum of red less green over the image: red
    cubes on a grey ground) then stays within 6% of a render's at 4x4 the pixels, box-filtered (measured
    3.6%; with those rays left out, as before, 11.8% of it was lost), and the changed pixels' mean error
    against that render falls by at least 40% (measured 68%)."""
    sc = specks()
    image, ref, *_ = glsl_and_numpy(sc, config=PLAIN, indirect="ao", indirect_samples=4, light_samples=2,
                                    antialias=True)
    frac, mean = compare(image, ref)
    assert frac >= 0.98 and mean < 1e-3, (frac, mean)
    k = 4
    truth, _ = _naive(specks(40 * k, 30 * k), 40 * k, 30 * k, **SHARP)
    truth = truth.reshape(30, k, 40, k, 4).mean(axis=(1, 3))
    plain, _ = _naive(sc, 40, 30, **SHARP)
    aa, _ = _naive(sc, 40, 30, antialias=True, **SHARP)

    def redness(im):
        return float((im[..., 0] - im[..., 1]).sum())

    assert abs(redness(aa) - redness(truth)) < 0.06 * redness(truth), (redness(aa), redness(truth))
    changed = np.abs(aa - plain).max(-1) > 1e-4
    err_plain = np.abs(plain - truth)[changed].mean()
    err_aa = np.abs(aa - truth)[changed].mean()
    assert changed.sum() > 50 and err_aa < 0.6 * err_plain, (changed.sum(), err_aa, err_plain)
