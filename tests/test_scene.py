"""Export from real Blender scenes (bpy in a subprocess): every geometry kind, instances with their
matrices and shared meshes, materials and textures, lights in Blender's units, and the camera against
Blender's own projection (bpy_extras.world_to_camera_view)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from blender_harness import ROOT, new_home, run_script

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def home():
    # The export runs from the working tree (pyramid.scene.export): no installed extension needed.
    return new_home(f"export-{id(object())}")


def probe(kind, home):
    return run_script("export_probe.py", kind, home=home, env={"PYTHONPATH": str(ROOT.parent)})


def test_every_object_that_evaluates_to_a_mesh_is_exported(home):
    r = probe("kinds", home)
    tris = [m["triangles"] for m in r["meshes"]]
    # In creation order: the subdivided cube (2 levels: 6 faces x 16 quads x 2 triangles), the bevelled
    # curve, the text, the NURBS surface and the metaball; the empty has no geometry.
    assert len(tris) == 5 and tris[0] == 192
    assert all(n > 0 for n in tris)
    assert [m["name"] for m in r["meshes"]][1:4] == ["BézierCircle", "Text", "SurfSphere"]
    assert len(r["instance_mesh"]) == 5


def test_instances_share_meshes_and_carry_their_matrices(home):
    r = probe("instances", home)
    names = r["mesh_names"]
    counts = {name: 0 for name in names}
    for i in r["instance_mesh"]:
        counts[names[i]] += 1
    # 16 geometry-nodes instances (a 3-cut grid has 4 x 4 points) of one ico sphere mesh, read once.
    assert counts["Mesh"] == 16
    # The monkey: the object itself plus 7 particle instances, one shared mesh.
    assert counts["Suzanne"] == 8
    # The collection instance: empty matrix times the object's own matrix.
    k = names.index("CubeMesh")
    got = np.array(r["instance_matrix"])[np.array(r["instance_mesh"]) == k]
    assert got.shape == (1, 4, 4)
    assert np.allclose(got[0], np.array(r["expected_ci_matrix"]), atol=1e-6)


def test_materials_textures_and_fallbacks(home):
    r = probe("materials", home)
    mats = {m["name"]: m for m in r["materials"]}
    tex = mats["Tex"]
    assert tex["source"] == "principled" and tex["texture"] == 0
    assert tex["metallic"] == pytest.approx(0.25) and tex["roughness"] == pytest.approx(0.75)
    glow = mats["Glow"]
    assert glow["emission"] == pytest.approx((4.0, 2.0, 1.0))
    assert glow["alpha"] == pytest.approx(0.3) and glow["base_color"] == pytest.approx((0.1, 0.2, 0.3))
    held = mats["Held"]  # a Holdout: not modelled, so the viewport display colour
    assert held["source"] == "viewport" and held["base_color"] == pytest.approx((0.2, 0.9, 0.4))
    # Two faces (4 triangles) per material, in slot order (Mapped has no face).
    assert r["meshes"][0]["materials"] == [0, 1, 2, 3]
    # Whatever is not evaluated is named once, with the material, the node and what stands in for it.
    warnings = r["warnings"]
    assert len(warnings) == len(set(warnings))
    assert ("material 'Held': its surface shader 'Holdout' (Holdout) is not evaluated; the material's "
            "viewport display colour is used") in warnings
    assert any(w.startswith("material 'Mixed': 'Principled BSDF' (BsdfPrincipled) input 'Base Color' comes "
                            "from 'Noise Texture' (TexNoise)") for w in warnings), warnings
    assert any(w.startswith("material 'Mixed'") and "'Normal' is linked and not evaluated" in w for w in warnings)
    assert any(w.startswith("material 'Mapped'") and "'Mapping' (Mapping) input 'Vector' is not linked" in w
               for w in warnings), warnings
    assert not any("'Tex'" in w or "'Glow'" in w for w in warnings), warnings  # those are evaluated
    # A byte image in sRGB (what bpy.data.images.new makes): stored values are display-encoded, and the
    # export keeps them so (8-bit storage, hence the tolerance), flagged for the lookup to decode after it
    # interpolates, as Cycles does; alpha is kept.
    px = np.array(r["texture"])
    assert px.shape == (2, 4, 4) and r["texture_srgb"]
    assert np.allclose(px[0, :, 0], [0.0, 0.5, 1.0, 0.25], atol=1 / 255)
    assert np.allclose(px[..., 3], 0.5, atol=1 / 255)
    assert r["world"] == pytest.approx([0.4, 0.6, 0.8])


def test_lights_in_blender_power_units(home):
    r = probe("lights", home)
    by_type = {lt["type"]: lt for lt in r["lights"]}
    colour = np.array([1.0, 0.5, 0.25])
    point = by_type[0]
    assert np.allclose(point["intensity"], colour * 100.0 / (4 * math.pi))
    assert point["radius"] == pytest.approx(0.25)
    sun = by_type[1]
    assert np.allclose(sun["intensity"], colour * 3.0) and sun["radius"] == pytest.approx(0.05)
    spot = by_type[2]
    assert spot["spot_cos"] == pytest.approx(math.cos(math.radians(30)))
    assert spot["spot_smooth"] == pytest.approx((1 - math.cos(math.radians(30))) * 0.2)
    area = by_type[3]
    # 2 m x 0.5 m, scaled 3x along X: 6 m x 0.5 m = 3 m^2; radiance P / (pi A).
    assert np.allclose(area["intensity"], colour * 200.0 / (math.pi * 3.0))
    assert np.linalg.norm(area["axis_u"]) == pytest.approx(3.0)
    assert np.linalg.norm(area["axis_v"]) == pytest.approx(0.25)
    for lt in r["lights"]:
        assert np.allclose(lt["position"], [1.0, 2.0, 3.0])


def test_camera_rays_hit_what_blender_projects_there(home):
    """A world point projected by Blender to (x, y) lies on the engine's ray through (x, y): relative
    distance below 1e-5 (float32 rays), for perspective, sensor fit, shift, orthographic and clipping."""
    r = probe("camera", home)
    assert len(r["cameras"]) == 4
    for c in r["cameras"]:
        assert c["max_rel_error"] < 1e-5, c


def test_numpy_triangulation_is_blenders(home):
    """Quads split in numpy exactly as Blender's loop triangles (same triangles, same order, same UVs);
    n-gons take Blender's own triangulation."""
    r = probe("triangulation", home)
    for name in ("Suzanne", "Circle"):
        assert r[name]["same_triangles"] and r[name]["same_uv"], name
    assert r["Suzanne"]["triangles"] == 968 and r["Circle"]["triangles"] == 5


def test_image_pixels_are_read_once_while_the_file_is_unchanged(home):
    """With an ExportCache (animations, the viewport), a file image's pixels are reused between exports; a
    resized image is read again, and one with unsaved changes (painted) is read at every export."""
    r = probe("texture_cache", home)
    assert r["source"] == "FILE"
    assert r["same"] == [True, False, False, False]  # again: reused; scaled, painted, painted again: read
    assert r["equal_again"]
    assert r["shapes"][0] == [2, 4, 4] and r["shapes"][2] == [4, 8, 4]
    # an sRGB byte image, kept as stored (decoded after the lookup interpolates, as Cycles does)
    assert r["dirty"] and r["srgb"] and r["painted_value"] == pytest.approx(0.5, abs=1 / 255)
    # The cache holds the file images the last export used, no more: a painted image is not kept.
    assert r["cached_after_again"] == ["Stone"] and r["cached_at_end"] == []


def test_environment_world_is_looked_up_as_cycles_does(home):
    """The camera sees an Environment Texture behind a rotating Mapping node where Cycles does: equirect and
    mirror ball against Cycles' own render of the same world (rays through pixel centres). Tolerance: mean
    absolute difference below 0.01, 95% of values within 0.03 (values 0 to 1.5; measured 0.0025 and 0.0032:
    bilinear lookups at slightly different points in Cycles); the image is asymmetric in u and v, so a
    mirrored mapping differs by 0.19 to 0.32."""
    r = probe("environment", home)
    for projection in ("EQUIRECTANGULAR", "MIRROR_BALL"):
        case = r[projection]
        assert case["source"] == "environment" and not case["warnings"], case["warnings"]
        cyc, pyr = np.array(case["cycles"]), np.array(case["pyramid"])
        assert cyc.std() > 0.1  # the world varies across the view
        diff = np.abs(cyc - pyr)
        assert diff.mean() < 0.01 and np.quantile(diff, 0.95) < 0.03, (projection, diff.mean())


def test_world_export_reads_the_mapping_and_names_what_it_replaces(home):
    """A mirror-ball Environment Texture behind a TEXTURE-type Mapping node is read with that node's
    direction matrix (the inverse of its rotation and scale) and the Background strength; its Window
    coordinates, a Sky Texture and a missing image are named in the warnings, once each."""
    from pyramid.scene.materials import mapping_direction_matrix

    r = probe("world_notes", home)
    w = r["window"]
    assert w["source"] == "environment" and w["projection"] == "MIRROR_BALL" and w["color"] == [2.0, 2.0, 2.0]
    np.testing.assert_allclose(w["matrix"], mapping_direction_matrix("TEXTURE", (0, 0, 0.5), (1, 2, 1)), atol=1e-6)
    assert any("'Window'" in m and "view direction is used" in m for m in w["warnings"]), w["warnings"]
    assert r["sky"]["source"] == "viewport"
    assert any("Sky Texture" in m for m in r["sky"]["warnings"]), r["sky"]["warnings"]
    assert r["no_image"]["source"] == "viewport"
    assert any("has no image" in m for m in r["no_image"]["warnings"]), r["no_image"]["warnings"]


def test_a_sky_texture_lights_and_shows_as_in_cycles(home):
    """A single-scattering Sky Texture (Nishita in 4.x) becomes an environment image and a sun light (scene/sky.py),
    computed once for the same settings (through the export cache). Against Cycles' render of the same view (16
    samples, rays through pixel centres): the sky's pixels (the brightest 1%, around the sun disc, left out) within
    3% in the median and 90% of them within 8% (measured 0.4% and 1.3%); the white diffuse ground lit by the sun and
    the sky within 5% in the mean per channel (measured 0.7 to 1.8%: the sun within 0.1% where measured alone, the
    sky's irradiance map a few percent bright, blurred over the horizon). Blender 5's Multiple Scattering sky is
    rendered as this one and named in the warnings. A Preetham sky (no disc, no sun light) within 1% in the median
    and 90% of its pixels within 3% (measured 0.2% and 1.5%)."""
    from pyramid.scene.sky import Sky

    r = probe("sky", home)
    assert r["source"] == "sky" and not r["warnings"], r["warnings"]
    assert r["cached"]
    (sun,) = r["lights"]
    expected = Sky(sun_elevation=math.radians(12.0), sun_rotation=math.radians(25.0)).sun_direction
    np.testing.assert_allclose(sun["direction"], -expected, atol=1e-6)
    assert sun["radius"] == pytest.approx(0.5 * math.radians(0.545), rel=1e-3)
    cyc, pyr = np.array(r["cycles"]), np.array(r["pyramid"])
    up = np.zeros(cyc.shape[:2], bool)
    up[cyc.shape[0] // 2 + 4:] = True  # rows well above the horizon (rows bottom to top)
    lum = cyc.sum(-1)
    sky = up & (lum < np.quantile(lum[up], 0.99))
    ratio = pyr[sky] / np.maximum(cyc[sky], 1e-6)
    assert np.all(np.abs(np.median(ratio, 0) - 1) < 0.03), np.median(ratio, 0)
    assert np.quantile(np.abs(ratio - 1).max(1), 0.9) < 0.08
    low = np.zeros_like(up)
    low[: cyc.shape[0] // 3] = True  # the ground
    np.testing.assert_allclose(pyr[low].mean(0), cyc[low].mean(0), rtol=0.05)
    if "multiple" in r:
        assert r["multiple"]["source"] == "sky"
        assert any("Multiple Scattering" in m for m in r["multiple"]["warnings"]), r["multiple"]["warnings"]
    p = r["preetham"]
    assert p["source"] == "sky" and not p["warnings"] and p["lights"] == 0, p["warnings"]
    cyc, pyr = np.array(p["cycles"]), np.array(p["pyramid"])
    ratio = pyr[up] / np.maximum(cyc[up], 1e-6)
    assert np.all(np.abs(np.median(ratio, 0) - 1) < 0.01), np.median(ratio, 0)
    assert np.quantile(np.abs(ratio - 1).max(1), 0.9) < 0.03


def test_node_groups_reroutes_muted_nodes_and_constant_nodes_are_followed(home):
    """A Principled BSDF two groups deep, its inputs reached through group inputs, a reroute and a muted
    Invert (which passes its colour through), reads the values built outside: Base Color = Combine Color
    (0.5, 1, 0.25) multiplied by Invert (0.2, 0.2, 0.6) = (0.4, 0.8, 0.1); Roughness = Math 0.3 x 2;
    Metallic = a Color Ramp at 0.25, read as a float (grey 0.25). The second material's Base Color is an
    Image Texture behind a UV Map node, through the same groups. Nothing needs a warning."""
    r = probe("node_graphs", home)
    mats = {m["name"]: m for m in r["materials"]}
    c = mats["Computed"]
    assert c["source"] == "principled" and c["texture"] == -1
    assert c["base_color"] == pytest.approx((0.4, 0.8, 0.1), abs=1e-6)
    assert c["roughness"] == pytest.approx(0.6) and c["metallic"] == pytest.approx(0.25, abs=1e-3)
    im = mats["Imaged"]
    assert im["source"] == "principled" and im["texture"] == 0 and im["base_color"] == pytest.approx((1, 1, 1))
    assert im["roughness"] == pytest.approx(0.6)
    assert r["warnings"] == [], r["warnings"]


def test_mix_add_and_other_shaders_become_one_surface_and_what_is_left_out_is_named(home):
    """Surfaces built from shaders other than one Principled BSDF (tests/blender_scripts/export_probe.py,
    "shaders"): a Mix Shader at 0.25 from a red Diffuse to a blue Glossy at roughness 0.2 blends them by
    weight: base (0.75, 0, 0.25), metallic 0.25, roughness 0.75 x 1 + 0.25 x 0.2 = 0.8; an image's alpha
    between Transparent and a Principled BSDF of that image is the image's alpha cut-out; Glass transmits
    (share 1, its IOR, opaque to the clip); Add Shader of a green Diffuse and a white Emission of strength 3
    is that surface glowing 3;
    a Fresnel factor from a Diffuse to a Glossy is the diffuse colour with the glossy roughness; Mix at 0.75
    onto Transparent covers 0.75; Sheen is read as diffuse of its colour; a Holdout in a Mix is left out.
    A Principled BSDF transmits as Glass does, by its share under the metallic layer: weight 1 share 1,
    weight 0.3 share 0.3, under metallic 1 no share at all; all of them opaque (alpha 1), and nothing said
    of smooth ones. The dielectric's F0 follows Cycles: ((IOR - 1) / (IOR + 1))^2 times 2 x
    Specular IOR Level (0.04 at the defaults, 0.0201 for IOR 1.33, 0 and 0.08 at levels 0 and 1); a Diffuse
    BSDF has none, a Fresnel mix takes its node's IOR (1.33 here), a mix blends it; a Specular Tint
    scales it by its luminance (named), and a sheen that a Principled BSDF turns on is named. A coat over
    a dielectric is read as its specular lobe (F0 w c + (1 - w c) F0 and the coat's roughness, as Cycles
    adds the coat's reflectance), over a metal left out. What is approximated or left out is named, per
    material and node."""
    r = probe("shaders", home)
    mats = {m["name"]: m for m in r["materials"]}
    mc = mats["MixConst"]
    assert mc["base_color"] == pytest.approx((0.75, 0.0, 0.25), abs=1e-6)
    assert mc["metallic"] == pytest.approx(0.25) and mc["roughness"] == pytest.approx(0.8, abs=1e-6)
    cut = mats["Cutout"]
    assert cut["texture"] == 0 and cut["alpha_from_texture"] and cut["alpha"] == 1.0
    glass = mats["Glass"]
    assert glass["alpha"] == 1.0 and glass["source"] == "glass" and glass["transmission"] == 1.0
    assert 1.4 < glass["ior"] < 1.6
    assert glass["specular"] == pytest.approx(((glass["ior"] - 1) / (glass["ior"] + 1)) ** 2)
    glow = mats["Glow"]
    assert glow["base_color"] == pytest.approx((0.0, 1.0, 0.0)) and glow["emission"] == pytest.approx((3, 3, 3))
    fr = mats["Fresnel"]
    assert fr["base_color"] == pytest.approx((0.2, 0.4, 0.6), abs=1e-6) and fr["metallic"] == 0.0
    assert fr["roughness"] == pytest.approx(0.3, abs=1e-6)
    assert mats["Half"]["alpha"] == pytest.approx(0.75) and mats["Half"]["base_color"] == pytest.approx((0.5,) * 3)
    assert mats["Velvet"]["base_color"] == pytest.approx((0.3, 0.1, 0.1), abs=1e-6)
    assert mats["Holdout"]["base_color"] == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)
    said = "\n".join(r["warnings"])
    assert "material 'Glass'" not in said and "see-through" not in said
    assert "material 'Velvet': 'Sheen BSDF'" in said and "sheen is left out" in said
    assert "material 'Holdout': 'Holdout'" in said
    assert mats["Clear"]["transmission"] == pytest.approx(1.0) and mats["Clear"]["source"] == "principled"
    assert mats["Clear"]["ior"] == pytest.approx(1.5, abs=0.06)
    assert mats["Frosted"]["transmission"] == pytest.approx(0.3, abs=1e-6)
    assert mats["Plated"]["transmission"] == 0.0 and mats["Plated"]["metallic"] == pytest.approx(1.0)
    assert all(mats[name]["alpha"] == pytest.approx(1.0) for name in ("Clear", "Frosted", "Plated"))
    assert all(f"material '{name}'" not in said for name in ("Clear", "Frosted", "Plated"))
    f0 = {name: mats[name]["specular"] for name in ("Clear", "Water", "Matte", "Shiny", "Velvet", "Fresnel",
                                                    "MixConst")}
    assert f0 == pytest.approx({"Clear": 0.04, "Water": (0.33 / 2.33) ** 2, "Matte": 0.0, "Shiny": 0.08,
                                "Velvet": 0.0, "Fresnel": (0.33 / 2.33) ** 2, "MixConst": 0.25 * 0.04}, abs=1e-6)
    assert "material 'Rosy'" in said and "'Specular Tint' is read by its luminance" in said
    assert mats["Rosy"]["specular"] == pytest.approx(0.04 * (0.2126 + 0.5 * (0.7152 + 0.0722)), abs=1e-6)
    # A coat over a dielectric becomes the specular lobe (Cycles adds its reflectance w c to (1 - w c) of the
    # base's); over a metal it is left out. Both named, and the sheen.
    coated = [line for line in r["warnings"] if line.startswith("material 'Coated'")]
    c = 0.8 * 0.04
    assert mats["Coated"]["specular"] == pytest.approx(c + (1 - c) * 0.04, abs=1e-6)
    assert mats["Coated"]["roughness"] == pytest.approx(0.03, abs=1e-6)  # (Coat Roughness' default)
    assert any("'Coat Weight' is 0.8: the coat is read as the specular layer" in line for line in coated), coated
    assert any("'Sheen Weight' is 0.5; the sheen is left out" in line for line in coated), coated
    assert any("'Coat Tint' is not evaluated" in line for line in coated), coated
    assert mats["CoatedMetal"]["specular"] == pytest.approx(0.04) and mats["CoatedMetal"]["roughness"] == 0.5
    metal = [line for line in r["warnings"] if line.startswith("material 'CoatedMetal'")]
    assert any("'Coat Weight' is 1; the coat layer is left out (the base reflects far more)" in line
               for line in metal), metal
    assert all(f"material '{name}'" not in said for name in ("Water", "Matte", "Shiny"))
    # An image times a colour (Mix Multiply, or the legacy MixRGB) is the base colour times the image: at
    # factor 1 the colour, at 0.5 (1 - 0.5) + 0.5 x colour; times a colour attribute, both; a Screen is
    # not a product: named, the base colour's own value used.
    for name, base in (("Tinted", (0.5, 0.25, 1.0)), ("Faded", (0.75, 0.625, 1.0)), ("Legacy", (0.2, 0.4, 0.6))):
        assert mats[name]["texture"] == 0 and mats[name]["base_color"] == pytest.approx(base, abs=1e-6), name
    assert mats["Painted"]["texture"] == 0 and mats["Painted"]["vertex_color"] == "Col"
    assert mats["Screened"]["texture"] == 1 and "material 'Screened'" not in said  # (per texel: test below)
    for quiet in ("MixConst", "Cutout", "Glow", "Fresnel", "Half", "Tinted", "Faded", "Legacy", "Painted"):
        assert f"material '{quiet}'" not in said, said


@pytest.mark.parametrize("vector_type", ["POINT", "TEXTURE", "VECTOR"])
def test_an_image_behind_a_mapping_node_is_looked_up_where_cycles_looks_it_up(home, vector_type):
    """An 8x8 image of random colours (Closest) on a plane through a Mapping node of each type that applies
    to UVs (location, a rotation about z, a non-uniform scale), seen straight down through pixel centres:
    the Pyramid's albedo equals Cycles' Diffuse Color pass at every pixel (float32 rounding at cell edges
    allowed for 1% of them), and without the node the image differs almost everywhere (the transform is
    what made them agree). Nothing is named: the Mapping is evaluated."""
    r = run_script("export_probe.py", "uv_mapping", vector_type, home=home, env={"PYTHONPATH": str(ROOT.parent)})
    cycles, mapped, unmapped = (np.array(r[k]) for k in ("cycles", "pyramid", "unmapped"))
    assert cycles.shape == mapped.shape == (96, 96, 3)
    agree = np.abs(cycles - mapped).max(axis=-1) < 1e-3
    assert agree.mean() >= 0.99, agree.mean()
    assert (np.abs(cycles - unmapped).max(axis=-1) < 1e-3).mean() < 0.25  # (cells near the origin may coincide)
    assert r["warnings"] == [], r["warnings"]


def test_an_image_through_nodes_that_act_per_texel_is_evaluated_as_cycles_does(home):
    """An 8x8 image of random colours (Closest) into Base Color through a Hue/Saturation/Value of it times a
    Color Ramp (three stops) of its green, with a factor of one minus its blue (a Mix node whose factor is
    linked): a texture of the result per texel (scene/nodes.py texel_values), whose albedo seen straight
    down equals Cycles' Diffuse Color pass at 99% of the pixels to 1e-3 (measured: every pixel within 2e-7;
    the Color Ramp is taken from a table of Blender's own evaluation); nothing is named, and the image alone
    looks unlike it. A second export through the same cache takes the texture as it was; a changed Color
    Ramp stop makes a new one."""
    r = probe("texels", home)
    cycles, graded, plain = (np.array(r[k]) for k in ("cycles", "pyramid", "plain"))
    assert cycles.shape == graded.shape == (64, 64, 3)
    assert r["warnings"] == [] and len(r["textures"]) == 1, (r["warnings"], r["textures"])
    agree = np.abs(cycles - graded).max(axis=-1) < 1e-3
    assert agree.mean() >= 0.99, agree.mean()
    assert (np.abs(cycles - plain).max(axis=-1) < 1e-2).mean() < 0.05
    assert r["kept"] and r["renewed"]


def test_a_cut_out_mask_made_by_nodes_cuts_where_cycles_does(home):
    """An image's red channel above 0.5 (Separate Color, Math Greater Than) into Alpha, its colour into Base
    Color: one texture of both (TextureTable.add_texels_rgba), its alpha the mask of every texel, and the
    plane's coverage seen straight down on a transparent film equal to Cycles' at 99% of the pixels (texel
    edges through pixel centres may round either way; measured: every pixel, 52% of them cut); nothing is
    named."""
    r = probe("texel_alpha", home)
    assert r["warnings"] == [], r["warnings"]
    (m,) = r["materials"]
    assert m["alpha_from_texture"] and m["alpha"] == 1.0 and m["texture"] == 0
    np.testing.assert_array_equal(np.array(r["texture_alpha"]), (np.array(r["red"]) > 0.5).astype(float))
    pyr, cyc = np.array(r["pyramid_alpha"]), np.array(r["cycles_alpha"])
    assert 0.2 < (cyc < 0.5).mean() < 0.8  # the mask cuts a good part of the plane
    assert ((pyr >= 0.5) == (cyc >= 0.5)).mean() >= 0.99


def test_an_emission_colour_from_an_image_shows_and_lights_as_in_cycles(home):
    """An 8x8 image of random colours (Closest) times a colour (a Multiply node) into a black Principled
    BSDF's Emission Color at strength 3 (Material.emission_texture): seen straight down, the naive render
    equals Cycles' (not denoised) at 99% of the pixels to 1e-3 (texel edges through pixel centres may round
    either way; measured: every pixel equal), and nothing is named. Raised above a white floor, the panel
    lights it as in Cycles (direct light, 256 samples; ours 64 light samples per pixel): the floor's mean
    within 2% per channel (measured: within 0.16%; the emitters' table picks triangles by their mean of the
    image and reads the image at the point picked), where the emission's colour without the image (what
    the export read before) lights it 1.8 to 2x as brightly."""
    r = probe("emission_texture", home)
    assert r["warnings"] == [], r["warnings"]
    (m,) = r["materials"]
    assert m["emission_texture"] == 0 and m["emission"] == pytest.approx((1.5, 3.0, 6.0))
    pyr, cyc = np.array(r["pyramid"]), np.array(r["cycles"])
    assert pyr.shape == cyc.shape == (64, 64, 3)
    agree = np.abs(pyr - cyc).max(axis=-1) < 1e-3
    assert agree.mean() >= 0.99, agree.mean()
    assert cyc.max() > 3.0  # (the image's texels times up to 6)
    fp, fc, flat = (np.array(r[k]) for k in ("floor_pyramid", "floor_cycles", "floor_flat"))
    # the floor's pixels outside the panel's footprint (2 wide of a view 6 wide, 64 pixels)
    x = (np.arange(64) + 0.5) / 64 * 6.0 - 3.0
    seen = np.maximum(np.abs(x)[None, :], np.abs(x)[:, None]) > 1.1
    ours, theirs, before = (a[seen].mean(axis=0) for a in (fp, fc, flat))
    assert np.all(theirs > 0.01), theirs
    np.testing.assert_allclose(ours, theirs, rtol=0.02)
    assert np.all(before > 1.5 * theirs), (before, theirs)


def test_metallic_and_roughness_read_per_pixel_from_an_image_render_as_the_same_values_would(home):
    """An occlusion-roughness-metallic image through a Separate Color node (Green x 0.8 by a Math node into
    Roughness, Blue into Metallic) on a plane of two faces, its left texel metallic at roughness 0.4 and its
    right texel dielectric at 0.8, renders exactly as the same plane with those values as two constant
    materials, one per face: the naive render pixel for pixel and the pyramid's too (its final pass reads
    the metallic from the stored surface images), and the metallic half looks unlike the other."""
    r = probe("orm", home)
    m = r["material"]
    assert m["mr_texture"] == 0 and m["mr_channels"] == [1, 2] and m["mr_scale"] == pytest.approx([0.8, 1.0])
    assert r["warnings"] == [] and r["faces"] == 2
    for kind in ("", "_pyramid"):
        textured, constant = np.array(r["textured" + kind]), np.array(r["constant" + kind])
        assert textured.shape == (48, 64, 3)
        assert np.abs(textured - constant).max() < 1e-5, kind
    naive = np.array(r["textured"])
    assert np.abs(naive[24, 10] - naive[24, 54]).max() > 0.2  # the metallic left against the dielectric right


def test_a_tangent_space_normal_map_shades_as_in_cycles(home):
    """A Normal Map node reading an image of four tangent-space normals (flat; 30 degrees towards +u and
    towards +v; 45 degrees towards -u) on a plane scaled non-uniformly (1 x 0.25), lit by a sun alone: the
    Pyramid's naive render matches Cycles' at each texel within 0.02 (4.6% of the flat texel's 0.43: the
    engine's single specular lobe, which Cycles' Specular IOR Level 0 leaves out, is most of it), including
    the texel tilted across the squashed axis, which the scale bends nearly edge-on to the sun as Cycles
    combines the map in the object's space; without the map every texel shades alike."""
    r = probe("normal_map", home)
    cycles, mapped, flat = (np.array(r[k])[8, [8, 24, 40, 56], 0] for k in ("cycles", "pyramid", "flat"))
    assert r["warnings"] == [] and r["material"]["normal_texture"] == 0
    assert np.abs(mapped - cycles).max() < 0.02, (mapped, cycles)
    assert cycles[2] < 0.1 * cycles[0]  # the bent texel: the reference itself shows it
    assert np.ptp(flat) < 1e-6 and np.abs(flat - cycles).max() > 0.3


def test_a_udim_image_maps_each_tile_where_cycles_does(home):
    """A UDIM image of two tiles (1001 red, 1002 blue) on a plane whose uv spans u 0 to 2: each half of the
    Pyramid's naive render shows its tile's colour where Cycles does (within 0.02 of values up to 0.55:
    the engine's sun shading beside Cycles' 4 samples), from the tiles' files and, once packed, from the
    packed data alone. A tile without data is named in a warning (its uv renders transparent black)."""
    r = probe("udim", home)
    assert r["tiles"] == [1001, 1002] and "<UDIM>" in r["path"]
    assert r["warnings"] == [], r["warnings"]
    udim = [t for t in r["textures"] if t["tiles"]]
    assert len(udim) == 1 and [p[0] for p in udim[0]["tiles"]] == [1001, 1002]
    assert all(t["srgb"] for t in r["textures"] if not t["tiles"])  # each tile an sRGB byte image
    cycles, pyramid, packed = (np.array(r[k])[8] for k in ("cycles", "pyramid", "packed"))
    left, right = slice(4, 28), slice(36, 60)
    for half in (left, right):
        assert np.abs(pyramid[half] - cycles[half]).max() < 0.02, (pyramid[half].mean(0), cycles[half].mean(0))
    assert pyramid[left].mean(0)[0] > 3 * pyramid[left].mean(0)[2]  # red on the left
    assert pyramid[right].mean(0)[2] > 3 * pyramid[right].mean(0)[0]  # blue on the right
    np.testing.assert_allclose(packed, pyramid, atol=1e-6)
    assert r["packed_warnings"] == [], r["packed_warnings"]
    # A third tile without a file (1003, beyond the plane's uv): named, the other two render as before.
    np.testing.assert_allclose(np.array(r["missing"])[8], pyramid, atol=1e-6)
    said = r["missing_warnings"]
    assert [w for w in said if "UDIM image 'paint.1001.png': tile(s) 1003 " in w], said


def test_a_gltf_import_with_pbr_maps_is_read_whole(home):
    """Materials with a tinted base colour image, a metallic-roughness image and a normal map, written as
    glTF and read back by Blender's importer: the importer's node trees are read without a warning, the
    tint as the base colour, roughness (x 0.9) and metallic from the green and blue channels of one image,
    and the normal map from another."""
    r = probe("gltf_pbr", home)
    mats = {m["name"]: m for m in r["materials"]}
    assert r["warnings"] == [], r["warnings"]
    assert set(mats) == {"PbrFloor", "PbrBall", "PbrBox"}
    ball = mats["PbrBall"]
    assert ball["base_color"] == pytest.approx((0.9, 0.6, 0.4), abs=1e-6) and ball["texture"] != -1
    assert ball["mr_channels"] == [1, 2] and ball["mr_scale"] == pytest.approx([0.9, 1.0])
    assert ball["normal_texture"] not in (-1, ball["texture"], ball["mr_texture"])


def test_a_point_cloud_renders_as_spheres_where_cycles_draws_them(home):
    """A 4x4 grid turned into a point cloud by geometry nodes (Mesh to Points, radius 0.3): the export
    instances one sphere mesh per point, scaled by the radius, and the Pyramid covers the pixels Cycles'
    exact spheres cover (an icosphere of 320 triangles lies inside the sphere: 2% less coverage; pixels
    that differ 2% at most, all on the outlines)."""
    r = probe("pointcloud", home)
    assert len(r["instance_mesh"]) == 16 and [m["triangles"] for m in r["meshes"]] == [320]
    assert r["sphere_scale"] == pytest.approx([0.3] * 16, abs=1e-6) and r["warnings"] == []
    ours, cycles = np.array(r["pyramid_alpha"]), np.array(r["cycles_alpha"])
    assert cycles.mean() > 0.3
    assert ours.mean() == pytest.approx(cycles.mean(), rel=0.03)
    assert (np.abs(ours - cycles) > 0.5).mean() < 0.02


def test_hair_curves_render_as_tubes_along_cycles_curves(home):
    """A curves object of five curves of four points (Catmull-Rom, Blender's default) lying in the ground
    plane, radius 0.06, seen from above: the export is one mesh of tubes (15 segments x 4 straight pieces x
    12 triangles), and the Pyramid covers the pixels Cycles' curves cover: along the same smooth path (2% of
    pixels differ at most) and as wide within 10% (a hexagonal prism, sized to the curve's diameter on
    average, is 0.87 to 1.0 of its widest depending on the side it is seen from)."""
    r = probe("hair", home)
    assert len(r["instance_mesh"]) == 1 and [m["triangles"] for m in r["meshes"]] == [15 * 4 * 12]
    assert r["warnings"] == [] and r["meshes"][0]["normals"]
    ours, cycles = np.array(r["pyramid_alpha"]), np.array(r["cycles_alpha"])
    assert 0.05 < cycles.mean() < 0.3
    assert ours.mean() == pytest.approx(cycles.mean(), rel=0.1)
    assert (np.abs(ours - cycles) > 0.5).mean() < 0.02


def test_a_bump_from_an_image_tilts_the_normal_as_in_cycles(home):
    """A Bump node (Distance 0.5) whose Height is an image ramping from 0 to 1 across u (64 texels, linear)
    on a plane of two faces, the right one inverted, lit by a sun alone: the height's gradient on the
    surface is 0.5 x (64 / 63) x 0.5 per unit, so the normal tilts by atan 0.254 towards -x on the left and
    +x on the right. The Pyramid's shading relative to the unbumped plane is that tilt's within 0.01, and
    its naive render is Cycles' within 0.02 (the engine's specular lobe, which Cycles' Specular IOR Level 0
    leaves out); nothing is named."""
    r = probe("bump", home)
    assert r["warnings"] == []
    assert [(m["bump_distance"], m["bump_channel"]) for m in r["materials"]] == [(0.5, 4), (-0.5, 4)]
    to_sun = np.array(r["to_sun"])
    slope = 0.5 * (64 / 63) * 0.5
    cols = [8, 16, 24, 40, 48, 56]
    ours, cycles, flat = (np.array(r[k])[8, cols, 0] for k in ("pyramid", "cycles", "flat"))
    for col, got, ref, base in zip(cols, ours, cycles, flat, strict=True):
        n = np.array([-slope if col < 32 else slope, 0.0, 1.0])
        want = max(0.0, n @ to_sun / np.linalg.norm(n)) / to_sun[2]
        assert got / base == pytest.approx(want, abs=0.01), col
        assert abs(got - ref) < 0.02, col


def test_a_border_traces_a_margin_on_the_frames_coarse_lattice_within_the_frame():
    """margin_window (no Blender needed): 8 coarsest spacings on each side, the origin moved down onto the
    frame's lattice of that spacing, clipped to the frame; the whole frame is left as it is."""
    from pyramid.scene.camera import BORDER_MARGIN_SPACINGS, margin_window

    assert BORDER_MARGIN_SPACINGS * 4 == 32
    assert margin_window((0, 0, 640, 400), (640, 400), 4) == (0, 0, 640, 400)
    # inside the frame: 32 pixels each side, the origin on the 4-pixel lattice (101 - 32 = 69 -> 68)
    assert margin_window((101, 150, 200, 100), (640, 400), 4) == (68, 116, 265, 166)
    # at the frame's edges the margin is clipped (the full frame has no pixels there either)
    assert margin_window((0, 350, 620, 50), (640, 400), 4) == (0, 316, 640, 84)
    # a coarser start has a wider margin on its own lattice
    assert margin_window((300, 200, 10, 10), (640, 400), 8) == (232, 136, 142, 138)
    assert margin_window((5, 5, 1, 1), (8, 8), 4) == (0, 0, 8, 8)
