// Sampler: the aurora volume renderer (samplers/aurora.py; paper section "Interactive Aurora Renderer").
// pyramid_sample: tone-mapped auroral curtains and air glow along the camera ray (the expensive, smooth
// channel the pyramid interpolates). pyramid_final: the stars, added once per output pixel after the pyramid
// (section "Channel Demultiplexing": they are cheap but would blink in and out if interpolated).
// Defines (samplers/aurora.py: AuroraSampler.gl_defines): AURORA_SKIP (distance-field jumps through empty
// space, or a plain march), AURORA_STARS, AURORA_MAX_STEPS.
#include "aurora_common.glsl"

// Sum of emission at the march points over [t0, t1) (times the step and over 30 km by the caller).
vec3 aurora_march(vec3 s, vec3 d, float t0, float t1) {
    vec3 sum = vec3(0.0);
    float t = t0;
    int n = 0;
    while (t < t1 && n < AURORA_MAX_STEPS) {
        vec3 p = s + d * t;
        float r = sqrt(aurora_dot(p, p));
        vec2 cg = aurora_map_lookup((p / r).xy);
#if AURORA_SKIP
        // A step of length L moves the map point by at most L: nothing emits within this distance.
        float dist = (aurora_dist_offset - cg.y) * aurora_dist_scale;
        if (dist > aurora_step) {
            t = t + dist;
        } else {
            sum += cg.x * aurora_deposition_lookup(r - 1.0);
            t = t + aurora_step;
        }
#else
        sum += cg.x * aurora_deposition_lookup(r - 1.0);
        t = t + aurora_step;
#endif
        n++;
    }
    return sum;
}

vec4 pyramid_sample(vec2 pos) {
    vec3 s = aurora_cam_pos;
    vec3 d = aurora_ray(pos);
    float t_planet = aurora_planet_hit(s, d);
    float trans = aurora_transmittance(s, d, t_planet);
    vec2 top = aurora_span(s, d, AURORA_TOP);
    vec2 bot = aurora_span(s, d, AURORA_BOTTOM);
    bool hit_bot = bot.y > bot.x;
    // Segment 1: entering the shell down to the bottom sphere (or out the far side), before any air;
    // segment 2: from leaving the bottom sphere out of the shell, behind the air.
    float s1_l = max(top.x, 0.0);
    float s1_h = min(hit_bot ? bot.x : top.y, t_planet);
    float s2_l = hit_bot ? max(bot.y, 0.0) : 0.0;
    float s2_h = hit_bot ? min(top.y, t_planet) : 0.0;
    vec3 a1 = aurora_march(s, d, s1_l, s1_h);
    vec3 a2 = aurora_march(s, d, s2_l, s2_h);
    float scale = aurora_step * (1.0 / AURORA_BRIGHTNESS);
    vec3 aurora = (a1 + trans * a2) * scale;
    vec3 glow = (1.0 - trans) * AURORA_AIR_COLOUR;
    return vec4(aurora_tonemap(aurora + glow), 0.0);
}

#ifdef PYRAMID_HAS_FINAL
vec4 pyramid_final(ivec2 pixel, vec4 value) {
#if AURORA_STARS
    vec3 s = aurora_cam_pos;
    vec3 d = aurora_ray(vec2(pixel) + 0.5);
    float t_planet = aurora_planet_hit(s, d);
    if (t_planet == AURORA_INF) {
        float trans = aurora_transmittance(s, d, t_planet);
        vec3 star = aurora_star_lookup(d);
        float s2 = aurora_dot(star, star);
        value.rgb += trans * (star * (AURORA_STAR_GAIN * s2 * s2));
    }
#endif
    return value;
}
#endif
