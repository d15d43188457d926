"""``bin/pyramid render``: the README's main job end to end (build, install into an isolated user folder,
render in background Blender, write the image, maps, passes, summary and the speed-versus-error report)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest
from blender_harness import ROOT

from pyramid.commands.render import LEVEL_COLOURS, read_passes

pytestmark = pytest.mark.blender


def test_render_command_writes_image_maps_passes_and_report(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pyramid.cli", "render", "--scene", "interior", "--width", "64", "--height", "40",
           "--samples", "4", "--out", str(out), "--report", "--blender-home", str(tmp_path / "home")]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    for name in ("image.png", "levels.png", "mask.png", "passes.exr", "summary.json", "error.png", "report.md",
                 "sweep.csv", "speed_error.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resolution"] == [64, 40]
    assert summary["warnings"] == []  # the demo's materials are all evaluated: nothing left out
    assert 0 < summary["spp"] < 1 and summary["ms"] > 0 and summary["naive_ms"] > 0
    assert 0 <= summary["error_e"] < 5
    image = oiio.ImageBuf(str(out / "image.png"))
    assert (image.spec().width, image.spec().height, image.spec().nchannels) == (64, 40, 4)
    pixels = np.asarray(image.get_pixels(oiio.FLOAT))
    assert pixels[..., :3].std() > 0.05  # a lit room, not a blank frame
    # The maps are the EXR's passes, pixel for pixel (a non-square frame: a swapped axis or stride shows).
    passes = read_passes(out / "passes.exr")
    mask = np.asarray(oiio.ImageBuf(str(out / "mask.png")).get_pixels(oiio.UINT8))
    assert mask.shape == (40, 64, 1)
    np.testing.assert_array_equal(mask[..., 0] > 127, passes["Sample Mask"][..., 0] > 0.5)
    assert 0 < (mask > 127).mean() < 1
    levels = np.asarray(oiio.ImageBuf(str(out / "levels.png")).get_pixels(oiio.UINT8))
    np.testing.assert_array_equal(levels, LEVEL_COLOURS[passes["Pyramid Level"][..., 0].astype(int)])
    report = (out / "report.md").read_text()
    assert "| sweep_" in report
    # Against Cycles (128 samples, denoised, the same light paths): FLIP of this image and the naive one
    # over the covered pixels (a closed room: all of them), and Cycles' own low-sample renders, timed;
    # more samples get closer to the reference (measured at 64x40: 0.112, 0.080, 0.051 at 1, 4, 16).
    cyc = summary["cycles"]
    assert cyc["samples"] == 128 and cyc["covered"] > 0.99 and cyc["wall_ms"] > 0
    assert 0 < cyc["flip"] < 0.5 and 0 < cyc["flip_naive"] < 0.5
    flips = [c["flip"] for c in cyc["sweep"]]
    assert [c["samples"] for c in cyc["sweep"]] == [1, 4, 16] and flips[0] > flips[1] > flips[2] > 0
    assert "## Against Cycles" in report and "| Cycles 16 spp, denoised |" in report
    assert not list(out.glob(".render-*"))  # the scratch folder is gone


def test_render_command_reports_bad_input(tmp_path):
    cmd = [sys.executable, "-m", "pyramid.cli", "render", "--scene", str(tmp_path / "missing.blend"),
           "--out", str(tmp_path / "out"), "--blender-home", str(tmp_path / "home")]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 1 and "no such .blend file" in res.stderr


def test_a_failing_cycles_render_leaves_the_report_without_the_comparison(tmp_path):
    """The job's Cycles renders are optional: one that fails (here a setting this Blender does not have,
    as a Blender without Cycles would fail) is recorded, the job goes on, and the report says what left the
    comparison out instead of losing the Pyramid's outputs."""
    from pyramid.commands.render import ensure_installed, run_blender_job, write_outputs

    home = ensure_installed(home=tmp_path / "home")
    renders = [{"name": "naive", "settings": {"naive": True}}, {"name": "passes", "settings": {}},
               {"name": "cycles_mask", "optional": True,
                "cycles": {"samples": 1, "denoise": False, "transparent": True, "settings": {"no_such_setting": 1}}},
               {"name": "cycles", "optional": True, "cycles": {"samples": 1, "denoise": False, "settings": {}}}]
    work, out = tmp_path / "work", tmp_path / "out"
    work.mkdir()
    out.mkdir()
    job = run_blender_job("interior", {"indirect_samples": 4}, renders, work, home, width=32, height=20, timeout=600)
    by_name = {r["name"]: r for r in job["renders"]}
    assert by_name["passes"]["error"] is None and "no_such_setting" in by_name["cycles_mask"]["error"]
    assert by_name["cycles"]["error"] is None  # the job went on
    summary = write_outputs(job, work, out, scene="interior", report=True, cycles_samples=1)
    assert "cycles_mask" in summary["cycles"]["error"]
    assert "Not measured: Cycles render 'cycles_mask' failed" in (out / "report.md").read_text()
    assert (out / "image.png").is_file()
