"""The Mandelbrot sampler (samplers/mandelbrot.py, gpu_shaders/mandelbrot_sampler.glsl, double_single.glsl):
precision at deep zoom against the float64 reference, the double-single arithmetic bit for bit, the GLSL
against numpy, the pyramid on the zoom, the small API and the benchmark command.

Deep zoom means frame 61 of the benchmark path (field of view 1.2e-6 across 1024 pixels, a pixel is about
1.2e-9), checked on crops of that frame at its own pixel size."""

import json

import numpy as np
import pytest
from compare import explain_differences

from pyramid.bench import mandelbrot as bench
from pyramid.core.errors import error_e
from pyramid.core.metrics import stencil_radius
from pyramid.core.reference import render_naive, render_reference
from pyramid.gpu.pyramid import GPUPyramid
from pyramid.samplers import mandelbrot as mb
from pyramid.samplers.mandelbrot import MandelbrotSampler

F32 = np.float32
DEEP = mb.ZOOM_FRAMES - 1
# Three 128x96 windows of the deepest frame: the centre of the spiral, a filament region, a smooth region.
CROPS = [(448, 336), (700, 500), (60, 80)]


def deep_crops(precision, **options):
    full = MandelbrotSampler.at_frame(DEEP, 1024, 768, precision=precision, **options)
    return [full.crop(x, y, 128, 96) for x, y in CROPS]


def ds_operands(n, seed=7):
    """ds pairs (hi, lo) over several magnitudes, with non-zero low parts, and plain floats whose products
    need more than 24 bits."""
    rng = np.random.default_rng(seed)
    big = rng.uniform(-4, 4, n) * np.exp2(rng.integers(-20, 3, n))
    hi = big.astype(F32)
    lo = ((big - hi) + rng.uniform(-1, 1, n) * np.abs(hi.astype(np.float64)) * 2.0**-30).astype(F32)
    hi, lo = mb.ds_quick_two_sum(hi, lo)  # normalise: |lo| <= ulp(hi)/2
    return hi, lo


# -- the double-single arithmetic ------------------------------------------------------------------------

def test_numpy_two_prod_is_exact():
    a, _ = ds_operands(2000, seed=1)
    b, _ = ds_operands(2000, seed=2)
    hi, lo = mb.ds_two_prod(a, b)
    exact = a.astype(np.float64) * b.astype(np.float64)
    assert np.array_equal(hi.astype(np.float64) + lo.astype(np.float64), exact)
    assert np.mean(lo != 0) > 0.9


def test_ds_probe_split_product_is_exact_and_matches_numpy(gl):
    """The Dekker-split two-product, and every ds operation, bit for bit against numpy; the low part of a
    product comes back non-zero and exact against float64 (the arithmetic was not folded into plain float)."""
    a = ds_operands(1500, seed=3)
    b = ds_operands(1500, seed=4)
    out = mb.run_ds_probe(gl, a, b, fma=False)
    hi, lo = out["two_prod"][:, 0], out["two_prod"][:, 1]
    exact = a[0].astype(np.float64) * b[0].astype(np.float64)
    assert np.mean(lo != 0) > 0.9, "the product's low part came back zero: the error terms were optimised away"
    assert np.array_equal(hi.astype(np.float64) + lo.astype(np.float64), exact)
    expected = {
        "two_prod": mb.ds_two_prod(a[0], b[0]), "two_sum": mb.ds_two_sum(a[0], b[0]),
        "add": mb.ds_add(a, b), "sub": mb.ds_sub(a, b), "mul": mb.ds_mul(a, b), "mul_f": mb.ds_mul_f(a, b[0]),
        "sqr": mb.ds_sqr(a), "add_fast": mb.ds_add_fast(a, b),
    }
    for name, (ehi, elo) in expected.items():
        assert np.array_equal(out[name][:, 0], ehi), name
        assert np.array_equal(out[name][:, 1], elo), name
    # quick_two_sum's precondition |a| >= |b| holds where the magnitudes are ordered.
    ok = np.abs(a[0]) >= np.abs(b[0])
    qs = mb.ds_quick_two_sum(a[0], b[0])
    assert np.array_equal(out["quick_two_sum"][ok, 0], qs[0][ok])
    assert np.array_equal(out["quick_two_sum"][ok, 1], qs[1][ok])


def test_ds_products_carry_about_48_bits(gl):
    """ds multiplication keeps ~2^-44 relative accuracy, far beyond float32's 2^-24 (checked in float64)."""
    a = ds_operands(1000, seed=5)
    b = ds_operands(1000, seed=6)
    out = mb.run_ds_probe(gl, a, b, fma=False)["mul"]
    got = out[:, 0].astype(np.float64) + out[:, 1].astype(np.float64)
    want = (a[0].astype(np.float64) + a[1]) * (b[0].astype(np.float64) + b[1])
    rel = np.abs(got - want) / np.abs(want)
    assert rel.max() < 2.0**-44
    assert (np.abs(a[0].astype(np.float64) * b[0] - want) / np.abs(want)).max() > 2.0**-30  # float alone is not


def test_fma_detection_tells_the_truth(gl):
    """fma_is_fused says whether the fma two-product is exact on this driver; the sampler uses the form that
    is. (llvmpipe lowers fma to a multiply and an add, so here the fma low part comes back 0.)"""
    a = ds_operands(500, seed=8)
    b = ds_operands(500, seed=9)
    lo = mb.run_ds_probe(gl, a, b, fma=True)["two_prod"][:, 1]
    exact = mb.ds_two_prod(a[0], b[0])[1]
    fused = bool(np.array_equal(lo, exact))
    assert mb.fma_is_fused(gl) == fused
    if not fused:
        assert np.mean(lo == 0) > 0.99  # unfused: the error term is fl(fl(a*b) - fl(a*b)) = 0
    used = MandelbrotSampler(8, 8, precision="ds").gl_defines["DS_FMA"]
    lo_used = mb.run_ds_probe(gl, a, b, fma=used)["two_prod"][:, 1]
    assert np.array_equal(lo_used, exact)


# -- precision at deep zoom (the numerical hard case) ----------------------------------------------------

def test_deep_zoom_numpy_ds_matches_float64():
    """numpy path: the double-single emulation gives the float64 iteration counts on >= 99.9% of pixels."""
    ds = np.concatenate([s.count_image().ravel() for s in deep_crops("ds")])
    ref = np.concatenate([s.count_image().ravel() for s in deep_crops("f64")])
    assert np.mean(ds == ref) >= 0.999
    assert len(np.unique(ref)) > 30  # the crops hold real detail


def test_deep_zoom_glsl_ds_matches_float64(gl):
    """GLSL path: the double-single sampler on the GPU gives the float64 counts on >= 99.9% of pixels, and
    exactly the counts of its numpy emulation."""
    gpu = [s.gpu_count_image() for s in deep_crops("ds")]
    ref = np.concatenate([s.count_image().ravel() for s in deep_crops("f64")])
    assert np.mean(np.concatenate([g.ravel() for g in gpu]) == ref) >= 0.999
    emulated = [s.count_image() for s in deep_crops("ds")]
    for g, e in zip(gpu, emulated, strict=True):
        assert np.array_equal(g, e)


def test_deep_zoom_float32_fails_visibly(gl):
    """float32 cannot resolve 6.4e-9 pixels near 0.75 (its spacing there is 6e-8): a third of the counts are
    wrong and the picture is made of constant blocks about ten pixels wide, on the GPU exactly as in numpy."""
    ref = [s.count_image() for s in deep_crops("f64")]
    f32 = [s.gpu_count_image() for s in deep_crops("f32")]
    for g, s in zip(f32, deep_crops("f32"), strict=True):
        assert np.array_equal(g, s.count_image())
    wrong = np.mean(np.concatenate([(g != r).ravel() for g, r in zip(f32, ref, strict=True)]))
    assert wrong > 0.25

    def edges(c):  # pixels whose count differs from the right neighbour's
        return np.count_nonzero(c[:, 1:] != c[:, :-1])

    # Blocks: one float32 complex number spans ~10 pixels, so count changes along a row are > 2.5x rarer.
    assert sum(map(edges, f32)) < 0.4 * sum(map(edges, ref))


def test_glsl_f64_matches_numpy_float64(gl):
    if not mb.has_fp64(gl):
        pytest.skip(f"the GL driver has no {mb.FP64_EXTENSION}")
    for s in deep_crops("f64")[:2]:
        assert np.array_equal(s.gpu_count_image(), s.count_image())


def test_missing_fp64_is_a_clear_error():
    class NoDoubles:  # a context description without the extension (llvmpipe has it, so it cannot be real here)
        extensions = {"GL_ARB_compute_shader"}
        info = {"GL_RENDERER": "some driver"}

    assert not mb.has_fp64(NoDoubles())
    with pytest.raises(RuntimeError, match="GL_ARB_gpu_shader_fp64.*use precision 'ds'"):
        mb.require_fp64(NoDoubles())


@pytest.mark.parametrize("precision", ["f32", "ds", "f64"])
@pytest.mark.parametrize("frame", [0, 30])
def test_glsl_counts_equal_numpy_counts(gl, precision, frame):
    if precision == "f64" and not mb.has_fp64(gl):
        pytest.skip(f"the GL driver has no {mb.FP64_EXTENSION}")
    s = MandelbrotSampler.at_frame(frame, 96, 72, precision=precision)
    assert np.array_equal(s.gpu_count_image(), s.count_image())


def test_low_iteration_limit_glsl_equals_numpy(gl):
    s = MandelbrotSampler.at_frame(5, 64, 48, iter_limit=20)
    counts = s.count_image()
    assert np.array_equal(s.gpu_count_image(), counts)
    assert (counts == mb.INSIDE).any() and counts[counts != mb.INSIDE].max() < 20


# -- the sampler ------------------------------------------------------------------------------------------

def test_interior_check_changes_time_not_counts(gl):
    """Frame 0 shows the whole set, the main cardioid and the period-2 bulb among it: the check skips them and
    every count stays what the loop gives (numpy and GLSL)."""
    plain = MandelbrotSampler.at_frame(0, 128, 96, precision="ds")
    checked = MandelbrotSampler.at_frame(0, 128, 96, precision="ds", interior_check=True)
    counts = plain.count_image()
    assert np.array_equal(checked.count_image(), counts)
    assert np.array_equal(checked.gpu_count_image(), counts)
    j, i = np.meshgrid(np.arange(128, dtype=F32) + F32(0.5), np.arange(96, dtype=F32) + F32(0.5))
    dx, dy = checked._offsets(j, i)
    cr = F32(checked.centre[0]) + F32(checked.pixel_size) * dx
    ci = F32(checked.centre[1]) + F32(checked.pixel_size) * dy
    inside = checked._interior(cr, ci)
    assert inside.mean() > 0.05
    assert np.all(counts.ravel()[inside] == mb.INSIDE)


def test_cost_repeat_keeps_the_counts(gl):
    """The profiling variant (every count computed twice) gives the same counts, hence the same decisions."""
    one = MandelbrotSampler.at_frame(45, 96, 72)
    two = MandelbrotSampler.at_frame(45, 96, 72, cost_repeat=2)
    assert two.gl_defines["MANDEL_COST_REPEAT"] == 2
    cfg = bench.CONFIGS["default"]
    a = GPUPyramid(one, cfg).render(96, 72, 0.03)
    b = GPUPyramid(two, cfg).render(96, 72, 0.03)
    assert np.array_equal(a.image, b.image) and a.samples_per_level == b.samples_per_level
    with pytest.raises(ValueError, match="cost_repeat"):
        MandelbrotSampler(8, 8, cost_repeat=0)


def test_view_api_and_validation():
    s = MandelbrotSampler.at_frame(10, 64, 48)
    assert s.frame == 10 and s.fov == pytest.approx(4 * 0.8**10 * 64 / 48) and s.centre == mb.CENTRE
    assert mb.frame_zoom(61) == pytest.approx(1.2259964326927117e-06)
    assert mb.frame_fov(61, 1024, 768) == pytest.approx(4 * 1.2259964326927117e-06 * 1024 / 768)
    s.set_view(fov=0.5, centre=(-0.5, 0.0))
    assert s.frame is None and s.pixel_size == pytest.approx(0.5 / 64)
    assert s.describe()["precision"] == "ds"
    for bad in ({"fov": 0}, {"fov": float("nan")}, {"centre": (1.0,)}, {"centre": (float("inf"), 0)},
                {"width": 0}):
        with pytest.raises(ValueError):
            s.set_view(**bad)
    with pytest.raises(ValueError, match="precision"):
        MandelbrotSampler(8, 8, precision="f16")
    with pytest.raises(ValueError, match="iter_limit"):
        MandelbrotSampler(8, 8, iter_limit=300)
    low = MandelbrotSampler.at_frame(0, 32, 24, iter_limit=20, precision="f64").count_image()
    assert set(np.unique(low)) <= set(range(1, 20)) | {mb.INSIDE}  # inside stays black at any limit
    with pytest.raises(ValueError, match="frame"):
        mb.frame_zoom(-1)
    with pytest.raises(ValueError, match="palette"):
        MandelbrotSampler(8, 8, palette=np.zeros((10, 3)))


def test_crop_is_a_window_of_the_view():
    full = MandelbrotSampler.at_frame(30, 160, 120, precision="f64")
    window = full.crop(40, 30, 48, 36)
    assert np.mean(window.count_image() == full.count_image()[30:66, 40:88]) >= 0.999


def test_palette_and_final():
    pal = mb.default_palette()
    assert pal.shape == (256, 3) and pal.dtype == F32 and np.all(pal[-1] == 0)
    assert pal.min() >= 0 and pal.max() <= 1
    counts = np.array([[0, 17, 254, 255]], F32)
    out = mb.apply_palette(counts / F32(255), pal)
    assert np.array_equal(out[0], pal[[0, 17, 254, 255]])
    half = mb.apply_palette(np.array([[17.5 / 255]], F32), pal)[0, 0]
    assert np.allclose(half, 0.5 * (pal[17] + pal[18]), atol=1e-6)
    assert np.isnan(mb.apply_palette(np.array([[np.nan]], F32), pal)).all()
    s = MandelbrotSampler(4, 4)
    assert s.final(np.zeros((4, 4, 1), F32)).shape == (4, 4, 3)


# -- the pyramid on the zoom -----------------------------------------------------------------------------

# Colours are compared on float levels only: on 8-bit levels one rounding step of the count is one
# colour-table entry, so there the stored values are compared.
@pytest.mark.parametrize(("name", "colour"), [("default", False), ("default", True), ("paper", False)])
@pytest.mark.parametrize("threshold", [0.0, 0.06])
def test_gpu_pyramid_matches_numpy_reference(gl, name, threshold, colour):
    """The GPU pyramid on the ds sampler against the numpy reference pyramid on the same sampler (same
    arithmetic): the same sample decisions, the same stored values (within one 8-bit step on 8-bit levels,
    whose rounding ties may break either way, as in test_gpu_pyramid.py) and, on float levels, the same
    colours after the colour table."""
    cfg = bench.CONFIGS[name]
    s = MandelbrotSampler.at_frame(DEEP, 1024, 768, colour=colour).crop(448, 336, 96, 64)
    ref = render_reference(s, 96, 64, cfg, threshold, keep_levels=True)
    gpu = GPUPyramid(s, cfg).render(96, 64, threshold, keep_levels=True)
    assert gpu.image.shape == ref.image.shape == (64, 96, 3 if colour else 1)
    # Decisions may differ only where a rounding tie explains it (tests/compare.py), and rarely.
    per_level = explain_differences(gpu, ref, threshold, stencil_radius(cfg))
    assert all(u == 0 for _, u in per_level), per_level
    differing = sum(d for d, _ in per_level)
    assert differing <= 0.005 * 96 * 64, per_level
    if differing == 0:
        assert gpu.samples_per_level == ref.samples_per_level
        assert np.array_equal(gpu.sample_mask, ref.sample_mask)
        tol = 1.0 / 255 + 1e-6 if cfg.storage == "u8" else 2e-6
        assert np.abs(gpu.image - ref.image).max() <= tol
    else:
        assert np.abs(gpu.image - ref.image).mean() <= 1e-3


def test_threshold_zero_skips_flat_regions_at_no_cost(gl):
    """Frame 0 is mostly points of the set (count 255, exactly flat): threshold 0 interpolates them, so few
    samples and an image almost equal to the naive one."""
    s = MandelbrotSampler.at_frame(0, 256, 192)
    g = GPUPyramid(s, bench.CONFIGS["default"])
    naive, _ = g.render_naive(256, 192)
    assert np.abs(naive - render_naive(s, 256, 192)).max() <= 2e-6  # naive GPU = naive numpy
    res = g.render(256, 192, 0.0)
    assert res.spp < 0.45
    assert error_e(res.image, naive) < 0.1
    coarse = g.render(256, 192, 0.12)
    assert coarse.spp < res.spp


def test_render_zoom_frame_api(gl):
    cfg = bench.CONFIGS["default"]
    rgb, res = mb.render_zoom_frame(40, 96, 64, cfg, 0.03)
    assert rgb.shape == (64, 96, 3) and rgb is res.image
    assert np.isfinite(rgb).all() and 0 < res.spp <= 1.0
    again, res2 = mb.render_zoom_frame(41, 96, 64, cfg, 0.03)  # the cached renderer, a new view
    fresh = GPUPyramid(MandelbrotSampler.at_frame(41, 96, 64), cfg).render(96, 64, 0.03)
    assert np.array_equal(again, fresh.image)
    assert not np.array_equal(again, rgb)
    with pytest.raises(ValueError, match="precision"):
        mb.render_zoom_frame(0, 32, 32, cfg, 0.0, precision="half")


# -- the benchmark ---------------------------------------------------------------------------------------

def test_frame_list_spreads_over_the_path():
    assert bench.frame_list(62) == list(range(62))
    assert bench.frame_list(4) == [0, 20, 41, 61]
    assert bench.frame_list(1) == [61]
    with pytest.raises(ValueError):
        bench.frame_list(0)
    with pytest.raises(ValueError):
        bench.parse_thresholds("0,-1")


def test_bench_writes_json_and_report(gl, tmp_path):
    from pyramid.cli import main

    out = tmp_path / "m.json"
    rep = tmp_path / "report"
    rc = main(["bench", "mandelbrot", "--frames", "2", "--width", "64", "--height", "48", "--thresholds", "0,0.06",
               "--work", "--json", str(out), "--report", str(rep)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["bench"] == "mandelbrot" and data["gl_renderer"]
    assert data["config"]["precision"] == "ds"
    rows = data["rows"]
    assert len(rows) == 2 * 2 * 2  # frames x configs x thresholds
    for r in rows:
        for key in ("threshold", "spp", "error", "ms", "naive_ms", "speedup", "precision", "frame"):
            assert key in r
        assert r["precision"] == "ds"
        assert r["speedup"] == pytest.approx(r["naive_ms"] / r["ms"])
        assert 0 < r["work_ratio"] <= 1.4  # at most every pixel of every level (4/3 with centre grids)
    summary = {(s["config"], s["threshold"]): s for s in data["summary"]}
    assert set(summary) == {(c, t) for c in bench.CONFIGS for t in (0.0, 0.06)}
    s = summary[("default", 0.0)]
    rs = [r for r in rows if r["config"] == "default" and r["threshold"] == 0.0]
    assert s["speedup"] == pytest.approx(sum(r["naive_ms"] for r in rs) / sum(r["ms"] for r in rs))
    assert s["work_speedup"] == pytest.approx(sum(r["naive_work"] for r in rs) / sum(r["work"] for r in rs))
    for name in ("report.md", "figure5.png", "figure4.png", "figure4_panels.png", "precision.png",
                 "mandelbrot_frames.csv", "mandelbrot_summary.csv"):
        assert (rep / name).stat().st_size > 0, name
    assert "Where the time goes" in (rep / "report.md").read_text()
