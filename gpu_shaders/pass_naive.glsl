#version 430
// The naive renderer: one sample at every output pixel centre, then the sampler's final pass, in one
// fragment pass (the fastest way this GL has to shade a full grid). With NAIVE_LIGHT 1, the samples only,
// drawn into a texture laid out as a 1:1 level (pixel p at texel p + APRON), for the light filter
// (pass_denoise.glsl) and the output pass to finish.
#include "common.glsl"

layout(location = 0) out vec4 out_image;

#include "sampler.glsl"

void main() {
#if NAIVE_LIGHT
    ivec2 p = ivec2(gl_FragCoord.xy) - APRON;
    out_image = active_channels(pyramid_sample(vec2(p) + 0.5));
#else
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 v = active_channels(pyramid_sample(vec2(p) + 0.5));
#ifdef PYRAMID_HAS_FINAL
    v = pyramid_final(p, v);
#endif
    out_image = v;
#endif
}
