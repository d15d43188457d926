"""bench/viewport.py, run as a user runs it (``bin/pyramid bench viewport``, in a process of its own: it
registers the extension in the bpy module): its report and the facts of each scripted step."""

import json
import subprocess
import sys

import pytest

from pyramid.bench.common import scene_names


def test_scene_names_are_the_demo_scenes_or_all():
    assert scene_names("all") == ("interior", "outdoor", "highpoly") and scene_names("outdoor") == ("outdoor",)
    with pytest.raises(SystemExit, match="unknown scene 'attic'"):
        scene_names("attic")


def test_bench_viewport_reports_every_step_with_its_stages(tmp_path):
    out = tmp_path / "vp.json"
    code = ("import sys; from pyramid.cli import main; sys.exit(main(['bench', 'viewport', '--sizes', '192x120', "
            f"'--json', {str(out)!r}, '--report', {str(tmp_path / 'report')!r}]))")
    run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    d = json.loads(out.read_text())
    steps = {s["step"]: s for s in d["steps"]}
    assert list(steps) == ["first switch", "switch", "orbit 5 deg", "move object", "time budget 150 ms"]
    for s in steps.values():
        assert s["size"] == "192x120" and s["redraws"] >= 1
        assert 0 < s["first_image_ms"] <= s["done_ms"] and s["longest_redraw_ms"] <= s["done_ms"]
        assert 0 < s["spp"] < 1 and 0 <= s["error"] < 5.0  # E of the finished image against the naive one
        if s["step"] != "time budget 150 ms":
            st = s["stages"]
            assert st["grid"] > 0 and st["output"] > 0 and s["samples_ms"] == pytest.approx(
                st["grid"] + st.get("sample", 0.0))
            assert s["fixed_ms"] == pytest.approx(s["done_ms"] - s["samples_ms"])
    # Moving one object is a transform: no mesh is read again and only the BVH's top level is refit.
    move = steps["move object"]
    assert move["update"] == "partial" and move["exports"] == [] and move["bvh"] == "tlas" and move["moved"]
    budget = steps["time budget 150 ms"]
    assert len(budget["budget_ms"]) == budget["redraws"] and budget["budget_error"][-1] == pytest.approx(
        budget["error"])
    rows = [r for r in d["redraws"] if r["step"] == "orbit 5 deg"]
    assert rows[0]["state"] == "refining" and rows[-1]["state"] == "done"
    report = tmp_path / "report"
    text = (report / "viewport.md").read_text()
    assert "## Stages" in text and "## Time Budget mode, 150 ms per redraw" in text
    assert (report / "viewport_stages.png").stat().st_size > 1000
    assert (report / "viewport_redraws.csv").read_text().count("\n") == len(d["redraws"]) + 1
