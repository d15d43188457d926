#version 430
// Nested placement: which cells refine (core/reference.py: _refine_nested). Cell (a, b) spans coarse
// pixels a..a+1, b..b+1 and refines when the mean of its four corner metrics exceeds the threshold; the far
// corner of an edge cell is virtual and takes the edge pixel's metric. A fragment pass over the coarse level
// writing 1 where the cell refines, so the select pass reads one byte per cell instead of four metrics.
#include "common.glsl"

layout(location = 0) out uint refines;
uniform sampler2D metric_in;
uniform ivec2 coarse_size;
uniform float threshold;

float metric_at(ivec2 q) { return texelFetch(metric_in, min(q, coarse_size - 1), 0).r; }

void main() {
    ivec2 c = ivec2(gl_FragCoord.xy);
    float m00 = metric_at(c), m01 = metric_at(c + ivec2(1, 0));
    float m10 = metric_at(c + ivec2(0, 1)), m11 = metric_at(c + ivec2(1, 1));
    precise float cell = 0.25 * (((m00 + m01) + m10) + m11);
    refines = (cell > threshold || !finite_f(cell)) ? 1u : 0u;
}
