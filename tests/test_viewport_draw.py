"""The viewport's drawing path in background Blender (tests/blender_scripts/viewport_draw.py): the installed
extension's session renders a bpy scene in the GL thread, ui/draw.py draws its frames into a GPUOffScreen
that is read back, and Blender's own colour management is applied to what was drawn.

Tolerances: the offscreen buffer is RGBA32F, the image and overlay textures are half floats (RGBA16F, as
Blender's own viewport display) and the image is drawn 1:1, so drawn pixels equal the session's image
within one half-float step (2^-10 of the value: 4.x truncates to half, 5.x rounds) plus 1e-4 (Blender's
textures filter bilinearly, and the interpolated texture coordinates land a hair off the texel centres, so
neighbours bleed in by up to ~2e-5 of their difference); blending an overlay at 0.6 opacity is compared
with core.overlays.composite within the same; colours through Blender's Standard view transform into an
8-bit PNG within 1.5/255 of the sRGB encoding (rounding).
"""

from __future__ import annotations

import numpy as np
import pytest
from blender_harness import run_script
from releases import ALL

from pyramid.core import overlays
from pyramid.core.colour import linear_to_srgb, srgb_to_linear

pytestmark = pytest.mark.blender


def drawn_as(got, want) -> bool:
    """Whether ``got`` is ``want`` through a half-float texture drawn 1:1 (see the module's tolerances)."""
    return bool(np.all(np.abs(got - want) <= 1e-4 + 2.0**-10 * np.abs(want)))


@pytest.fixture(scope="module", params=ALL)
def drawn(request, tmp_path_factory):
    """What viewport_draw.py drew, on each tested Blender release."""
    folder = tmp_path_factory.mktemp("viewport_draw")
    r = run_script("viewport_draw.py", str(folder), timeout=180, python=request.param.python)
    return {k: np.array(v, dtype=np.float32) if isinstance(v, list) and k.endswith(
        ("image", "drawn", "overlay", "linear")) else v for k, v in r.items()}


def read_png(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    px = np.asarray(inp.read_image(0, 0, 0, 4, "uint8"))[::-1]  # rows bottom to top, as Blender's
    inp.close()
    return px.astype(np.float32)


def test_the_session_renders_coarse_first_in_blender(drawn):
    assert drawn["first"] == ["full", 0, 3]
    assert drawn["levels_seen"][0] == 0 and drawn["levels_seen"][-1] == 2
    assert "level 3/3" in drawn["stats_text"] and "spp" in drawn["stats_text"]


def test_the_image_is_drawn_as_rendered(drawn):
    img, px = drawn["image"], drawn["drawn_image"]
    assert px.shape == img.shape == (60, 80, 4)
    assert drawn_as(px, img)
    assert img[..., :3].std() > 0.05  # a real picture, not a constant


@pytest.mark.parametrize("kind", ["levels", "mask"])
def test_overlays_over_and_instead_of_the_image(drawn, kind):
    img = drawn["image"]
    over = drawn[f"{kind}_over_overlay"]
    want = overlays.composite(img, over, "over", 0.6)
    assert drawn_as(drawn[f"{kind}_over_drawn"][..., :3], want[..., :3])
    instead = drawn[f"{kind}_instead_overlay"]
    want = overlays.composite(img, instead, "instead")
    got = drawn[f"{kind}_instead_drawn"]
    assert drawn_as(got[..., :3], want[..., :3])
    if kind == "levels":  # every pixel has a level: three greys, white the coarsest
        assert set(np.unique(np.round(got[..., 0], 3))) <= {0.0, 0.5, 1.0}
    else:  # sampled pixels orange, the others black
        orange = np.all(np.abs(got[..., :3] - (1.0, 0.35, 0.1)) < 1e-3, axis=-1)
        assert 0.05 < orange.mean() < 0.6 and np.all(got[~orange][..., :3] < 1e-4)


def test_the_legend_shows_each_entry_with_its_colour_and_a_label(drawn):
    px = drawn["legend_drawn"]
    rows = drawn["legend_rows"]
    assert [r["label"] for r in rows[:3]] == [e[0] for e in reversed(drawn["legend"])]
    for r in rows:
        if r["swatch"] is None:
            continue
        x, y, w, h = (int(round(v)) for v in r["swatch"])
        patch = px[y + 2:y + h - 2, x + 2:x + w - 2, :3]
        assert np.abs(patch - np.array(r["colour"][:3], np.float32)).max() < 1e-4, r
        tx, ty = (int(round(v)) for v in r["text"])
        label = px[ty:ty + 10, tx:tx + 30, :3]
        assert (label.max(-1) > 0.8).sum() >= 5, r["label"]  # white text on the dark legend box


def test_the_statistics_are_drawn_bottom_right(drawn):
    plain, with_stats = drawn["drawn_image"], drawn["stats_drawn"]
    changed = np.abs(with_stats - plain).max(-1) > 0.05
    ys, xs = np.nonzero(changed)
    # One line along the bottom edge, right-aligned 12 px from the right (it is wider than this small frame).
    assert len(xs) > 30 and ys.max() < 30 and 60 < xs.max() <= 80 - 12
    assert drawn["stats_drawn_text"] == drawn["stats_text"]


def test_blender_colour_management_brings_the_overlay_colours_back(drawn):
    """Drawn into a scene-linear buffer the overlay is converted to linear; Blender's Standard view
    transform (save_render) then gives its display colours back."""
    ov = drawn["managed_overlay"]
    assert drawn_as(drawn["managed_linear"][..., :3], srgb_to_linear(ov[..., :3]))
    png = read_png(drawn["managed_png"])
    assert np.abs(png[..., :3] - ov[..., :3] * 255.0).max() <= 1.5
    # The rendered image itself is scene-linear: the view transform encodes it as sRGB.
    img = read_png(drawn["image_png"])
    want = linear_to_srgb(np.clip(drawn["image"][..., :3], 0, 1)) * 255.0
    assert np.abs(img[..., :3] - want).max() <= 1.5


def test_pixel_size_two_draws_blocks_over_the_whole_region(drawn):
    small, px = drawn["px2_image"], drawn["px2_drawn"]
    assert small.shape == (30, 40, 4) and px.shape == (60, 80, 4)
    blocks = np.repeat(np.repeat(small, 2, 0), 2, 1)
    assert drawn_as(px, blocks)


def test_depsgraph_edits_re_export_only_what_changed(drawn):
    kind, changed, reused, meshes, same_bvh = drawn["moved"]
    assert (kind, changed, reused, meshes, same_bvh) == ("partial", [], 3, 3, True)
    kind, changed, reused, meshes, same_bvh = drawn["edited"]
    assert (kind, changed, reused, meshes, same_bvh) == ("partial", ["Sphere"], 2, 3, False)
    assert drawn["blind"] == [True, False]  # unnamed objects are not even compared; named ones are re-read


def test_the_driver_renders_in_the_gl_thread_and_asks_for_redraws(drawn):
    """``ViewportDriver.request`` (what ``view_draw`` calls) returns before any frame of the new view exists;
    the GL thread then renders the view from its coarsest level to the end on its own, asking for a redraw
    after each frame."""
    d = drawn["driver"]
    assert not d["latest_after_request"]
    assert d["restart"] == "view" and d["first_level"] == 0 and d["last_state"] == "done"
    assert d["tags"] == d["jobs"] >= 2  # the coarsest level alone first, then the rest (a small view)
