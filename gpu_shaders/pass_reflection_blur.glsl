#version 430
// The reflection grid's blur (gpu/reflection_grid.py: blur_line, the same float32 operations but for exp):
// what a rough lobe reflects, blurred over the screen as far as the lobe spreads it. One fragment per
// anchor, drawn twice (along rows, then along columns: blur_axis) after the anchors are drawn
// (pass_reflection_grid.glsl) and before the surfaces' pass reads them.
// Each pass is a Gaussian along its axis over the anchors on the anchor's surface (the guide's same-surface
// rule), cut at 2 sigma, of sigma (blur_sigma) LOBE_SIGMA alpha t / (fo + fd (d + t)) output pixels over
// REFLECTION_GRID_SPACING: the lobe's angular spread (alpha the GGX roughness squared) seen from the camera
// at the distance of the mirror image (d from the camera to the surface, t on to what the ray hit), in
// pixels of that footprint; at most BLUR_REACH / 2 anchors, and none below BLUR_MIN (the grid's own
// interpolation blurs as much). An anchor whose ray escaped takes its t from the anchors along the axis
// that have one (a hit, or the first pass's estimate) and whose own blur reaches it: their mean (an
// object's reflection spreads onto the world's beside it as far as it does within it); it stays the world
// where none does. The pass writes the blurred value and the lobe with that t (0: none yet).
// Defines: REFLECTION_GRID_SPACING, LOBE_SIGMA, BLUR_MIN, BLUR_REACH, and guide_rule.glsl's.
#include "guide_rule.glsl"

uniform sampler2D grid_value;   // a the share of the lobe the hit stands for (0: escaped), rgb its radiance x a
uniform usampler2D grid_guide;  // the anchor's guide texel (GUIDE_NONE: no rough surface there)
uniform sampler2D grid_lobe;    // alpha, t (0: none), fo, fd (scene_sampler.glsl: reflection_anchor)
uniform ivec2 blur_axis;        // (1, 0) along rows, (0, 1) along columns
layout(location = 0) out vec4 blurred;
layout(location = 1) out vec4 blurred_lobe;

bool on_surface(uvec4 a, vec3 n, ivec2 q, ivec2 size, out uvec4 b) {
    if (q.x < 0 || q.y < 0 || q.x >= size.x || q.y >= size.y) return false;
    b = texelFetch(grid_guide, q, 0);
    if (b.x != a.x) return false;
    vec3 m = guide_normal(b.w);
    precise float c = (n.x * m.x + n.y * m.y) + n.z * m.z;
    return same_surface_cos(a, b, c);
}

// The blur's sigma in anchors (NaN or below BLUR_MIN: none) of a lobe of GGX alpha whose ray went t on from
// distance d, with pixels fo + fd z wide at distance z.
float blur_sigma(float alpha, float t, float d, float fo, float fd) {
    precise float px = (LOBE_SIGMA * alpha * t) / (fo + fd * (d + t));
    precise float sigma = min(px / float(REFLECTION_GRID_SPACING), 0.5 * float(BLUR_REACH));
    return sigma;
}

void main() {
    ivec2 g = ivec2(gl_FragCoord.xy);
    ivec2 size = textureSize(grid_value, 0);
    vec4 v = texelFetch(grid_value, g, 0);
    uvec4 a = texelFetch(grid_guide, g, 0);
    vec4 lobe = texelFetch(grid_lobe, g, 0);
    blurred = v;
    blurred_lobe = lobe;
    if (a.x == GUIDE_NONE) return;
    vec3 n = guide_normal(a.w);
    float t = lobe.y;
    uvec4 b;
    if (t == 0.0) {
        precise float sum = 0.0;
        float count = 0.0;
        for (int i = -BLUR_REACH; i <= BLUR_REACH; ++i) {
            ivec2 q = g + i * blur_axis;
            if (!on_surface(a, n, q, size, b)) continue;
            vec4 lq = texelFetch(grid_lobe, q, 0);
            if (lq.y == 0.0) continue;
            float sq = blur_sigma(lq.x, lq.y, uintBitsToFloat(b.y), lq.z, lq.w);
            if (!(sq >= BLUR_MIN) || float(abs(i)) > ceil(2.0 * sq)) continue;
            sum += lq.y;
            count += 1.0;
        }
        if (count == 0.0) return;
        t = sum / count;
        blurred_lobe.y = t;
    }
    float sigma = blur_sigma(lobe.x, t, uintBitsToFloat(a.y), lobe.z, lobe.w);
    if (!(sigma >= BLUR_MIN)) return;
    int reach = int(ceil(2.0 * sigma));
    precise float k = -0.5 / (sigma * sigma);
    precise vec4 acc = vec4(0.0);
    precise float wsum = 0.0;
    for (int i = -reach; i <= reach; ++i) {
        ivec2 q = g + i * blur_axis;
        if (!on_surface(a, n, q, size, b)) continue;
        float w = exp(k * float(i * i));
        acc += w * texelFetch(grid_value, q, 0);
        wsum += w;
    }
    blurred = acc / wsum;
}
