#version 430
// Take the samples a level asked for: one invocation per entry of the compacted sample list, so pixels
// that interpolate cost nothing here (on llvmpipe a SIMD lane that interpolates would otherwise still wait
// for a neighbour that samples). The sampler's GLSL is spliced in as "sampler.glsl". A dispatch takes the
// entries list_offset .. min(count, list_end) (the whole list in one indirect dispatch, or chunks).
layout(local_size_x = 64) in;
#include "common.glsl"

layout(binding = 2, STORAGE_FORMAT) writeonly uniform image2D fine_values;
layout(binding = 3, r8ui) writeonly uniform uimage2D fine_flags;
layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) readonly uniform uimage2D sample_list;
uniform float spacing;
uniform int level_index;
uniform uint list_offset;
uniform uint list_end;

#define PYRAMID_FINER_LEVEL 1  // (for the sampler: gpu/sampler.py)
#include "sampler.glsl"

void main() {
    uint idx = gl_GlobalInvocationID.x + list_offset;
    if (idx >= min(counts[level_index], list_end)) return;
    ivec2 p = unpack_pixel(imageLoad(sample_list, list_texel(idx)).r);
    vec4 v = active_channels(pyramid_sample(level_position(p, spacing)));
    bool ok = finite_v(v);
    imageStore(fine_values, p + APRON, quantize(v));
    imageStore(fine_flags, p + APRON, uvec4(uint(level_index) | FLAG_OWN | FLAG_SAMPLED | (ok ? 0u : FLAG_BAD), 0u, 0u, 0u));
}
