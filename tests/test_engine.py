"""The PYRAMID engine rendering as a user would: bpy.ops.render.render in background Blender with the
installed extension (F12 and animation), its passes, border and percentage, cancelling, and bad input.

Tolerances are stated per test; images are compared as float32 read back from Blender's EXR files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from blender_harness import read_exr, run_script

pytestmark = pytest.mark.blender


def render(tmp_path, name="out.exr", **spec):
    out = tmp_path / name
    spec.setdefault("out", str(out))
    result = run_script("engine_render.py", json.dumps(spec))
    return result, out


def test_f12_render_writes_every_pass(tmp_path):
    result, out = render(tmp_path, settings={"error_pass": True})
    assert result["error"] is None and result["operator"] == ["FINISHED"]
    assert result["scene_unchanged"]
    ex = read_exr(out)
    for name, channels in (("Combined", 4), ("Depth", 1), ("Albedo", 3), ("Pyramid Level", 1),
                           ("Sample Mask", 1), ("Error", 1)):
        assert ex[name].shape == (48, 64, channels), name
    meta = ex["_meta"]
    spp = float(meta["Pyramid spp"])
    assert 0.05 < spp < 1.0
    assert 0 < int(meta["Pyramid antialiased outline pixels"]) < 0.5 * 48 * 64  # the objects' outlines
    # The sample mask marks output pixels whose value is their own sample: at most the samples taken.
    assert ex["Sample Mask"].mean() <= spp + 1e-6
    levels = ex["Pyramid Level"][..., 0]
    assert set(np.unique(levels)) <= {0.0, 1.0, 2.0} and (levels == 2).any() and (levels < 2).any()
    # Background pixels (the sky above the horizon) have Blender's background depth and zero albedo.
    depth = ex["Depth"][..., 0]
    sky = depth >= 1e9
    assert sky[0].mean() > 0.5 and not sky[-1].any()
    assert np.allclose(ex["Albedo"][sky], 0.0)
    # The ground plane's albedo is its base colour (0.8), wherever the pyramid interpolated the light.
    assert np.allclose(ex["Albedo"][-1], 0.8, atol=1e-6)
    assert np.all(ex["Combined"][..., 3] == 1.0)
    # The Error pass is |pyramid - naive| summed over RGB; its mean is the E the engine recorded.
    assert abs(ex["Error"].mean() * 100.0 - float(meta["Pyramid error E"])) < 1e-3
    assert result["moderngl"] and "/extensions/.local/" in result["moderngl"]


def test_naive_mode_samples_every_pixel(tmp_path):
    result, out = render(tmp_path, settings={"naive": True})
    ex = read_exr(out)
    assert float(ex["_meta"]["Pyramid spp"]) == 1.0
    assert np.all(ex["Sample Mask"] == 1.0)


def test_percentage_and_film_transparent(tmp_path):
    result, out = render(tmp_path, render={"resolution_percentage": 50, "film_transparent": True})
    ex = read_exr(out)
    assert ex["Combined"].shape == (24, 32, 4)
    alpha = ex["Combined"][..., 3]
    sky = ex["Depth"][..., 0] >= 1e9
    # Away from the outlines the film is clear or opaque; on them (Antialias Outlines) alpha is the coverage.
    padded = np.pad(sky, 1, mode="edge")
    inner = np.ones_like(sky)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        inner &= padded[1 + dy : 25 + dy, 1 + dx : 33 + dx] == sky
    assert np.all(alpha[sky & inner] == 0.0) and np.all(alpha[~sky & inner] == 1.0)
    assert np.all((alpha >= 0.0) & (alpha <= 1.0)) and ((alpha > 0.0) & (alpha < 1.0)).sum() >= 10
    assert np.all(ex["Combined"][alpha == 0.0][:, :3] == 0.0)


@pytest.mark.parametrize(("crop", "naive"), [(True, True), (False, False)])
def test_border_render_matches_the_same_pixels_of_a_full_render(tmp_path, crop, naive):
    """A border (a tile of a frame split across a farm) traces a margin of 32 pixels around it
    (scene/camera.py: margin_window), so its pixels equal the full frame's within float32 rounding of the
    camera rays (1e-5): the light filter, the outlines' antialiasing and, in pyramid mode, every level's
    decisions see what they see in the full frame. The frame is large enough that the margin is not the
    whole frame."""
    settings = {"naive": naive}
    size = {"resolution_x": 192, "resolution_y": 144}
    _, full = render(tmp_path, "full.exr", settings=settings, render=size)
    border = {**size, "use_border": True, "use_crop_to_border": crop, "border_min_x": 0.25,
              "border_max_x": 0.75, "border_min_y": 0.125, "border_max_y": 0.5}
    _, part = render(tmp_path, "part.exr", settings=settings, render=border)
    a, b = read_exr(full), read_exr(part)
    # Blender's border: x from int(0.25*192)=48 to 144, y (bottom-up) from 18 to 72, i.e. rows 72..126
    # top-down.
    rows, cols = slice(144 - 72, 144 - 18), slice(48, 144)
    for name in ("Combined", "Pyramid Level", "Sample Mask"):
        window = a[name][rows, cols]
        if crop:
            assert b[name].shape == (54, 96, a[name].shape[2])
            got = b[name]
        else:
            assert b[name].shape == a[name].shape
            got = b[name][rows, cols]
        assert np.abs(got - window).max() < 1e-5, name
    if not naive:  # a pyramid render, with samples on more than one level
        assert 0.0 < b["Sample Mask"].mean() < 0.9 and len(np.unique(b["Pyramid Level"])) > 1


def test_animation_writes_each_frame_and_keeps_unchanged_meshes(tmp_path):
    spec = {"animation": True, "frames": [1, 3], "edit": "animate", "out": str(tmp_path / "frame_")}
    result = run_script("engine_render.py", json.dumps(spec))
    assert result["error"] is None
    files = [f for f in result["files"] if f.startswith("frame_")]
    assert files == ["frame_0001.exr", "frame_0002.exr", "frame_0003.exr"]
    frames = [read_exr(tmp_path / f) for f in files]
    assert not np.array_equal(frames[0]["Combined"], frames[2]["Combined"])  # the cube moved
    assert frames[0]["_meta"]["Pyramid bvh"] == "full"
    assert frames[0]["_meta"]["Pyramid primary"] == "raster"  # ~1000 triangles for 3072 pixels
    assert frames[0]["_meta"]["Pyramid reused frame"] == "no"
    for f in frames[1:]:
        # Every mesh is the same as last frame: nothing re-exported, only the BVH's top level rebuilt.
        assert int(f["_meta"]["Pyramid reused meshes"]) == 3
        assert f["_meta"]["Pyramid bvh"] == "tlas"
        # and the samples of the last frame lend their indirect light (the moved cube's surroundings aside)
        assert f["_meta"]["Pyramid reused frame"] == "yes"


@pytest.mark.parametrize("checks", [2, 5, 6])
def test_cancelled_render_writes_no_file(tmp_path, checks):
    """Esc after the export (2), before the pyramid (5) or between its first two levels (6)."""
    result, out = render(tmp_path, cancel_after=checks)
    assert result["error"] is not None and "cancelled" in result["error"]
    assert not out.exists()
    assert result["scene_unchanged"]


def test_missing_moderngl_is_a_clear_error_in_blender(tmp_path):
    result, out = render(tmp_path, gl="missing")
    assert result["returncode"] == 0  # Blender itself carries on
    assert "moderngl" in result["error"] and "not installed" in result["error"]
    assert not out.exists()


def test_without_numpy_the_engine_registers_and_a_render_names_what_is_missing():
    """A Linux distribution's Blender without its numpy package (Debian: python3-numpy): registration, the
    engine list and the panels must not depend on numpy; a render fails with a sentence naming it."""
    result = run_script("without_numpy.py")
    assert result["enabled"] and result["engine_selectable"] and result["disabled"]
    assert "RENDER_PT_pyramid" in result["panels"] and "VIEW3D_PT_pyramid" in result["panels"]
    assert result["render_error"] is not None and "numpy" in result["render_error"]
    assert "python3-numpy" in result["render_error"]
    assert not result["numpy_loaded"] and not result["numpy_loaded_at_end"]
    assert result["operators_poll"] == {"error_map": False, "export_maps": False, "sweep": False}


def test_gl_context_that_cannot_be_created_is_a_clear_error(tmp_path):
    out = tmp_path / "out.exr"
    result = run_script("engine_render.py", json.dumps({"out": str(out)}),
                        env={"PYRAMID_GL_BACKEND": "no-such-backend"})
    assert "cannot create a headless OpenGL" in result["error"]
    assert not out.exists()


@pytest.mark.parametrize("edit, message", [
    ("no_camera", "no camera"),  # Blender itself refuses before the engine runs
])
def test_bad_scenes_are_reported_not_crashed(tmp_path, edit, message):
    result, out = render(tmp_path, edit=edit)
    assert result["returncode"] == 0
    assert message in result["error"]
    assert not out.exists()
    assert result["scene_unchanged"]


def test_one_broken_object_costs_only_itself(tmp_path):
    """An object moved to 1e20 is left out with a warning that names it, and the rest renders as if it were
    hidden: every pass within 1e-4 (the two renders find their surfaces differently, traced against
    rasterised, and trace their shadow and AO rays through different BVHs, one instance fewer; differences
    up to 5e-5 were seen); a vertex at infinity (3.4e38, as Blender stores it) costs only the triangles that
    use it, with a warning."""
    far, far_out = render(tmp_path, "far.exr", edit="huge")
    assert far["error"] is None and far_out.exists(), far["output"][-2000:]
    assert "lie too far from the camera" in far["output"] and "Cube" in far["output"]
    hidden, hidden_out = render(tmp_path, "hidden.exr", edit="hide_cube")
    a, b = read_exr(far_out), read_exr(hidden_out)
    assert "Cube" in a["_meta"]["Pyramid warnings"] and "Pyramid warnings" not in b["_meta"]
    for name in ("Combined", "Albedo", "Depth"):
        assert np.abs(a[name] - b[name]).max() <= 1e-4, name
    inf, inf_out = render(tmp_path, "inf.exr", edit="infinite_vertex")
    assert inf["error"] is None and inf_out.exists(), inf["output"][-2000:]
    assert "have a vertex at infinity" in inf["output"] and "Sphere" in inf["output"]
    c = read_exr(inf_out)
    assert np.isfinite(c["Combined"]).all()
    whole = read_exr(render(tmp_path, "whole.exr")[1])
    changed = (np.abs(c["Combined"] - whole["Combined"]).max(axis=-1) > 1e-3).mean()
    assert changed < 0.05  # the triangles around one vertex of the sphere, and their shadow


def test_empty_scene_renders_the_world(tmp_path):
    result, out = render(tmp_path, edit="empty")
    assert result["error"] is None
    ex = read_exr(out)
    world = np.array([0.05, 0.06, 0.08], np.float32)
    assert np.allclose(ex["Combined"][..., :3], world, atol=1e-6)


def test_nan_vertex_is_dropped_and_the_rest_renders(tmp_path):
    # No indirect light (a bounce or occlusion ray from anywhere may see the cube), no light filter (it carries
    # a difference up to 14 pixels along a surface).
    settings = {"naive": True, "indirect": "none", "sample_pattern": "shared"}
    _, ref = render(tmp_path, "ref.exr", settings=settings)
    result, out = render(tmp_path, settings=settings, edit="nan_vertex")
    assert result["error"] is None
    a, b = read_exr(ref)["Combined"], read_exr(out)["Combined"]
    assert np.isfinite(b).all()
    # Only pixels that saw the cube or its shadow (3 of its 12 triangles use the NaN vertex) differ by more
    # than 0.01 (measured 6.9% of them); the rough ground's reflection of the cube, blurred as far as its lobe
    # spreads it, carries smaller differences farther (31% differ at all, 18% by more than 0.001).
    diff = np.abs(a - b).max(-1)
    assert diff.max() > 0.01 and (diff > 0.01).mean() < 0.1


def test_hidden_in_render_objects_are_skipped(tmp_path):
    _, ref = render(tmp_path, "ref.exr", settings={"naive": True})
    _, out = render(tmp_path, settings={"naive": True}, edit="hide_sphere")
    a, b = read_exr(ref)["Albedo"], read_exr(out)["Albedo"]
    red = (a[..., 0] > 0.7) & (a[..., 1] < 0.2)
    assert red.sum() > 50 and not ((b[..., 0] > 0.7) & (b[..., 1] < 0.2)).any()


@pytest.mark.parametrize("size", [(1, 1), (7, 3)])
def test_tiny_outputs_render(tmp_path, size):
    # Blender's resolution fields start at 4 pixels; 25% of them gives the tiny outputs.
    result, out = render(tmp_path, size=[4 * size[0], 4 * size[1]], render={"resolution_percentage": 25})
    assert result["error"] is None
    ex = read_exr(out)
    assert ex["Combined"].shape == (size[1], size[0], 4) and np.isfinite(ex["Combined"]).all()


def test_alpha_zero_material_is_a_hole(tmp_path):
    _, out = render(tmp_path, settings={"naive": True}, edit="alpha_hole")
    albedo = read_exr(out)["Albedo"]
    assert not ((albedo[..., 0] > 0.7) & (albedo[..., 1] < 0.2)).any()  # the red sphere is gone


def test_image_texture_reaches_the_albedo_pass(tmp_path):
    """A 2x2 texture with closest interpolation: every ground pixel's albedo is one of its 4 colours
    (exactly: pure primaries and white survive the sRGB decode unchanged)."""
    _, out = render(tmp_path, settings={"naive": True}, edit="texture")
    albedo = read_exr(out)["Albedo"].reshape(-1, 3)
    colours = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], np.float32)
    ground = np.isin(albedo, [0.0, 1.0]).all(-1) & (albedo.sum(-1) > 0)
    assert ground.mean() > 0.3
    seen = {tuple(c) for c in albedo[ground].tolist()}
    assert seen <= {tuple(c) for c in colours.tolist()} and len(seen) == 4


def test_8k_output_renders(tmp_path):
    """7680x4320 through the engine at a cheap setting (no shadows or indirect light, coarse start, high
    threshold): the Albedo/Depth image holds more than one storage buffer could (128 MiB on llvmpipe). An
    8-bit PNG keeps the file small; its pixels are checked against the scene's layout (sky above, lit
    ground below) and the engine's stamp."""
    import OpenImageIO as oiio

    settings = {"indirect": "none", "shadows": False, "start": "16", "threshold": 4.0, "light_samples": 1}
    result, out = render(tmp_path, "out.png", size=[7680, 4320], settings=settings,
                         image_settings={"file_format": "PNG", "color_depth": "8", "color_mode": "RGB",
                                         "compression": 10})
    assert result["error"] is None and result["operator"] == ["FINISHED"], result["output"]
    inp = oiio.ImageInput.open(str(out))
    spec = inp.spec()
    img = np.asarray(inp.read_image(0, 0, 0, 3, "uint8"))
    meta = {a.name: a.value for a in spec.extra_attribs}
    inp.close()
    assert img.shape == (4320, 7680, 3)
    spp = float(meta["Pyramid spp"])
    assert 0.0 < spp < 0.5  # the pyramid, not one sample per pixel
    # The sky above the cube (top right): the world colour (0.05, 0.06, 0.08) through the view transform,
    # one dark blue-grey throughout (8-bit rounding aside).
    sky = img[:400, 5600:].reshape(-1, 3).astype(int)
    assert np.ptp(sky, axis=0).max() <= 2 and sky[0, 2] > sky[0, 0]
    assert img[-200:].mean() > sky.mean() + 40  # the sunlit ground
    r, g, b = (img[..., k].astype(int) for k in range(3))
    assert ((r > g + 50) & (r > b + 50)).mean() > 0.1  # the red sphere
    assert ((b > r + 50) & (b > g + 50)).mean() > 0.05  # the blue cube


def test_settings_are_saved_in_the_blend(tmp_path):
    r = run_script("settings_roundtrip.py", str(tmp_path / "settings.blend"))
    assert r["fresh"] != r["set"]  # a new file has the defaults
    for key, value in r["set"].items():
        assert r["loaded"][key] == pytest.approx(value) if isinstance(value, float) else r["loaded"][key] == value


def test_final_renders_decorrelate_and_the_viewport_keeps_the_shared_pattern(tmp_path):
    """A new file's defaults: final renders take decorrelated rays through the light filter, the viewport
    the shared pattern (it needs fewer samples for the same error and no filter pass)."""
    r = run_script("settings_roundtrip.py", str(tmp_path / "settings.blend"))
    assert r["fresh"]["sample_pattern"] == "per_pixel" and r["fresh"]["viewport_sample_pattern"] == "shared"
    from types import SimpleNamespace

    from pyramid.engine.options import RenderOptions

    s = SimpleNamespace(**RenderOptions().__dict__)
    s.__dict__.update(preset="default", start="4", metric="P3", stencil="8", guide=True,
                      sample_pattern="per_pixel", viewport_sample_pattern="shared")
    assert RenderOptions.from_settings(s).pattern == "per_pixel"
    assert RenderOptions.from_settings(s, viewport=True).pattern == "shared"


def test_target_spp_mode_finds_the_threshold(tmp_path):
    _, out = render(tmp_path, settings={"mode": "target_spp", "target_spp": 0.4})
    meta = read_exr(out)["_meta"]
    assert meta["Pyramid mode"] == "target_spp"
    assert abs(float(meta["Pyramid spp"]) - 0.4) <= 0.02  # the solver's tolerance (0.01) plus the step size
