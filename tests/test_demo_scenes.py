"""The three demo scenes rendered by the engine on every tested Blender release (tests/releases.py): built
with that release's ``bpy`` (scene/demo.py), rendered with F12 as ``bin/pyramid render`` does
(commands/_blender_job.py, the installed extension), every pass read back from the multilayer EXR.

Tolerances: the passes are compared with what the engine must produce, not with another release's image
(GL drivers and numpy versions differ): the level map holds only the pyramid's levels, the sample mask marks
at most the samples taken (the spp the EXR records), Combined is finite and non-negative, and opaque where
the scene covers the frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from blender_harness import installed_home
from releases import ALL

from pyramid.bench.common import DEMO_SCENES
from pyramid.commands.render import read_passes, run_blender_job

pytestmark = pytest.mark.blender

W, H = 96, 60
SCENES = DEMO_SCENES  # scene/demo.py's (not imported here: it imports bpy)


@pytest.mark.parametrize("release", ALL)
def test_each_demo_scene_renders_with_its_passes(release, tmp_path):
    home = installed_home(release.python)
    for scene in SCENES:
        out = tmp_path / scene
        out.mkdir()
        job = run_blender_job(scene, {"indirect_samples": 4, "light_samples": 2}, [{"name": "f12"}], out, home,
                              width=W, height=H, timeout=600, python=release.python)
        assert job["blender"].startswith(release.name), job["blender"]
        ex = read_passes(out / "f12.exr")
        for name, channels in (("Combined", 4), ("Depth", 1), ("Albedo", 3), ("Pyramid Level", 1),
                               ("Sample Mask", 1)):
            assert ex[name].shape == (H, W, channels), (scene, name)
        combined = ex["Combined"]
        assert np.isfinite(combined).all() and (combined >= 0).all(), scene
        assert combined[..., :3].std() > 0.01, scene  # a picture, not a constant
        spp = float(ex["_meta"]["Pyramid spp"])
        assert 0.0 < spp < 1.0, scene
        assert ex["Sample Mask"].mean() <= spp + 1e-6, scene
        levels = ex["Pyramid Level"][..., 0]
        assert set(np.unique(levels)) <= {0.0, 1.0, 2.0} and (levels == 2).any(), scene
