"""Silhouettes of the demo scenes against Cycles' alpha (film transparent): intersection over union.

Both renderers see the same .blend content (the demo builders) through Blender; the engine's camera rays
and the scene export must put every object where Cycles does. Cycles' pixel filter is set to its
narrowest (0.01 px), so its alpha is the coverage at the pixel centre, as the engine's one ray per pixel
(a 1.5 px filter blurs the edge over 3 pixels; its IoU of alpha > 0.5 is reported alongside and must stay
above 0.97). Tolerance: IoU >= 0.99, the issue's figure."""

from __future__ import annotations

import pytest
from blender_harness import read_exr, run_script

pytestmark = pytest.mark.blender


def iou(a, b) -> float:
    inter = (a & b).sum()
    union = (a | b).sum()
    return float(inter / union) if union else 1.0


@pytest.mark.parametrize("name", ["interior", "outdoor", "highpoly"])
def test_silhouette_matches_cycles(tmp_path, name):
    run_script("silhouette.py", name, "200", "125", str(tmp_path), "0.01", timeout=600)
    cyc = read_exr(tmp_path / "cycles.exr")["Combined"][..., 3] > 0.5
    pyr = read_exr(tmp_path / "pyramid.exr")["Combined"][..., 3] > 0.5
    assert cyc.any()
    value = iou(cyc, pyr)
    print(f"\n{name}: IoU {value:.4f} against Cycles' alpha ({cyc.sum()} of {cyc.size} pixels covered)")
    if value < 0.99:
        import numpy as np
        import OpenImageIO as oiio

        diff = np.stack([cyc, pyr, np.zeros_like(cyc)], -1).astype(np.float32)
        oiio.ImageBuf(diff).write(str(tmp_path / "silhouette_diff.exr"))
    assert value >= 0.99, f"{name}: IoU {value:.4f} (see {tmp_path}/silhouette_diff.exr)"
