#version 430
// The compacted sample list of one level: every fine pixel pass_select marked (FLAG_SAMPLED before the
// sample pass). One invocation per COMPACT_TILE x COMPACT_TILE block of pixels (defines, gpu/pyramid.py;
// no barriers, one global atomic per block):
// the block's marked pixels get consecutive slots in row order within the block, so the sample pass's SIMD
// lanes hold neighbouring pixels whose sampler costs are alike (on llvmpipe a vector of lanes runs until
// its slowest lane is done), as a fragment pass's 4x4 blocks would.
layout(local_size_x = COMPACT_GROUP, local_size_y = COMPACT_GROUP) in;
#include "common.glsl"

const int TILE = COMPACT_TILE;  // TILE * TILE <= 32: the marks fit one 32-bit word

layout(binding = 3, r8ui) readonly uniform uimage2D fine_flags;
layout(std430, binding = 0) buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) writeonly uniform uimage2D sample_list;
uniform ivec2 fine_size;
uniform int level_index;

void main() {
    ivec2 origin = TILE * ivec2(gl_GlobalInvocationID.xy);
    if (origin.x >= fine_size.x || origin.y >= fine_size.y) return;
    uint marks = 0u;
    for (int i = 0; i < TILE * TILE; ++i) {
        ivec2 p = origin + ivec2(i % TILE, i / TILE);
        bool inside = p.x < fine_size.x && p.y < fine_size.y;
        if (inside && (imageLoad(fine_flags, p + APRON).r & FLAG_SAMPLED) != 0u) marks |= 1u << uint(i);
    }
    if (marks == 0u) return;
    uint slot = atomicAdd(counts[level_index], uint(bitCount(marks)));
    while (marks != 0u) {
        int i = findLSB(marks);
        marks &= marks - 1u;
        imageStore(sample_list, list_texel(slot++), uvec4(pack_pixel(origin + ivec2(i % TILE, i / TILE)), 0u, 0u, 0u));
    }
}
