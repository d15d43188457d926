"""bench/fidelity.py, run as a user runs it (``bin/pyramid bench fidelity``, in a process of its own: it
registers the extension in the bpy module), on three corpus scenes at a small size: real Cycles references
(cached), the Pyramid renders, FLIP over the covered pixels and the report."""

import json
import subprocess
import sys

import numpy as np
import pytest


def _bench(tmp_path, *extra):
    out = tmp_path / "fidelity.json"
    argv = ["bench", "fidelity", "--width", "64", "--height", "48", "--samples", "4", "--cache",
            str(tmp_path / "cache"), "--json", str(out), "--report", str(tmp_path / "report"), *extra]
    code = f"import sys; from pyramid.cli import main; sys.exit(main({argv!r}))"
    run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(out.read_text()), run.stdout


def test_bench_fidelity_compares_with_cycles_and_reports(tmp_path):
    d, stdout = _bench(tmp_path, "--only", "node_groups,vertex_colours,shader_mixes")
    rows = {r["scene"]: r for r in d["rows"]}
    assert list(rows) == ["node_groups", "vertex_colours", "shader_mixes"]
    for r in rows.values():
        assert 0.0 < r["flip"] < 1.0 and 0.0 < r["flip_naive"] < 1.0
        assert 0.2 < r["covered"] < 1.0 and 0 < r["spp"] <= 1.0 and r["cycles_ms"] > 0
    # All export without a warning: the node groups are followed, the colour attribute is read, and the Mix,
    # Add, Fresnel, cut-out and Mapping nodes are evaluated.
    assert all(r["warnings"] == [] for r in rows.values()), {k: r["warnings"] for k, r in rows.items()}
    s = d["summary"]
    assert s["rendered"] == 3 and s["mean_flip"] == pytest.approx(np.mean([r["flip"] for r in rows.values()]))
    assert "mean FLIP" in stdout
    report = tmp_path / "report"
    text = (report / "fidelity.md").read_text()
    assert "## node_groups" in text and "![FLIP per scene](fidelity.png)" in text
    assert (report / "node_groups.png").stat().st_size > 500 and (report / "fidelity.png").stat().st_size > 1000
    # A second run takes the Cycles references from the cache and measures the same FLIP.
    again, _ = _bench(tmp_path, "--only", "node_groups")
    assert again["rows"][0]["cycles_ms"] is None
    assert again["rows"][0]["flip"] == pytest.approx(rows["node_groups"]["flip"], abs=1e-6)


def test_bench_fidelity_says_what_it_cannot_find(tmp_path):
    code = ("import sys; from pyramid.cli import main; sys.exit(main(['bench', 'fidelity', '--only', 'attic', "
            f"'--cache', {str(tmp_path)!r}]))")
    run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=300)
    assert run.returncode != 0 and "unknown corpus scene(s) ['attic']" in run.stderr
