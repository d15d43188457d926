// Light transport of the scene sampler: direct light from point, sun, spot and area lights with shadow rays,
// and the expensive channel, ambient occlusion or one diffuse bounce with N rays per sample (distribution
// ray tracing: the sample's value is the mean). samplers/scene_reference.py mirrors this in numpy.
//
// Defines: SCENE_HAS_POINT, SCENE_HAS_SUN, SCENE_HAS_SPOT, SCENE_HAS_AREA (light types present),
// SCENE_SHADOWS, SCENE_LIGHT_SAMPLES (shadow rays per soft light), SCENE_INDIRECT (0 none, 1 ambient
// occlusion, 2 diffuse bounce), SCENE_INDIRECT_SAMPLES, SCENE_PATTERN_PER_PIXEL (0: every pixel uses the
// same stratified directions; 1: rotated by a hash of the sample position).
//
// Demultiplexing (paper section "Channel Demultiplexing"): what goes through the pyramid is light, not
// colour: D (rgb), the diffuse light such that the outgoing radiance is albedo * D (irradiance / pi), and
// S, the specular light (GGX without the Fresnel colour, weighted by the light's luminance). Albedo,
// textures and emission are applied per output pixel in pyramid_final.

uniform float ao_distance;
uniform uint pattern_seed;

const int LIGHT_POINT = 0;
const int LIGHT_SUN = 1;
const int LIGHT_SPOT = 2;
const int LIGHT_AREA_RECT = 3;
const int LIGHT_AREA_DISK = 4;
const int LIGHT_EMITTERS = 5;
const int LIGHT_WORLD_PEAK = 6;

// A point of the 2D stratified pattern: Hammersley point k of n, Cranley-Patterson rotated by r.
vec2 pattern_point(int k, int n, vec2 r) {
    uint b = bitfieldReverse(uint(k));
    vec2 u = vec2((float(k) + 0.5) / float(n), float(b) * 2.3283064365386963e-10);
    return fract(u + r);
}

// The rotation of a sample's pattern: shared by all pixels, or hashed from the sample position in the
// frame (a border render's pixels get the full frame's rotations).
vec2 pattern_rotation(vec2 pos, uint stream) {
#if SCENE_PATTERN_PER_PIXEL
    vec2 f = pos + window_origin;
    uint h = hash_u32(floatBitsToUint(f.x) ^ hash_u32(floatBitsToUint(f.y) ^ hash_u32(pattern_seed + stream)));
    uint h2 = hash_u32(h ^ 0x9e3779b9u);
#else
    uint h = hash_u32(pattern_seed + stream);
    uint h2 = hash_u32(h ^ 0x9e3779b9u);
#endif
    return vec2(float(h >> 8), float(h2 >> 8)) * (1.0 / 16777216.0);
}

// Orthonormal basis around n (Duff et al. 2017, "Building an Orthonormal Basis, Revisited").
void basis(vec3 n, out vec3 t, out vec3 b) {
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + sgn * n.x * n.x * a, sgn * c, -sgn * n.x);
    b = vec3(c, sgn + n.y * n.y * a, -n.y);
}

vec3 cosine_direction(vec3 n, vec2 u) {
    vec3 t, b;
    basis(n, t, b);
    float r = sqrt(u.x);
    float phi = 2.0 * SCENE_PI * u.y;
    return normalize(r * cos(phi) * t + r * sin(phi) * b + sqrt(max(0.0, 1.0 - u.x)) * n);
}

vec2 disk_point(vec2 u) {
    float r = sqrt(u.x);
    float phi = 2.0 * SCENE_PI * u.y;
    return vec2(r * cos(phi), r * sin(phi));
}

// GGX specular without Fresnel: D * G / (4 cos_l cos_v) (Smith height-correlated visibility).
float specular_brdf(vec3 n, vec3 v, vec3 l, float roughness) {
    float a = max(roughness * roughness, 0.002);
    vec3 h = normalize(v + l);
    float nh = max(dot(n, h), 0.0);
    float nl = max(dot(n, l), 1e-4);
    float nv = max(dot(n, v), 1e-4);
    float a2 = a * a;
    float dd = nh * nh * (a2 - 1.0) + 1.0;
    float D = a2 / (SCENE_PI * dd * dd);
    float gv = nl * sqrt(nv * nv * (1.0 - a2) + a2);
    float gl = nv * sqrt(nl * nl * (1.0 - a2) + a2);
    return D * 0.5 / (gv + gl);
}

// Whether the shadow ray from surface point p (geometric normal ng) along dir is blocked before distance
// dist from p: it starts off the surface (offset_ray_origin) and stops as far along dir as dist from p.
bool shadowed(vec3 p, vec3 ng, vec3 dir, float dist) {
#if SCENE_SHADOWS
    vec3 o = offset_ray_origin(p, ng);
    return scene_occluded(o, dir, 0.0, dist - dot(o - p, dir));
#else
    return false;
#endif
}

// Light i's record (scene/data.py: pack_lights, its SCENE_LIGHT_VEC4 vec4s), read from the buffer once per
// light and passed to every point of it: on llvmpipe each buffer read is a gather per fragment, and a
// light's points (its shadow rays, the base's and the specular's many points) read the same record.
#if SCENE_LIGHT_VEC4 != 5
#error "struct Light holds 5 vec4s: scene/data.py's LIGHT_VEC4 changed"
#endif
struct Light { vec4 a, b, c, ax, ay; };

Light scene_light_record(int i) {
    int k = SCENE_LIGHT_VEC4 * i;
    return Light(scene_light[k], scene_light[k + 1], scene_light[k + 2], scene_light[k + 3], scene_light[k + 4]);
}

// Point u of light `light` seen from p: direction to the light, distance, and the irradiance it
// delivers on a surface facing it (before the cosine at the receiver). False when it delivers nothing.
bool light_sample(Light light, vec3 p, vec2 u, out vec3 l, out float dist, out vec3 e) {
    vec4 a = light.a, b = light.b, c = light.c, ax = light.ax, ay = light.ay;
    int type = int(a.w);
    e = vec3(0.0);
#if SCENE_HAS_SUN
    if (type == LIGHT_SUN) {
        // A sun of angular radius c.w: directions spread over its disk (soft shadows).
        vec3 t, bb;
        basis(-b.xyz, t, bb);
        vec2 dpt = disk_point(u) * tan(c.w);
        l = normalize(-b.xyz + dpt.x * t + dpt.y * bb);
        dist = SCENE_INF;
        e = c.rgb;
        return true;
    }
#endif
#if SCENE_HAS_AREA
    if (type == LIGHT_AREA_RECT || type == LIGHT_AREA_DISK) {
        vec2 q = type == LIGHT_AREA_RECT ? 2.0 * u - 1.0 : disk_point(u);
        vec3 x = a.xyz + q.x * ax.xyz + q.y * ay.xyz;
        vec3 d = x - p;
        float d2 = dot(d, d);
        dist = sqrt(d2);
        l = d / dist;
        float cos_l = dot(-l, b.xyz);  // one-sided: emits along the light's -Z axis
        if (cos_l <= 0.0) return false;
        float area = length(cross(ax.xyz, ay.xyz)) * (type == LIGHT_AREA_RECT ? 4.0 : SCENE_PI);
        e = c.rgb * (cos_l * area / d2);
        return true;
    }
#endif
#if SCENE_ENV_PEAK
    if (type == LIGHT_WORLD_PEAK) {
        // The environment's peak (a sun in the image): a direction drawn from its power (scene_world.glsl).
        float pdf;
        vec3 radiance;
        world_peak_sample(u, l, pdf, radiance);
        dist = SCENE_INF;
        e = radiance / max(pdf, 1e-30);
        return pdf > 0.0;
    }
#endif
#if SCENE_HAS_EMITTERS
    if (type == LIGHT_EMITTERS) {
        // The scene's emissive triangles (scene/data.py pack_emitters, rows from a.x, a.y of them): one
        // picked by power with u.x (the first whose cumulative power exceeds it), a point on it from what
        // is left of u.x and u.y (uniform in area); both sides emit.
        int start = int(a.x);
        int lo = 0, hi = int(a.y) - 1;
        while (lo < hi) {
            int mid = (lo + hi) / 2;
            if (scene_light[start + SCENE_EMITTER_VEC4 * mid].w > u.x) hi = mid; else lo = mid + 1;
        }
        int row = start + SCENE_EMITTER_VEC4 * lo;
        vec4 t0 = scene_light[row];
        vec4 t1 = scene_light[row + 1];
        vec4 t2 = scene_light[row + 2];
        vec3 radiance = scene_light[row + 3].rgb;
        float c0 = lo > 0 ? scene_light[row - SCENE_EMITTER_VEC4].w : 0.0;
        float pt = t0.w - c0;
        if (!(pt > 0.0)) return false;
        float su = sqrt(clamp((u.x - c0) / pt, 0.0, 1.0));
        float b1 = su * (1.0 - u.y), b2 = su * u.y;
        vec3 x = t0.xyz + t1.xyz * b1 + t2.xyz * b2;
#if SCENE_HAS_TEXTURES
        // A triangle whose material's emission reads an image: its radiance there (its row 3 holds it times
        // the triangle's mean of the image, by which it was picked)
        vec4 corners = scene_light[row + 4], last = scene_light[row + 5];
        int emitting = floatBitsToInt(last.z);
        if (emitting >= 0)
            radiance = material_emission(emitting, corners.xy * (1.0 - b1 - b2) + corners.zw * b1 + last.xy * b2);
#endif
        vec3 nt = cross(t1.xyz, t2.xyz);
        float area2 = max(length(nt), 1e-30);
        // The point lifted off the triangle toward p, as a ray's origin off its surface: the shadow ray
        // then ends short of the emitter, which blocked it where the lift of the ray's own origin (which
        // grows with p's distance from the BVH's origin) was more than the shadow ray's margin, seen from
        // where the triangle is at a slant (a floor beside a panel lit nothing).
        vec3 side = dot(nt, p - x) >= 0.0 ? nt / area2 : -nt / area2;
        x = offset_ray_origin(x, side);
        vec3 d = x - p;
        float d2 = dot(d, d);
        dist = sqrt(d2);
        l = d / dist;
        float cos_l = abs(dot(l, nt)) / area2;
        e = radiance * (cos_l * t1.w / (d2 * pt));
        return cos_l > 0.0;
    }
#endif
#if SCENE_HAS_POINT || SCENE_HAS_SPOT
    // Point and spot: a sphere of radius c.w; shadow rays aim at a disk of that radius facing p.
    vec3 d0 = a.xyz - p;
    float d2 = dot(d0, d0);
    vec3 l0 = d0 * inversesqrt(d2);
    vec3 t, bb;
    basis(-l0, t, bb);
    vec2 dpt = disk_point(u) * c.w;
    vec3 x = a.xyz + dpt.x * t + dpt.y * bb;
    vec3 d = x - p;
    dist = length(d);
    l = d / dist;
    e = c.rgb / d2;
#if SCENE_HAS_SPOT
    if (type == LIGHT_SPOT) {
        float cs = dot(-l0, b.xyz);
        if (cs <= b.w) return false;
        float smooth_ = ax.w;
        if (smooth_ > 0.0) e *= smoothstep(0.0, smooth_, cs - b.w);
    }
#endif
    return true;
#else
    return false;
#endif
}

int light_samples(Light light) {
    bool soft = int(light.a.w) >= LIGHT_AREA_RECT || light.c.w > 0.0;
    return soft ? SCENE_LIGHT_SAMPLES : 1;
}

// Point u of `light` as it lights s seen from v, before any shadow ray: its direction l and distance, the
// irradiance ei it delivers to the diffuse (at the shading normal's cosine) and its specular w (at the
// lobe's normal, luminance-weighted); false where it reaches neither.
bool light_point(Light light, Surface s, vec3 v, float roughness, vec2 u, out vec3 l, out float dist, out vec3 ei,
                 out float w) {
    vec3 e;
    ei = vec3(0.0);
    w = 0.0;
    if (!light_sample(light, s.p, u, l, dist, e)) return false;
    float cos_d = dot(s.n, l), cos_s = dot(s.ns, l);  // (the diffuse's normal and the lobe's)
    if ((cos_d <= 0.0 && cos_s <= 0.0) || dot(s.ng, l) <= 0.0) return false;
    ei = e * max(cos_d, 0.0);
    w = cos_s > 0.0 ? luminance(e * cos_s) * specular_brdf(s.ns, v, l, roughness) : 0.0;
    return true;
}

// The specular of `light` at s seen from v, unshadowed, over n points of the light (the pattern of its
// shadow rays, with as many points): no rays, so many more points than shadow rays.
float unshadowed_specular(Light light, Surface s, vec3 v, float roughness, vec2 rot, int n) {
    float spec = 0.0;
    for (int m = 0; m < n; ++m) {
        vec3 l, e;
        float dist;
        if (!light_sample(light, s.p, pattern_point(m, n, rot), l, dist, e)) continue;
        float cos_s = dot(s.ns, l);
        if (cos_s <= 0.0 || dot(s.ng, l) <= 0.0) continue;
        spec += luminance(e * cos_s) * specular_brdf(s.ns, v, l, roughness);
    }
    return spec / float(n);
}

// Direct light at a surface: diffuse D (rgb) and specular S (scalar) for view direction v. At a bounce or a
// mirror ray's hit (bounce >= 0, the index of the ray among the `bounces` that bring back light) each light
// gets one shadow ray, point `bounce` of a pattern of `bounces`, so the bounces of a sample still spread
// over the light's area (points 0 to 7 of a pattern of 16 cover half of it: its first coordinate is k / n).
// A soft light's specular is a ratio estimate (Heitz et al. 2018, "Combining analytic direct illumination
// and stochastic shadows"): its unshadowed specular over SPECULAR_SAMPLES points (or as many as the shadow
// rays, where they are more), times the share of the
// shadow rays' specular that reaches the surface (their visible fraction where none of them is in the
// lobe). A glossy highlight of an area light is the lobe's view of the light's area, which a few shadow
// rays per pixel sampled as sparkles (decorrelated) or as a few copies of the highlight (shared); their
// visibility alone still draws the shadow.
void direct_light(Surface s, vec3 v, float roughness, vec2 pos, int bounce, int bounces, out vec3 D, out float S) {
    D = vec3(0.0);
    S = 0.0;
    for (int i = 0; i < light_count; ++i) {
        Light light = scene_light_record(i);
        int n = bounce < 0 ? light_samples(light) : 1;
        vec2 rot = pattern_rotation(pos, uint(16 + i));
        vec3 acc = vec3(0.0);
        float spec = 0.0, spec_all = 0.0;
        int seen = 0;
        for (int j = 0; j < n; ++j) {
            vec3 l, ei;
            float dist, w;
            vec2 u = bounce < 0 ? pattern_point(j, n, rot) : pattern_point(bounce, bounces, rot);
            if (!light_point(light, s, v, roughness, u, l, dist, ei, w)) continue;
            spec_all += w;
            if (shadowed(s.p, s.ng, l, dist * 0.9999)) continue;
            acc += ei;
            spec += w;
            ++seen;
        }
        D += acc / (SCENE_PI * float(n));
        if (n > 1) {
            float share = spec_all > 0.0 ? spec / spec_all : float(seen) / float(n);
            S += unshadowed_specular(light, s, v, roughness, rot, max(SPECULAR_SAMPLES, n)) * share;
        } else {
            S += spec;
        }
    }
}

// The light base of a camera ray's surface s seen from v (samplers/scene.py: the light base): the direct
// light as if no shadow ray were blocked, known at every output pixel without a ray. The pyramid carries a
// sample's light less its base (scene_sampler.glsl: scene_sample), what the shadows take away and the
// indirect light adds, and the final pass adds the base back exactly, so the lights' falloff, a spot's
// edge and the shading of a curved or bumped surface are never interpolated. D: each light's diffuse over
// its points (direct_light's), unrotated for a soft light (the same at every pixel and seed: the base adds
// no noise of its own; the difference to the sample's rotated points goes through the light filter). S: a
// hard light's specular (its one point); a soft light's, a ratio estimate over many points, stays in the
// sample (over as many points here, the guide pass that stores the base took three times as long).
// (precise: every pass that finds the surfaces, and every one that samples, computes the same bits.)
void light_base(Surface s, vec3 v, float roughness, out vec3 D, out float S) {
    precise vec3 diffuse = vec3(0.0);
    precise float specular = 0.0;
    for (int i = 0; i < light_count; ++i) {
        Light light = scene_light_record(i);
        int n = light_samples(light);
        precise vec3 acc = vec3(0.0);
        for (int j = 0; j < n; ++j) {
            vec3 l, ei;
            float dist, w;
            if (!light_point(light, s, v, roughness, pattern_point(j, n, vec2(0.0)), l, dist, ei, w)) continue;
            acc += ei;
            if (n == 1) specular += w;
        }
        diffuse += acc / (SCENE_PI * float(n));
    }
    D = diffuse;
    S = specular;
}

// seen / all per channel (0 where all is 0): the fraction of the world's light that the rays saw.
vec3 light_ratio(vec3 seen, vec3 all) {
    return vec3(all.r > 0.0 ? seen.r / all.r : 0.0, all.g > 0.0 ? seen.g / all.g : 0.0, all.b > 0.0 ? seen.b / all.b : 0.0);
}

// scene_compose at surface s seen along d, with its metallic and roughness mr (surface_metal_rough, which the
// caller has read for its lights already), its diffuse layer share, and `emission`.
vec4 scene_composite(Surface s, vec3 d, vec4 base, vec2 mr, vec3 emission, vec4 light, vec3 reflection) {
    float specular = material_specular(s.material);
    return scene_compose(base.rgb, diffuse_layer(mr.y, dot(s.ns, -d), specular), mr.x, specular, emission, light,
                         reflection);
}

// The world's diffuse light at s as far as the scene lets it through, from n rays (a ratio estimate, as
// indirect_light's) that look at most `reach` far.
vec3 world_light_seen(Surface s, vec2 rot, int n, float reach) {
    vec3 seen = vec3(0.0), all = vec3(0.0);
    vec3 o = offset_ray_origin(s.p, s.ng);
    for (int k = 0; k < n; ++k) {
        vec3 dir = cosine_direction(s.n, pattern_point(k, n, rot));
        vec3 sky = world_diffuse_radiance(dir);
        all += sky;
        if (dot(dir, s.ng) > 0.0 && !scene_occluded(o, dir, 0.0, reach)) seen += sky;  // (below ng: blocked)
    }
    return world_irradiance(s.n) * light_ratio(seen, all);
}

// The roughness a bounce point's specular is seen with, for a diffuse bounce ray at cosine `cos_in` to the
// normal it left: Cycles' Filter Glossy (its default, 1.0) raises a lobe's alpha to at least
// 0.5 sqrt(1 - pdf) after a ray of density pdf (cos_in / pi), so a highlight seen through a bounce is a blur,
// not a few fireflies.
float bounce_roughness(float roughness, float cos_in) {
    float alpha = 0.5 * sqrt(max(1.0 - cos_in / SCENE_PI, 0.0));
    return max(roughness, sqrt(alpha));
}

#if SCENE_INDIRECT == 2
// The diffuse bounce at surface s from n rays (cosine-distributed about its normal, the pattern rotated by
// rot): the world's share, its irradiance map at the normal times the fraction of the world's light along
// the rays that the scene lets through, plus what the rays that hit a surface bring back. That is what a
// path tracer's light sample there finds: the lights' direct light (diffuse and specular, its lobe blurred
// as Cycles' Filter Glossy does after a diffuse bounce: bounce_roughness) and the world's through one more
// ray (rotated by rot_w; the world lighting a wall that lights the floor), and its emission unless the
// emitters are a light (then direct_light counted them already).
// With `glossy`, the bounce point also reflects what is around it (a glossy bounce after the diffuse one,
// as Cycles' one of each allows): its specular layer's reflectance (bounce_roughness' lobe) times the mean
// radiance of what the n rays saw around s, the world where they escaped and the bounce points' diffuse
// light and emission where they hit (not their specular of the lights: that is what the bounce points
// reflect themselves, no surroundings): the bounce points' surroundings taken as those of s, with no ray of
// their own. Without it a room's ceiling, lit by the floor and walls alone, was 6 to 8% darker than
// Cycles' with one glossy bounce (a rough floor seen from the ceiling at grazing angles reflects 10 to 20% of
// what reaches it), and the interior's FLIP against Cycles 0.061 instead of 0.047.
vec3 bounce_light(Surface s, vec2 pos, int n, vec2 rot, vec2 rot_w, bool glossy) {
    vec3 seen = vec3(0.0), all = vec3(0.0), bounced = vec3(0.0), around = vec3(0.0), reflectance = vec3(0.0);
    vec3 o = offset_ray_origin(s.p, s.ng);
    int above = 0;
    for (int k = 0; k < n; ++k) {
        vec3 dir = cosine_direction(s.n, pattern_point(k, n, rot));
        vec3 sky = world_diffuse_radiance(dir);
        all += sky;
        if (dot(dir, s.ng) <= 0.0) continue;  // below the true surface: blocked by it
        ++above;
        Surface b;
        if (!scene_trace(o, dir, 0.0, SCENE_INF, b)) {
            seen += sky;
            continue;
        }
        vec2 mr = surface_metal_rough(b);
        float roughness = bounce_roughness(mr.y, dot(s.n, dir));
        vec3 Db;
        float Sb;
        direct_light(b, -dir, roughness, pos, k, n, Db, Sb);
#if SCENE_WORLD_LIT
        vec3 wd = cosine_direction(b.n, pattern_point(k, n, rot_w));
        if (dot(wd, b.ng) > 0.0 && !scene_occluded(offset_ray_origin(b.p, b.ng), wd, 0.0, SCENE_INF))
            Db += world_diffuse_radiance(wd);
#endif
#if SCENE_HAS_EMITTERS
        vec3 emission = vec3(0.0);
#else
        vec3 emission = surface_emission(b);
#endif
        vec4 base = surface_base(b);
        float specular = material_specular(b.material);
        vec3 lit = scene_composite(b, dir, base, mr, emission, vec4(Db, 0.0), vec3(0.0)).rgb;
        bounced += lit + layer_f0(base.rgb, mr.x, specular) * max(Sb, 0.0);
        if (glossy) {
            around += lit;
            reflectance += layer_reflectance(env_brdf(roughness, max(dot(b.ns, -dir), 1e-4)), roughness, base.rgb,
                                             mr.x, specular);
        }
    }
    if (glossy && above > 0) bounced += reflectance * ((seen + around) / float(above));
    return world_irradiance(s.n) * light_ratio(seen, all) + bounced / float(n);
}
#endif

// The expensive channel's contribution to D at a surface. The world's share is its irradiance map at the
// normal (exact for a surface that sees the whole sky) times the fraction of the world's light along the
// rays that the scene lets through (a ratio estimate: a few rays cannot find a small bright sun in an
// environment image, but they can tell how much of the sky is blocked); a uniform world gives the plain
// count of unblocked rays. The diffuse bounce adds what the rays that hit a surface bring back: the
// lights' direct light there (diffuse and specular), and the world's through one more ray per bounce (the
// world lighting a wall that lights the floor: without it, a room's floor lost about 40% of its share of the
// world's light against Cycles with one diffuse bounce).
vec3 indirect_light(Surface s, vec2 pos) {
#if SCENE_INDIRECT == 0
    return world_irradiance(s.n);  // the whole world, unoccluded
#elif SCENE_INDIRECT == 1
    return world_light_seen(s, pattern_rotation(pos, 1u), SCENE_INDIRECT_SAMPLES, ao_distance);
#else
    vec2 rot = pattern_rotation(pos, 1u), rot_w = pattern_rotation(pos, 3u);
    return bounce_light(s, pos, SCENE_INDIRECT_SAMPLES, rot, rot_w, true);
#endif
}

// What surface s, seen along d, reflects in its mirror direction, times the reflectance of its lobe (one
// glossy bounce; the lobe is sampled for occlusion only): the world, from the level the roughness blurs
// it to, or the surface the ray hits, whose diffuse light stands for its radiance there (hit_light: its
// direct light, one shadow ray per light, and hit_indirect_light), plus its emission. One ray shows a sharp
// image of what it hits, right for a smooth surface only: from roughness REFLECTION_SHARP on, the hit
// stands only for the share of the lobe that the scene blocks (lobe_blocked_share), the blurred world for
// the rest. (A blend from the hit towards the blurred world by roughness, at 0.71 for roughness 1, made up
// for hits that lacked their bounce light; with it, a room's walls and floor reflected the sky where they
// see walls: 2 to 6% too blue against Cycles, FLIP 0.062 on the interior, 0.047 without.)
// Defines: SCENE_REFLECTIONS (the world or an emitter has light to reflect), SCENE_WORLD_LIT (the world
// is not black).
const float REFLECTION_SHARP = 0.1;
// The light at the surface b a mirror ray hits besides the lights' direct light: with the diffuse bounce,
// bounce_light's from `rays` rays (HIT_RAYS at a pixel), the world's light that the scene lets through to b
// and what the surfaces around b bring back (the path of a glossy bounce then a diffuse one, as Cycles' one
// of each allows; none more after it); with ambient occlusion or none, the world's irradiance unoccluded
// (as cheap as the pixel's own estimate). Unoccluded, it lit the walls of a room as if they stood outside,
// several times what reaches them: reflected in a glossy floor, that was the floor's largest error against
// Cycles. Without the bounce, a room's reflections lacked their walls' bounce light (with the blend towards
// the blurred world gone, the interior's walls and floor were 3 to 8% darker than Cycles). 16 rays: with 4,
// a lit floor reflected in a sharp coat or a chrome sphere showed as speckle (each pixel traces its own
// mirror ray, and no filter sees what it brings back). A reflection grid anchor takes fewer
// (scene_sampler.glsl: ANCHOR_HIT_RAYS), as every pixel reads several of them.
const int HIT_RAYS = 16;
vec3 hit_indirect_light(Surface b, vec2 pos, int rays) {
#if SCENE_INDIRECT == 2
    return bounce_light(b, pos, rays, pattern_rotation(pos, 2u), pattern_rotation(pos, 5u), false);
#elif SCENE_WORLD_LIT
    return world_irradiance(b.n);
#else
    return vec3(0.0);
#endif
}
// The parts of the mirror reflection that belong to the surface point and not to what the ray hits: the
// lobe's reflectance (weight), the mirror direction and the blurred world there.
struct Mirror {
    vec3 weight;
    vec3 r;
    vec3 sky;
};

Mirror surface_mirror(Surface s, vec3 d, vec3 base, float metallic, float roughness) {
    Mirror m;
    float nv = max(dot(s.ns, -d), 1e-4);
    m.weight = layer_reflectance(env_brdf(roughness, nv), roughness, base, metallic,
                                 material_specular(s.material));
    m.r = reflect(d, s.ns);
    if (dot(m.r, s.ng) <= 0.0) m.r = reflect(d, s.ng);  // (a view from behind ng: no normal reflects it off)
    m.sky = world_reflection(s.ns, m.r, roughness);
    return m;
}

// The share of a rough lobe's reflection that the surface its mirror ray hit stands for: of LOBE_RAYS
// directions drawn from the GGX lobe of s seen along d (half-vectors from its distribution at the pattern's
// points), those the scene blocks, out of those above the surface; the rest of the lobe sees the world
// past what the mirror ray hit (a metal cube's side reflects the floor in front of it and, in part, the
// horizon beyond), which the blurred world stands for (Mirror.sky). One ray stands for the whole lobe only
// where the lobe is narrow: traced from roughness REFLECTION_SHARP on (the reflection grid's anchors and
// the rough pixels that trace their own mirror ray), and only where the mirror ray hit a surface.
const int LOBE_RAYS = 8;
float lobe_blocked_share(Surface s, vec3 d, float roughness, vec2 pos) {
    float a = roughness * roughness;
    vec3 t, b;
    basis(s.ns, t, b);
    vec2 rot = pattern_rotation(pos, 4u);
    vec3 o = offset_ray_origin(s.p, s.ng);
    float blocked = 0.0, counted = 0.0;
    for (int k = 0; k < LOBE_RAYS; ++k) {
        vec2 u = pattern_point(k, LOBE_RAYS, rot);
        float ct = sqrt((1.0 - u.x) / (1.0 + (a * a - 1.0) * u.x));
        float st = sqrt(max(1.0 - ct * ct, 0.0));
        float phi = 2.0 * SCENE_PI * u.y;
        vec3 h = (st * cos(phi)) * t + (st * sin(phi)) * b + ct * s.ns;
        vec3 l = reflect(d, h);
        if (dot(l, s.ng) <= 0.0 || dot(l, s.ns) <= 0.0) continue;
        counted += 1.0;
        if (scene_occluded(o, l, 0.0, SCENE_INF)) blocked += 1.0;
    }
    return counted > 0.0 ? blocked / counted : 1.0;
}

// What surface b, hit by a ray along dir from a reflecting or transmitting surface, sends back along it:
// its diffuse and specular light of the lights (one shadow ray each) and the rest of the light that
// reaches it (`indirect`: hit_indirect_light, or the world's irradiance), composited.
vec3 hit_light(Surface b, vec3 dir, vec2 pos, vec3 indirect) {
    vec3 Db;
    float Sb;
    vec2 mr = surface_metal_rough(b);
    direct_light(b, -dir, mr.y, pos, 0, 1, Db, Sb);
    Db += indirect;
    return scene_composite(b, dir, surface_base(b), mr, surface_emission(b), vec4(Db, Sb), vec3(0.0)).rgb;
}

// The radiance that the mirror ray of m from s (seen along d, of `roughness`) brings back from the surface
// it hits (its diffuse and specular light of the lights, one shadow ray each, and its indirect light from
// `rays` rays: hit_indirect_light), how far that is (t) and the share of the lobe that it stands for (1
// below REFLECTION_SHARP, else lobe_blocked_share); false where it escapes to the world, with share 0.
bool mirror_hit(Surface s, vec3 d, Mirror m, float roughness, vec2 pos, int rays, out vec3 hit, out float t,
                out float share) {
    Surface b;
    hit = vec3(0.0);
    t = 0.0;
    share = 0.0;
    if (!scene_trace(offset_ray_origin(s.p, s.ng), m.r, 0.0, SCENE_INF, b)) return false;
    t = b.t;
    share = roughness >= REFLECTION_SHARP ? lobe_blocked_share(s, d, roughness, pos) : 1.0;
    hit = hit_light(b, m.r, pos, hit_indirect_light(b, pos, rays));
    return true;
}

#if SCENE_HAS_TRANSMISSION
const int TRANSMIT_INSIDE = 3;  // the surfaces a refracted ray meets inside a glass at most

// The light that reaches the eye through transmitting surface s seen along d, before its tint and share at
// s (a simplified refraction, as through a smooth surface): the ray refracts into s by its IOR. Where it
// next meets the same object (the far side of a closed glass) it is tinted by the colour there, as Cycles
// tints at every event in a glass, and refracts out, weighed by what the specular layer lets out, or
// reflects inside where it cannot (total internal reflection) and goes on to the next side; after
// TRANSMIT_INSIDE sides it is dark, as Cycles' bounce limits leave it. Where it meets anything else first
// (a sheet of glass, one face with no far side) it goes on refracted, as in Cycles. What the ray hits
// outside brings its light (hit_light, with the world's irradiance unoccluded: the few rays that would
// look for the world there leave noise that no filter removes), or the world where it escapes.
vec3 transmitted_light(Surface s, vec3 d, vec2 pos) {
    float ior = material_ior(s.material);
    vec3 o = offset_ray_origin(s.p, -s.ng);
    vec3 dir = refract(d, s.ns, 1.0 / ior);
    if (dot(dir, dir) == 0.0 || dot(dir, s.ng) >= 0.0) dir = d;  // (a normal map may turn n past ng)
    vec3 tint = vec3(1.0);
    Surface b;
    for (int k = 0; k <= TRANSMIT_INSIDE; ++k) {
        if (!scene_trace(o, dir, 0.0, SCENE_INF, b)) return tint * world_radiance(dir, 0.0);
        if (b.instance != s.instance || b.material != s.material) break;  // (a sheet's ray goes on)
        if (k == TRANSMIT_INSIDE) return vec3(0.0);  // still inside
        tint *= surface_base(b).rgb;  // (b's normals face the ray: into the glass)
        vec3 out_dir = refract(dir, b.ns, ior);
        if (dot(out_dir, out_dir) > 0.0) {
            tint *= diffuse_layer(surface_metal_rough(b).y, dot(b.ns, -dir), material_specular(b.material));
            o = offset_ray_origin(b.p, -b.ng);
            dir = out_dir;
            if (!scene_trace(o, dir, 0.0, SCENE_INF, b)) return tint * world_radiance(dir, 0.0);
            break;
        }
        dir = reflect(dir, b.ns);
        o = offset_ray_origin(b.p, b.ng);
    }
    return tint * hit_light(b, dir, pos, world_irradiance(b.n));
}
#endif

// What transmitting surface s (seen along d, of base colour `base` and roughness `roughness`) adds to its
// composite: its transmitting share of what its specular layer leaves (diffuse_layer), tinted by its base
// colour, of the light through it (transmitted_light); its diffuse takes the rest (surface_diffuse_share).
vec3 surface_transmission(Surface s, vec3 d, vec3 base, float roughness, vec2 pos) {
#if SCENE_HAS_TRANSMISSION
    float share = material_transmission(s.material);
    if (share <= 0.0) return vec3(0.0);
    float layer = diffuse_layer(roughness, dot(s.ns, -d), material_specular(s.material));
    precise vec3 through = (share * layer) * base * transmitted_light(s, d, pos);
    return through;
#else
    return vec3(0.0);
#endif
}

// The share of the light a surface's diffuse base gets (diffuse_layer), less what it transmits.
float surface_diffuse_share(Surface s, vec3 d, float roughness, float specular) {
    return diffuse_layer(roughness, dot(s.ns, -d), specular) * (1.0 - material_transmission(s.material));
}

// The reflection of m where its mirror ray brought back `hit`.
vec3 mirror_reflection(Mirror m, vec3 hit) {
    // precise: rounded as written, so that a composite from the kept value (scene_sampler.glsl) is the
    // composite that computed it, bit for bit (no multiply-add fused across the two)
    precise vec3 reflected = m.weight * hit;
    return reflected;
}

vec3 surface_reflection(Surface s, vec3 d, vec3 base, float metallic, float roughness, vec2 pos) {
#if SCENE_REFLECTIONS
    Mirror m = surface_mirror(s, d, base, metallic, roughness);
    vec3 hit;
    float t, share;
    if (!mirror_hit(s, d, m, roughness, pos, HIT_RAYS, hit, t, share)) {
        precise vec3 reflected = m.weight * m.sky;
        return reflected;
    }
    if (share < 1.0) hit = hit * share + m.sky * (1.0 - share);
    return mirror_reflection(m, hit);
#else
    return vec3(0.0);
#endif
}
