#version 430
// Trace a buffer of rays through the scene BVH (tests and benchmarks; gpu/tracer.py GPUTracer.trace).
// Rays: 2 vec4 each, (origin, tmin) and (direction, tmax), camera-relative. TRACE_ANY 0: closest hit,
// 2 vec4 out per ray, (t, u, v, instance bits) and (primitive bits, 0, 0, 0); t = inf on a miss.
// TRACE_ANY 1: one int per ray, 1 when anything lies between tmin and tmax.
layout(local_size_x = 64) in;
#include "bvh_traverse.glsl"

layout(std430, binding = 0) readonly restrict buffer TraceRays { vec4 trace_rays[]; };
#if TRACE_ANY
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
#if TRACE_ANY
    trace_occluded[i] = trace_any(a.xyz, b.xyz, a.w, b.w) ? 1 : 0;
#else
    Hit hit;
    bool found = trace_closest(a.xyz, b.xyz, a.w, b.w, hit);
    float t = found ? hit.t : uintBitsToFloat(0x7f800000u);
    trace_hits[2 * i] = vec4(t, hit.uv, intBitsToFloat(hit.instance));
    trace_hits[2 * i + 1] = vec4(intBitsToFloat(hit.primitive), 0.0, 0.0, 0.0);
#endif
}
