#version 430
// The geometry guide at the pixels pass_guide.glsl listed (PYRAMID_GUIDE_UNTRACED: where the sampler's
// pyramid_guide traces a ray), one invocation per entry, so the rays cost only the pixels that trace them.
// A dispatch covers work-group rows group_row0 on (Pace.dispatch runs it in bands), 64 entries per row.
layout(local_size_x = 64) in;
#include "common.glsl"

layout(binding = 4, rgba32ui) writeonly uniform uimage2D guide_image;
layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) readonly uniform uimage2D sample_list;
uniform int group_row0;

#include "sampler.glsl"

void main() {
    uint idx = (gl_WorkGroupID.y + uint(group_row0)) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (idx >= counts[GUIDE_DEFERRED_COUNTER]) return;
    ivec2 p = unpack_pixel(imageLoad(sample_list, list_texel(idx)).r);
    imageStore(guide_image, p, pyramid_guide(p));
}
