// Sampler: the Mandelbrot set's escape iteration count (samplers/mandelbrot.py; paper section "Pyramidal
// Fractal Renderer"). The pyramid stores count / 255 (one channel); the colour table is applied only in
// pyramid_final, after the pyramid, at full resolution.
//
// Defines (set by MandelbrotSampler.gl_defines):
//   MANDEL_PRECISION       0 float32, 1 double-single (double_single.glsl), 2 native float64
//   MANDEL_ITER_LIMIT      the iteration limit (255); a point that has not escaped by then is inside:
//                          count MANDEL_INSIDE (255, the colour table's black entry) whatever the limit
//   MANDEL_INTERIOR_CHECK  1: points safely inside the main cardioid or the period-2 bulb return
//                          MANDEL_INSIDE at once (the same answer the loop gives, only sooner)
//   DS_FMA                 two-product by fma (1) or by Dekker's split (0); see double_single.glsl
//   MANDEL_COST_REPEAT     profiling only: compute every count this many times (default 1)
// Every float expression the numpy sampler mirrors is `precise`, so both round the same way.
#include "double_single.glsl"

uniform vec2 mandel_centre_re;  // the view's centre as ds (hi, lo)
uniform vec2 mandel_centre_im;
uniform vec2 mandel_scale;      // complex units per output pixel, ds
uniform vec2 mandel_half;       // (width / 2, height / 2) in output pixels
uniform sampler2D mandel_palette;  // 256 x 1 colour table (texture unit 0)
#if MANDEL_PRECISION == 2
uniform dvec2 mandel_centre_d;
uniform double mandel_scale_d;
#endif

const int MANDEL_INSIDE = 255;
const float MANDEL_VALUE_SCALE = 1.0 / 255.0;  // count -> stored value; the same float32 as numpy's

// Conservative: only points inside by a margin that float32 rounding cannot cross (those never escape,
// so the loop would return the limit too).
bool mandel_interior(float x, float y) {
    precise float xq = x - 0.25;
    precise float y2 = y * y;
    precise float q = xq * xq + y2;
    precise float card = q * (q + xq) - 0.25 * y2;
    precise float xb = x + 1.0;
    precise float bulb = xb * xb + y2 - 0.0625;
    return card < -1.0e-4 || bulb < -1.0e-4;
}

int mandel_count(vec2 pos) {
    precise float dx = pos.x - mandel_half.x;
    precise float dy = mandel_half.y - pos.y;  // row 0 is the top of the picture: imaginary axis up
#if MANDEL_PRECISION == 0
    precise float cr = mandel_centre_re.x + mandel_scale.x * dx;
    precise float ci = mandel_centre_im.x + mandel_scale.x * dy;
#if MANDEL_INTERIOR_CHECK
    if (mandel_interior(cr, ci)) return MANDEL_INSIDE;
#endif
    float x = 0.0, y = 0.0;
    for (int n = 0; n < MANDEL_ITER_LIMIT; ++n) {
        precise float x2 = x * x;
        precise float y2 = y * y;
        precise float r2 = x2 + y2;
        if (r2 > 4.0) return n;
        precise float xy = x * y;
        precise float nx = (x2 - y2) + cr;
        precise float ny = (xy + xy) + ci;
        x = nx;
        y = ny;
    }
#elif MANDEL_PRECISION == 1
    vec2 cr = ds_add(mandel_centre_re, ds_mul_f(mandel_scale, dx));
    vec2 ci = ds_add(mandel_centre_im, ds_mul_f(mandel_scale, dy));
#if MANDEL_INTERIOR_CHECK
    if (mandel_interior(cr.x, ci.x)) return MANDEL_INSIDE;
#endif
    vec2 x = vec2(0.0), y = vec2(0.0);
    for (int n = 0; n < MANDEL_ITER_LIMIT; ++n) {
        vec2 x2 = ds_sqr(x), y2 = ds_sqr(y);
        precise float r2 = x2.x + y2.x;  // escape test on the high parts
        if (r2 > 4.0) return n;
        vec2 xy = ds_mul(x, y);
        // Dekker's addition: its error is relative to the operands' size, as a product's already is.
        x = ds_add_fast(ds_add_fast(x2, -y2), cr);
        y = ds_add_fast(xy + xy, ci);  // doubling is exact on both parts
    }
#else
    precise double cr = mandel_centre_d.x + mandel_scale_d * double(dx);
    precise double ci = mandel_centre_d.y + mandel_scale_d * double(dy);
#if MANDEL_INTERIOR_CHECK
    if (mandel_interior(float(cr), float(ci))) return MANDEL_INSIDE;
#endif
    double x = 0.0, y = 0.0;
    for (int n = 0; n < MANDEL_ITER_LIMIT; ++n) {
        precise double x2 = x * x;
        precise double y2 = y * y;
        precise double r2 = x2 + y2;
        if (r2 > 4.0) return n;
        precise double xy = x * y;
        precise double nx = (x2 - y2) + cr;
        precise double ny = (xy + xy) + ci;
        x = nx;
        y = ny;
    }
#endif
    return MANDEL_INSIDE;
}

#ifndef MANDEL_COST_REPEAT
#define MANDEL_COST_REPEAT 1
#endif
uniform float mandel_zero;  // 0.0; the compiler cannot know, so it cannot merge the repeats below

vec4 pyramid_sample(vec2 pos) {
    int n = mandel_count(pos);
#if MANDEL_COST_REPEAT > 1
    // Profiling only (bench mandelbrot): the same count computed again, so the sampler's share of a
    // render's time is the difference between a render with 2 and one with 1 (the passes stay the same).
    for (int k = 1; k < MANDEL_COST_REPEAT; ++k) n = min(n, mandel_count(pos + vec2(mandel_zero * float(k))));
#endif
    precise float v = float(n) * MANDEL_VALUE_SCALE;
    return vec4(v, 0.0, 0.0, 0.0);
}

#ifdef PYRAMID_HAS_FINAL
// The colour table, linear between entries (interpolated counts fall between them); counts within 1/512
// of an integer snap to it, so 8-bit levels (k/255 decoded) read their entry exactly.
vec4 pyramid_final(ivec2 pixel, vec4 value) {
    if (!finite_f(value.x)) return vec4(value.x);
    precise float t = clamp(value.x * 255.0, 0.0, 255.0);
    float r = floor(t + 0.5);
    if (abs(t - r) < 1.0 / 512.0) t = r;
    float i0 = floor(t);
    precise float f = t - i0;
    int a = int(i0);
    int b = min(a + 1, 255);
    vec3 ca = texelFetch(mandel_palette, ivec2(a, 0), 0).rgb;
    vec3 cb = texelFetch(mandel_palette, ivec2(b, 0), 0).rgb;
    precise vec3 c = (1.0 - f) * ca + f * cb;
    return vec4(c, 1.0);
}
#endif
