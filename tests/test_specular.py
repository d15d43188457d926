"""The specular layer's albedo table (core/specular.py, gpu_shaders/specular_table.glsl) and the functions
that read it (gpu_shaders/specular.glsl and its numpy twin in samplers/scene_reference.py).

Tolerances: the quadrature against an independent one 5e-4 absolute (they agree to 3e-4 or better at their
resolutions); GLSL against numpy 2e-6 (float32, the same arithmetic); energy conservation 2e-3."""

from __future__ import annotations

import numpy as np
import pytest

from pyramid.core import specular
from pyramid.gpu.shaders import compute_program
from pyramid.samplers import scene_reference as ref


def test_the_glsl_table_is_what_the_module_computes():
    table, e_avg = specular.compute_table()
    held, held_avg, blend = specular.read_table()
    assert np.allclose(held, table, rtol=1e-6, atol=1e-9)
    assert np.allclose(held_avg, e_avg, rtol=1e-6, atol=1e-9)
    assert blend == pytest.approx(specular.fresnel_blend_mean(), rel=1e-6)
    assert specular.TABLE_PATH.read_text() == specular.glsl_source(table, e_avg, specular.fresnel_blend_mean())


def _hemisphere_albedo(roughness, mu, fresnel, n=1024):
    """The lobe's albedo by uniform quadrature over the directions of the light (not the half-vectors)."""
    a = roughness * roughness
    u = (np.arange(n) + 0.5) / n
    cos_l, u2 = np.meshgrid(u, u, indexing="ij")
    sin_l, phi = np.sqrt(1 - cos_l * cos_l), 2 * np.pi * u2
    light = np.stack([sin_l * np.cos(phi), sin_l * np.sin(phi), cos_l], -1)
    view = np.array([np.sqrt(1 - mu * mu), 0, mu])
    h = light + view
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    d = a * a / (np.pi * (h[..., 2] ** 2 * (a * a - 1) + 1) ** 2)
    g = 1 / (1 + specular._smith_lambda(mu, a) + specular._smith_lambda(cos_l, a))
    brdf = fresnel(h @ view) * d * g / (4 * mu * cos_l)
    return float(np.mean(brdf * cos_l) * 2 * np.pi)


@pytest.mark.parametrize("roughness, mu", [(0.5, 0.2), (0.5, 0.8), (0.9, 0.1), (0.9, 0.6), (0.3, 0.5)])
def test_split_sums_match_an_independent_quadrature(roughness, mu):
    got = specular.split_sum(roughness, np.array([mu]))[0]
    f0 = 0.04
    real = lambda c: f0 + (1 - f0) * specular._fresnel_blend(c)  # noqa: E731
    schlick = lambda c: f0 + (1 - f0) * (1 - c) ** 5  # noqa: E731
    assert f0 * got[0] + got[1] == pytest.approx(_hemisphere_albedo(roughness, mu, real), abs=5e-4)
    assert f0 * got[2] + got[3] == pytest.approx(_hemisphere_albedo(roughness, mu, schlick), abs=5e-4)
    white = _hemisphere_albedo(roughness, mu, np.ones_like)
    assert got[2] + got[3] == pytest.approx(white, abs=5e-4)


def test_hard_cases_of_the_table():
    table, e_avg, blend = specular.read_table()
    assert (table >= 0).all() and (table[..., 2:].sum(-1) <= 1 + 1e-5).all()
    # A sharp lobe seen head-on reflects f0 (G = 1, Fresnel at normal incidence); a mirror's Schlick terms
    # at view cosine mu are 1 - (1 - mu)^5 and (1 - mu)^5.
    assert table[0, -1, 0] + table[0, -1, 1] == pytest.approx(1, abs=1e-3)
    mu = 20 / 31
    assert table[0, 20, 3] == pytest.approx((1 - mu) ** 5, abs=1e-3)
    # Rough lobes lose light to single scattering, the more the rougher; a smooth one loses none.
    assert e_avg[0] == pytest.approx(1, abs=1e-4) and np.all(np.diff(e_avg) <= 1e-6) and e_avg[-1] < 0.5
    # The mean Fresnel of glass (IOR 1.5) over the hemisphere is 9.2%.
    assert 0.04 + 0.96 * blend == pytest.approx(0.0918, abs=5e-4)


def test_a_white_metal_conserves_energy_with_multiple_scattering():
    grid = np.linspace(0, 1, 17, dtype=np.float32)
    r, mu = (a.ravel() for a in np.meshgrid(grid, np.maximum(grid, 0.05), indexing="ij"))
    ab = ref.env_brdf(r, mu)
    white = ref.layer_reflectance(ab, r, np.ones((len(r), 3), np.float32), np.ones(len(r), np.float32),
                                  np.full(len(r), 0.04, np.float32))
    assert np.allclose(white, 1, atol=2e-3)
    # Without the gain a rough white metal loses what single scattering loses.
    assert (ab[:, 2] + ab[:, 3]).min() < 0.5


SHADER = """#version 430
layout(local_size_x = 64) in;
#include "specular.glsl"
layout(std430, binding = 0) readonly buffer Inputs { vec4 inputs[]; };  // roughness, nv, specular, metallic
layout(std430, binding = 1) writeonly buffer Outputs { vec4 outputs[]; };  // layer rgb, diffuse layer
uniform vec3 base;
void main() {
    uint i = gl_GlobalInvocationID.x;
    vec4 x = inputs[i];
    outputs[i] = vec4(layer_reflectance(env_brdf(x.x, x.y), x.x, base, x.w, x.z),
                      diffuse_layer(x.x, x.y, x.z));
}
"""


def test_glsl_and_numpy_read_the_table_alike(gl):
    rng = np.random.default_rng(5)
    n = 64 * 32
    x = np.stack([rng.random(n), rng.random(n), rng.choice([0.0, 0.02, 0.04, 0.08], n), rng.random(n)], -1)
    x[:64, 0] = np.linspace(0, 1, 64)  # the table's edges and points exactly
    x[64:128, 1] = np.linspace(0, 1, 64)
    x = x.astype(np.float32)
    base = np.array([0.9, 0.6, 0.2], np.float32)
    prog = compute_program(gl, "main.glsl", virtual={"main.glsl": SHADER})
    prog["base"].value = tuple(base)
    inputs, outputs = gl.buffer(x.tobytes()), gl.buffer(reserve=n * 16)
    inputs.bind_to_storage_buffer(0)
    outputs.bind_to_storage_buffer(1)
    prog.run(n // 64)
    got = np.frombuffer(outputs.read(), np.float32).reshape(n, 4)
    ab = ref.env_brdf(x[:, 0], x[:, 1])
    want = ref.layer_reflectance(ab, x[:, 0], np.broadcast_to(base, (n, 3)), x[:, 3], x[:, 2])
    assert np.allclose(got[:, :3], want, atol=2e-6, rtol=2e-6)
    assert np.allclose(got[:, 3], ref.diffuse_layer(x[:, 0], x[:, 1], x[:, 2]), atol=2e-6, rtol=2e-6)
    inputs.release()
    outputs.release()
    prog.release()
