// The geometry guide's same-surface rule (core/guide.py, the same float32 operations), for the pyramid's
// guided passes (guide.glsl) and the scene sampler's reflection grid (scene_sampler.glsl). A guide texel is
// (surface id, distance bits, plane offset bits, octahedral normal 16+16); GUIDE_NONE where no surface is.
// Defines: GUIDE_NORMAL_COS, GUIDE_PLANE_TOLERANCE, GUIDE_NORMAL_SCALE (2/65535 as float32; core/guide.py
// GLSL_DEFINES). Included once however many files include it.
#ifndef GUIDE_RULE_INCLUDED
#define GUIDE_RULE_INCLUDED 1

const uint GUIDE_NONE = 0xFFFFFFFFu;

vec3 guide_normal(uint q) {
    precise float u = float(q & 0xFFFFu) * GUIDE_NORMAL_SCALE - 1.0;
    precise float v = float(q >> 16) * GUIDE_NORMAL_SCALE - 1.0;
    precise float z = (1.0 - abs(u)) - abs(v);
    precise float fu = (1.0 - abs(v)) * (u >= 0.0 ? 1.0 : -1.0);
    precise float fv = (1.0 - abs(u)) * (v >= 0.0 ? 1.0 : -1.0);
    float x = z < 0.0 ? fu : u, y = z < 0.0 ? fv : v;
    precise float len = sqrt((x * x + y * y) + z * z);
    precise vec3 n = vec3(x / len, y / len, z / len);
    return n;
}

// same_surface of two guide texels whose normals' cosine `d` is known: (na.x nb.x + na.y nb.y) + na.z nb.z
// of their guide_normal (a pass that also weighs by it decodes each normal once).
bool same_surface_cos(uvec4 a, uvec4 b, float d) {
    precise float dn = sqrt(max(2.0 - 2.0 * d, 0.0));
    precise float tol = (GUIDE_PLANE_TOLERANCE + dn) * max(uintBitsToFloat(a.y), uintBitsToFloat(b.y));
    precise float gap = abs(uintBitsToFloat(a.z) - uintBitsToFloat(b.z));
    bool close = d >= GUIDE_NORMAL_COS && gap <= tol;
    return a.x == b.x && (a.x == GUIDE_NONE || close);
}

bool same_surface(uvec4 a, uvec4 b) {
    vec3 na = guide_normal(a.w), nb = guide_normal(b.w);
    precise float d = (na.x * nb.x + na.y * nb.y) + na.z * nb.z;
    return same_surface_cos(a, b, d);
}
#endif
