#version 430
// Nested placement, in place on the fine level: cell centres that were not sampled become the mean of the
// cell's four edge midpoints, which may be samples taken for a neighbouring cell; the corners stand in when
// an edge is not finite (core/reference.py: _fill_centres). The row and column just past the level (in its
// apron) hold the extended lattice's virtual points, written by pass_select; pass_apron runs after this.
// GUIDED: the mean of the edge midpoints on the centre's surface only (guide.glsl; pass_select sampled the
// centres that have none). One invocation per cell (compute: it touches a quarter of the pixels, and only
// those).
layout(local_size_x = 8, local_size_y = 8) in;
#include "common.glsl"

layout(binding = 0, STORAGE_FORMAT) uniform image2D fine_values;
layout(binding = 1, r8ui) uniform uimage2D fine_flags;
uniform ivec2 fine_size;
uniform int group_row0;  // the first work-group row of this dispatch (Pace.dispatch runs a level in bands)
#if GUIDED
#include "guide.glsl"
#endif

vec4 at(ivec2 q) { return imageLoad(fine_values, q + APRON); }
uint flags_at(ivec2 q) { return imageLoad(fine_flags, q + APRON).r; }

void main() {
    ivec2 p = 2 * (ivec2(gl_GlobalInvocationID.xy) + ivec2(0, int(gl_WorkGroupSize.y) * group_row0)) + 1;
    if (p.x >= fine_size.x || p.y >= fine_size.y) return;
    if ((flags_at(p) & FLAG_SAMPLED) != 0u) return;
    uint fu = flags_at(p + ivec2(0, -1)), fd = flags_at(p + ivec2(0, 1));
    uint fl = flags_at(p + ivec2(-1, 0)), fr = flags_at(p + ivec2(1, 0));
    vec4 value;
    bool corners_stand_in = ((fu | fd | fl | fr) & FLAG_BAD) != 0u;
    precise vec4 edges = 0.25 * (((at(p + ivec2(0, -1)) + at(p + ivec2(0, 1))) + at(p + ivec2(-1, 0)))
                                 + at(p + ivec2(1, 0)));
#if GUIDED
    if (guide_fine_stride > 0) {
        uvec4 g = guide_at(p, fine_size, guide_fine_stride);
        bool uu = same_surface(g, guide_at(p + ivec2(0, -1), fine_size, guide_fine_stride));
        bool ud = same_surface(g, guide_at(p + ivec2(0, 1), fine_size, guide_fine_stride));
        bool ul = same_surface(g, guide_at(p + ivec2(-1, 0), fine_size, guide_fine_stride));
        bool ur = same_surface(g, guide_at(p + ivec2(1, 0), fine_size, guide_fine_stride));
        // Only the edges that are used decide whether the corners stand in.
        corners_stand_in = (((uu ? fu : 0u) | (ud ? fd : 0u) | (ul ? fl : 0u) | (ur ? fr : 0u)) & FLAG_BAD) != 0u;
        precise vec4 total = (((uu ? at(p + ivec2(0, -1)) : vec4(0.0)) + (ud ? at(p + ivec2(0, 1)) : vec4(0.0)))
                              + (ul ? at(p + ivec2(-1, 0)) : vec4(0.0))) + (ur ? at(p + ivec2(1, 0)) : vec4(0.0));
        precise float n = ((float(uu) + float(ud)) + float(ul)) + float(ur);
        edges = total / max(n, 1.0);
    }
#endif
    if (corners_stand_in) {
        precise vec4 corners = 0.25 * (((at(p + ivec2(-1, -1)) + at(p + ivec2(1, -1))) + at(p + ivec2(-1, 1)))
                                       + at(p + ivec2(1, 1)));
        value = corners;
    } else {
        value = edges;
    }
    uint origin = max(max(fu & FLAG_ORIGIN, fd & FLAG_ORIGIN), max(fl & FLAG_ORIGIN, fr & FLAG_ORIGIN));
    imageStore(fine_values, p + APRON, quantize(value));
    imageStore(fine_flags, p + APRON, uvec4(origin, 0u, 0u, 0u));
}
