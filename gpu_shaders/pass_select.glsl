#version 430
// One finer level: per fine pixel, sample (append to the sample list) or interpolate from the coarser
// level (core/reference.py: _refine_centre, _refine_nested). Extra defines: FOOTPRINT (centre placement:
// any coarse pixel of the bilinear footprint refines).
layout(local_size_x = 8, local_size_y = 8) in;
#include "common.glsl"

layout(binding = 0, STORAGE_FORMAT) readonly uniform image2D coarse_values;
layout(binding = 1, r8ui) readonly uniform uimage2D coarse_flags;
layout(binding = 2, STORAGE_FORMAT) writeonly uniform image2D fine_values;
layout(binding = 3, r8ui) writeonly uniform uimage2D fine_flags;
layout(binding = 4, r32f) readonly uniform image2D metric_in;
layout(std430, binding = 0) buffer Counters { uint counts[]; };
layout(std430, binding = 1) writeonly buffer SampleList { uint sample_list[]; };
uniform ivec2 coarse_size;
uniform ivec2 fine_size;
uniform float threshold;
uniform int level_index;  // of the fine level

#include "coarse_fetch.glsl"

bool exceeds(float m) { return m > threshold || !finite_f(m); }
uint origin_of(ivec2 q) { return imageLoad(coarse_flags, q).r & FLAG_ORIGIN; }

shared uint group_count;
shared uint group_base;

#if PLACEMENT_NESTED
// Cell (a, b) spans coarse pixels a..a+1, b..b+1; the far corner of an edge cell is virtual (its metric
// is the edge pixel's, as core/reference.py pads it).
bool cell_refines(int ca, int cb) {
    if (ca < 0 || ca >= coarse_size.y || cb < 0 || cb >= coarse_size.x) return false;
    int a1 = min(ca + 1, coarse_size.y - 1), b1 = min(cb + 1, coarse_size.x - 1);
    float m00 = imageLoad(metric_in, ivec2(cb, ca)).r;
    float m01 = imageLoad(metric_in, ivec2(b1, ca)).r;
    float m10 = imageLoad(metric_in, ivec2(cb, a1)).r;
    float m11 = imageLoad(metric_in, ivec2(b1, a1)).r;
    precise float cell = 0.25 * (((m00 + m01) + m10) + m11);
    return exceeds(cell);
}

uint clamped_origin(ivec2 q) { return origin_of(clamp(q, ivec2(0), coarse_size - 1)); }
#endif

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    bool inside = p.x < fine_size.x && p.y < fine_size.y;
    bool need = false;
    bool write = false;  // write an interpolated (or copied) value now
    vec4 value = vec4(0.0);
    uint flags = 0u;
    if (inside) {
#if PLACEMENT_NESTED
        int a = p.y >> 1, b = p.x >> 1;
        bool oddx = (p.x & 1) == 1, oddy = (p.y & 1) == 1;
        if (!oddx && !oddy) {  // a coarse pixel: carried over as it is
            ivec2 q = ivec2(b, a);
            value = coarse_raw(q);
            flags = imageLoad(coarse_flags, q).r & ~FLAG_SAMPLED;
            write = true;
        } else if (oddx && !oddy) {  // horizontal edge midpoint, between coarse (a, b) and (a, b+1)
            bool b0, b1;
            vec4 v0 = coarse_fetch(ivec2(b, a), false, b0), v1 = coarse_fetch(ivec2(b + 1, a), false, b1);
            need = cell_refines(a - 1, b) || cell_refines(a, b) || b0 || b1;
            precise vec4 mid = 0.5 * (v0 + v1);
            value = mid;
            flags = max(clamped_origin(ivec2(b, a)), clamped_origin(ivec2(b + 1, a)));
            write = !need;
        } else if (!oddx && oddy) {  // vertical edge midpoint, between coarse (a, b) and (a+1, b)
            bool b0, b1;
            vec4 v0 = coarse_fetch(ivec2(b, a), false, b0), v1 = coarse_fetch(ivec2(b, a + 1), false, b1);
            need = cell_refines(a, b - 1) || cell_refines(a, b) || b0 || b1;
            precise vec4 mid = 0.5 * (v0 + v1);
            value = mid;
            flags = max(clamped_origin(ivec2(b, a)), clamped_origin(ivec2(b, a + 1)));
            write = !need;
        } else {  // cell centre: sampled if the cell refines, else filled from its edges (pass_fill)
            need = cell_refines(a, b);
            flags = 0u;
            value = vec4(0.0);
            write = !need;
        }
#else
        // Bilinear taps at coarse coordinate u = p/2 - 0.25 (weights 0.25/0.75).
        int y0 = (p.y - 1) >> 1, x0 = (p.x - 1) >> 1;
        float wy1 = (p.y & 1) == 0 ? 0.75 : 0.25, wx1 = (p.x & 1) == 0 ? 0.75 : 0.25;
        float wy0 = 1.0 - wy1, wx0 = 1.0 - wx1;
        bool b00, b01, b10, b11;
        vec4 v00 = coarse_fetch(ivec2(x0, y0), false, b00);
        vec4 v01 = coarse_fetch(ivec2(x0 + 1, y0), false, b01);
        vec4 v10 = coarse_fetch(ivec2(x0, y0 + 1), false, b10);
        vec4 v11 = coarse_fetch(ivec2(x0 + 1, y0 + 1), false, b11);
        precise vec4 row0 = wx0 * v00 + wx1 * v01;
        precise vec4 row1 = wx0 * v10 + wx1 * v11;
        precise vec4 interp = wy0 * row0 + wy1 * row1;
        ivec2 parent = p >> 1;
#if FOOTPRINT
        ivec2 hi = coarse_size - 1;
        bool decide = exceeds(imageLoad(metric_in, clamp(ivec2(x0, y0), ivec2(0), hi)).r)
                   || exceeds(imageLoad(metric_in, clamp(ivec2(x0 + 1, y0), ivec2(0), hi)).r)
                   || exceeds(imageLoad(metric_in, clamp(ivec2(x0, y0 + 1), ivec2(0), hi)).r)
                   || exceeds(imageLoad(metric_in, clamp(ivec2(x0 + 1, y0 + 1), ivec2(0), hi)).r);
#else
        bool decide = exceeds(imageLoad(metric_in, parent).r);
#endif
        need = decide || b00 || b01 || b10 || b11;
        value = interp;
        flags = origin_of(parent);
        write = !need;
#endif
    }
    if (write) {
        imageStore(fine_values, p, quantize(value));
        imageStore(fine_flags, p, uvec4(flags, 0u, 0u, 0u));
    }

    // Append the pixels that need a sample: one atomic per work group on the global counter.
    if (gl_LocalInvocationIndex == 0u) group_count = 0u;
    barrier();
    uint slot = 0u;
    if (need) slot = atomicAdd(group_count, 1u);
    barrier();
    if (gl_LocalInvocationIndex == 0u) group_base = atomicAdd(counts[level_index], group_count);
    barrier();
    if (need) sample_list[group_base + slot] = pack_pixel(p);
}
