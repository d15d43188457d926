#version 430
// One a-trous step of the light filter (core/denoise.py, the same float32 operations in the same order):
// the B3-spline mean of the 5 x 5 taps `denoise_step` pixels apart that lie on the pixel's own surface (the
// geometry guide's same-surface rule), each also weighed by the cosine between its normal and the pixel's to
// the power 2**NORMAL_SQUARINGS and by exp(-|L_p - L_q| / (light_sigma max(L_p, L_q, 0) + LIGHT_FLOOR)) of
// the luminance of their light (light_sigma: LIGHT_SIGMA / sqrt(2)^i at the i-th step), over the first three
// channels (the diffuse light; the fourth passes through). A fragment pass over a level's pixels (the 1:1
// level before the output, or a coarser one before the next level reads it, its guide every
// `guide_stride` output pixels), drawn into the same place of a texture laid out like it (apron
// included): pixel q of the level is texel q + APRON.
// Compiled with DESPECKLE (and DESPECKLE_RANK, DESPECKLE_MIN), the pass before the first step instead: a
// pixel whose light lies outside the DESPECKLE_RANK-th lowest and highest of its 8 neighbours on its surface
// takes that neighbour's light (core/denoise.py: despeckle), for the first step's light weight.
// PYRAMID_LIGHT_BASE: the sampler's values are its light less a base it knows at every output pixel (the
// texture at PYRAMID_LIGHT_BASE_UNIT, output size). The light weight then compares the values, and scales
// by the light itself (values plus base): the base's own detail is exact, neither noise nor an edge to keep,
// while the noise grows with the whole light (core/denoise.py: denoise's `base`).
#include "common.glsl"
#include "guide.glsl"

layout(location = 0) out vec4 out_value;
VALUES_INPUT(UNIT_LEVEL_VALUES, level_values);
// The first step's light weight (compiled with DESPECKLED_LIGHT 1) compares the luminance of the despeckled
// values (read in the coarse values' place, which the filter does not use), the later steps' that of
// level_values. (A define, not a uniform: llvmpipe would load both for every tap.)
#if DESPECKLED_LIGHT
VALUES_INPUT(UNIT_COARSE_VALUES, coarse_values);
#define LIGHT_OF(r, n) LOAD_VALUES(coarse_values, (r) + APRON)
#else
#define LIGHT_OF(r, n) (n)
#endif
uniform ivec2 out_size;
uniform int denoise_step;
uniform float light_sigma;
uniform int guide_stride;  // output pixels per pixel of the filtered level (1: the 1:1 level)

#if PYRAMID_LIGHT_BASE
layout(binding = PYRAMID_LIGHT_BASE_UNIT) uniform sampler2D light_base_in;
#endif

float tap(int i) {
    return i == 0 ? 0.375 : (abs(i) == 1 ? 0.25 : 0.0625);
}

float light_luminance(vec4 v) {
#if PYRAMID_CHANNELS >= 3
    precise float l = (v.x * 0.2126 + v.y * 0.7152) + v.z * 0.0722;
    return l;
#else
    return v.x;
#endif
}

// The luminance the light weight scales by at level pixel r whose value (or despeckled value) is v: of v
// plus its base.
float scale_luminance(ivec2 r, vec4 v) {
#if PYRAMID_LIGHT_BASE
    precise vec4 l = v + texelFetch(light_base_in, r * guide_stride, 0);
    return light_luminance(l);
#else
    return light_luminance(v);
#endif
}

// This fragment's level pixel q, its value c (written out unchanged unless the pass changes it), guide
// texel g and normal np_ (load_pixel: false where there is nothing to filter, no surface or a non-finite
// value).
ivec2 q;
vec4 c;
uvec4 g;
vec3 np_;

bool load_pixel() {
    q = ivec2(gl_FragCoord.xy) - APRON;
    c = LOAD_VALUES(level_values, q + APRON);
    g = LOAD_INPUT(guide_in, q * guide_stride);
    out_value = c;
    np_ = guide_normal(g.w);
    return g.x != GUIDE_NONE && finite_v(c);
}

// Level pixel r as a tap of this pixel: its value n and the cosine d between their normals; false where
// it lies outside the level, on another surface (the guide's rule) or holds a non-finite value.
bool surface_tap(ivec2 r, out vec4 n, out float d) {
    if (r.x < 0 || r.y < 0 || r.x >= out_size.x || r.y >= out_size.y) return false;
    uvec4 gr = LOAD_INPUT(guide_in, r * guide_stride);
    if (gr.x != g.x) return false;  // another object or material (same_surface's first rule)
    n = LOAD_VALUES(level_values, r + APRON);
    vec3 nq = guide_normal(gr.w);
    precise float dd = (np_.x * nq.x + np_.y * nq.y) + np_.z * nq.z;
    d = dd;
    return finite_v(n) && same_surface_cos(g, gr, dd);
}

#if DESPECKLE
void main() {
    if (!load_pixel()) return;
    // the RANK lowest and highest neighbours' luminance (ascending, descending) and light, by insertion
    float low[DESPECKLE_RANK], high[DESPECKLE_RANK];
    vec3 low_v[DESPECKLE_RANK], high_v[DESPECKLE_RANK];
    for (int k = 0; k < DESPECKLE_RANK; ++k) {
        low[k] = 1.0 / 0.0;
        high[k] = -1.0 / 0.0;
        low_v[k] = high_v[k] = vec3(0.0);
    }
    int count = 0;
    for (int a = -1; a <= 1; ++a) {
        for (int b = -1; b <= 1; ++b) {
            vec4 n;
            float d;
            if ((a == 0 && b == 0) || !surface_tap(q + ivec2(b, a), n, d)) continue;
            ++count;
            float lk = light_luminance(n), hk = lk;
            vec3 lv = n.rgb, hv = n.rgb;
            for (int k = 0; k < DESPECKLE_RANK; ++k) {
                if (lk < low[k]) {
                    float t = low[k]; low[k] = lk; lk = t;
                    vec3 tv = low_v[k]; low_v[k] = lv; lv = tv;
                }
                if (hk > high[k]) {
                    float t = high[k]; high[k] = hk; hk = t;
                    vec3 tv = high_v[k]; high_v[k] = hv; hv = tv;
                }
            }
        }
    }
    if (count < DESPECKLE_MIN) return;
    float lp = light_luminance(c);
    if (lp < low[DESPECKLE_RANK - 1]) out_value = vec4(low_v[DESPECKLE_RANK - 1], c.a);
    else if (lp > high[DESPECKLE_RANK - 1]) out_value = vec4(high_v[DESPECKLE_RANK - 1], c.a);
}
#else
void main() {
    if (!load_pixel()) return;
    vec4 vp = LIGHT_OF(q, c);
    float lp = light_luminance(vp), sp = scale_luminance(q, vp);
    precise vec3 acc = vec3(0.0);
    precise float wsum = 0.0;
    for (int a = -2; a <= 2; ++a) {
        for (int b = -2; b <= 2; ++b) {
            ivec2 r = q + ivec2(b, a) * denoise_step;
            vec4 n;
            float d;
            if (!surface_tap(r, n, d)) continue;
            precise float c = max(d, 0.0);
            for (int i = 0; i < NORMAL_SQUARINGS; ++i) c = c * c;
            vec4 vq = LIGHT_OF(r, n);
            float lq = light_luminance(vq);
            precise float scale = light_sigma * max(max(sp, scale_luminance(r, vq)), 0.0) + LIGHT_FLOOR;
            float wl = exp(-abs(lp - lq) / scale);
            precise float k = ((tap(a) * tap(b)) * c) * wl;
            acc += k * n.rgb;
            wsum += k;
        }
    }
    out_value = vec4(acc / wsum, c.a);
}
#endif
