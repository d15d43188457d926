#version 430
// Sample every pixel of a level (the coarsest one). A fragment pass; the sampler's GLSL is spliced in as
// "sampler.glsl" and defines vec4 pyramid_sample(vec2 pos), pos in output-pixel units.
#include "common.glsl"

layout(location = 0) out vec4 fine_value;
layout(location = 1) out uint fine_flags;
uniform float spacing;
uniform int level_index;

#include "sampler.glsl"

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy) - APRON;  // the pass covers the level's interior
    vec4 v = active_channels(pyramid_sample(level_position(p, spacing)));
    fine_value = quantize(v);
    fine_flags = uint(level_index) | FLAG_OWN | FLAG_SAMPLED | (finite_v(v) ? 0u : FLAG_BAD);
}
