#version 430
// The output image from the 1:1 level, or from the finest level box-filtered when supersampling
// (core/reference.py: _to_output, box_correction, downsample). Writes the image (NaN where a sample was
// not finite), the level map and the sample mask. If the sampler defines PYRAMID_HAS_FINAL, its
// pyramid_final(pixel, value) runs last (channels demultiplexed from the pyramid are composited here).
// Extra defines: SUPERSAMPLE_FACTOR (1 = none), BOX_CORRECTION.
layout(local_size_x = 8, local_size_y = 8) in;
#include "common.glsl"

layout(binding = 0, STORAGE_FORMAT) readonly uniform image2D level_values;  // finest level
layout(binding = 1, r8ui) readonly uniform uimage2D level_flags;
layout(binding = 5, r8ui) readonly uniform uimage2D base_flags;             // the 1:1 level
layout(binding = 6, rgba32f) writeonly uniform image2D out_image;
layout(binding = 7, r8ui) writeonly uniform uimage2D out_info;             // origin | own << 5
uniform ivec2 out_size;
uniform ivec2 level_size;

#include "sampler.glsl"

const float NAN_VALUE = uintBitsToFloat(0x7fc00000u);

vec4 value_at(ivec2 q) { return imageLoad(level_values, q); }
bool bad_at(ivec2 q) { return (imageLoad(level_flags, q).r & FLAG_BAD) != 0u; }

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= out_size.x || p.y >= out_size.y) return;
    vec4 v;
    uint origin, own;
#if SUPERSAMPLE_FACTOR == 1
    uint f = imageLoad(level_flags, p).r;
    origin = f & FLAG_ORIGIN;
    own = (f & FLAG_OWN) != 0u ? 1u : 0u;
    if ((f & FLAG_BAD) != 0u) {
        v = vec4(NAN_VALUE);
    } else {
        v = value_at(p);
#if BOX_CORRECTION
        // 1/6 towards the mean of the 4 neighbours (clamped; non-finite neighbours replaced by the pixel).
        ivec2 hi = out_size - 1;
        ivec2 q[4] = ivec2[4](clamp(p + ivec2(-1, 0), ivec2(0), hi), clamp(p + ivec2(1, 0), ivec2(0), hi),
                              clamp(p + ivec2(0, -1), ivec2(0), hi), clamp(p + ivec2(0, 1), ivec2(0), hi));
        vec4 n[4];
        for (int k = 0; k < 4; ++k) n[k] = bad_at(q[k]) ? v : value_at(q[k]);
        precise vec4 mean4 = 0.25 * (((n[0] + n[1]) + n[2]) + n[3]);
        precise vec4 corrected = (1.0 - BOX_WEIGHT) * v + BOX_WEIGHT * mean4;
        v = corrected;
#endif
    }
#else
    // Box filter: the mean of the sub-pixels (centre placement), or the trapezoid rule over the lattice
    // points on the pixel's footprint, renormalised where the lattice ends (nested placement).
    const int K = SUPERSAMPLE_FACTOR;
    vec4 acc = vec4(0.0);
    float wsum = 0.0;
    origin = 0u;
    own = (imageLoad(base_flags, p).r & FLAG_OWN) != 0u ? 1u : 0u;
    bool any_bad = false;
#if PLACEMENT_NESTED
    for (int a = -K / 2; a <= K / 2; ++a) {
        for (int b = -K / 2; b <= K / 2; ++b) {
            ivec2 q = p * K + ivec2(b, a);
            if (q.x < 0 || q.y < 0 || q.x >= level_size.x || q.y >= level_size.y) continue;
            float w = (abs(a) == K / 2 ? 0.5 : 1.0) * (abs(b) == K / 2 ? 0.5 : 1.0);
#else
    for (int a = 0; a < K; ++a) {
        for (int b = 0; b < K; ++b) {
            ivec2 q = p * K + ivec2(b, a);
            float w = 1.0;
#endif
            uint f = imageLoad(level_flags, q).r;
            any_bad = any_bad || (f & FLAG_BAD) != 0u;
            acc += w * value_at(q);
            wsum += w;
            origin = max(origin, f & FLAG_ORIGIN);
            if ((f & FLAG_OWN) != 0u) own = 1u;
        }
    }
    v = any_bad ? vec4(NAN_VALUE) : acc / wsum;
#endif
#ifdef PYRAMID_HAS_FINAL
    v = pyramid_final(p, v);
#endif
    imageStore(out_image, p, v);
    imageStore(out_info, p, uvec4(origin | (own << 5), 0u, 0u, 0u));
}
