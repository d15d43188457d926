#version 430
// Nested placement: cell centres that were not sampled become the mean of the cell's four edge
// midpoints, which may be samples taken for a neighbouring cell; the corners stand in when an edge is
// not finite (core/reference.py: _fill_centres). An edge past the fine level's far edge is virtual: it is
// interpolated from the coarse level (with its border rule). One invocation per cell.
layout(local_size_x = 8, local_size_y = 8) in;
#include "common.glsl"

layout(binding = 0, STORAGE_FORMAT) readonly uniform image2D coarse_values;
layout(binding = 1, r8ui) readonly uniform uimage2D coarse_flags;
layout(binding = 2, STORAGE_FORMAT) uniform image2D fine_values;
layout(binding = 3, r8ui) uniform uimage2D fine_flags;
uniform ivec2 coarse_size;
uniform ivec2 fine_size;

#include "coarse_fetch.glsl"

// The fine edge midpoint q, between coarse pixels c0 and c1; virtual when q is past the fine level.
vec4 edge(ivec2 q, ivec2 c0, ivec2 c1, out uint flags) {
    if (q.x < fine_size.x && q.y < fine_size.y) {
        flags = imageLoad(fine_flags, q).r;
        return imageLoad(fine_values, q);
    }
    bool b0, b1;
    vec4 v0 = coarse_fetch(c0, false, b0), v1 = coarse_fetch(c1, false, b1);
    precise vec4 mid = 0.5 * (v0 + v1);
    uint o0 = imageLoad(coarse_flags, clamp(c0, ivec2(0), coarse_size - 1)).r & FLAG_ORIGIN;
    uint o1 = imageLoad(coarse_flags, clamp(c1, ivec2(0), coarse_size - 1)).r & FLAG_ORIGIN;
    flags = max(o0, o1) | ((b0 || b1) ? FLAG_BAD : 0u);
    return quantize(mid);
}

void main() {
    ivec2 cell = ivec2(gl_GlobalInvocationID.xy);
    ivec2 p = 2 * cell + 1;
    if (p.x >= fine_size.x || p.y >= fine_size.y) return;
    if ((imageLoad(fine_flags, p).r & FLAG_SAMPLED) != 0u) return;
    int a = cell.y, b = cell.x;
    uint fu, fd, fl, fr;
    vec4 up = edge(p + ivec2(0, -1), ivec2(b, a), ivec2(b + 1, a), fu);
    vec4 down = edge(p + ivec2(0, 1), ivec2(b, a + 1), ivec2(b + 1, a + 1), fd);
    vec4 left = edge(p + ivec2(-1, 0), ivec2(b, a), ivec2(b, a + 1), fl);
    vec4 right = edge(p + ivec2(1, 0), ivec2(b + 1, a), ivec2(b + 1, a + 1), fr);
    vec4 value;
    if (((fu | fd | fl | fr) & FLAG_BAD) != 0u) {
        bool bb;
        vec4 c00 = coarse_fetch(ivec2(b, a), false, bb), c01 = coarse_fetch(ivec2(b + 1, a), false, bb);
        vec4 c10 = coarse_fetch(ivec2(b, a + 1), false, bb), c11 = coarse_fetch(ivec2(b + 1, a + 1), false, bb);
        precise vec4 corners = 0.25 * (((c00 + c01) + c10) + c11);
        value = corners;
    } else {
        precise vec4 edges = 0.25 * (((up + down) + left) + right);
        value = edges;
    }
    uint origin = max(max(fu & FLAG_ORIGIN, fd & FLAG_ORIGIN), max(fl & FLAG_ORIGIN, fr & FLAG_ORIGIN));
    imageStore(fine_values, p, quantize(value));
    imageStore(fine_flags, p, uvec4(origin, 0u, 0u, 0u));
}
