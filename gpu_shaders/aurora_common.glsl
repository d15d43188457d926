// Geometry, atmosphere and table lookups of the aurora renderer (samplers/aurora.py: the same float32
// arithmetic, in the same order). Units: planet radii; the planet is the unit sphere at the origin.
const float AURORA_KM = 1.0 / 6371.0;
const float AURORA_AIR_TOP = 1.0 + 75.0 * AURORA_KM;
const float AURORA_AIR_H = 8.0 * AURORA_KM;          // scale height
const float AURORA_AIR_OPACITY = 100.0;              // optical depth per radius at the surface
const vec3 AURORA_AIR_COLOUR = vec3(0.05 * 0.4, 0.05 * 0.5, 0.05 * 0.7);
const float AURORA_BOTTOM = 1.0 + 80.0 * AURORA_KM;
const float AURORA_TOP = 1.0 + 300.0 * AURORA_KM;
const float AURORA_DEPOSITION_TOP = 300.0 * AURORA_KM;
const float AURORA_BRIGHTNESS = 30.0 * AURORA_KM;
const float AURORA_STAR_GAIN = 0.1;
const float AURORA_INF = uintBitsToFloat(0x7f800000u);

uniform sampler2D aurora_map;         // RG8: curtain brightness, distance-field closeness
uniform sampler2D aurora_deposition;  // RGB32F, width = rows of the table, height 1
uniform sampler2DArray aurora_stars;  // RGB8, 6 cube faces +X -X +Y -Y +Z -Z
uniform vec3 aurora_cam_pos;
uniform vec3 aurora_cam_forward;
uniform vec3 aurora_cam_right;        // scaled: image corners at forward +- right +- up
uniform vec3 aurora_cam_up;
uniform vec2 aurora_out_size;
uniform float aurora_step;            // march step, radii
uniform float aurora_dist_offset;     // distance field decoding: (offset - closeness) * scale radii
uniform float aurora_dist_scale;

float aurora_dot(vec3 a, vec3 b) {
    precise float v = (a.x * b.x + a.y * b.y) + a.z * b.z;
    return v;
}

vec3 aurora_ray(vec2 pos) {
    precise float sx = 2.0 * pos.x / aurora_out_size.x - 1.0;
    precise float sy = 1.0 - 2.0 * pos.y / aurora_out_size.y;
    precise vec3 d = (aurora_cam_forward + sx * aurora_cam_right) + sy * aurora_cam_up;
    return d / sqrt(aurora_dot(d, d));
}

vec3 aurora_tonemap(vec3 c) {
    float len = sqrt(aurora_dot(c, c)) + 1e-6;
    return c * pow(len, 1.0 / 2.2 - 1.0);
}

// Ray parameters (near, far) where s + t d crosses the sphere of this radius; (inf, inf) on a miss.
vec2 aurora_span(vec3 s, vec3 d, float radius) {
    float b = aurora_dot(s, d);
    precise float c = aurora_dot(s, s) - radius * radius;
    precise float disc = b * b - c;
    if (disc < 0.0) return vec2(AURORA_INF);
    float root = sqrt(disc);
    precise vec2 t = vec2(-b - root, -b + root);
    return t;
}

float aurora_planet_hit(vec3 s, vec3 d) {
    float near = aurora_span(s, d, 1.0).x;
    return near > 0.0 ? near : AURORA_INF;
}

// exp(z^2) erfc(z) for z >= 0: Numerical Recipes' erfcc Chebyshev fit without its exp(-z^2) factor.
float aurora_erfcx(float z) {
    float t = 1.0 / (1.0 + 0.5 * z);
    float p = 0.17087277;
    p = -0.82215223 + t * p;
    p = 1.48851587 + t * p;
    p = -1.13520398 + t * p;
    p = 0.27886807 + t * p;
    p = -0.18628806 + t * p;
    p = 0.09678418 + t * p;
    p = 0.37409196 + t * p;
    p = 1.00002368 + t * p;
    return t * exp(-1.26551223 + t * p);
}

// Integral of exp(-(A + C u^2 - 1)/H) du from x to infinity, over sc*sqrt(pi)/2 (see air_mass in
// samplers/aurora.py).
float aurora_air_tail(float A, float C, float sc, float x) {
    return exp(-(A + C * x * x - 1.0) / AURORA_AIR_H) * aurora_erfcx(x / sc);
}

// Optical depth of the exponential atmosphere along s + t d, t in [t0, t1], in closed form: the radius along
// the ray replaced by the parabola A + C x^2 through the lowest point and the point 2 scale heights higher.
float aurora_air_mass(vec3 s, vec3 d, float t0, float t1) {
    const float H = AURORA_AIR_H;
    float tc = -aurora_dot(s, d);
    vec3 q = s + d * tc;
    float y2 = aurora_dot(q, q);
    float xl = t0 - tc;
    float xh = t1 - tc;
    bool cross = xl < 0.0 && xh > 0.0;
    float far_l = abs(xl), far_h = abs(xh);
    float near = cross ? 0.0 : min(far_l, far_h);
    float r1 = sqrt(y2 + near * near);
    float C = 1.0 / (2.0 * r1 + 2.0 * H);
    float A = r1 - C * near * near;
    float sc = sqrt(H / C);
    float m;
    if (cross) {
        m = aurora_air_tail(A, C, sc, 0.0) * 2.0 - aurora_air_tail(A, C, sc, far_l) - aurora_air_tail(A, C, sc, far_h);
    } else {
        m = aurora_air_tail(A, C, sc, near) - aurora_air_tail(A, C, sc, max(far_l, far_h));
    }
    return AURORA_AIR_OPACITY * sc * (0.5 * sqrt(3.14159265358979)) * m;
}

// Transmittance of the air between the camera and the end of the ray (the planet, or space).
float aurora_transmittance(vec3 s, vec3 d, float t_planet) {
    vec2 air = aurora_span(s, d, AURORA_AIR_TOP);
    float l = max(air.x, 0.0);
    float h = min(air.y, t_planet);
    return h > l ? exp(-aurora_air_mass(s, d, l, h)) : 1.0;
}

// Manual bilinear filtering with texelFetch (clamp to edge), as numpy does it.
void aurora_bilinear_setup(float coord, int n, out int i0, out int i1, out float fr) {
    float f0 = floor(coord);
    fr = coord - f0;
    int i = int(f0);
    i0 = clamp(i, 0, n - 1);
    i1 = clamp(i + 1, 0, n - 1);
}

// (curtain, closeness) at map coordinate n.xy: the map seen from above the north pole, rows from the top.
vec2 aurora_map_lookup(vec2 n) {
    int size = textureSize(aurora_map, 0).x;
    precise float col = (0.5 + 0.5 * n.x) * float(size) - 0.5;
    precise float row = (0.5 - 0.5 * n.y) * float(size) - 0.5;
    int c0, c1, r0, r1;
    float fx, fy;
    aurora_bilinear_setup(col, size, c0, c1, fx);
    aurora_bilinear_setup(row, size, r0, r1, fy);
    vec2 v00 = texelFetch(aurora_map, ivec2(c0, r0), 0).rg;
    vec2 v10 = texelFetch(aurora_map, ivec2(c1, r0), 0).rg;
    vec2 v01 = texelFetch(aurora_map, ivec2(c0, r1), 0).rg;
    vec2 v11 = texelFetch(aurora_map, ivec2(c1, r1), 0).rg;
    precise vec2 h0 = (1.0 - fx) * v00 + fx * v10;
    precise vec2 h1 = (1.0 - fx) * v01 + fx * v11;
    precise vec2 v = (1.0 - fy) * h0 + fy * h1;
    return v;
}

// Emission colour at this altitude (radii): the table interpolated linearly, then squared (stored as sqrt).
vec3 aurora_deposition_lookup(float altitude) {
    int n = textureSize(aurora_deposition, 0).x;
    precise float coord = altitude * (float(n) / AURORA_DEPOSITION_TOP) - 0.5;
    int i0, i1;
    float fr;
    aurora_bilinear_setup(coord, n, i0, i1, fr);
    vec3 a = texelFetch(aurora_deposition, ivec2(i0, 0), 0).rgb;
    vec3 b = texelFetch(aurora_deposition, ivec2(i1, 0), 0).rgb;
    precise vec3 v = (1.0 - fr) * a + fr * b;
    return v * v;
}

// Cube map lookup along the -x-mirrored direction (the sky seen from inside), bilinear within a face.
vec3 aurora_star_lookup(vec3 dir) {
    float x = -dir.x, y = dir.y, z = dir.z;
    float ax = abs(x), ay = abs(y), az = abs(z);
    int face;
    float ma, sc, tc;
    if (ax >= ay && ax >= az) {
        face = x > 0.0 ? 0 : 1; ma = ax; sc = x > 0.0 ? -z : z; tc = -y;
    } else if (ay >= az) {
        face = y > 0.0 ? 2 : 3; ma = ay; sc = x; tc = y > 0.0 ? z : -z;
    } else {
        face = z > 0.0 ? 4 : 5; ma = az; sc = z > 0.0 ? x : -x; tc = -y;
    }
    int size = textureSize(aurora_stars, 0).x;
    precise float u = (0.5 * (sc / ma) + 0.5) * float(size) - 0.5;
    precise float v = (0.5 * (tc / ma) + 0.5) * float(size) - 0.5;
    int c0, c1, r0, r1;
    float fx, fy;
    aurora_bilinear_setup(u, size, c0, c1, fx);
    aurora_bilinear_setup(v, size, r0, r1, fy);
    vec3 v00 = texelFetch(aurora_stars, ivec3(c0, r0, face), 0).rgb;
    vec3 v10 = texelFetch(aurora_stars, ivec3(c1, r0, face), 0).rgb;
    vec3 v01 = texelFetch(aurora_stars, ivec3(c0, r1, face), 0).rgb;
    vec3 v11 = texelFetch(aurora_stars, ivec3(c1, r1, face), 0).rgb;
    precise vec3 h0 = (1.0 - fx) * v00 + fx * v10;
    precise vec3 h1 = (1.0 - fx) * v01 + fx * v11;
    precise vec3 r = (1.0 - fy) * h0 + fy * h1;
    return r;
}
