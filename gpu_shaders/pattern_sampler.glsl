// Sampler: procedural test patterns (samplers/pattern.py), same float32 operations as numpy.
uniform int pattern_kind;  // 0 constant, 1 ramp, 2 zoneplate, 3 disc
uniform vec4 pattern_a;
uniform vec4 pattern_b;
uniform vec4 pattern_c;
uniform float pattern_k;

vec4 pyramid_sample(vec2 pos) {
    if (pattern_kind == 0) return pattern_a;
    if (pattern_kind == 1) {
        precise vec4 v = (pattern_a + pos.x * pattern_b) + pos.y * pattern_c;
        return v;
    }
    precise vec2 d = pos - pattern_b.xy;
    precise float r2 = d.x * d.x + d.y * d.y;
    if (pattern_kind == 2) return vec4(0.5 + 0.5 * cos(pattern_k * r2));
    return r2 <= pattern_b.z * pattern_b.z ? pattern_a : pattern_c;
}
