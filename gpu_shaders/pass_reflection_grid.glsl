#version 430
// The scene sampler's reflection grid (scene_sampler.glsl: reflection_anchor), one fragment per anchor, before
// the pass that finds the surfaces of a render (gpu/reflection_grid.py).
#include "hash.glsl"
#include "scene_sampler.glsl"

layout(location = 0) out vec4 grid_value;
layout(location = 1) out uvec4 grid_guide;
layout(location = 2) out vec4 grid_lobe;

void main() {
    grid_value = reflection_anchor(ivec2(gl_FragCoord.xy), grid_guide, grid_lobe);
}
