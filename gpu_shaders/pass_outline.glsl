#version 430
// Outline antialiasing of the output image: at each pixel pass_outline_list.glsl listed, the sampler's
// pyramid_antialias(pixel, colour, size) replaces the colour, from more camera rays, the light of the
// output's level (the values pass_output.glsl read; pyramid_light_at) and the geometry guide
// (pyramid_guide_at). One invocation per entry, 64 entries per work-group row; a dispatch covers rows
// group_row0 on (Pace). A pixel whose colour is not finite keeps it.
layout(local_size_x = 64) in;
#define PYRAMID_ANTIALIAS_PASS 1
#include "common.glsl"
#include "guide.glsl"

layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) readonly uniform uimage2D sample_list;
layout(binding = OUTLINE_IMAGE_UNIT, rgba32f) restrict uniform image2D out_image;
VALUES_INPUT(UNIT_LEVEL_VALUES, level_values);
uniform ivec2 out_size;
uniform int group_row0;

vec4 pyramid_light_at(ivec2 q) { return LOAD_VALUES(level_values, q + APRON); }
uvec4 pyramid_guide_at(ivec2 q) { return guide_at(q, out_size, 1); }

#include "sampler.glsl"

void main() {
    uint idx = (gl_WorkGroupID.y + uint(group_row0)) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (idx >= counts[OUTLINE_COUNTER]) return;
    ivec2 p = unpack_pixel(imageLoad(sample_list, list_texel(idx)).r);
    vec4 c = imageLoad(out_image, p);
    if (finite_v(c)) imageStore(out_image, p, pyramid_antialias(p, c, out_size));
}
