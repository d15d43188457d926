#version 430
// A probe of the double-single arithmetic (double_single.glsl) for tests: for each input pair of ds values
// (a, b) it writes every operation's result, so numpy can check them bit for bit (a product's low part
// must come back non-zero and exact: proof that the compiler kept the fma and did not simplify the
// error terms away). Bindings: SSBO 4 in (vec4 a.hi, a.lo, b.hi, b.lo), SSBO 5 out (PROBE_OUTPUTS vec2).
layout(local_size_x = 64) in;
#include "double_single.glsl"

const int PROBE_OUTPUTS = 9;
layout(std430, binding = 4) readonly buffer ProbeIn { vec4 probe_in[]; };
layout(std430, binding = 5) writeonly buffer ProbeOut { vec2 probe_out[]; };
uniform uint probe_count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= probe_count) return;
    vec4 v = probe_in[i];
    vec2 a = v.xy, b = v.zw;
    uint o = i * uint(PROBE_OUTPUTS);
    probe_out[o + 0u] = ds_two_prod(a.x, b.x);
    probe_out[o + 1u] = ds_two_sum(a.x, b.x);
    probe_out[o + 2u] = ds_quick_two_sum(a.x, b.x);
    probe_out[o + 3u] = ds_add(a, b);
    probe_out[o + 4u] = ds_sub(a, b);
    probe_out[o + 5u] = ds_mul(a, b);
    probe_out[o + 6u] = ds_mul_f(a, b.x);
    probe_out[o + 7u] = ds_sqr(a);
    probe_out[o + 8u] = ds_add_fast(a, b);
}
