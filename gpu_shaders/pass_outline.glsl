#version 430
// Outline antialiasing of the output image, at the pixels pass_outline_list.glsl listed, in two dispatches
// over the list (one invocation per entry, 64 entries per work-group row; a dispatch covers rows group_row0
// on, Pace):
// - OUTLINE_APPLY 0: each entry's new colour, the sampler's pyramid_antialias(pixel, colour, size), from
//   more camera rays, the output's colours (pyramid_colour_at), the values of the 1:1 level that the output
//   pass read (pyramid_value_at) and the geometry guide (pyramid_guide_at),
//   into the entry's texel of outline_colours (laid out as the list), so that no pixel reads a neighbour
//   this pass already changed; a pixel whose colour is not finite keeps it;
// - OUTLINE_APPLY 1: the new colours into the output image.
layout(local_size_x = 64) in;
#define PYRAMID_ANTIALIAS_PASS 1
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(binding = 5, r32ui) readonly uniform uimage2D sample_list;
uniform ivec2 out_size;
uniform int group_row0;
#if OUTLINE_APPLY
layout(binding = OUTLINE_IMAGE_UNIT, rgba32f) restrict writeonly uniform image2D out_image;
layout(binding = OUTLINE_COLOURS_UNIT, rgba32f) restrict readonly uniform image2D outline_colours;
#else
#include "guide.glsl"
layout(binding = OUTLINE_IMAGE_UNIT, rgba32f) restrict readonly uniform image2D out_image;
layout(binding = OUTLINE_COLOURS_UNIT, rgba32f) restrict writeonly uniform image2D outline_colours;

VALUES_INPUT(UNIT_LEVEL_VALUES, level_values);

vec4 pyramid_colour_at(ivec2 q) { return imageLoad(out_image, q); }
vec4 pyramid_value_at(ivec2 q) { return LOAD_VALUES(level_values, q + APRON); }
uvec4 pyramid_guide_at(ivec2 q) { return guide_at(q, out_size, 1); }

#include "sampler.glsl"
#endif

void main() {
    uint idx = (gl_WorkGroupID.y + uint(group_row0)) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (idx >= counts[OUTLINE_COUNTER]) return;
    ivec2 p = unpack_pixel(imageLoad(sample_list, list_texel(idx)).r);
#if OUTLINE_APPLY
    imageStore(out_image, p, imageLoad(outline_colours, list_texel(idx)));
#else
    vec4 c = imageLoad(out_image, p);
    imageStore(outline_colours, list_texel(idx), finite_v(c) ? pyramid_antialias(p, c, out_size) : c);
#endif
}
