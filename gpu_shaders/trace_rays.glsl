#version 430
// Trace a buffer of rays through the scene BVH (tests and benchmarks; gpu/tracer.py GPUTracer).
// Rays: 2 vec4 each, (origin, tmin) and (direction, tmax), camera-relative.
//   TRACE_MODE 0: closest hit; out 2 vec4 per ray, (t, u, v, instance bits), (primitive bits, 0, 0, 0),
//                 t = inf on a miss.
//   TRACE_MODE 1: any hit; out one int per ray, 1 when anything lies between tmin and tmax.
//   TRACE_MODE 2: closest hit plus what a shader reads at it; out 3 vec4 per ray, the two of mode 0
//                 with (mesh bits, attribute index bits, 0, 0) in the second, then the geometric normal.
//   TRACE_MODE 3: offset_ray_origin(p, n) for p = the "origin" and n = the "direction" of each ray;
//                 out one vec4 per ray.
layout(local_size_x = 64) in;
#include "bvh_traverse.glsl"

layout(std430, binding = 0) readonly restrict buffer TraceRays { vec4 trace_rays[]; };
#if TRACE_MODE == 1
layout(std430, binding = 1) writeonly restrict buffer TraceOccluded { int trace_occluded[]; };
#else
layout(std430, binding = 1) writeonly restrict buffer TraceHits { vec4 trace_hits[]; };
#endif
uniform uint ray_offset;
uniform uint ray_count;

void main() {
    uint i = gl_GlobalInvocationID.x + ray_offset;
    if (i >= ray_count) return;
    vec4 a = trace_rays[2 * i];
    vec4 b = trace_rays[2 * i + 1];
#if TRACE_MODE == 1
    trace_occluded[i] = trace_any(a.xyz, b.xyz, a.w, b.w) ? 1 : 0;
#elif TRACE_MODE == 3
    trace_hits[i] = vec4(offset_ray_origin(a.xyz, b.xyz), 0.0);
#else
    Hit hit;
    bool found = trace_closest(a.xyz, b.xyz, a.w, b.w, hit);
    float t = found ? hit.t : uintBitsToFloat(0x7f800000u);
#if TRACE_MODE == 0
    trace_hits[2 * i] = vec4(t, hit.uv, intBitsToFloat(hit.instance));
    trace_hits[2 * i + 1] = vec4(intBitsToFloat(hit.primitive), 0.0, 0.0, 0.0);
#else
    int mesh = found ? instance_mesh(hit.instance) : -1;
    int attribute_index = found ? mesh_triangle_base(mesh) + hit.primitive : -1;
    trace_hits[3 * i] = vec4(t, hit.uv, intBitsToFloat(hit.instance));
    trace_hits[3 * i + 1] = vec4(intBitsToFloat(hit.primitive), intBitsToFloat(mesh), intBitsToFloat(attribute_index), 0.0);
    trace_hits[3 * i + 2] = vec4(found ? hit_geometric_normal(hit) : vec3(0.0), 0.0);
#endif
#endif
}
