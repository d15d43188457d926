"""The specular layer's directional albedo: how much of the light from all around a GGX lobe reflects
towards the viewer, the table that gpu_shaders/specular_table.glsl holds and both render paths read
(gpu_shaders/specular.glsl: env_brdf; samplers/scene_reference.py mirrors it).

The split sum (Karis 2013) writes the albedo of a lobe with Schlick's Fresnel, F = f0 + (f90 - f0)
(1 - v.h)^5, as f0 A + f90 B: A and B depend on the roughness and the view's cosine mu alone. They are
integrated here numerically for GGX with the height-correlated Smith masking, as Cycles' Principled BSDF
shades its specular lobes, at TABLE_SIZE x TABLE_SIZE points (roughness and mu from 0 to 1, as Cycles'
own tables). A + B is the lobe's albedo without Fresnel (E), and E_avg its cosine-weighted mean over mu:
one scattering event loses 1 - E of the light, which Cycles' multiple-scattering GGX (the Principled
BSDF's default) gives back in part, scaling the lobe by 1 + F_ms (1 - E) / E with F_ms = F_avg E_avg / (1 -
F_avg (1 - E_avg)) and F_avg the lobe's mean Fresnel (specular.glsl: multiscatter_gain).

The fit the engine used before (Karis 2014, "Physically Based Shading on Mobile") is flat in mu at high
roughness: a dielectric of roughness 0.9 reflected 2.3% of a uniform sky at every angle, where Cycles
reflects 3.4% seen from 28 degrees above the surface and 7.4% from 5 degrees (a ground seen towards the
horizon), which this table gives within 0.002.

``python -m pyramid.core.specular`` rewrites the GLSL table; tests/test_specular.py checks that the file
is what this module computes.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

TABLE_SIZE = 32
QUADRATURE = 256  # stratified half-vector samples per axis at each table point
DIELECTRIC_IOR = 1.5  # the IOR whose real Fresnel shapes the dielectric layer's table (Principled's default)
TABLE_PATH = Path(__file__).resolve().parent.parent / "gpu_shaders" / "specular_table.glsl"


def _smith_lambda(cos, alpha):
    t2 = np.maximum(1.0 - cos * cos, 0.0) / np.maximum(cos * cos, 1e-12)
    return 0.5 * (np.sqrt(1.0 + alpha * alpha * t2) - 1.0)


def _fresnel_blend(cos, eta=DIELECTRIC_IOR):
    """The real dielectric Fresnel of ``eta`` remapped to 0..1 from its value at normal incidence, s in
    F = f0 + (f90 - f0) s: Cycles' generalized Schlick Fresnel with its exponent -1, which its Principled
    BSDF gives the dielectric layer (exactly the real Fresnel where f0 is the IOR's own and f90 1)."""
    c = np.clip(cos, 0.0, 1.0)
    g = np.sqrt(eta * eta - 1.0 + c * c)
    a, b = (g - c) / (g + c), (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    f = 0.5 * a * a * (1.0 + b * b)
    f0 = ((eta - 1.0) / (eta + 1.0)) ** 2
    return (f - f0) / (1.0 - f0)


def split_sum(roughness: float, mu: np.ndarray, n: int = QUADRATURE) -> np.ndarray:
    """(len(mu), 4): (A, B) of the dielectric's Fresnel blend (_fresnel_blend) and (A, B) of Schlick's,
    (1 - v.h)^5, a metal's, for GGX at ``roughness`` (alpha = roughness^2) and view cosines ``mu``: the
    lobe's albedo is f0 A + f90 B. Half-vectors are drawn from the distribution of the normals the view
    sees (Heitz 2018) on an n x n stratified grid, whose estimate G2 / G1 is smooth and bounded, for a
    sharp lobe as for a rough one."""
    alpha = max(roughness * roughness, 1e-4)
    mu = np.clip(np.asarray(mu, np.float64), 1e-4, 1.0)
    u = (np.arange(n) + 0.5) / n
    u1, u2 = (a.ravel() for a in np.meshgrid(u, u, indexing="ij"))
    r, phi = np.sqrt(u1), 2.0 * np.pi * u2
    out = np.empty((len(mu), 4))
    for i, m in enumerate(mu):
        v = np.array([np.sqrt(1.0 - m * m), 0.0, m])
        vs = np.array([alpha * v[0], 0.0, v[2]])
        vs /= np.linalg.norm(vs)  # the view in the lobe's stretched space; t1 = (0, 1, 0), t2 = vs x t1
        t2_axis = np.array([-vs[2], 0.0, vs[0]])
        p1 = r * np.cos(phi)
        s = 0.5 * (1.0 + vs[2])
        p2 = (1.0 - s) * np.sqrt(1.0 - p1 * p1) + s * r * np.sin(phi)
        pz = np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))
        nh = p2[:, None] * t2_axis + pz[:, None] * vs
        h = np.stack([alpha * nh[:, 0], alpha * p1, np.maximum(nh[:, 2], 1e-9)], -1)
        h /= np.linalg.norm(h, axis=-1, keepdims=True)
        vh = np.clip(h @ v, 0.0, 1.0)
        lz = 2.0 * vh * h[:, 2] - m
        g1 = 1.0 + _smith_lambda(m, alpha)
        w = np.where(lz > 0, g1 / (1.0 + _smith_lambda(m, alpha) + _smith_lambda(np.maximum(lz, 1e-9), alpha)),
                     0.0)  # G2 / G1: the BRDF times cos(l) over the pdf of l
        for k, f in enumerate((_fresnel_blend(vh), (1.0 - vh) ** 5)):
            out[i, 2 * k], out[i, 2 * k + 1] = np.mean(w * (1.0 - f)), np.mean(w * f)
    return out


def compute_table(size: int = TABLE_SIZE, n: int = QUADRATURE) -> tuple[np.ndarray, np.ndarray]:
    """(size, size, 4) float32 split_sum at roughness i / (size - 1) (first axis) and mu j / (size - 1),
    and (size,) float32 E_avg per roughness: 2 * integral of E(mu) mu dmu, E = A + B (the trapezoid rule
    over the table's own mu)."""
    grid = np.linspace(0.0, 1.0, size)
    table = np.stack([split_sum(float(r), grid, n) for r in grid])
    f = 2.0 * table[..., 2:].sum(-1) * grid
    e_avg = np.sum((f[:, 1:] + f[:, :-1]) * 0.5 * np.diff(grid), axis=1)
    return table.astype(np.float32), e_avg.astype(np.float32)


def fresnel_blend_mean(n: int = 4096) -> float:
    """The cosine-weighted mean of _fresnel_blend, 2 * integral of s(mu) mu dmu: a dielectric layer's mean
    Fresnel is f0 + (f90 - f0) times this (specular.glsl: multiscatter_gain's F_avg)."""
    mu = (np.arange(n) + 0.5) / n
    return float(np.mean(2.0 * _fresnel_blend(mu) * mu))


def glsl_source(table: np.ndarray, e_avg: np.ndarray, blend_mean: float) -> str:
    """The text of gpu_shaders/specular_table.glsl for ``compute_table``'s arrays and
    ``fresnel_blend_mean``."""
    size = len(e_avg)
    vec = lambda v: "vec4(" + ", ".join(f"{x:.7g}" for x in v) + ")"  # noqa: E731
    rows = [",\n".join("    " + ", ".join(vec(v) for v in table[i, j:j + 2]) for j in range(0, size, 2))
            for i in range(size)]
    avg = ",\n".join("    " + ", ".join(f"{x:.7g}" for x in e_avg[j:j + 8]) for j in range(0, size, 8))
    return ("// Generated by core/specular.py (python -m pyramid.core.specular): do not edit.\n"
            "// SPECULAR_TABLE[i * N + j]: the split sums (A, B) of GGX at roughness i / (N - 1) and view cosine\n"
            "// j / (N - 1), a dielectric's (its real Fresnel) then a metal's (Schlick's); SPECULAR_E_AVG[i]: the\n"
            "// lobe's cosine-weighted mean albedo without Fresnel; SPECULAR_BLEND_MEAN: the dielectric Fresnel\n"
            "// blend's cosine-weighted mean.\n"
            f"const int SPECULAR_TABLE_N = {size};\n"
            f"const float SPECULAR_BLEND_MEAN = {blend_mean:.7g};\n"
            f"const vec4 SPECULAR_TABLE[{size * size}] = vec4[](\n" + ",\n".join(rows) + ");\n"
            f"const float SPECULAR_E_AVG[{size}] = float[](\n" + avg + ");\n")


def read_table(path: Path = TABLE_PATH) -> tuple[np.ndarray, np.ndarray, float]:
    """What the GLSL table holds, as float32 (table, E_avg) and the blend mean: what the numpy render path
    reads, so that both paths share the same numbers."""
    text = path.read_text()
    size = int(re.search(r"SPECULAR_TABLE_N = (\d+);", text).group(1))
    blend = float(re.search(r"SPECULAR_BLEND_MEAN = ([^;]+);", text).group(1))
    body, tail = text.split("const float SPECULAR_E_AVG[")
    vecs = re.findall(r"vec4\(([^)]+)\)", body)
    table = np.array([v.split(",") for v in vecs], np.float64).astype(np.float32).reshape(size, size, 4)
    e_avg = np.array(tail[tail.index("(") + 1:tail.index(")")].split(","), np.float64).astype(np.float32)
    return table, e_avg, blend


if __name__ == "__main__":
    TABLE_PATH.write_text(glsl_source(*compute_table(), fresnel_blend_mean()))
    print(f"wrote {TABLE_PATH}")
