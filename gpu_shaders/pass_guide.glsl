#version 430
// The geometry guide of every output pixel (core/guide.py), from the sampler's pyramid_guide: one fragment
// pass over the output, before the first guided level.
// PYRAMID_GUIDE_UNTRACED: the sampler's pyramid_guide_untraced instead, which traces no ray; the pixels where
// it would need one are listed (the guide's counter and the sample list, free before the levels' samples)
// for pass_guide_deferred.glsl, which overwrites their guide texel.
#include "common.glsl"

layout(location = 0) out uvec4 guide_out;

#if PYRAMID_GUIDE_UNTRACED
layout(std430, binding = 0) buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) writeonly uniform uimage2D sample_list;
#endif

#include "sampler.glsl"

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
#if PYRAMID_GUIDE_UNTRACED
    uvec4 g;
    if (!pyramid_guide_untraced(p, g)) {
        imageStore(sample_list, list_texel(atomicAdd(counts[GUIDE_DEFERRED_COUNTER], 1u)),
                   uvec4(pack_pixel(p), 0u, 0u, 0u));
    }
    guide_out = g;
#else
    guide_out = pyramid_guide(p);
#endif
}
