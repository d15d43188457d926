"""bench/animation.py: its camera path and summary arithmetic, and a short run as a user runs it (``bin/pyramid
bench animation``, in a process of its own: it registers the extension in the bpy module)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from test_scene_sampler import scene

from pyramid.bench.animation import at_error, camera_path, summarise


def test_camera_path_orbits_and_dollies_in_equal_steps():
    cam = scene(40, 30).camera
    pivot = np.array([0.0, 0.3, 0.5])
    path = camera_path(cam, pivot, 5, 12.0, 0.1)
    assert len(path) == 5
    np.testing.assert_allclose(path[0].world_from_camera, cam.world_from_camera)
    d0 = cam.position - pivot
    for k, c in enumerate(path):
        d = c.position - pivot
        # the dolly shrinks the distance to the pivot, the orbit turns it about the vertical
        assert np.linalg.norm(d) == pytest.approx(np.linalg.norm(d0) * (1 - 0.1 * k / 4), rel=1e-9)
        turned = math.degrees(math.atan2(d[1], d[0]) - math.atan2(d0[1], d0[0]))
        assert turned == pytest.approx(3.0 * k, abs=1e-9)
        assert d[2] == pytest.approx(d0[2] * (1 - 0.1 * k / 4), rel=1e-9)
        np.testing.assert_allclose(np.linalg.det(c.world_from_camera[:3, :3]), 1.0)


def test_time_at_an_error_is_interpolated_between_the_runs_around_it():
    points = [(0.6, 1000.0), (0.8, 500.0), (1.0, 400.0)]
    assert at_error(points, 0.7) == pytest.approx(math.sqrt(1000.0 * 500.0))
    assert at_error(points, 0.8) == pytest.approx(500.0)
    assert at_error(points, 0.5) == 1000.0  # more accurate than every run: the most accurate one's time
    assert at_error(points, 2.0) == 400.0


def test_summary_counts_every_run_and_the_speedups():
    rows = [{"naive_ms": 100.0, "fresh_ms": 40.0, "fresh_error": 0.5, "fresh_spp": 0.1, "reuse_ms": 20.0,
             "reuse_error": 0.55, "reuse_spp": 0.1, "fresh_x2_ms": 30.0, "fresh_x2_error": 0.65, "fresh_x2_spp": 0.08},
            {"naive_ms": 100.0, "fresh_ms": 40.0, "fresh_error": 0.5, "fresh_spp": 0.1, "reuse_ms": 20.0,
             "reuse_error": 0.6, "reuse_spp": 0.1, "fresh_x2_ms": 30.0, "fresh_x2_error": 0.7, "fresh_x2_spp": 0.08}]
    out = summarise(rows, ["fresh", "reuse", "fresh_x2"], 1.0)
    assert out["fresh_ms"] == 80.0 and out["reuse_ms"] == 40.0 and out["speedup"] == 2.0
    assert out["reuse_max_error"] == 0.6 and out["fresh_max_error"] == 0.5
    # reuse's largest E 0.6 lies half way between the runs' 0.5 (80 ms) and 0.7 (60 ms)
    assert out["matched_ms"] == pytest.approx(math.sqrt(80.0 * 60.0))
    assert out["speedup_at_equal_error"] == pytest.approx(math.sqrt(80.0 * 60.0) / 40.0)
    assert out["frames_worse"] == 0


def test_bench_animation_reports_every_frame(tmp_path):
    out = tmp_path / "anim.json"
    code = ("import sys; from pyramid.cli import main; sys.exit(main(['bench', 'animation', '--width', '160', "
            f"'--height', '100', '--frames', '3', '--match', '2', '--json', {str(out)!r}, '--report', "
            f"{str(tmp_path / 'report')!r}]))")
    run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    d = json.loads(out.read_text())
    (info,) = d["scenes"]
    assert info["scene"] == "interior" and info["frames"] == 3 and len(d["rows"]) == 3
    assert [r["reused"] for r in d["rows"]] == [False, True, True]
    for r in d["rows"]:
        for label in ("fresh", "reuse", "fresh_x2"):
            assert r[f"{label}_ms"] > 0 and 0 <= r[f"{label}_error"] < 5 and 0 < r[f"{label}_spp"] <= 1
    # the first frame has nothing to reuse: the same render as from scratch
    assert d["rows"][0]["reuse_error"] == pytest.approx(d["rows"][0]["fresh_error"], abs=1e-6)
    assert info["speedup"] > 0 and info["matched_ms"] > 0
    report = tmp_path / "report"
    assert (report / "animation.png").stat().st_size > 1000
    assert "speedup of reuse" in (report / "animation.md").read_text()
