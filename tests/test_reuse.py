"""Reuse across frames (samplers/reuse.py, scene_sampler.glsl SCENE_REUSE): records where the samples are,
exact reuse of an unchanged view, bounded error after a camera move, what changed traced afresh, and the
final renderer and the viewport taking part."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_scene_sampler import look_at, scene

from pyramid.core.config import DEFAULT
from pyramid.core.errors import error_e
from pyramid.engine.frame import FrameRenderer
from pyramid.engine.options import RenderOptions
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.reuse import MODE_OFF, MODE_RECORD, MODE_REUSE, FrameReuse, changed_boxes
from pyramid.samplers.scene import SceneSampler
from pyramid.samplers.scene_reference import SceneReferenceSampler

W, H = 96, 72
CONFIG = dataclasses.replace(DEFAULT, guide=True)
SAMPLING = {"indirect": "ao", "indirect_samples": 16, "light_samples": 2, "ao_distance": 1.5}


def orbit(camera, degrees, target=(0.0, 0.3, 0.5)):
    a = math.radians(degrees)
    eye = (0.5 + 6.0 * math.sin(a), -6.0 * math.cos(a), 3.0)
    return dataclasses.replace(camera, world_from_camera=look_at(eye, target))


class Pair:
    """A sampler with reuse and one without on the same scene and BVH, and their pyramids."""

    def __init__(self, gl, data, period=8, **kw):
        self.reuse = FrameReuse(gl, period=period, **kw)
        self.with_reuse = SceneSampler(data, ctx=gl, reuse=self.reuse, **SAMPLING)
        self.fresh = SceneSampler(data, ctx=gl, bvh=self.with_reuse.bvh, **SAMPLING)
        self.p_reuse = GPUPyramid(self.with_reuse, CONFIG)
        self.p_fresh = GPUPyramid(self.fresh, CONFIG)

    def view(self, camera):
        for s in (self.with_reuse, self.fresh):
            s.update_camera(camera)

    def release(self):
        for x in (self.p_reuse, self.p_fresh, self.with_reuse, self.fresh, self.reuse):
            x.release()


@pytest.fixture
def pair(gl):
    made = []

    def make(data=None, **kw):
        made.append(Pair(gl, data if data is not None else scene(W, H), **kw))
        return made[-1]

    yield make
    for p in made:
        p.release()


def test_records_lie_where_the_samples_on_surfaces_are(pair):
    p = pair()
    r = p.p_reuse.render(W, H, 1.0)
    assert p.reuse.mode == MODE_RECORD  # nothing to reuse yet
    value, point, _normal = p.reuse.read()
    _albedo, depth = p.with_reuse.read_aux()
    on_surface = depth < 1e9
    np.testing.assert_array_equal(value[..., 3] >= 0, r.sample_mask & on_surface)
    assert (value[..., 3][value[..., 3] >= 0] == 0).all()  # every one traced
    assert 0.05 < r.sample_mask.mean() < 0.6


def test_an_unchanged_view_reuses_every_sample_and_gives_the_same_image(pair):
    """Without refresh (period 0) a second render of the same view takes every sample's indirect light from
    the first (the records' points are the samples' own), and the image is the first to the bit."""
    p = pair(period=0)
    first = p.p_reuse.render(W, H, 1.0)
    second = p.p_reuse.render(W, H, 1.0)
    assert p.reuse.mode == MODE_REUSE
    np.testing.assert_array_equal(second.image, first.image)
    np.testing.assert_array_equal(second.sample_mask, first.sample_mask)
    value, _point, _normal = p.reuse.read()
    ages = value[..., 3][value[..., 3] >= 0]
    assert ages.size and (ages == 1).all()
    np.testing.assert_array_equal(first.image, p.p_fresh.render(W, H, 1.0).image)


def test_every_block_traces_afresh_with_period_one(pair):
    p = pair(period=1)
    p.p_reuse.render(W, H, 1.0)
    p.view(orbit(p.fresh.camera, 3.0))
    r = p.p_reuse.render(W, H, 1.0)
    value, _point, _normal = p.reuse.read()
    assert (value[..., 3][value[..., 3] >= 0] == 0).all()
    np.testing.assert_array_equal(r.image, p.p_fresh.render(W, H, 1.0).image)


def test_a_camera_move_reuses_most_samples_within_a_bounded_error(pair):
    """Six frames of a 1.5 degree per frame orbit: most samples take their indirect light from the last
    frame, and each frame's E against its naive render stays within 1.25x the from-scratch E plus 0.05
    points (measured: 0.60 from scratch, at most 0.71 with reuse; the records lie at most 2 pixels from
    the samples)."""
    p = pair(period=8)
    cam0 = p.fresh.camera
    reused = []
    for f in range(6):
        p.view(orbit(cam0, 1.5 * f))
        r = p.p_reuse.render(W, H, 1.0)
        value, _point, _normal = p.reuse.read()
        ages = value[..., 3][value[..., 3] >= 0]
        reused.append(float((ages > 0).mean()))
        naive, _ms = p.p_fresh.render_naive(W, H)
        fresh = p.p_fresh.render(W, H, 1.0)
        e_reuse, e_fresh = error_e(r.image, naive), error_e(fresh.image, naive)
        assert e_reuse <= 1.25 * e_fresh + 0.05, (f, e_reuse, e_fresh)
    assert reused[0] == 0.0 and min(reused[1:]) > 0.5, reused
    assert p.reuse.frames == 5


def test_records_are_never_passed_on_beyond_max_age(pair):
    """An unchanged view without refresh: each render passes every value on once more, until the age
    limit has it traced again."""
    p = pair(period=0, max_age=3)
    ages = []
    for _ in range(6):
        p.p_reuse.render(W, H, 1.0)
        value, _point, _normal = p.reuse.read()
        held = value[..., 3][value[..., 3] >= 0]
        assert held.min() == held.max()
        ages.append(int(held.max()))
    assert ages == [0, 1, 2, 3, 0, 1]


def test_a_naive_render_in_the_middle_of_a_render_leaves_its_reuse_on(pair):
    """The viewport renders its naive reference (the Error overlay, a benchmark's per-redraw E) between the
    steps of a render: the rest of that render still reuses and records."""
    p = pair(period=0)
    first = p.p_reuse.render(W, H, 1.0)
    st = p.p_reuse.stepper(W, H, 1.0)
    st.step()
    p.p_reuse.render_naive(W, H)
    assert p.reuse.mode == MODE_OFF
    while st.step():
        pass
    r = st.result()
    assert p.reuse.mode == MODE_REUSE
    value, _point, _normal = p.reuse.read()
    _albedo, depth = p.with_reuse.read_aux()
    # the finer levels' samples, taken after the naive render, recorded (and reused) too
    np.testing.assert_array_equal(value[..., 3] >= 0, r.sample_mask & (depth < 1e9))
    ages = value[..., 3][value[..., 3] >= 0]
    assert ages.size and (ages == 1).all()
    np.testing.assert_array_equal(r.image, first.image)


def test_the_naive_render_and_sample_counting_leave_the_records_alone(pair):
    p = pair(period=0)
    p.p_reuse.render(W, H, 1.0)
    before = p.reuse.read()
    p.p_reuse.render_naive(W, H)
    assert p.reuse.mode == MODE_OFF
    p.p_reuse.count_samples(W, H, 2.0)
    for a, b in zip(before, p.reuse.read(), strict=True):
        np.testing.assert_array_equal(a, b)
    p.p_reuse.render(W, H, 1.0)
    assert p.reuse.mode == MODE_REUSE


def moved(data, k, offset):
    m = data.instance_matrix.copy()
    m[k, :3, 3] += offset
    return dataclasses.replace(data, instance_matrix=m)


def test_changed_boxes_name_what_moved_and_give_up_on_shading_the_indirect_light_sees():
    data = scene(W, H)
    assert changed_boxes(data, dataclasses.replace(data)) == []
    after = moved(data, 2, (0.5, 0.0, 0.0))  # the sphere (radius 0.6 at (0.1, -0.4, 0.6))
    boxes = changed_boxes(data, after, indirect="ao", ao_distance=0.25)
    assert len(boxes) == 2
    (lo0, hi0), (lo1, hi1) = boxes
    # occlusion: the bounds grown by the occlusion distance; the bounce: by the sphere's extent (1.2)
    np.testing.assert_allclose(lo0, np.array([0.1, -0.4, 0.6]) - 0.6 - 0.25, atol=0.02)
    np.testing.assert_allclose(hi1, np.array([0.6, -0.4, 0.6]) + 0.6 + 0.25, atol=0.02)
    np.testing.assert_allclose(changed_boxes(data, after)[0][0], lo0 + 0.25 - 1.2, atol=1e-6)
    lights = [dataclasses.replace(data.lights[0], intensity=data.lights[0].intensity * 2), *data.lights[1:]]
    mats = [dataclasses.replace(data.materials[0], roughness=0.9), *data.materials[1:]]
    for edit in ({"lights": lights}, {"materials": mats}):
        assert changed_boxes(data, dataclasses.replace(data, **edit)) is None  # what the bounce brings back
        assert changed_boxes(data, dataclasses.replace(data, **edit), indirect="ao") == []  # occlusion sees none
    clipped = [dataclasses.replace(data.materials[0], alpha=0.5), *data.materials[1:]]
    assert changed_boxes(data, dataclasses.replace(data, materials=clipped), indirect="ao") is None
    world = dataclasses.replace(data.world, color=(0.4, 0.4, 0.4))
    assert changed_boxes(data, dataclasses.replace(data, world=world), indirect="ao") is None
    fewer = dataclasses.replace(data, instance_mesh=data.instance_mesh[:-1], instance_matrix=data.instance_matrix[:-1])
    assert changed_boxes(data, fewer) is None
    assert changed_boxes(None, data) is None


def test_what_moved_is_traced_afresh(gl, pair):
    """An object moved between frames: no record inside the changed boxes is reused, and the frame's E
    against its naive render is that of a from-scratch render within 0.1 points; told nothing, the reuse
    would carry the old shadow (a larger E)."""
    data = scene(W, H)
    after = moved(data, 2, (0.6, 0.0, 0.0))
    errors = {}
    for told in (True, False):
        p = pair(data, period=0)
        p.p_reuse.render(W, H, 1.0)
        s = SceneSampler(after, ctx=gl, reuse=p.reuse, **SAMPLING)
        fresh = SceneSampler(after, ctx=gl, bvh=s.bvh, **SAMPLING)
        ps, pf = GPUPyramid(s, CONFIG), GPUPyramid(fresh, CONFIG)
        try:
            boxes = changed_boxes(data, after, indirect="ao", ao_distance=SAMPLING["ao_distance"])
            if told:
                p.reuse.changed(boxes)
            r = ps.render(W, H, 1.0)
            assert p.reuse.mode == MODE_REUSE
            naive, _ms = pf.render_naive(W, H)
            errors[told] = error_e(r.image, naive)
            errors["fresh"] = error_e(pf.render(W, H, 1.0).image, naive)
            value, point, _normal = p.reuse.read()
            pts = point[..., :3].view(np.float32) + s.origin.astype(np.float32)
            inside = np.zeros(value.shape[:2], bool)
            for lo, hi in boxes:
                inside |= np.all((pts >= lo) & (pts <= hi), axis=-1)
            inside &= value[..., 3] >= 0
            assert inside.any()
            if told:
                # traced afresh, or the coarsest level's mean at a finer sample (of records valid this frame:
                # traced inside the boxes, reused outside them, where nothing changed)
                ys, xs = np.nonzero(inside)
                coarse = s.read_coarse_records()
                spacing = int(coarse["spacing"])
                mean_taken, _ = SceneReferenceSampler(s).coarse_indirect(xs + np.float32(0.5),
                                                                         ys + np.float32(0.5), coarse)
                mean_taken &= (xs % spacing != 0) | (ys % spacing != 0)
                assert (value[ys, xs, 3][~mean_taken] == 0).all() and (~mean_taken).mean() > 0.5
            else:
                assert (value[..., 3][inside] > 0).any()
        finally:
            for x in (ps, pf, s, fresh):
                x.release()
    assert errors[True] <= errors["fresh"] + 0.1, errors
    assert errors[False] > errors[True], errors


def test_drop_starts_over(pair):
    p = pair(period=0)
    p.p_reuse.render(W, H, 1.0)
    p.reuse.drop()
    p.p_reuse.render(W, H, 1.0)
    assert p.reuse.mode == MODE_RECORD
    p.reuse.changed([(np.zeros(3), np.ones(3))] * 9)  # more boxes than it takes: everything changed
    p.p_reuse.render(W, H, 1.0)
    assert p.reuse.mode == MODE_RECORD


def test_the_final_renderer_reuses_the_last_frame_unless_settings_change(gl):
    """Two renders of an unchanged scene: the second reuses the first's samples and gives the same image
    (refreshed blocks trace the same light); other sampling settings, or Reuse Across Frames off, start
    over."""
    options = RenderOptions(threshold=1.0, **SAMPLING)
    renderer = FrameRenderer()
    try:
        first = renderer.render(scene(W, H), options)
        second = renderer.render(scene(W, H), options)
        assert not first.stats["reused_frame"] and second.stats["reused_frame"]
        np.testing.assert_array_equal(second.combined, first.combined)
        other = dataclasses.replace(options, indirect_samples=8)
        assert not renderer.render(scene(W, H), other).stats["reused_frame"]
        off = dataclasses.replace(other, reuse_frames=False)
        assert not renderer.render(scene(W, H), off).stats["reused_frame"]
    finally:
        renderer.free()


def test_the_viewport_reuses_the_last_view_and_starts_over_when_the_world_changes(gl):
    from test_viewport import OPTIONS, Tick, run, view

    from pyramid.engine.viewport import SceneChanges, ViewportSession, ViewportSettings

    settings = ViewportSettings(dataclasses.replace(OPTIONS, reuse_frames=True))
    s = ViewportSession(clock=Tick(1.0))
    data = scene(lights=("sun", "point"))
    try:
        assert s.sync(SceneChanges(full=True), settings, lambda changed: data) == "full"
        run(s, view())
        assert s.reuse.mode == MODE_RECORD
        orbited = view(eye=(0.8, -6.0, 3.0))
        run(s, orbited)
        assert s.reuse.mode == MODE_REUSE and s.reuse.frames == 1 and s.reuse.boxes == 0
        after = moved(data, 2, (0.3, 0.0, 0.0))
        assert s.sync(SceneChanges(transform=True), settings, lambda changed: after) == "partial"
        run(s, orbited)
        assert s.reuse.mode == MODE_REUSE and s.reuse.boxes == 2  # the sphere before and after
        brighter = dataclasses.replace(after.lights[0], intensity=after.lights[0].intensity * 2)
        lit = dataclasses.replace(after, lights=[brighter, *after.lights[1:]])
        assert s.sync(SceneChanges(shading=True), settings, lambda changed: lit) == "partial"
        run(s, orbited)
        assert s.reuse.mode == MODE_REUSE and s.reuse.boxes == 0  # ambient occlusion sees no light
        sky = dataclasses.replace(lit, world=dataclasses.replace(lit.world, color=(0.5, 0.5, 0.6)))
        assert s.sync(SceneChanges(shading=True), settings, lambda changed: sky) == "partial"
        run(s, orbited)
        assert s.reuse.mode == MODE_RECORD
        fewer = ViewportSettings(dataclasses.replace(settings.options, indirect_samples=2))
        assert s.sync(SceneChanges(), fewer, lambda changed: lit) == "settings"
        run(s, orbited)
        assert s.reuse.mode == MODE_RECORD
    finally:
        s.free()
    assert s.reuse is None


def test_the_glsl_takes_the_records_the_numpy_twin_takes(pair):
    """After a 2 degree orbit, every record the GLSL wrote (reused or traced) against the numpy twin's
    reuse_lookup at the same pixel, from the previous frame's records and the render's uniforms: the same
    choice (traced or reused, and which point) at 99.5% of the pixels at least (float32 ties between
    records equally near, and the last bits of the projections, may differ)."""
    from pyramid.samplers.reuse import DEFINES

    p = pair(period=4)
    p.p_reuse.render(W, H, 1.0)
    p.view(orbit(p.fresh.camera, 2.0))
    p.p_reuse.render(W, H, 1.0)
    uniforms = p.reuse.uniforms(p.with_reuse.origin)
    prev = p.reuse.read(previous=True)
    value, point, _normal = p.reuse.read()
    ys, xs = np.nonzero(value[..., 3] >= 0)
    twin = SceneReferenceSampler(p.with_reuse)
    taken, v_ref, pt_ref = twin.reuse_lookup(xs + np.float32(0.5), ys + np.float32(0.5), prev, uniforms, DEFINES)
    gl_taken = value[ys, xs, 3] > 0
    # Not the finer levels' samples that took the coarsest level's mean (they record it, of the age of the
    # oldest record in it: samplers/scene_reference.py coarse_indirect tells which they are).
    coarse = p.with_reuse.read_coarse_records()
    spacing = int(coarse["spacing"])
    fine = (xs % spacing != 0) | (ys % spacing != 0)
    mean_taken, _ = twin.coarse_indirect(xs + np.float32(0.5), ys + np.float32(0.5), coarse)
    own = ~(fine & mean_taken)
    assert own.mean() > 0.5
    xs, ys, taken, v_ref, pt_ref, gl_taken = (a[own] for a in (xs, ys, taken, v_ref, pt_ref, gl_taken))
    assert gl_taken.mean() > 0.5 and (~gl_taken).any()  # reused, and traced (the refreshed blocks, what was hidden)
    same = (taken == gl_taken) & np.where(taken, np.all(pt_ref == point[ys, xs], -1), True)
    assert same.mean() >= 0.995, same.mean()
    both = taken & gl_taken & same
    np.testing.assert_array_equal(v_ref[both], value[ys, xs][both])
