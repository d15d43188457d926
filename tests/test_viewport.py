"""The viewport session (engine/viewport.py) driven as Blender drives it, with plain inputs and the real GL
pyramid: the coarse level first and finer ones on later redraws, restart on navigation, debounced resizes,
re-export of only the changed objects, Time Budget mode on scripted frame times, overlays, and the viewport
camera against the scene camera.

Images the session finishes are compared with ``GPUPyramid.render`` of the same view exactly (the same
passes run); the scripted-frame-time test states its tolerance where it asserts.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_scene_sampler import look_at, perspective, scene

from pyramid.core import overlays
from pyramid.core.errors import error_e, error_map
from pyramid.engine.options import RenderOptions
from pyramid.engine.viewport import (
    SceneChanges,
    ViewportSession,
    ViewportSettings,
    ViewState,
    changes_from_updates,
    format_stats,
)
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.scene import SceneSampler
from pyramid.scene.camera import CameraError, viewport_camera
from pyramid.scene.data import Camera

W, H = 96, 72
# Without reuse across frames, so that a view the session rendered can be compared to the bit with the same
# view rendered on its own (tests/test_reuse.py covers the session with reuse).
OPTIONS = RenderOptions(indirect="ao", indirect_samples=4, light_samples=2, reuse_frames=False)


class Tick:
    """A clock that advances ``dt`` seconds per reading (so each redraw does exactly one piece of work)."""

    def __init__(self, dt):
        self.t, self.dt = 0.0, dt

    def __call__(self):
        self.t += self.dt
        return self.t


class Manual:
    """A clock the test sets."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def view(eye=(0.5, -6.0, 3.0), target=(0.0, 0.3, 0.5), size=(W, H), pixel_size=1, ortho=False):
    w, h = size[0] // pixel_size, size[1] // pixel_size
    if ortho:
        s = 3.0
        win = np.array([[1 / (s * w / h), 0, 0, 0], [0, 1 / s, 0, 0], [0, 0, -2 / 40.0, 0], [0, 0, 0, 1]])
    else:
        win = perspective(math.radians(40), w / h, 0.1, 100.0)
    return ViewState.make(size, np.linalg.inv(look_at(eye, target)), win, pixel_size)


def session(settings=None, clock=None, **kw):
    s = ViewportSession(clock=clock or Tick(1.0), **kw)
    data = scene(lights=("sun", "point"))
    assert s.sync(SceneChanges(full=True), settings or ViewportSettings(OPTIONS), lambda changed: data) == "full"
    return s, data


def run(s, v, limit=50):
    frames = []
    for _ in range(limit):
        frames.append(s.draw(v))
        if not frames[-1].redraw:
            return frames
    raise AssertionError(f"the viewport still asks for redraws after {limit}")


def direct_render(data, v, options=OPTIONS, threshold=None, bvh=None):
    """The same view rendered in one go, outside the session (with the session's BVH, the rays are
    relative to the same origin, so the images are equal to the bit)."""
    data.camera = v.camera()
    sampler = SceneSampler(data, bvh=bvh, **options.sampler_options())
    pyr = GPUPyramid(sampler, options.config)
    try:
        return pyr.render(*v.render_size, options.threshold if threshold is None else threshold)
    finally:
        pyr.release()
        sampler.release()


def test_coarse_level_first_then_each_finer_level_on_a_later_redraw(gl):
    s, data = session()
    v = view()
    frames = run(s, v)
    levels = [f.stats["level"] for f in frames]
    assert levels[0] == 0 and frames[0].stats["state"] == "refining" and frames[0].redraw
    assert levels == sorted(levels) and levels[-1] == 2 and len(set(levels)) == 3
    assert all(f.image.shape == (H, W, 4) for f in frames)
    spp = [f.stats["spp"] for f in frames]
    assert spp[0] == pytest.approx(1 / 16, abs=0.01) and spp == sorted(spp)
    assert frames[-1].stats["state"] == "done" and not frames[-1].redraw
    # The coarse preview is already a whole image (not black) and differs from the finished one.
    assert frames[0].image[..., :3].mean() > 0.05 and not np.array_equal(frames[0].image, frames[-1].image)
    ref = direct_render(data, v)
    assert np.array_equal(frames[-1].image, ref.image)
    assert s.result.spp == pytest.approx(ref.spp) and frames[-1].stats["spp"] == pytest.approx(ref.spp)
    text = frames[-1].stats_text
    assert "level 3/3" in text and f"{ref.spp:.3f} spp" in text and "threshold 0.5" in text and "ms/frame" in text


def test_a_large_view_shows_a_first_look_before_the_coarse_level(gl):
    """A view whose coarsest level has more than FIRST_LOOK_SAMPLES pixels shows the first look (a lattice
    of the coarsest level, in a smaller image) on its first redraw, previews of the whole image after it,
    and ends in the one-go render."""
    from pyramid.engine.viewport import FIRST_LOOK_SAMPLES, first_look_stride

    size = (192, 144)  # coarsest level 48x36 = 1728 pixels: a stride-2 lattice of 24x18
    assert first_look_stride(*size, OPTIONS.config) == 2 and first_look_stride(W, H, OPTIONS.config) == 1
    assert first_look_stride(7680, 4320, OPTIONS.config) == 64  # 8K: 30x17 points
    assert FIRST_LOOK_SAMPLES >= 30 * 17
    s, data = session()
    v = view(size=size)
    frames = run(s, v)
    assert frames[0].image.shape == (144 // 2, 192 // 2, 4) and frames[0].stats["spp"] == pytest.approx(
        24 * 18 / (192 * 144))
    assert frames[0].image[..., :3].mean() > 0.05
    assert any(f.image.shape == (144, 192, 4) for f in frames[1:-1])  # the whole coarsest level, then finer
    assert np.array_equal(frames[-1].image, direct_render(data, v).image)


def test_a_clock_that_never_runs_out_finishes_on_the_second_redraw(gl):
    s, _ = session(clock=lambda: 0.0)
    frames = run(s, view())
    assert len(frames) == 2 and frames[0].stats["level"] == 0 and frames[1].stats["state"] == "done"


def test_the_guide_starts_a_redraw_of_its_own_once_the_view_shows_something(gl):
    """The pieces before the geometry guide (sampling chunks of about GL_SLICE_MS) say nothing of how long its
    start takes (the reflection grid, the visibility, the first band: 100 to 160 ms at 960x540 on llvmpipe,
    which once made a Time Budget redraw of 150 ms take 231), so once the view shows something (the first
    look) the redraw ends before it, even with time left: with a clock that never runs out, a large view
    takes a redraw for the first look, one for the rest of the coarsest level (still shown as the first
    look, which holds until the level is filtered), and one for the rest (two before this rule)."""
    s, data = session(clock=lambda: 0.0)
    v = view(size=(192, 144))  # a first look of stride 2 (test_a_large_view_shows_a_first_look_...)
    frames = run(s, v)
    assert len(frames) == 3 and [f.image.shape for f in frames] == [(72, 96, 4), (72, 96, 4), (144, 192, 4)]
    assert frames[0].stats["spp"] == pytest.approx(24 * 18 / (192 * 144))
    assert frames[1].stats["state"] == "refining" and frames[1].stats["spp"] == pytest.approx(48 * 36 / (192 * 144))
    assert frames[2].stats["state"] == "done" and frames[2].stats["spp"] > frames[1].stats["spp"]
    assert np.array_equal(frames[2].image, direct_render(data, v).image)


def test_navigation_restarts_from_the_coarse_level_and_a_still_view_renders_nothing(gl):
    s, data = session()
    v1 = view()
    run(s, v1)
    assert s.restarts == ["scene"]
    again = s.draw(v1)
    assert not again.redraw and s.restarts == ["scene"]  # nothing to do for the same view
    v2 = view(eye=(1.5, -5.5, 2.5))
    f = s.draw(v2)
    assert s.restarts == ["scene", "view"] and f.stats["level"] == 0 and f.redraw
    frames = run(s, v2)
    assert np.array_equal(frames[-1].image, direct_render(data, v2, bvh=s.bvh).image)
    # An orthographic view (the window matrix alone says so) renders too.
    v3 = view(ortho=True)
    frames = run(s, v3)
    assert s.restarts[-1] == "view" and frames[-1].stats["state"] == "done"
    assert np.array_equal(frames[-1].image, direct_render(data, v3, bvh=s.bvh).image)


def test_resizes_are_debounced(gl):
    clock = Manual()
    s, data = session(clock=clock, debounce_s=0.2)
    run(s, view())
    old = s.draw(view()).image
    sizes = [(90, 70), (84, 66), (80, 60)]
    for k, size in enumerate(sizes):  # a drag: a new size every 0.1 s
        clock.t = 0.1 * k
        f = s.draw(view(size=size))
        assert f.stats["state"] == "resizing" and f.redraw and f.image is old
    clock.t = 0.2 + 0.15  # 0.15 s after the last size: still waiting
    assert s.draw(view(size=(80, 60))).stats["state"] == "resizing"
    clock.t = 0.2 + 0.25
    f = s.draw(view(size=(80, 60)))
    assert s.restarts[-1] == "size" and s.restarts.count("size") == 1
    assert f.image.shape == (60, 80, 4) and f.stats["level"] == 0
    frames = run(s, view(size=(80, 60)))
    assert np.array_equal(frames[-1].image, direct_render(data, view(size=(80, 60)), bvh=s.bvh).image)


def test_the_reflection_grid_draws_in_a_redraw_of_its_own(gl, monkeypatch):
    """The guide pass starts with the scene sampler's reflection grid (about 100 ms at 960x540 on llvmpipe, as
    long as a Time Budget redraw), whose piece ends once it is drawn: on a clock that ends every redraw after
    one piece, the grid is drawn alone in its redraw, with neither the coarsest level's samples nor the
    guide's first band, and the view still ends in the one-go render."""
    from pyramid.gpu import pyramid as gpu_pyramid
    from pyramid.gpu.reflection_grid import ReflectionGrid

    log = []

    def logged(draw, entry):
        return lambda self, *a, **k: (log.append(entry or self), draw(self, *a, **k))[1]

    monkeypatch.setattr(ReflectionGrid, "draw", logged(ReflectionGrid.draw, "grid"))
    monkeypatch.setattr(gpu_pyramid._Pass, "draw", logged(gpu_pyramid._Pass.draw, None))
    s, data = session()  # (Tick(1.0): one piece per redraw)
    v = view(size=(192, 144))
    redraws = []
    for _ in range(100):
        log.clear()
        frame = s.draw(v)
        redraws.append(list(log))
        if not frame.redraw:
            break
    p = s._pyramid
    assert s._sampler.uses_reflection_grid
    with_grid = [k for k, r in enumerate(redraws) if "grid" in r]
    assert len(with_grid) == 1 and not any(e is p.p_guide or e is p.p_grid for e in redraws[with_grid[0]])
    assert any(e is p.p_grid for e in redraws[with_grid[0] - 1])  # (the coarsest level's last samples)
    assert any(e is p.p_guide for e in redraws[with_grid[0] + 1])
    assert not frame.redraw and np.array_equal(frame.image, direct_render(data, v).image)


def test_pixel_size_renders_fewer_pixels_over_the_same_view(gl):
    s, _ = session()
    v = view(size=(W, H), pixel_size=2)
    assert v.render_size == (W // 2, H // 2)
    frames = run(s, v)
    assert frames[-1].image.shape == (H // 2, W // 2, 4)


def test_edits_re_export_only_the_objects_the_depsgraph_reports(gl):
    s, data = session()
    v = view()
    run(s, v)
    bvh = s.bvh
    asked = []

    def export(changed):
        asked.append(changed)
        return scene(lights=("sun", "point")) if changed else _moved(data)

    settings = s.settings
    # A moved object: the export re-reads no mesh; the BVH keeps its BLASes (same mesh objects).
    assert s.sync(SceneChanges(transform=True), settings, export) == "partial"
    assert asked[-1] == frozenset()
    frames = run(s, v)
    assert s.bvh is bvh and s.restarts[-1] == "scene"
    assert np.array_equal(frames[-1].image, direct_render(_moved(data), v, bvh=s.bvh).image)
    # An edited mesh: only that object is asked for, and the BVH is rebuilt.
    assert s.sync(SceneChanges(geometry=frozenset({"sphere"})), settings, export) == "partial"
    assert asked[-1] == frozenset({"sphere"})
    run(s, v)
    assert s.bvh is not bvh
    # A material: an export that re-reads no mesh.
    assert s.sync(SceneChanges(shading=True), settings, export) == "partial" and asked[-1] == frozenset()
    assert s.exports == [None, [], ["sphere"], []]
    # Settings: a threshold restarts without an export; an overlay only redraws.
    n = len(asked)
    new = ViewportSettings(RenderOptions(**{**OPTIONS.__dict__, "threshold": 0.25}))
    assert s.sync(SceneChanges(settings=True), new, export) == "settings"
    frames = run(s, v)
    assert s.restarts[-1] == "settings" and frames[-1].stats["threshold"] == 0.25
    overlay = ViewportSettings(new.options, overlay="levels")
    restarts = len(s.restarts)
    assert s.sync(SceneChanges(settings=True), overlay, export) == "none"
    f = s.draw(v)
    assert len(asked) == n and len(s.restarts) == restarts and f.overlay is not None and not f.redraw
    # Film transparency is part of the export.
    film = ViewportSettings(new.options, overlay="levels", film_transparent=True)
    assert s.sync(SceneChanges(settings=True), film, export) == "partial"


def _moved(data):
    moved = scene(lights=("sun", "point"))
    moved.meshes = data.meshes  # the same mesh objects: the export took them from its cache
    moved.instance_matrix = data.instance_matrix.copy()
    moved.instance_matrix[2, :3, 3] += (0.4, 0.0, 0.0)
    return moved


def test_depsgraph_updates_become_scene_changes():
    def obj(name, otype="MESH"):
        ident = SimpleNamespace(id_type="OBJECT", name=name + ".eval", type=otype)
        ident.original = SimpleNamespace(name=name, type=otype)
        return ident

    def upd(ident, geometry=False, transform=False, shading=False):
        return SimpleNamespace(id=ident, is_updated_geometry=geometry, is_updated_transform=transform,
                               is_updated_shading=shading)

    c = changes_from_updates([upd(obj("Cube"), transform=True)])
    assert c == SceneChanges(transform=True) and c.scene_content
    c = changes_from_updates([upd(obj("Sphere"), geometry=True, shading=True),
                              upd(SimpleNamespace(id_type="MESH", name="Sphere"), True, True, True)])
    assert c.geometry == {"Sphere"} and c.shading and not c.transform
    assert changes_from_updates([upd(obj("Sun", "LIGHT"), transform=True)]) == SceneChanges(shading=True)
    assert changes_from_updates([upd(SimpleNamespace(id_type="MATERIAL", name="Red"), shading=True)]).shading
    c = changes_from_updates([upd(SimpleNamespace(id_type="SCENE", name="Scene"))])
    assert c.settings and not c.scene_content
    assert changes_from_updates([upd(SimpleNamespace(id_type="COLLECTION", name="C"))]).transform


def test_time_budget_converges_on_scripted_frame_times(gl):
    """Frame time scripted as 10 ms + 200 ms per spp of the frame actually rendered (the spp is the real
    pyramid's at each threshold). Nothing is known of the first view, so it is refined over several redraws;
    views keep being refined while the last one cost more than twice the budget, and each tells the
    controller its cost; once a view fits, views render whole frames, which settle within 20% of 50 ms (spp
    is a step function of the threshold, so exact hits are not always possible). The threshold never jumps
    by more than 2x."""
    settings = ViewportSettings(RenderOptions(**{**OPTIONS.__dict__, "mode": "time_budget", "threshold": 0.01}),
                                target_ms=50.0)
    s, _ = session(settings, frame_time=lambda result, measured: 10.0 + 200.0 * result.spp)
    times, thresholds, redraws = [], [], []
    eyes = [(0.5 + 0.05 * k, -6.0, 3.0) for k in range(14)]  # navigation: a new view every time
    for eye in eyes:
        v = view(eye=eye)
        frames = [s.draw(v)]
        while frames[-1].stats["state"] != "done":
            frames.append(s.draw(v))
        f = frames[-1]
        assert f.stats["mode"] == "time_budget"
        times.append(10.0 + 200.0 * f.stats["spp"])
        thresholds.append(f.stats["threshold"])
        redraws.append(len(frames))
    steps = np.abs(np.diff(np.log(thresholds)))
    assert steps.max() <= math.log(2) + 1e-9
    assert times[0] > 75 and redraws[0] > 1  # started far too fine, and refined
    assert all(n == 1 for n in redraws[-6:]) and f.stats["frame_ms"] == pytest.approx(times[-1])
    assert np.all(np.abs(np.array(times[-4:]) / 50 - 1) <= 0.2), times
    assert "target 50 ms" in format_stats(f.stats)
    # A view that holds still: at most a few settling frames, then no more redraws.
    v = view(eye=eyes[-1])
    for _ in range(6):
        f = s.draw(v)
        if not f.redraw:
            break
    assert not f.redraw and not s.draw(v).redraw


def test_time_budget_refines_over_redraws_where_a_whole_frame_does_not_fit(gl):
    """A frame scripted at 10x the budget: every view is refined over redraws of one slice each (the clock
    advances a whole slice per reading) instead of whole frames that would take 10 budgets, and ends in
    the render at the mode's threshold: the coarsest level's share of that cost alone exceeds the budget,
    so no threshold would make a whole frame fit, and the controller is not told to raise it."""
    settings = ViewportSettings(RenderOptions(**{**OPTIONS.__dict__, "mode": "time_budget", "threshold": 0.5}),
                                target_ms=50.0)
    s, data = session(settings, frame_time=lambda result, measured: 500.0, clock=Tick(0.05))
    for eye in [(0.5, -6.0, 3.0), (0.6, -6.0, 3.0)]:
        v = view(eye=eye)
        frames = run(s, v)
        assert len(frames) >= OPTIONS.config.levels and all(f.stats["state"] == "refining" for f in frames[:-1])
        assert frames[-1].stats["state"] == "done" and frames[-1].stats["mode"] == "time_budget"
        assert frames[-1].stats["threshold"] == 0.5
        assert np.array_equal(frames[-1].image, direct_render(data, v, threshold=0.5, bvh=s.bvh).image)


def test_target_spp_mode_lands_near_the_target(gl):
    settings = ViewportSettings(RenderOptions(**{**OPTIONS.__dict__, "mode": "target_spp", "target_spp": 0.3}))
    s, _ = session(settings)
    frames = run(s, view())
    assert abs(frames[-1].stats["spp"] - 0.3) <= 0.03


def test_naive_mode_draws_one_sample_per_pixel(gl):
    settings = ViewportSettings(RenderOptions(**{**OPTIONS.__dict__, "naive": True}))
    s, data = session(settings)
    v = view()
    frames = run(s, v)
    assert len(frames) == 1 and frames[0].stats["spp"] == 1.0 and "naive" in frames[0].stats_text
    data.camera = v.camera()
    sampler = SceneSampler(data, **OPTIONS.sampler_options())
    pyr = GPUPyramid(sampler, OPTIONS.config)
    ref, _ = pyr.render_naive(W, H)
    pyr.release()
    sampler.release()
    assert np.array_equal(frames[0].image, ref)


@pytest.mark.parametrize("overlay", ["none", "error"])
def test_one_pass_renders_give_way_to_other_gl_work_and_finish_after_it(gl, overlay):
    """Naive mode's image and the error overlay's reference are one long pass each (minutes at 1280x720 with
    256 diffuse rays on llvmpipe): while ``yield_to`` says other work waits for the GL thread (a final
    render, whose Esc waits for it too), the pass stops between its bands and the redraw asks for another;
    when nothing waits any more, a redraw renders it whole, the same image as without the yield."""
    naive = overlay == "none"
    options = RenderOptions(**{**OPTIONS.__dict__, "naive": naive})
    settings = ViewportSettings(options, overlay=overlay)
    waiting = [True]
    asked = []

    def yield_to():
        asked.append(1)
        return waiting[0]

    s, data = session(settings, yield_to=yield_to)
    v = view()
    for _ in range(50):
        f = s.draw(v)
        if asked:
            break
    assert asked and f.redraw  # the pass asked, stopped, and wants another redraw
    assert (f.image is None) if naive else (s.reference is None)
    waiting[0] = False
    frames = [f, *run(s, v)]
    assert not frames[-1].redraw
    plain, _ = session(settings)
    ref = run(plain, v)[-1]
    if naive:
        assert np.array_equal(frames[-1].image, ref.image)
    else:
        assert np.array_equal(s.reference, plain.reference)


def test_others_waiting_counts_the_callers_of_run_gl():
    """``glthread.others_waiting`` is True exactly while a caller blocks in ``run_gl`` (what the viewport's
    one-pass renders give way to), and False again once it returned, also when its function raised."""
    import threading

    from pyramid.engine import glthread

    release = threading.Event()
    glthread.submit(release.wait)  # the GL thread is busy with the viewport's job
    results = []
    caller = threading.Thread(target=lambda: results.append(glthread.run_gl(lambda: 7)))
    caller.start()
    for _ in range(200):
        if glthread.others_waiting():
            break
        threading.Event().wait(0.01)
    assert glthread.others_waiting()
    release.set()
    caller.join(10)
    assert results == [7] and not glthread.others_waiting()
    with pytest.raises(ZeroDivisionError):
        glthread.run_gl(lambda: 1 / 0)
    assert not glthread.others_waiting()


@pytest.mark.parametrize("kind", ["levels", "mask", "error"])
def test_overlays_are_the_figure_8_maps_of_the_finished_render(gl, kind):
    settings = ViewportSettings(OPTIONS, overlay=kind, overlay_mode="instead", overlay_opacity=0.4)
    s, data = session(settings)
    v = view()
    frames = run(s, v)
    during = [f for f in frames if f.stats["state"] == "refining"]
    assert during and all(f.overlay is None for f in during)  # the maps belong to the finished render
    f = frames[-1]
    ref = direct_render(data, v)
    if kind == "levels":
        want = overlays.level_map_rgba(ref.level_map, OPTIONS.config.levels)
        assert f.legend_title == "Pyramid level" and len(f.legend) == 3
    elif kind == "mask":
        want = overlays.sample_mask_rgba(ref.sample_mask)
        assert f.legend[0][0] == "sampled"
    else:
        assert s.reference is not None  # rendered because the error overlay is shown
        data.camera = v.camera()
        sampler = SceneSampler(data, **OPTIONS.sampler_options())
        pyr = GPUPyramid(sampler, OPTIONS.config)
        naive, _ = pyr.render_naive(W, H)
        pyr.release()
        sampler.release()
        assert np.array_equal(s.reference, naive)
        want = overlays.error_rgba(error_map(ref.image, naive))
        assert f.stats["error_e"] == pytest.approx(error_e(ref.image, naive))
        assert "E " in f.stats_text and f.legend_title == "Error x10"
    assert np.array_equal(f.overlay, want)
    assert f.overlay_mode == "instead" and f.overlay_opacity == 0.4


def test_no_reference_is_rendered_unless_the_error_overlay_is_shown(gl):
    s, _ = session(ViewportSettings(OPTIONS, overlay="levels"))
    run(s, view())
    assert s.reference is None
    s.sync(SceneChanges(settings=True), ViewportSettings(OPTIONS, overlay="error"), lambda c: None)
    frames = run(s, view())
    assert s.reference is not None and frames[-1].overlay is not None
    # the redraw before the (slow) full-sample render says that it comes, and shows no stale map
    announced = [f for f in frames if f.stats["state"] == "reference"]
    assert len(announced) == 1 and announced[0].overlay is None and announced[0].redraw
    assert "full-sample reference" in announced[0].stats_text


def test_bad_views_and_a_broken_scene_are_messages_not_exceptions(gl):
    with pytest.raises(ValueError, match="at least 1x1"):
        ViewState.make((0, 10), np.eye(4), np.eye(4))
    with pytest.raises(ValueError, match="4x4"):
        ViewState.make((10, 10), np.eye(3), np.eye(4))
    s, _ = session()
    bad = ViewState.make((W, H), np.zeros((4, 4)), perspective(1.0, 1.0, 0.1, 10.0))
    f = s.draw(bad)
    assert f.image is None and "degenerate" in f.message and not f.redraw
    frames = run(s, view())  # a good view renders again
    assert frames[-1].stats["state"] == "done"
    assert ViewportSession().draw(view()).message.startswith("Pyramid: waiting")


def test_viewport_camera_gives_the_rays_of_the_same_scene_camera():
    world = look_at((0.5, -6.0, 3.0), (0.0, 0.3, 0.5))
    proj = perspective(math.radians(40), W / H, 0.1, 100.0)
    cam = Camera(world, proj, False, 0.1, 100.0, (W, H), (0, 0, W, H))
    vc = viewport_camera(np.linalg.inv(world), proj, W, H)
    assert not vc.ortho and vc.clip_start == pytest.approx(0.1) and vc.clip_end == pytest.approx(100.0)
    x = np.array([0.5, 40.5, 95.5], np.float32)
    y = np.array([0.5, 30.5, 71.5], np.float32)
    for a, b in zip(cam.rays(x, y, cam.position), vc.rays(x, y, cam.position), strict=True):
        assert np.allclose(a, b, atol=1e-6)
    ortho = np.array([[0.25, 0, 0, 0], [0, 1 / 3, 0, 0], [0, 0, -2 / 40.0, 0], [0, 0, 0, 1]])
    oc = viewport_camera(np.linalg.inv(world), ortho, W, H)
    assert oc.ortho and oc.clip_start == pytest.approx(-20.0) and oc.clip_end == pytest.approx(20.0)
    _, d, _ = oc.rays(x, y, oc.position)
    assert np.allclose(d, d[0], atol=1e-6)  # parallel rays
    with pytest.raises(CameraError, match="non-finite"):
        viewport_camera(np.full((4, 4), np.nan), proj, W, H)


# ------------------------------------------------------------------------------------------------------
# The driver: the session's work in the GL thread, Blender's thread only asks and draws
# ------------------------------------------------------------------------------------------------------


class Queue:
    """A stand-in for ``glthread.submit`` that the test runs by hand, job by job."""

    def __init__(self):
        self.jobs = []

    def submit(self, fn):
        self.jobs.append(fn)

    def run_all(self, limit=200):
        n = 0
        while self.jobs and n < limit:
            self.jobs.pop(0)()
            n += 1
        assert not self.jobs, "the driver never stopped"
        return n


def test_the_driver_works_in_jobs_and_stops_when_the_view_is_done(gl):
    from pyramid.engine.viewport import ViewportDriver

    s, _ = session()
    q = Queue()
    tags = []
    d = ViewportDriver(s, submit=q.submit, tag_redraw=lambda: tags.append(1))
    v = view()
    d.request(v)
    assert len(q.jobs) == 1 and d.latest is None  # asking returns at once; nothing is rendered yet
    d.request(v)
    assert len(q.jobs) == 1  # the same view while a job is queued: no second one
    n = q.run_all()
    # coarse level, finer levels: one frame per job, and a redraw for each that shows something new
    assert n == d.jobs >= len(tags) == d.redraws_asked >= 3
    assert d.latest.image is s.result.image and not d.latest.redraw
    d.request(v)
    assert q.jobs == []  # the finished view asks for no work
    # another view restarts (from the coarsest level); a poke (settings, scene) works again on the same view
    v2 = view(eye=(0.8, -6.0, 3.0))
    d.request(v2)
    first = q.jobs.pop(0)
    first()
    assert s.restarts[-1] == "view" and d.latest.stats["level"] == 0
    q.run_all()
    assert s.result is not None and s.view == v2
    applied = []
    d.update(lambda: applied.append(s.result is not None))
    assert len(q.jobs) == 2  # the update, then the work it asks for
    q.run_all()
    assert applied == [True]
    d.close()
    d.poke()
    assert q.jobs == []


def test_the_driver_reports_a_failed_update_as_the_viewport_message(gl):
    from pyramid.engine.viewport import ViewportDriver

    s, _ = session()
    q = Queue()
    d = ViewportDriver(s, submit=q.submit, tag_redraw=lambda: None)

    def broken():
        raise ValueError("this update failed")

    d.update(broken)
    q.jobs.pop(0)()
    assert d.latest.image is None and d.latest.message == "Pyramid: this update failed"


def test_a_new_session_takes_over_the_last_ones_bvh(gl):
    """Switching to Rendered again (a new engine, a new session) on the same export refits the BVH it is
    handed instead of building it, and renders the same image."""
    s, data = session()
    v = view()
    first = run(s, v)[-1].image
    s.free()
    again = ViewportSession(clock=Tick(1.0), bvh_cache=s.bvh_cache)
    assert again.sync(SceneChanges(full=True), ViewportSettings(OPTIONS), lambda changed: data) == "full"
    second = run(again, v)[-1].image
    assert again.bvh_updates == ["tlas"] and s.bvh_updates == ["full"]
    np.testing.assert_array_equal(second, first)
    again.free()
