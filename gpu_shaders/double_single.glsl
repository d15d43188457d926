// Double-single ("float-float") arithmetic: a value is the unevaluated sum hi + lo of two floats with
// |lo| <= ulp(hi)/2, about 48 significant bits from single-precision hardware (paper section "Pyramidal
// Fractal Renderer", the "double single" technique [Bail05]; error-free transformations of Dekker and
// Knuth, the formulas of the QD library). A ds value is a vec2: .x = hi, .y = lo.
//
// Every intermediate is `precise`: without it a compiler may legally rewrite (s - a) - b as 0 or fuse a
// product into an add, and the low parts silently become zero (plain float with extra steps).
// samplers/mandelbrot.py (ds_* functions) performs the same float32 operations in the same order, and
// tests/test_mandelbrot.py checks both, bit for bit, through gpu_shaders/ds_probe.glsl.

// a + b = s + e exactly (Knuth's two-sum, no precondition on |a|, |b|).
vec2 ds_two_sum(float a, float b) {
    precise float s = a + b;
    precise float bb = s - a;
    precise float e = (a - (s - bb)) + (b - bb);
    return vec2(s, e);
}

// a + b = s + e exactly, provided |a| >= |b| (or a == 0).
vec2 ds_quick_two_sum(float a, float b) {
    precise float s = a + b;
    precise float e = b - (s - a);
    return vec2(s, e);
}

// a * b = p + e exactly. DS_FMA 1: the fused multiply-add rounds a*b - p only once, and that error is a
// float. DS_FMA 0: Dekker's product of Veltkamp halves (12 bits each, so every partial product is exact),
// for drivers whose fma() is a separate multiply and add: Mesa's llvmpipe lowers ffma32 that way, and the
// fma form then returns a low part of 0 (samplers/mandelbrot.py: fma_is_fused probes which one holds).
#ifndef DS_FMA
#define DS_FMA 1
#endif

#if DS_FMA
vec2 ds_two_prod(float a, float b) {
    precise float p = a * b;
    precise float e = fma(a, b, -p);
    return vec2(p, e);
}

vec2 ds_two_sqr(float a) { return ds_two_prod(a, a); }
#else
const float DS_SPLITTER = 4097.0;  // 2^12 + 1

vec2 ds_split(float a) {
    precise float t = DS_SPLITTER * a;
    precise float hi = t - (t - a);
    precise float lo = a - hi;
    return vec2(hi, lo);
}

vec2 ds_two_prod(float a, float b) {
    precise float p = a * b;
    vec2 sa = ds_split(a), sb = ds_split(b);
    precise float e = (((sa.x * sb.x - p) + sa.x * sb.y) + sa.y * sb.x) + sa.y * sb.y;
    return vec2(p, e);
}

vec2 ds_two_sqr(float a) {
    precise float p = a * a;
    vec2 sa = ds_split(a);
    precise float m = sa.x * sa.y;
    precise float e = ((sa.x * sa.x - p) + (m + m)) + sa.y * sa.y;
    return vec2(p, e);
}
#endif

vec2 ds_from_float(float a) { return vec2(a, 0.0); }

// Accurate addition (QD's ieee_add): correct even when hi parts cancel, as in x^2 - y^2.
vec2 ds_add(vec2 a, vec2 b) {
    vec2 s = ds_two_sum(a.x, b.x);
    vec2 t = ds_two_sum(a.y, b.y);
    precise float s1 = s.y + t.x;
    s = ds_quick_two_sum(s.x, s1);
    precise float s2 = s.y + t.y;
    return ds_quick_two_sum(s.x, s2);
}

// Dekker's addition: one two-sum instead of two. Its error is bounded relative to |a| + |b| (not to the
// result), which is all an iteration such as z^2 + c needs; cheaper by 9 operations.
vec2 ds_add_fast(vec2 a, vec2 b) {
    vec2 s = ds_two_sum(a.x, b.x);
    precise float lo = a.y + b.y;
    precise float e = s.y + lo;
    return ds_quick_two_sum(s.x, e);
}

vec2 ds_neg(vec2 a) { return -a; }

vec2 ds_sub(vec2 a, vec2 b) { return ds_add(a, -b); }

// Product; the cross terms a.hi*b.lo + a.lo*b.hi are plain (not fused) so numpy can repeat them exactly.
vec2 ds_mul(vec2 a, vec2 b) {
    vec2 p = ds_two_prod(a.x, b.x);
    precise float cross = a.x * b.y + a.y * b.x;
    precise float e = p.y + cross;
    return ds_quick_two_sum(p.x, e);
}

// ds times a float (the float exact, e.g. a pixel offset).
vec2 ds_mul_f(vec2 a, float b) {
    vec2 p = ds_two_prod(a.x, b);
    precise float cross = a.y * b;
    precise float e = p.y + cross;
    return ds_quick_two_sum(p.x, e);
}

// Square: one cross term, doubled (exact).
vec2 ds_sqr(vec2 a) {
    vec2 p = ds_two_sqr(a.x);
    precise float cross = a.x * a.y;
    precise float e = p.y + (cross + cross);
    return ds_quick_two_sum(p.x, e);
}
