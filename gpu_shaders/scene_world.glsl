// The world's radiance: uniform (world_color), or world_color times an environment image, and what a
// surface reflects of it. scene/environment.py makes the maps and is the numpy twin of these lookups.
// Include after scene_surface.glsl.
//
// Defines: SCENE_HAS_ENVIRONMENT; with it SCENE_ENV_PROJECTION (0 equirectangular, 1 mirror ball),
// SCENE_ENV_FIRST (the texture header of level 0; the levels follow it, then the irradiance map),
// SCENE_ENV_LEVELS, SCENE_ENV_WIDTH (level 0's width), SCENE_ENV_DIFFUSE_LOD (the level diffuse and AO rays
// read), SCENE_ENV_PEAK (the world has a peak, sampled as a light: world_peak_sample; its two tables follow
// the irradiance map) and SCENE_ENV_PEAK_W, SCENE_ENV_PEAK_H (its grid), SCENE_ENV_CLAMP (the luminance
// where the rest ends).

#include "specular.glsl"

uniform mat3 world_direction_matrix;  // world direction -> the image's (the Mapping node's rotation and scale)

#if SCENE_HAS_ENVIRONMENT
// Equirectangular coordinates of a direction (straight up or down: the centre column, as numpy's
// arctan2(0, 0) = 0; GLSL leaves atan(0, 0) undefined).
vec2 equirect_uv(vec3 d) {
    float phi = d.x == 0.0 && d.y == 0.0 ? 0.0 : atan(d.y, d.x);
    return vec2(0.5 - phi / (2.0 * SCENE_PI), 0.5 + atan(d.z, sqrt(d.x * d.x + d.y * d.y)) / SCENE_PI);
}

// Image coordinates of a direction as Cycles maps it (scene/environment.py: direction_to_uv).
vec2 world_uv(vec3 d) {
#if SCENE_ENV_PROJECTION == 0
    return equirect_uv(d);
#else
    vec3 n = normalize(d);
    float div = 2.0 * sqrt(max(-0.5 * (n.y - 1.0), 0.0));
    if (!(div > 0.0)) div = 1.0;
    return vec2(0.5 * (n.x / div + 1.0), 0.5 * (n.z / div + 1.0));
#endif
}
#endif

// Radiance arriving along dir, from the prefiltered level lod (0 sharp; fractional levels blend two).
#if SCENE_HAS_ENVIRONMENT
// The environment image along world direction dir, between the two prefiltered levels around lod (without
// the world's multiplier).
vec3 world_image(vec3 dir, float lod) {
    vec2 uv = world_uv(world_direction_matrix * dir);
    int l0 = int(floor(lod));
    float f = lod - float(l0);
    int l1 = min(l0 + 1, SCENE_ENV_LEVELS - 1);
    vec3 a = texture_lookup(SCENE_ENV_FIRST + l0, uv).rgb;
    vec3 b = texture_lookup(SCENE_ENV_FIRST + l1, uv).rgb;
    return a * (1.0 - f) + b * f;
}
#endif

vec3 world_radiance(vec3 dir, float lod) {
#if SCENE_HAS_ENVIRONMENT
    return world_color * world_image(dir, lod);
#else
    return world_color;
#endif
}

// What diffuse and AO rays that escape the scene bring back: the rest of the world (the peak is a light of
// its own), from a blurred level (less variance, no lost detail).
vec3 world_diffuse_radiance(vec3 dir) {
#if SCENE_HAS_ENVIRONMENT
    vec3 t = world_image(dir, float(SCENE_ENV_DIFFUSE_LOD));
#if SCENE_ENV_PEAK
    float y = luminance(t);
    if (y > float(SCENE_ENV_CLAMP)) t *= float(SCENE_ENV_CLAMP) / max(y, 1e-30);
#endif
    return world_color * t;
#else
    return world_color;
#endif
}

#if SCENE_ENV_PEAK
// A direction drawn from the peak's power for u in [0, 1)^2 (scene/environment.py sample_peak): the row
// from the cumulative distribution over rows, the texel from its row's, the point within it from what is
// left of u; its world direction, solid-angle density and the peak's radiance there.
void world_peak_sample(vec2 u, out vec3 dir, out float pdf, out vec3 radiance) {
    ivec4 cells = scene_texture[SCENE_ENV_FIRST + SCENE_ENV_LEVELS + 1];
    ivec4 rows = scene_texture[SCENE_ENV_FIRST + SCENE_ENV_LEVELS + 2];
    int lo = 0, hi = SCENE_ENV_PEAK_H - 1;
    while (lo < hi) {  // the first row whose cumulative value exceeds u.y
        int mid = (lo + hi) / 2;
        if (texel(rows, ivec2(mid, 0)).r > u.y) hi = mid; else lo = mid + 1;
    }
    int i = lo;
    float r0 = i > 0 ? texel(rows, ivec2(i - 1, 0)).r : 0.0;
    float pr = texel(rows, ivec2(i, 0)).r - r0;
    lo = 0;
    hi = SCENE_ENV_PEAK_W - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (texel(cells, ivec2(mid, i)).a > u.x) hi = mid; else lo = mid + 1;
    }
    int j = lo;
    float c0 = j > 0 ? texel(cells, ivec2(j - 1, i)).a : 0.0;
    vec4 cell = texel(cells, ivec2(j, i));
    float pc = cell.a - c0;
    float fy = clamp((u.y - r0) / max(pr, 1e-30), 0.0, 1.0);
    float fx = clamp((u.x - c0) / max(pc, 1e-30), 0.0, 1.0);
    float uu = (float(j) + fx) / float(SCENE_ENV_PEAK_W);
    float vv = (float(i) + fy) / float(SCENE_ENV_PEAK_H);
    float lat = (vv - 0.5) * SCENE_PI;
    float phi = (0.5 - uu) * (2.0 * SCENE_PI);
    dir = vec3(cos(lat) * cos(phi), cos(lat) * sin(phi), sin(lat));
    pdf = pr * pc * float(SCENE_ENV_PEAK_W * SCENE_ENV_PEAK_H) / (2.0 * SCENE_PI * SCENE_PI * max(cos(lat), 1e-6));
    radiance = world_color * cell.rgb;
}
#endif

// E(n) / pi of the world's rest at a surface of normal n that nothing occludes: the diffuse light D it gives.
vec3 world_irradiance(vec3 n) {
#if SCENE_HAS_ENVIRONMENT
    return world_color * texture_lookup(SCENE_ENV_FIRST + SCENE_ENV_LEVELS, equirect_uv(n)).rgb;
#else
    return world_color;
#endif
}

// What a glossy lobe of `roughness` around mirror direction r of a surface of normal n reflects of the world:
// the prefiltered levels read at texels LOBE_TEXELS x 2 GGX alpha wide (alpha = roughness^2 radians; the
// lobe's half energy), and where the surface's horizon cuts the lobe's reach (LOBE_REACH alpha), at the
// middle of what lies above it with the blur narrowed to its width (scene/environment.py:
// reflection_lookup, whose comment has the measurements).
const float LOBE_TEXELS = 1.7;
const float LOBE_REACH = 4.0;
const float SHARPEST = 0.002;
vec3 world_reflection(vec3 n, vec3 r, float roughness) {
#if SCENE_HAS_ENVIRONMENT
    float a = roughness * roughness;  // GGX alpha
    float reach = LOBE_REACH * max(a, SHARPEST);
    float e = asin(clamp(dot(n, r), 0.0, 1.0));
    float lo = max(e - reach, 0.0), hi = e + reach;
    float centre = min(max(e, 0.5 * (lo + hi)), 0.5 * SCENE_PI);
    float narrow = (hi - lo) / (2.0 * reach);
    vec3 along = r - sin(e) * n;
    float len = length(along);
    along = len > 1e-6 ? along / len : vec3(0.0);
    vec3 dir = cos(centre) * along + sin(centre) * n;
    float lod = clamp(log2(float(SCENE_ENV_WIDTH) * max(LOBE_TEXELS * a * narrow, SHARPEST) / SCENE_PI), 0.0,
                      float(SCENE_ENV_LEVELS - 1));
    return world_radiance(dir, lod);
#else
    return world_color;
#endif
}
