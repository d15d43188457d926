#version 430
// Sample every pixel of a level (the coarsest one). A fragment pass; the sampler's GLSL is spliced in as
// "sampler.glsl" and defines vec4 pyramid_sample(vec2 pos), pos in output-pixel units.
#include "common.glsl"

layout(location = 0) out vec4 fine_value;
layout(location = 1) out uint fine_flags;
uniform float spacing;
uniform int level_index;
// The first look (a viewport's first image): part 1 samples only the level's pixels on a lattice of
// grid_stride (both coordinates multiples of it) into a small level of their own (one texel per lattice
// point, drawn over that level's interior); part 2 samples the others and copies the lattice from that small
// level (bound as coarse_values / coarse_flags). Part 0 samples every pixel. Each pixel's value is the one a
// single pass gives.
uniform int grid_stride;
uniform int grid_part;
VALUES_INPUT(UNIT_COARSE_VALUES, coarse_values);
PYRAMID_INPUT(UNIT_COARSE_FLAGS, r8ui, uimage2D, usampler2D, coarse_flags);

#define PYRAMID_COARSEST_LEVEL 1  // (for the sampler: gpu/sampler.py)
#include "sampler.glsl"

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy) - APRON;  // the pass covers the level's interior
    if (grid_part == 1) {
        p *= grid_stride;
    } else if (grid_part == 2 && p.x % grid_stride == 0 && p.y % grid_stride == 0) {
        ivec2 q = p / grid_stride + APRON;
        fine_value = LOAD_VALUES(coarse_values, q);
        fine_flags = LOAD_INPUT(coarse_flags, q).r;
        return;
    }
    vec4 v = active_channels(pyramid_sample(level_position(p, spacing)));
    fine_value = quantize(v);
    fine_flags = uint(level_index) | FLAG_OWN | FLAG_SAMPLED | (finite_v(v) ? 0u : FLAG_BAD);
}
