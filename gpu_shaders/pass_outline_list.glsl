#version 430
// The output pixels on an outline, listed for pass_outline.glsl: those that do not lie on the same surface
// as one of their 4 neighbours by the geometry guide's rule (guide.glsl; the background is a surface of its
// own). One invocation per output pixel, in 8x8 work groups; a dispatch covers work-group rows group_row0 on
// (Pace).
layout(local_size_x = 8, local_size_y = 8) in;
#include "common.glsl"
#include "guide.glsl"

layout(std430, binding = 0) buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) writeonly uniform uimage2D sample_list;
uniform ivec2 out_size;
uniform int group_row0;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.x, gl_GlobalInvocationID.y + 8u * uint(group_row0));
    if (p.x >= out_size.x || p.y >= out_size.y) return;
    uvec4 g = guide_at(p, out_size, 1);
    bool outline = !same_surface(g, guide_at(p + ivec2(1, 0), out_size, 1))
                || !same_surface(g, guide_at(p - ivec2(1, 0), out_size, 1))
                || !same_surface(g, guide_at(p + ivec2(0, 1), out_size, 1))
                || !same_surface(g, guide_at(p - ivec2(0, 1), out_size, 1));
    if (outline) {
        imageStore(sample_list, list_texel(atomicAdd(counts[OUTLINE_COUNTER], 1u)), uvec4(pack_pixel(p), 0u, 0u, 0u));
    }
}
