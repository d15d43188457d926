"""The GLSL path against the numpy reference: the same algorithm, the same decisions, the same colours
(within 1/255 on 8-bit levels, float rounding on float levels)."""

import numpy as np
import pytest
from compare import explain_differences

from pyramid.core.config import DEFAULT, PAPER, parse_config
from pyramid.core.metrics import stencil_radius
from pyramid.core.reference import render_naive, render_reference
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers.image import ImageSampler
from pyramid.samplers.pattern import PatternSampler

CONFIGS = {
    "paper": PAPER,
    "default": DEFAULT,
    "paper_f32_extrapolate": PAPER.replace(storage="f32", border="extrapolate"),
    "footprint": PAPER.replace(footprint=True),
    "P1x4_max_L1": DEFAULT.replace(metric="P1", stencil=4, combine="max", distance="L1"),
    "P5x20": PAPER.replace(metric="P5", stencil=20),
    "P9x46": DEFAULT.replace(metric="P9", stencil=46),
    "contrast": PAPER.replace(metric="contrast"),
    "random": PAPER.replace(metric="random"),
    "log": DEFAULT.replace(value_space="log"),
    "start16": DEFAULT.replace(start=16),
    "start2_u8": DEFAULT.replace(start=2, storage="u8"),
    "supersample_nested": DEFAULT.replace(supersample=2),
    "supersample_centre": PAPER.replace(supersample=1),
}


def check_same(gpu, ref, threshold, cfg, max_fraction=1e-3):
    assert gpu.image.shape == ref.image.shape
    per_level = explain_differences(gpu, ref, threshold, stencil_radius(cfg))
    total = sum(d for d, _ in per_level)
    assert all(u == 0 for _, u in per_level), f"unexplained decision differences per level: {per_level}"
    assert total <= max_fraction * gpu.width * gpu.height, per_level
    if total == 0:
        assert gpu.samples_per_level == ref.samples_per_level
        assert np.array_equal(gpu.sample_mask, ref.sample_mask)
        assert np.array_equal(gpu.level_map, ref.level_map)
        tol = 1.0 / 255 + 1e-6 if cfg.storage == "u8" else 2e-6
        finite = np.isfinite(ref.image)
        assert np.array_equal(finite, np.isfinite(gpu.image))
        assert np.abs(gpu.image[finite] - ref.image[finite]).max(initial=0) <= tol
    return total


def zoneplate_source():
    y, x = np.mgrid[0:300, 0:400].astype(np.float32)
    r2 = (x - 200) ** 2 + (y - 150) ** 2
    img = np.stack([0.5 + 0.5 * np.cos(r2 * 0.002), 0.5 + 0.5 * np.sin(x * 0.05), y / 300], -1)
    img[100:140, 250:300] = [1.0, 0.2, 0.1]
    return img.astype(np.float32)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_gpu_matches_reference_on_an_image(gl, name):
    cfg = CONFIGS[name]
    s = ImageSampler(zoneplate_source(), 160, 120)
    g = GPUPyramid(s, cfg)
    threshold = 0.5 if cfg.metric == "random" else (0.05 if cfg.metric == "contrast" else 0.2)
    check_same(g.render(160, 120, threshold, keep_levels=True),
               render_reference(s, 160, 120, cfg, threshold, keep_levels=True), threshold, cfg)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
@pytest.mark.parametrize(("w", "h"), [(1, 1), (1, 9), (9, 1), (13, 11), (37, 3), (101, 67)])
@pytest.mark.parametrize("threshold", [0.0, 0.1, np.inf])
def test_gpu_matches_reference_at_any_size(gl, cfg, w, h, threshold):
    s = PatternSampler("zoneplate", b=(w / 2, h / 2, 0), k=0.05)
    g = GPUPyramid(s, cfg)
    check_same(g.render(w, h, threshold, keep_levels=True),
               render_reference(s, w, h, cfg, threshold, keep_levels=True), threshold, cfg)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
@pytest.mark.parametrize("threshold", [0.5, np.inf])
def test_gpu_nan_and_inf_handling_matches(gl, cfg, threshold):
    src = np.full((40, 60, 3), 0.4, np.float32)
    src[10:16, 20:26] = np.nan
    src[28:33, 44:49] = np.inf
    s = ImageSampler(src, 60, 40)
    g = GPUPyramid(s, cfg).render(60, 40, threshold, keep_levels=True)
    r = render_reference(s, 60, 40, cfg, threshold, keep_levels=True)
    check_same(g, r, threshold, cfg)
    assert g.nonfinite == r.nonfinite > 0
    assert g.sample_mask[~np.isfinite(g.image).all(-1)].all()


def test_gpu_constant_and_ramp_cases(gl):
    const = PatternSampler("constant", a=(128 / 255, 1.0, 0.0))
    for cfg in (PAPER, DEFAULT):
        r = GPUPyramid(const, cfg).render(64, 48, 0.0)
        assert r.spp == 1 / 16
        np.testing.assert_array_equal(r.image, np.broadcast_to(np.float32((128 / 255, 1.0, 0.0)), r.image.shape))
    ramp = PatternSampler("ramp", a=(0.25, 0.5, 0.125), b=(1 / 512, -1 / 1024, 1 / 2048), c=(1 / 1024, 1 / 2048, 0))
    cfg = DEFAULT.replace(box_correction=False)
    r = GPUPyramid(ramp, cfg).render(96, 64, 0.0)
    assert r.spp == 1 / 16
    np.testing.assert_allclose(r.image, render_naive(ramp, 96, 64), atol=2e-7)


def test_gpu_hdr_and_tiny_values(gl):
    sky = np.exp(np.linspace(0, np.log(1e4), 64, dtype=np.float32))[None, :, None].repeat(48, 0).repeat(3, 2)
    sky[20:24, 30:34] = 0.01
    tiny = (np.random.default_rng(1).random((32, 32, 3)) * 1e-30).astype(np.float32)
    for src, cfg, t in ((sky, DEFAULT.replace(value_space="log"), 2.0), (sky, DEFAULT, 2.0), (tiny, DEFAULT, 1e-32)):
        s = ImageSampler(src, src.shape[1], src.shape[0])
        w, h = src.shape[1], src.shape[0]
        g = GPUPyramid(s, cfg).render(w, h, t, keep_levels=True)
        assert np.isfinite(g.image).all()
        check_same(g, render_reference(s, w, h, cfg, t, keep_levels=True), t, cfg)


def test_gpu_is_deterministic(gl):
    s = ImageSampler(zoneplate_source(), 200, 150)
    g = GPUPyramid(s, DEFAULT)
    a, b = g.render(200, 150, 0.1), g.render(200, 150, 0.1)
    assert a.image.tobytes() == b.image.tobytes() and np.array_equal(a.level_map, b.level_map)


def test_gpu_naive_matches_reference_naive(gl):
    s = ImageSampler(zoneplate_source(), 150, 100)
    img, ms = GPUPyramid(s, DEFAULT).render_naive(150, 100)
    assert ms > 0
    np.testing.assert_array_equal(img, render_naive(s, 150, 100))


def test_more_than_four_channels_is_refused_clearly(gl):
    s = ImageSampler(np.zeros((8, 8, 5), np.float32), 8, 8)
    with pytest.raises(ValueError, match="1 to 4 channels"):
        GPUPyramid(s, DEFAULT)
    # the numpy reference takes any number of channels
    assert render_reference(s, 8, 8, DEFAULT, 0.1).image.shape == (8, 8, 5)


def test_cancel_between_levels(gl):
    from pyramid.gpu.pyramid import Cancelled

    s = ImageSampler(zoneplate_source(), 64, 48)
    with pytest.raises(Cancelled):
        GPUPyramid(s, DEFAULT).render(64, 48, 0.1, test_break=lambda: True)


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["paper", "default"])
def test_gpu_matches_reference_on_the_shared_images(gl, paper_images, spec):
    """Every shared image at 1024x768: decisions differ only within rounding of the threshold (or
    downstream of such a difference), under 0.01% of pixels in total."""
    from pyramid.samplers.image import load_image

    cfg = parse_config(spec)
    threshold = 0.55 if spec == "paper" else 0.65
    total = 0
    for path in paper_images:
        s = ImageSampler(load_image(path), 1024, 768)
        g = GPUPyramid(s, cfg)
        total += check_same(g.render(1024, 768, threshold, keep_levels=True),
                            render_reference(s, 1024, 768, cfg, threshold, keep_levels=True), threshold, cfg,
                            max_fraction=1e-4)
        g.release()
        s.gl_release()
    assert total <= 1e-4 * 1024 * 768 * len(paper_images)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
def test_stepper_in_chunks_gives_the_same_render(gl, cfg):
    """Stepping with small sample chunks (what the viewport does) ends in exactly the one-go render; the
    preview is usable at every step, coarse first, and equals the result at the end."""
    s = ImageSampler(zoneplate_source(), 160, 120)
    g = GPUPyramid(s, cfg)
    whole = g.render(160, 120, 0.2)
    st = g.stepper(160, 120, 0.2, sample_chunk=500)
    levels, progress, previews = [], [], 0
    while st.step():
        levels.append(st.level)
        progress.append(st.progress)
        pv = st.preview()
        assert pv.shape == (120, 160, 3) and np.isfinite(pv).all()
        previews += 1
    r = st.result()
    assert levels[0] == 0 and levels == sorted(levels) and previews > cfg.levels
    assert all(0 <= p <= 1 for p in progress)
    assert r.samples_per_level == whole.samples_per_level
    np.testing.assert_array_equal(r.image, whole.image)
    np.testing.assert_array_equal(st.preview(), r.image)


def test_stepper_preview_of_the_coarse_level_resembles_the_image(gl):
    s = ImageSampler(zoneplate_source(), 160, 120)
    st = GPUPyramid(s, DEFAULT).stepper(160, 120, 0.2)
    st.step()  # the coarsest level only
    coarse = st.preview()
    truth = render_naive(s, 160, 120)
    assert st.level == 0 and np.abs(coarse - truth).mean() < 0.1


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
@pytest.mark.parametrize("k", [2, 4, 64])
def test_first_look_shows_a_lattice_first_and_renders_the_same(gl, cfg, k):
    """The first look (``first_look=k``) samples the coarsest level on a lattice of stride k first and
    previews it in a smaller image (one pixel per quarter of the lattice's spacing); the finished render is
    the one-go render bit for bit (the lattice is copied, not sampled again). k = 64 exceeds the coarsest
    level (a 1x1 lattice)."""
    w, h = 160, 120
    s = ImageSampler(zoneplate_source(), w, h)
    g = GPUPyramid(s, cfg)
    try:
        whole = g.render(w, h, 0.2)
        st = g.stepper(w, h, 0.2, sample_chunk=700, first_look=k)
        assert st.step() and st.looking and st.level == -1
        top = st.levels[0]
        lattice = (-(-top.width // k), -(-top.height // k))
        assert st.counts()[0] == lattice[0] * lattice[1]
        look = st.preview()
        scale = max(1, min(int(top.spacing * k) // 4, w, h))
        assert look.shape == (-(-h // scale), -(-w // scale), 3) and np.isfinite(look).all()
        if k == 2:  # a lattice of 1/8 of the output: the look already resembles the image
            truth = render_naive(s, w, h)[scale // 2::scale, scale // 2::scale]
            assert np.abs(look - truth).mean() < 0.15
        strips = 0
        while st.looking:  # the rest of the coarsest level, in strips of about sample_chunk pixels
            assert st.step()
            assert st.preview().shape == (look.shape if st.looking else (h, w, 3))
            strips += 1
        assert strips == -(-top.height // max(1, 700 // top.width)) and st.level == 0
        assert st.preview().shape == (h, w, 3)
        while st.step():
            pass
        r = st.result()
        assert r.samples_per_level == whole.samples_per_level
        np.testing.assert_array_equal(r.image, whole.image)
        np.testing.assert_array_equal(r.level_map, whole.level_map)
    finally:
        g.release()


def test_chunk_ms_adapts_the_chunks_and_renders_the_same(gl):
    """With ``chunk_ms`` the stepper sizes its sampling calls from what the previous ones took per sample
    (on llvmpipe a dispatch holds Python's GIL until it is done); the chunks change, the render does not."""
    w, h = 160, 120
    s = ImageSampler(zoneplate_source(), w, h)
    g = GPUPyramid(s, DEFAULT)
    try:
        whole = g.render(w, h, 0.2)
        st = g.stepper(w, h, 0.2, sample_chunk=10_000, first_look=2, chunk_ms=0.05)
        chunks = set()
        while st.step():
            chunks.add(st.sample_chunk)
        assert st.ms_per_sample > 0 and len(chunks) > 1 and min(chunks) < 10_000
        np.testing.assert_array_equal(st.result().image, whole.image)
    finally:
        g.release()


def test_stepper_honours_test_break(gl):
    from pyramid.gpu.pyramid import Cancelled

    s = ImageSampler(zoneplate_source(), 64, 48)
    calls = []
    st = GPUPyramid(s, DEFAULT).stepper(64, 48, 0.1, test_break=lambda: len(calls) > 1)
    with pytest.raises(Cancelled):
        while True:
            calls.append(1)
            st.step()
    with pytest.raises(RuntimeError, match="not finished"):
        st.result()


@pytest.mark.parametrize("slice_ms", [0.05, 5.0])
def test_paced_passes_give_the_same_render_bit_for_bit(gl, slice_ms):
    """Drawing the large passes in bands that yield Python's GIL (``slice_ms``, what the viewport uses so
    Blender's UI thread keeps running) shades every pixel exactly as one draw does: the image, level map,
    sample mask, counts and a stepper's preview are identical. 400x300 output: the coarse grid and the
    output pass exceed one band (tiny slices give bands of one row)."""
    sampler = ImageSampler(zoneplate_source(), 400, 300)
    plain, paced = GPUPyramid(sampler, DEFAULT), GPUPyramid(sampler, DEFAULT, slice_ms=slice_ms)
    try:
        a, b = plain.render(400, 300, 0.05), paced.render(400, 300, 0.05)
        assert np.array_equal(a.image, b.image)
        assert np.array_equal(a.level_map, b.level_map) and np.array_equal(a.sample_mask, b.sample_mask)
        assert a.samples_per_level == b.samples_per_level
        previews = []
        for pyr in (plain, paced):
            st = pyr.stepper(400, 300, 0.05)
            st.step()
            previews.append(st.preview())
        assert np.array_equal(*previews)
    finally:
        plain.release()
        paced.release()


def test_paced_pieces_cover_the_pass_once_in_whole_blocks(gl):
    """A paced pass is drawn in scissored pieces that cover its rectangle exactly once, each ending on
    llvmpipe's 4x4 pixel blocks (a piece through a block shades all of it) except at the rectangle's own
    edges; a later draw of the same pass starts from the rate its last one showed."""
    from pyramid.gpu.pyramid import Pace

    sampler = ImageSampler(zoneplate_source(), 203, 151)
    pyr = GPUPyramid(sampler, DEFAULT, slice_ms=0.02)
    try:
        pyr.render(203, 151, 0.05)  # compiled, textures made
        fbo = pyr._fbo("out_image", "out_info")
        pass_ = pyr.p_output
        pieces = []

        class _Recording:  # the real vertex array, noting the scissor of each draw
            def __init__(self, vao):
                self.vao = vao

            def render(self, **k):
                pieces.append(fbo.scissor)
                self.vao.render(**k)

        vao = pass_.vao
        pass_.vao = _Recording(vao)
        try:
            rect = (1, 3, 202, 147)
            for _ in range(2):
                pieces.clear()
                fbo.viewport = rect
                pyr.pace.draw(pass_, fbo, rect)
                covered = np.zeros((151, 203), np.int32)
                for x, y, w, h in pieces:
                    covered[y:y + h, x:x + w] += 1
                    for lo, size, edge_lo, edge_hi in ((x, w, 1, 203), (y, h, 3, 150)):
                        assert lo == edge_lo or lo % Pace.BLOCK == 0
                        assert lo + size == edge_hi or (lo + size) % Pace.BLOCK == 0
                assert (covered[3:150, 1:203] == 1).all() and covered.sum() == 202 * 147
                assert len(pieces) > 4
                assert pass_.pace_rate > 0
        finally:
            pass_.vao = vao
    finally:
        pyr.release()


def test_paced_dispatch_runs_every_work_group_row_once(gl):
    """A paced compute pass (the nested fill, whose dispatch on llvmpipe holds Python's GIL until it is
    done) runs in bands of work-group rows that cover the dispatch exactly once, in order, more than one
    band at a tiny slice; the render stays bit for bit the one-dispatch render (the test above)."""
    sampler = ImageSampler(zoneplate_source(), 400, 300)
    pyr = GPUPyramid(sampler, DEFAULT, slice_ms=0.02)
    try:
        pyr.render(400, 300, 0.05)
        bands = []
        prog = pyr.p_fill

        class _Recording:  # the real program, noting each dispatch's first row and row count
            def __getattr__(self, name):
                return getattr(prog, name)

            def __getitem__(self, name):
                return prog[name]

            def get(self, name, default=None):
                return prog.get(name, default)

            def run(self, gx, gy, gz):
                bands.append((prog["group_row0"].value, gx, gy))
                prog.run(gx, gy, gz)

        pyr.pace.dispatch(_Recording(), 13, 29)
        assert len(bands) > 1
        assert [b[0] for b in bands] == list(np.cumsum([0] + [b[2] for b in bands[:-1]]))
        assert sum(b[2] for b in bands) == 29 and all(b[1] == 13 for b in bands)
        assert prog["group_row0"].value == 0  # left as a one-dispatch run expects it
    finally:
        pyr.release()


def test_a_paced_naive_render_stops_within_its_pass(gl):
    """Esc during a final render's one long pass: with pacing, ``test_break`` is asked after every band, so
    a naive render stops at the band where it first says yes (here the third of many, 400x300 at a tiny
    slice), raises Cancelled, and leaves the pyramid usable: the next naive render, and a pyramid render
    cancelled inside its passes, are followed by renders bit for bit the unpaced ones."""
    from pyramid.gpu.pyramid import Cancelled

    sampler = ImageSampler(zoneplate_source(), 400, 300)
    plain, paced = GPUPyramid(sampler, DEFAULT), GPUPyramid(sampler, DEFAULT, slice_ms=0.02)
    try:
        calls = []

        def third_band():
            calls.append(1)
            return len(calls) >= 3

        with pytest.raises(Cancelled):
            paced.render_naive(400, 300, test_break=third_band)
        assert len(calls) == 3
        assert paced.pace.test_break is None
        assert np.array_equal(paced.render_naive(400, 300)[0], plain.render_naive(400, 300)[0])

        calls.clear()
        with pytest.raises(Cancelled):  # asked by every step and every band: it stops at the fourth call
            paced.render(400, 300, 0.05, test_break=lambda: calls.append(1) or len(calls) >= 4)
        assert len(calls) == 4
        a, b = plain.render(400, 300, 0.05), paced.render(400, 300, 0.05)
        assert np.array_equal(a.image, b.image) and np.array_equal(a.sample_mask, b.sample_mask)
    finally:
        plain.release()
        paced.release()


def test_pace_refuses_a_slice_that_is_not_positive():
    from pyramid.gpu.pyramid import Pace

    with pytest.raises(ValueError, match="slice_ms"):
        Pace(None, 0.0)


@pytest.mark.parametrize("name", ["paper", "default", "footprint", "start2_u8", "supersample_nested", "log"])
def test_inputs_read_as_images_or_textures_render_the_same(gl, name):
    # The passes read their inputs as images on llvmpipe and as textures on a GPU (reads_images): the same
    # loads either way, so the same bits: levels, decisions, previews and the output.
    cfg = CONFIGS[name]
    s = ImageSampler(zoneplate_source(), 160, 120)
    renders = []
    for read_images in (True, False):
        g = GPUPyramid(s, cfg, read_images=read_images)
        assert g.read_images is read_images
        st = g.stepper(160, 120, 0.2)
        previews = []
        while st.step():
            previews.append(st.preview())
        renders.append((st.result(keep_levels=True), previews))
        g.release()
    (a, pa), (b, pb) = renders
    assert np.array_equal(a.image, b.image, equal_nan=True)
    assert np.array_equal(a.level_map, b.level_map) and np.array_equal(a.sample_mask, b.sample_mask)
    assert a.samples_per_level == b.samples_per_level
    for la, lb in zip(a.levels, b.levels, strict=True):
        assert np.array_equal(la.values, lb.values, equal_nan=True) and np.array_equal(la.sampled, lb.sampled)
        assert la.metric is None or np.array_equal(la.metric, lb.metric)
    assert len(pa) == len(pb) >= 1
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(pa, pb, strict=True))
