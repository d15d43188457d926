#version 430
// Take the samples a level asked for: one invocation per entry of the sample list (SAMPLE_GRID 0), or
// per pixel of the level (SAMPLE_GRID 1: the coarsest level, and the naive renderer).
// The sampler's GLSL is spliced in as "sampler.glsl": it defines vec4 pyramid_sample(vec2 pos), pos in
// output-pixel units.
#if SAMPLE_GRID
layout(local_size_x = 8, local_size_y = 8) in;
#else
layout(local_size_x = 64) in;
#endif
#include "common.glsl"

layout(binding = 2, STORAGE_FORMAT) writeonly uniform image2D fine_values;
layout(binding = 3, r8ui) writeonly uniform uimage2D fine_flags;
layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(std430, binding = 1) readonly buffer SampleList { uint sample_list[]; };
uniform ivec2 fine_size;
uniform float spacing;
uniform int level_index;

#include "sampler.glsl"

void main() {
#if SAMPLE_GRID
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= fine_size.x || p.y >= fine_size.y) return;
#else
    uint idx = gl_GlobalInvocationID.x;
    if (idx >= counts[level_index]) return;
    ivec2 p = unpack_pixel(sample_list[idx]);
#endif
    vec4 v = active_channels(pyramid_sample(level_position(p, spacing)));
    bool ok = finite_v(v);
    uint flags = uint(level_index) | FLAG_OWN | FLAG_SAMPLED | (ok ? 0u : FLAG_BAD);
    imageStore(fine_values, p, quantize(v));
    imageStore(fine_flags, p, uvec4(flags, 0u, 0u, 0u));
}
