#version 430
// The error metric of every coarse pixel, times the level's area weight (core/metrics.py: level_metric).
// Extra defines: METRIC_POLY 1/3/5/9 (0 for the others), METRIC_CONTRAST, METRIC_RANDOM, DISTANCE_L1,
// COMBINE_MAX, STENCIL_COUNT and STENCIL_TAPS (the stencil's ivec2 offsets in the released code's order).
// GUIDED: a neighbour on another surface than the pixel's (guide.glsl) is the surface continued through it
// (core/metrics.py: _guided_taps).
// A fragment pass over the coarse level (fragment shading is llvmpipe's fastest path for full grids).
#include "common.glsl"

layout(location = 0) out float metric_out;
uniform float area_weight;
uniform int level_index;

#include "coarse_fetch.glsl"
#if GUIDED
#include "guide.glsl"
#endif

float tap_distance(vec4 d) {
    d = active_channels(d);
#if DISTANCE_L1
    precise float s = abs(d.x);
#if PYRAMID_CHANNELS > 1
    s = s + abs(d.y);
#endif
#if PYRAMID_CHANNELS > 2
    s = s + abs(d.z);
#endif
#if PYRAMID_CHANNELS > 3
    s = s + abs(d.w);
#endif
    return s;
#else
    precise float s = d.x * d.x;
#if PYRAMID_CHANNELS > 1
    s = s + d.y * d.y;
#endif
#if PYRAMID_CHANNELS > 2
    s = s + d.z * d.z;
#endif
#if PYRAMID_CHANNELS > 3
    s = s + d.w * d.w;
#endif
    return sqrt(s);
#endif
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    bool bad = false, b;
    // The 3x3 neighbourhood the fit uses (y+ is the next row; names as in the released shader).
    vec4 mc = coarse_fetch(p, true, b); bad = bad || b;
    vec4 ml = coarse_fetch(p + ivec2(-1, 0), true, b); bad = bad || b;
    vec4 mr = coarse_fetch(p + ivec2(1, 0), true, b); bad = bad || b;
    vec4 tc = coarse_fetch(p + ivec2(0, 1), true, b); bad = bad || b;
    vec4 bc = coarse_fetch(p + ivec2(0, -1), true, b); bad = bad || b;
    vec4 tl = coarse_fetch(p + ivec2(-1, 1), true, b); bad = bad || b;
    vec4 tr = coarse_fetch(p + ivec2(1, 1), true, b); bad = bad || b;
    vec4 bl = coarse_fetch(p + ivec2(-1, -1), true, b); bad = bad || b;
    vec4 br = coarse_fetch(p + ivec2(1, -1), true, b); bad = bad || b;
    float m = 0.0;
#if GUIDED
    // A tap on another surface: the opposite tap mirrored through the centre where that one is on the
    // surface, else the tap as it is (core/metrics.py: _guided_taps).
    bool guided = guide_coarse_stride > 0;
    uvec4 gc = guide_at(p, coarse_size, guide_coarse_stride);
#define GUIDE_SAME(o) (!guided || same_surface(gc, guide_at(p + (o), coarse_size, guide_coarse_stride)))
#define GUIDE_TAP(v, o, vo, same_o, same_opp) ((same_o) ? (v) : ((same_opp) ? 2.0 * mc - (vo) : (v)))
    bool sl = GUIDE_SAME(ivec2(-1, 0)), sr = GUIDE_SAME(ivec2(1, 0));
    bool st = GUIDE_SAME(ivec2(0, 1)), sb = GUIDE_SAME(ivec2(0, -1));
    bool stl = GUIDE_SAME(ivec2(-1, 1)), sbr = GUIDE_SAME(ivec2(1, -1));
    bool str = GUIDE_SAME(ivec2(1, 1)), sbl = GUIDE_SAME(ivec2(-1, -1));
    precise vec4 g_l = GUIDE_TAP(ml, ivec2(-1, 0), mr, sl, sr), g_r = GUIDE_TAP(mr, ivec2(1, 0), ml, sr, sl);
    precise vec4 g_t = GUIDE_TAP(tc, ivec2(0, 1), bc, st, sb), g_b = GUIDE_TAP(bc, ivec2(0, -1), tc, sb, st);
    precise vec4 g_tl = GUIDE_TAP(tl, ivec2(-1, 1), br, stl, sbr), g_br = GUIDE_TAP(br, ivec2(1, -1), tl, sbr, stl);
    precise vec4 g_tr = GUIDE_TAP(tr, ivec2(1, 1), bl, str, sbl), g_bl = GUIDE_TAP(bl, ivec2(-1, -1), tr, sbl, str);
    ml = g_l; mr = g_r; tc = g_t; bc = g_b; tl = g_tl; br = g_br; tr = g_tr; bl = g_bl;
#else
#endif

#if METRIC_RANDOM
    uint h = hash_u32(uint(p.x) ^ hash_u32(uint(p.y) ^ hash_u32(uint(level_index) + 0x9E3779B9u)));
    m = float(h >> 8) * (1.0 / 16777216.0);
#elif METRIC_CONTRAST
    // Mitchell's contrast (max-min)/(max+min) over the 3x3 stencil, the largest over the channels.
    vec4 cmax = mc, cmin = mc;
    vec4 nb[8] = vec4[8](bl, bc, br, ml, mr, tl, tc, tr);
    for (int k = 0; k < 8; ++k) { cmax = max(cmax, nb[k]); cmin = min(cmin, nb[k]); }
    precise vec4 den = cmax + cmin;
    precise vec4 num = cmax - cmin;
    vec4 c = vec4(0.0);
    for (int k = 0; k < 4; ++k) c[k] = den[k] != 0.0 ? num[k] / den[k] : 0.0;
    m = max_channel(c);
#else
    // Polynomial fit through the centre (paper: A = C, B = (R-L)/2, D = (T-B)/2, ...).
    precise vec4 A = mc;
    precise vec4 B = (mr - ml) * 0.5;
    precise vec4 D = (tc - bc) * 0.5;
#if METRIC_POLY >= 5
    precise vec4 C = (mr + ml) * 0.5 - mc;
    precise vec4 G = (tc + bc) * 0.5 - mc;
#endif
#if METRIC_POLY == 9
    precise vec4 E = (-tl + tr + bl - br) * 0.25;
    precise vec4 F = (tl + tr - bl - br) * 0.25 - D;
    precise vec4 H = (-tl + tr - bl + br) * 0.25 - B;
    precise vec4 I = (tl + tr + bl + br) * 0.25 - C - G - mc;
#endif
    const ivec2 taps[STENCIL_COUNT] = ivec2[STENCIL_COUNT](STENCIL_TAPS);
    // The 3x3 neighbourhood already loaded, indexed [dy+1][dx+1]; taps beyond it are fetched.
    vec4 nb3[3][3] = vec4[3][3](vec4[3](bl, bc, br), vec4[3](ml, mc, mr), vec4[3](tl, tc, tr));
    precise float total = 0.0;
    for (int k = 0; k < STENCIL_COUNT; ++k) {
        ivec2 o = taps[k];
        vec4 cv;
        if (abs(o.x) <= 1 && abs(o.y) <= 1) {
            cv = nb3[o.y + 1][o.x + 1];
        } else {
            cv = coarse_fetch(p + o, true, b); bad = bad || b;
#if GUIDED
            bool so = GUIDE_SAME(o), sopp = GUIDE_SAME(-o);
            bool bo;
            vec4 vo = coarse_fetch(p - o, true, bo);  // (its badness is counted at its own tap)
            precise vec4 gcv = GUIDE_TAP(cv, o, vo, so, sopp);
            cv = gcv;
#endif
        }
        float x = float(o.x), y = float(o.y);
#if METRIC_POLY == 1
        precise vec4 pv = A;
#elif METRIC_POLY == 3
        precise vec4 pv = (A + x * B) + y * D;
#elif METRIC_POLY == 5
        precise vec4 pv = (A + x * (B + x * C)) + y * (D + y * G);
#else
        precise vec4 pv = (A + x * (B + x * C)) + y * ((D + x * (E + x * F)) + y * (G + x * (H + x * I)));
#endif
        float err = tap_distance(pv - cv);
#if COMBINE_MAX
        total = k == 0 ? err : max(total, err);
#else
        total = k == 0 ? err : total + err;
#endif
    }
    m = total;
#endif
    if (bad || !finite_f(m)) m = uintBitsToFloat(0x7f800000u);  // +Inf: refinement is forced
    precise float weighted = m * area_weight;
    metric_out = weighted;
}
