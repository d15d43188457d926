"""bin/pyramid render --scene mandelbrot|aurora: the paper's renderers written like a scene render."""

import json

import numpy as np
import pytest

from pyramid.cli import main
from pyramid.commands.render import read_passes
from pyramid.core.solve import TARGET_TOLERANCE
from pyramid.samplers import procedural


@pytest.mark.parametrize("scene", ["mandelbrot", "aurora"])
def test_render_writes_image_maps_and_report(tmp_path, scene, gl):
    out = tmp_path / scene
    assert main(["render", "--scene", scene, "--frame", "12", "--width", "96", "--height", "64", "--report",
                 "--out", str(out)]) == 0
    for f in ("image.png", "levels.png", "mask.png", "passes.exr", "summary.json", "error.png", "report.md",
              "sweep.csv", "speed_error.png"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    assert s["resolution"] == [96, 64] and 0 < s["spp"] <= 1.34 and s["naive_ms"] > 0 and s["error_e"] >= 0
    p = read_passes(out / "passes.exr")
    assert p["Combined"].shape == (64, 96, 4) and p["Pyramid Level"].max() >= 1
    assert float(p["_meta"]["Pyramid spp"]) == pytest.approx(s["spp"])


def test_procedural_frames_agree_with_naive_at_threshold_zero(gl):
    pyr = procedural.render_frame("mandelbrot", 5, 128, 96, threshold=0.0)
    naive = procedural.render_frame("mandelbrot", 5, 128, 96, naive=True)
    assert pyr.result.spp < 1 and naive.result is None
    # threshold 0 interpolates only where the counts are exactly predictable
    assert np.mean(np.abs(pyr.image - naive.image).sum(-1) > 1e-6) < 0.05


def test_unknown_scene_and_bad_frame():
    with pytest.raises(ValueError, match="procedural scene"):
        procedural.render_frame("teapot", 0, 8, 8)
    with pytest.raises(ValueError, match="frame"):
        procedural.render_frame("aurora", -1, 8, 8)


def test_target_spp_is_solved_within_the_tolerance(gl):
    f = procedural.render_frame("aurora", 10, 128, 72, target_spp=0.2)
    assert abs(f.result.spp - 0.2) <= TARGET_TOLERANCE
    assert f.info["solver_evaluations"] >= 1
    with pytest.raises(ValueError, match="target spp"):
        procedural.render_frame("aurora", 10, 128, 72, target_spp=0.0)


def test_released_renderers_render_again_the_same(gl):
    first = procedural.render_frame("aurora", 3, 64, 40)
    procedural.render_frame("aurora", 3, 48, 30)  # another size replaces the kept renderer
    assert procedural.has_renderers()
    procedural.release()
    assert not procedural.has_renderers()
    again = procedural.render_frame("aurora", 3, 64, 40)
    assert np.array_equal(first.image, again.image)
