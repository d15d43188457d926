#version 430
// The geometry guide of every output pixel (core/guide.py), from the sampler's pyramid_guide: one fragment
// pass over the output, before the first guided level.
#include "common.glsl"

layout(location = 0) out uvec4 guide_out;

#include "sampler.glsl"

void main() {
    guide_out = pyramid_guide(ivec2(gl_FragCoord.xy));
}
