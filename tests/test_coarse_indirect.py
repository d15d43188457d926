"""The finer levels' samples take the coarsest level's indirect light (scene_sampler.glsl: coarse_indirect;
samplers/scene_reference.py: sample_level): the GLSL against its numpy twin, and the rule's hard cases.

A small scene built without Blender (tests/test_scene_sampler.py: two boxes, a sphere, a ground plane)
with ambient occlusion, which the twin models; the rule is the same for the diffuse bounce."""

from __future__ import annotations

import numpy as np
import pytest
from test_scene_sampler import compare
from test_scene_sampler import scene as demo_scene

from pyramid.core.config import DEFAULT
from pyramid.core.guide import NONE
from pyramid.core.reference import render_reference
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import COARSE_DEFINES, SceneSampler
from pyramid.samplers.scene_reference import SceneReferenceSampler

W, H = 160, 120
# As the engine renders (core/config.py), without the levels' light filter, so a finer level keeps the
# values its samples brought back.
GUIDED = DEFAULT.replace(box_correction=False, guide=True, filter_levels=False)
F32 = np.float32


def sampler_of(coarse_indirect=True):
    return SceneSampler(demo_scene(W, H), indirect="ao", indirect_samples=6, light_samples=3, ao_distance=1.5,
                        coarse_indirect=coarse_indirect)


@pytest.fixture(scope="module")
def rendered(gl_context):
    """One guided render at threshold 0.02 (most of the frame refines), its levels kept."""
    sampler = sampler_of()
    pyr = GPUPyramid(sampler, GUIDED)
    result = pyr.render(W, H, 0.02, keep_levels=True)
    records = sampler.read_coarse_records()
    yield sampler, result, records
    pyr.release()
    sampler.release()
    assert gl_context.error == "GL_NO_ERROR"


def test_the_coarsest_levels_records_are_its_samples_surfaces(rendered):
    """Every pixel of the coarsest level holds the record of its own sample: the surface the twin finds at
    its position (id; NONE where the ray misses), the point within 1e-4 of the twin's, and the indirect
    light within the scene sampler tests' tolerance of the twin's (98% of the records)."""
    sampler, result, records = rendered
    top = result.levels[0].level
    twin = SceneReferenceSampler(sampler)
    x, y = top.grid_positions()
    twin.sample_level(x.ravel(), y.ravel(), top, True, 0.02)
    mine = twin._coarse
    assert records["id"].shape == (top.height, top.width)
    assert (records["id"] == NONE).any() and (records["id"] != NONE).mean() > 0.5  # sky above, scene below
    np.testing.assert_array_equal(records["id"], mine["id"])
    on = mine["id"] != NONE
    np.testing.assert_allclose(records["point"][on], mine["point"][on], atol=1e-4)
    ok, mean = compare(records["value"][on], mine["value"][on])
    assert ok >= 0.98 and mean < 1e-3, (ok, mean)


def test_the_glsl_takes_the_coarse_light_where_the_numpy_twin_does(rendered):
    """The finer levels' own samples against the twin's from the same records: the twin takes the coarse
    light for a share of them (measured 0.55), not for all (outlines, the sphere's curve, the boxes' edges
    trace), and the GLSL's values agree with the twin's within the scene sampler tests' tolerance (98% of
    the samples, mean difference below 1e-3). A twin that traced every sample instead would not agree
    (the test can tell the two apart: at most 90% of the taken samples agree with traced ones)."""
    sampler, result, records = rendered
    twin = SceneReferenceSampler(sampler)
    shares = []
    for state in result.levels[1:]:
        lv = state.level
        ii, jj = np.nonzero(state.sampled)
        x, y = lv.positions(ii, jj)
        taken, _light = twin.coarse_indirect(x, y, records)
        shares.append(taken.mean())
        ref = twin._sample(x, y, less_base=True, coarse=records)
        ok, mean = compare(state.values[ii, jj], ref)
        assert ok >= 0.98 and mean < 1e-3, (lv.index, ok, mean)
        if taken.sum() > 100:
            traced_ok, _ = compare(state.values[ii, jj][taken], twin.sample(x, y)[taken])
            assert traced_ok <= 0.9, traced_ok
    assert 0.2 < max(shares) < 0.95, shares


def test_a_sample_traces_where_a_record_around_it_is_on_another_surface(rendered):
    """The hard cases of the rule, on the twin from the GLSL's records: at a coarse pixel's column between
    two records of which one lies on another surface (an outline: the sky, another object) the sample
    traces, whatever the records farther out; a sample between four records of its own surface takes their
    mean over COARSE_RADIUS coarse pixels, which lies within the range of the records it weighs."""
    sampler, result, records = rendered
    twin = SceneReferenceSampler(sampler)
    spacing = float(records["spacing"])
    ids = records["id"]
    # pixel midway between coarse pixels (a, b) and (a, b + 1) of differing ids: never taken
    a, b = np.nonzero(ids[:, :-1] != ids[:, 1:])
    x = (b * spacing + spacing / 2 + 0.5).astype(F32)
    y = (a * spacing + 0.5).astype(F32)
    taken, _ = twin.coarse_indirect(x, y, records)
    assert len(x) > 20 and not taken.any()
    # midway in cells whose four corners share an id and a plane (the ground's flat middle): taken, and
    # the mean lies within the weighed records' range
    same = (ids[:-1, :-1] == ids[1:, 1:]) & (ids[:-1, :-1] == ids[:-1, 1:]) & (ids[:-1, :-1] == ids[1:, :-1])
    same &= ids[:-1, :-1] != NONE
    a, b = np.nonzero(same)
    x = (b * spacing + spacing / 2 + 0.5).astype(F32)
    y = (a * spacing + spacing / 2 + 0.5).astype(F32)
    taken, light = twin.coarse_indirect(x, y, records)
    assert taken.mean() > 0.5
    r = int(COARSE_DEFINES["COARSE_RADIUS"])
    lum = records["value"].sum(-1)
    for k in np.flatnonzero(taken)[:50]:
        window = lum[max(a[k] - r + 1, 0): a[k] + r + 1, max(b[k] - r + 1, 0): b[k] + r + 1]
        assert window.min() - 1e-5 <= light[k].sum() <= window.max() + 1e-5


def test_the_numpy_pyramid_takes_the_same_samples_as_the_glsl(rendered):
    """The numpy pyramid (core/reference.py, through sample_level) against the GLSL one: the same samples
    but for float32 ties (at most 0.5% of the pixels), and images within 2e-3 on average."""
    sampler, result, _records = rendered
    num = render_reference(SceneReferenceSampler(sampler), W, H, GUIDED, 0.02)
    assert (result.sample_mask != num.sample_mask).mean() <= 0.005
    assert np.abs(result.image - num.image).mean() < 2e-3


def test_its_error_is_the_size_of_a_naive_renders_own_noise(gl):
    """With the engine's per-pixel rays (noise rather than a fixed pattern) and the levels' light filter:
    at thresholds 0.05 and 0.5 the render differs from the naive one (every pixel traced) by at most 1.5x
    as much as a naive render with other rays does (mean absolute difference; measured 1.17x and 1.23x),
    while tracing every sample comes closer (0.28x and 0.75x). coarse_indirect=False makes no records."""
    def render(threshold, on, seed=0):
        sampler = SceneSampler(demo_scene(W, H), indirect="ao", indirect_samples=6, light_samples=3,
                               ao_distance=1.5, pattern="per_pixel", seed=seed, coarse_indirect=on)
        pyr = GPUPyramid(sampler, GUIDED.replace(filter_levels=True))
        try:
            image = pyr.render(W, H, threshold).image if threshold is not None else pyr.render_naive(W, H)[0]
            if not on:
                with pytest.raises(RuntimeError, match="no render"):
                    sampler.read_coarse_records()
            return image[..., :3]
        finally:
            pyr.release()
            sampler.release()

    naive = render(None, True)
    noise = np.abs(render(None, True, seed=7) - naive).mean()
    for threshold in (0.05, 0.5):
        taken = np.abs(render(threshold, True) - naive).mean()
        traced = np.abs(render(threshold, False) - naive).mean()
        assert taken <= 1.5 * noise, (threshold, taken, noise)
        assert traced <= taken, (threshold, traced, taken)
