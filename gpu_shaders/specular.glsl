// The specular layer's reflectance and what it leaves the diffuse base beneath: the split sums of
// core/specular.py's table (specular_table.glsl), with Cycles' multiple-scattering gain. Needs nothing
// else; samplers/scene_reference.py is the numpy twin (tests/test_specular.py holds them together).

#include "specular_table.glsl"

// The specular layer's split sums at roughness and view cosine nv, bilinear between the points of
// core/specular.py's table: (A, B) of a dielectric's lobe, then of a metal's; the lobe reflects
// f0 A + f90 B of the light around it before multiple scattering (layer_reflectance). (The fit used
// before, Karis 2014, is flat in nv at high roughness: 2.3% of a uniform sky off a dielectric of roughness
// 0.9 at any angle, where Cycles reflects 3.4% seen from 28 degrees above the surface and 7.4% from 5.)
vec4 env_brdf(float roughness, float nv) {
    const int n = SPECULAR_TABLE_N;
    vec2 x = clamp(vec2(roughness, nv), 0.0, 1.0) * float(n - 1);
    ivec2 i = min(ivec2(x), ivec2(n - 2));
    vec2 f = x - vec2(i);
    int k = i.x * n + i.y;
    vec4 lo = mix(SPECULAR_TABLE[k], SPECULAR_TABLE[k + 1], f.y);
    vec4 hi = mix(SPECULAR_TABLE[k + n], SPECULAR_TABLE[k + n + 1], f.y);
    return mix(lo, hi, f.x);
}

// The lobe's cosine-weighted mean albedo without Fresnel at `roughness` (linear between the table's).
float specular_e_avg(float roughness) {
    float x = clamp(roughness, 0.0, 1.0) * float(SPECULAR_TABLE_N - 1);
    int i = min(int(x), SPECULAR_TABLE_N - 2);
    return mix(SPECULAR_E_AVG[i], SPECULAR_E_AVG[i + 1], x - float(i));
}

// What Cycles' multiple-scattering GGX (the Principled BSDF's default) scales a lobe of albedo e without
// Fresnel, mean albedo e_avg and mean Fresnel f_avg by: the light that single scattering loses, 1 - e,
// partly given back (microfacet_ggx_preserve_energy's 1 + F_ms (1 - e) / e).
vec3 multiscatter_gain(float e, float e_avg, vec3 f_avg) {
    vec3 f_ms = f_avg * e_avg / (1.0 - f_avg * (1.0 - e_avg));
    return 1.0 + f_ms * ((1.0 - e) / max(e, 1e-4));
}

// How much of the split sums' grazing term B a dielectric of F0 `specular` keeps: all of it from F0
// 0.04 (IOR 1.5) up, less below, down to nothing at F0 0 (Specular IOR Level 0, or IOR 1: Cycles then
// reflects nothing, where the table would still give B towards grazing angles).
float specular_grazing(float specular) { return min(specular * 25.0, 1.0); }

// A dielectric layer's reflectance of F0 `specular` from env_brdf's split sums ab at `roughness`.
float dielectric_reflectance(vec4 ab, float roughness, float specular) {
    float f90 = specular_grazing(specular);
    float f_avg = mix(specular, f90, SPECULAR_BLEND_MEAN);
    float gain = multiscatter_gain(ab.z + ab.w, specular_e_avg(roughness), vec3(f_avg)).x;
    return (specular * ab.x + f90 * ab.y) * gain;
}

// The specular layer's reflectance from env_brdf's split sums ab at `roughness`: the dielectric's of F0
// `specular` mixed by metallic with the metal's, base A + B (Schlick's mean Fresnel f0 + (1 - f0) / 21).
vec3 layer_reflectance(vec4 ab, float roughness, vec3 base, float metallic, float specular) {
    vec3 metal = (base * ab.z + ab.w) * multiscatter_gain(ab.z + ab.w, specular_e_avg(roughness),
                                                          base + (1.0 - base) / 21.0);
    return mix(vec3(dielectric_reflectance(ab, roughness, specular)), metal, metallic);
}

// The share of the light that a dielectric's diffuse base gets under its specular layer (F0 `specular`),
// seen at cosine nv: 1 - the layer's directional albedo (dielectric_reflectance), as Cycles' Principled BSDF
// layers the two. It darkens the diffuse towards grazing angles: a glossy floor seen far off by about a
// quarter, which the composite without it showed that much brighter than Cycles.
float diffuse_layer(float roughness, float nv, float specular) {
    return 1.0 - dielectric_reflectance(env_brdf(roughness, max(nv, 1e-4)), roughness, specular);
}
