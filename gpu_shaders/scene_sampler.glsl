// Sampler: a Blender scene ray traced through the two-level BVH (samplers/scene.py).
//
// pyramid_sample(pos) traces the camera ray through output position pos and returns the light at the hit
// (D rgb: diffuse light, a: specular light; see scene_lighting.glsl) less its light base (light_base: the
// lights unshadowed, which needs no ray), the channel that is expensive and smooth, so it goes through the
// pyramid; the final pass adds the base back at every output pixel. pyramid_final(pixel, value) runs once per output pixel: it
// traces the pixel's camera ray again, reads the surface's albedo, texture, metallic and emission there
// and composites colour = albedo * D + F0 * S + the world's reflection + emission (paper section "Channel
// Demultiplexing": texture detail stays sharp however coarse the light was). It also writes the Albedo and
// Depth passes.
// With SCENE_DEMULTIPLEX 0 the sample is the composited colour itself (the comparison the paper's section
// makes): the pyramid interpolates colour, and the final pass only writes the Albedo and Depth passes.
#include "bvh_traverse.glsl"
#include "scene_surface.glsl"
#include "scene_world.glsl"
#include "scene_lighting.glsl"

// Albedo rgb and depth per output pixel (an image: it holds 8K frames, a storage buffer would not).
layout(rgba32f, binding = SCENE_AUX_UNIT) restrict uniform image2D scene_aux;
// What the composite needs beside the albedo under each output pixel: rgb the reflection there
// (surface_reflection), or the background's radiance where no surface is; a the material (-1: none). The
// first final pass of a render finds the surfaces
// and writes it and the albedo; the later ones of the same render and camera (a viewport's previews, then
// the output) composite from the two instead of finding each pixel's surface again, which is most of a
// final pass's cost: their programs are compiled with PYRAMID_FINAL_STORED 1 (gpu/pyramid.py), so they hold
// none of the tracing code (on llvmpipe a fragment pays for the code of a branch it does not take, several
// times the composite itself).
layout(rgba32f, binding = SCENE_SHADING_UNIT) restrict uniform image2D scene_shading;
// The same two images as textures, for the passes that composite from them (a texel fetch costs much less
// than an image load on llvmpipe).
uniform sampler2D scene_albedo_in;
uniform sampler2D scene_shading_in;
#if SCENE_DEMULTIPLEX
// The light base under each output pixel (scene_lighting.glsl: light_base; 0 where no surface is), stored
// beside the other two and read by the final passes and the light filter (pass_denoise.glsl) at
// PYRAMID_LIGHT_BASE_UNIT.
layout(rgba32f, binding = SCENE_LIGHT_BASE_IMAGE_UNIT) restrict writeonly uniform image2D scene_light_base;
layout(binding = PYRAMID_LIGHT_BASE_UNIT) uniform sampler2D light_base_in;
#endif
uniform int film_transparent;

const float SCENE_NO_DEPTH = 1e10;  // Blender's depth of the background

// The world seen along camera ray d (or nothing, with a transparent film).
vec4 scene_background(vec3 d) {
    return film_transparent != 0 ? vec4(0.0) : vec4(world_radiance(d, 0.0), 1.0);
}


vec4 scene_sample(vec2 pos);

// The surface id of the geometry guide and of the reuse records (core/guide.py surface_ids).
uint surface_id(Surface s) {
    return (uint(s.instance) << 12) | (uint(s.material) & 0xFFFu);
}

// One output pixel's footprint across the camera ray (o, d) through pos at the depth of point p: the
// neighbouring pixel's ray at the same distance.
float pixel_footprint(vec2 pos, vec3 o, vec3 d, vec3 p) {
    vec3 o1, d1;
    float t1;
    camera_ray(pos + vec2(1.0, 0.0), o1, d1, t1);
    float t = dot(p - o, d);
    return length((o1 + d1 * t) - (o + d * t));
}

#if SCENE_REUSE
// Reuse across frames (samplers/reuse.py): the indirect light, most of a sample's cost, taken from the
// previous frame's samples where they saw the same surface point. Each sample at an output pixel records
// its indirect light, age (0: traced this frame; one more each frame it is passed on) and where it was
// traced: the point (relative to the BVH origin), its surface id and normal, so a value passed on from frame to
// frame stays tied to the point that traced it. A sample takes the record of the previous frame whose point
// this frame sees nearest its own position, within REUSE_RADIUS_PX pixels, on its surface (same id, within
// REUSE_PLANE pixel footprints of its tangent plane, normals within acos(REUSE_NORMAL_COS); and no farther
// than the records' own spacing where the previous frame sampled densely), younger than reuse_max_age and outside every box of what changed; otherwise, and
// in the blocks of REUSE_BLOCK pixels whose turn it is to refresh, it traces.
layout(rgba32f, binding = SCENE_REUSE_VALUE_UNIT) restrict writeonly uniform image2D reuse_value_out;
layout(rgba32ui, binding = SCENE_REUSE_POINT_UNIT) restrict writeonly uniform uimage2D reuse_point_out;
layout(rgba16f, binding = SCENE_REUSE_NORMAL_UNIT) restrict writeonly uniform image2D reuse_normal_out;
uniform sampler2D reuse_value_in;   // the previous frame's records: rgb the indirect light, a the age (< 0: none)
uniform usampler2D reuse_point_in;  // xyz the traced point's float bits, w its surface id
uniform sampler2D reuse_normal_in;  // xyz the shading normal there
uniform int reuse_mode;             // 0: neither; 1: record; 2: reuse and record
uniform mat4 reuse_projection;      // a point (relative to this BVH's origin) to the previous frame's clip space
uniform mat4 reuse_projection_now;  // and to this frame's
uniform vec2 reuse_frame_size;      // the previous frame's camera window, as frame_size and window_origin
uniform vec2 reuse_window_origin;
uniform vec3 reuse_shift;           // the previous origin less this one: added to the recorded points
uniform int reuse_period;           // blocks trace afresh one frame in reuse_period (0: never)
uniform int reuse_phase;
uniform float reuse_max_age;
uniform int reuse_box_count;
uniform vec3 reuse_box_lo[REUSE_MAX_BOXES];  // what changed since the previous frame (relative to this origin)
uniform vec3 reuse_box_hi[REUSE_MAX_BOXES];

bool reuse_changed(vec3 p) {
    for (int i = 0; i < reuse_box_count; ++i) {
        if (all(greaterThanEqual(p, reuse_box_lo[i])) && all(lessThanEqual(p, reuse_box_hi[i]))) return true;
    }
    return false;
}

// Output position of point p (relative to the BVH origin) in the window of frame_size and window_origin
// that clip space `m` projects to; false behind the camera.
bool reuse_project(mat4 m, vec2 size, vec2 origin, vec3 p, out vec2 q) {
    vec4 c = m * vec4(p, 1.0);
    q = (c.xy / c.w * 0.5 + 0.5) * size - origin;
    return c.w > 0.0;
}

// The previous frame's record for surface s seen through output position pos along the camera ray (o, d).
bool reuse_lookup(Surface s, vec2 pos, vec3 o, vec3 d, out vec4 value, out uvec4 point, out vec3 normal) {
    if (reuse_mode != 2) return false;
    uvec2 block = uvec2(pos) / uint(REUSE_BLOCK);
    if (reuse_period > 0 && (hash_u32(block.x ^ hash_u32(block.y)) + uint(reuse_phase)) % uint(reuse_period) == 0u)
        return false;
    if (reuse_changed(s.p)) return false;
    vec2 q;
    if (!reuse_project(reuse_projection, reuse_frame_size, reuse_window_origin, s.p, q)) return false;
    ivec2 size = textureSize(reuse_value_in, 0);
    if (!(q.x > -float(REUSE_WINDOW) && q.y > -float(REUSE_WINDOW) && q.x < float(size.x + REUSE_WINDOW)
          && q.y < float(size.y + REUSE_WINDOW))) return false;
    float foot = pixel_footprint(pos, o, d, s.p);
    float best = REUSE_RADIUS_PX * REUSE_RADIUS_PX;  // squared distance in this frame's pixels
    uint id = surface_id(s);
    ivec2 q0 = ivec2(floor(q));
    bool found = false;
    int held = 0;  // records in the window: how densely the previous frame sampled here
    for (int dy = -REUSE_WINDOW; dy <= REUSE_WINDOW; ++dy) {
        for (int dx = -REUSE_WINDOW; dx <= REUSE_WINDOW; ++dx) {
            ivec2 k = q0 + ivec2(dx, dy);
            if (any(lessThan(k, ivec2(0))) || any(greaterThanEqual(k, size))) continue;
            vec4 v = texelFetch(reuse_value_in, k, 0);
            if (v.a < 0.0) continue;
            ++held;
            if (v.a >= reuse_max_age) continue;
            uvec4 r = texelFetch(reuse_point_in, k, 0);
            if (r.w != id) continue;
            vec3 p = uintBitsToFloat(r.xyz) + reuse_shift;
            vec2 seen;
            if (!reuse_project(reuse_projection_now, frame_size, window_origin, p, seen)) continue;
            vec2 dq = seen - pos;
            float d2 = dot(dq, dq);
            if (d2 >= best || abs(dot(p - s.p, s.nb)) > REUSE_PLANE * foot || reuse_changed(p)) continue;
            vec3 n = texelFetch(reuse_normal_in, k, 0).xyz;
            if (dot(n, s.nb) < REUSE_NORMAL_COS) continue;
            best = d2;
            value = v;
            point = uvec4(floatBitsToUint(p), id);
            normal = n;
            found = true;
        }
    }
    // Where the previous frame sampled densely (its metric found detail), the records must lie as near
    // as their spacing: about one per sqrt(window / held) pixels.
    float spacing = sqrt(float((2 * REUSE_WINDOW + 1) * (2 * REUSE_WINDOW + 1)) / float(max(held, 1)));
    return found && best <= spacing * spacing;
}
#endif

#if SCENE_COARSE_INDIRECT && (defined(PYRAMID_COARSEST_LEVEL) || defined(PYRAMID_FINER_LEVEL))
#define COARSE_RECORDS 1
// The coarsest level's indirect light, offered to the finer levels' samples (samplers/scene.py). The
// pass that samples the coarsest level (pass_grid.glsl: PYRAMID_COARSEST_LEVEL) records at each of its
// pixels the sample's indirect light, the point that traced it and its surface (id and shape normal), as
// reuse across frames records them (none where the ray missed). A finer level's sample at an output pixel
// centre (pass_sample.glsl: PYRAMID_FINER_LEVEL) takes, instead of tracing, the mean of the records within
// COARSE_RADIUS coarse pixels of it, tent-weighted by distance, over those on its own surface (same id,
// within COARSE_PLANE pixel footprints of its tangent plane, normals within acos(COARSE_NORMAL_COS)) -
// where the four records around it are all on its surface (or outside the level); it traces where one is
// not (an outline, a crease, a depth step). The finer levels sample where the light changes: mostly shadow
// edges, whose direct light each sample still traces, while the indirect light, smooth along a surface,
// costs most of a sample (16 rays or more). The mean over many records also removes their noise, which a
// plain bilinear blend of four would carry into the finer samples as blotches 4 pixels wide. Declared in
// those two passes only (their image units are free there).
#include "guide_rule.glsl"
layout(rgba32f, binding = SCENE_COARSE_VALUE_UNIT) restrict uniform image2D coarse_value;
layout(rgba32ui, binding = SCENE_COARSE_POINT_UNIT) restrict uniform uimage2D coarse_point;
layout(rgba16f, binding = SCENE_COARSE_NORMAL_UNIT) restrict uniform image2D coarse_normal;
uniform float coarse_spacing;  // the coarsest level's spacing in output pixels; 0: no records for this render

// The record of the coarsest level's sample at output position pos (its pixel centre): the indirect light
// `light` at the surface s (hit: true) or none (the ray missed), and its age across frames (0: traced).
void coarse_record(vec2 pos, bool hit, Surface s, vec3 light, float age) {
#ifdef PYRAMID_COARSEST_LEVEL
    if (coarse_spacing <= 0.0) return;
    ivec2 q = ivec2(round((pos - 0.5) / coarse_spacing));
    imageStore(coarse_value, q, vec4(light, age));
    imageStore(coarse_point, q, hit ? uvec4(floatBitsToUint(s.p), surface_id(s)) : uvec4(0u, 0u, 0u, GUIDE_NONE));
    imageStore(coarse_normal, q, vec4(hit ? s.nb : vec3(0.0), 0.0));
#endif
}

// The indirect light at surface s seen through output position pos along (o, d) from the coarsest level's
// records (light, and the age of the oldest of them), or false where the sample traces its own.
bool coarse_indirect(Surface s, vec2 pos, vec3 o, vec3 d, out vec3 light, out float age) {
    light = vec3(0.0);
    age = 0.0;
#ifdef PYRAMID_FINER_LEVEL
    if (coarse_spacing <= 0.0 || fract(pos) != vec2(0.5)) return false;
    vec2 u = (pos - 0.5) / coarse_spacing;
    ivec2 c = ivec2(floor(u));
    vec2 f = u - vec2(c);
    ivec2 size = imageSize(coarse_value);
    float foot = pixel_footprint(pos, o, d, s.p);
    uint id = surface_id(s);
    float total = 0.0;
    for (int dy = 1 - COARSE_RADIUS; dy <= COARSE_RADIUS; ++dy) {
        for (int dx = 1 - COARSE_RADIUS; dx <= COARSE_RADIUS; ++dx) {
            ivec2 q = c + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            uvec4 r = imageLoad(coarse_point, q);
            bool on = r.w == id && abs(dot(uintBitsToFloat(r.xyz) - s.p, s.nb)) <= COARSE_PLANE * foot
                      && dot(imageLoad(coarse_normal, q).xyz, s.nb) >= COARSE_NORMAL_COS;
            if (!on) {
                if (dx >= 0 && dx <= 1 && dy >= 0 && dy <= 1) return false;  // one of the four around pos
                continue;
            }
            float w = (1.0 - abs(float(dx) - f.x) / float(COARSE_RADIUS))
                      * (1.0 - abs(float(dy) - f.y) / float(COARSE_RADIUS));
            vec4 v = imageLoad(coarse_value, q);
            light += w * v.rgb;
            age = max(age, v.a);
            total += w;
        }
    }
    if (total <= 0.0) return false;
    light /= total;
    return true;
#else
    return false;
#endif
}
#else
#define COARSE_RECORDS 0
#endif

#if SCENE_REUSE
// The record of the sample at output position pos for the next frame, where pos is a pixel centre.
void reuse_record(vec2 pos, vec4 value, uvec4 point, vec3 normal) {
    if (reuse_mode != 0 && fract(pos) == vec2(0.5)) {
        ivec2 pixel = ivec2(pos);
        imageStore(reuse_value_out, pixel, value);
        imageStore(reuse_point_out, pixel, point);
        imageStore(reuse_normal_out, pixel, vec4(normal, 0.0));
    }
}
#endif

// indirect_light(s, pos), or (reusing) the previous frame's record of the same surface point; recorded at
// the sample's output pixel when pos is one (a pixel centre: levels finer than 1:1 record nothing).
vec3 reused_indirect_light(Surface s, vec2 pos, vec3 o, vec3 d, out float age) {
#if SCENE_REUSE
    vec4 value;
    uvec4 point;
    vec3 normal;
    if (reuse_lookup(s, pos, o, d, value, point, normal)) {
        value.a += 1.0;
    } else {
        value = vec4(indirect_light(s, pos), 0.0);
        point = uvec4(floatBitsToUint(s.p), surface_id(s));
        normal = s.nb;
    }
    reuse_record(pos, value, point, normal);
    age = value.a;
    return value.rgb;
#else
    age = 0.0;
    return indirect_light(s, pos);
#endif
}

vec4 pyramid_sample(vec2 pos) {
#if BVH_COUNT_STEPS
    scene_sample(pos);
    return vec4(float(bvh_steps), 0.0, 0.0, 0.0);  // the sample's traversal steps, not its light
#else
    return scene_sample(pos);
#endif
}

vec4 scene_sample(vec2 pos) {
    vec3 o, d;
    float tmax;
    camera_ray(pos, o, d, tmax);
    Surface s;
    bool hit = scene_trace(o, d, 0.0, tmax, s);
#if COARSE_RECORDS
    if (!hit) coarse_record(pos, false, s, vec3(0.0), 0.0);
#endif
#if SCENE_DEMULTIPLEX
    if (!hit) return vec4(0.0);
#else
    if (!hit) return scene_background(d);
#endif
    vec2 mr = surface_metal_rough(s);
    float roughness = mr.y;
    vec3 D;
    float S;
    direct_light(s, -d, roughness, pos, -1, 0, D, S);
#if COARSE_RECORDS
    vec3 indirect;
    float age;  // (reuse across frames: of the oldest record it comes from)
    if (coarse_indirect(s, pos, o, d, indirect, age)) {
#if SCENE_REUSE
        reuse_record(pos, vec4(indirect, age), uvec4(floatBitsToUint(s.p), surface_id(s)), s.nb);
#endif
    } else {
        indirect = reused_indirect_light(s, pos, o, d, age);
    }
    coarse_record(pos, true, s, indirect, age);
    D += indirect;
#else
    float age;
    D += reused_indirect_light(s, pos, o, d, age);
#endif
#if SCENE_DEMULTIPLEX
    vec3 base_d;
    float base_s;
    light_base(s, -d, roughness, base_d, base_s);
    return vec4(D - base_d, S - base_s);  // what the pyramid carries: the light less its base
#else
    vec4 base = surface_base(s);
    vec3 reflection = surface_reflection(s, d, base.rgb, mr.x, roughness, pos)
                      + surface_transmission(s, d, base.rgb, roughness, pos);
    float specular = material_specular(s.material);
    vec3 shares = surface_shares(surface_diffuse_share(s, d, roughness, specular), mr.x, specular);  // (mr once)
    return scene_compose(base.rgb, shares.x, shares.y, shares.z, surface_emission(s), vec4(D, S),
                         reflection);
#endif
}

#if SCENE_RASTER_PRIMARY
// (instance + 1, triangle) nearest at each output pixel, rasterised just before this pass (gpu/raster.py).
uniform sampler2D scene_visibility;

// The surface under the pixel: the rasterised triangle, hit by the pixel's own ray with the tracer's test.
// Traced instead at an object's outline (a 4-neighbour shows another instance or nothing: there the
// rasteriser's edge rule and the ray's watertight test may pick different sides of an edge), and where the
// test misses the rasterised triangle; so it is what scene_trace would find.
float visible_instance(ivec2 q) {
    return texelFetch(scene_visibility, clamp(q, ivec2(0), textureSize(scene_visibility, 0) - 1), 0).x;
}

// The surface under the pixel from the raster alone: 1 the rasterised triangle's (s), 0 none (no instance
// here or beside it), -1 the ray must be traced.
int rastered_surface(ivec2 pixel, vec3 o, vec3 d, float tmax, out Surface s) {
    vec2 vis = texelFetch(scene_visibility, pixel, 0).xy;
    bool outline = visible_instance(pixel + ivec2(1, 0)) != vis.x || visible_instance(pixel - ivec2(1, 0)) != vis.x
                || visible_instance(pixel + ivec2(0, 1)) != vis.x || visible_instance(pixel - ivec2(0, 1)) != vis.x;
    Hit h;
    if (!outline && vis.x > 0.0 && hit_instance_triangle(o, d, int(vis.x) - 1, int(vis.y), tmax, h)) {
        s = surface_at(o, d, h);
        return 1;
    }
    return outline || vis.x > 0.0 ? -1 : 0;
}

bool primary_surface(ivec2 pixel, vec3 o, vec3 d, float tmax, out Surface s) {
    int r = rastered_surface(pixel, o, d, tmax, s);
    return r > 0 || (r < 0 && scene_trace(o, d, 0.0, tmax, s));
}
#else
bool primary_surface(ivec2 pixel, vec3 o, vec3 d, float tmax, out Surface s) {
    return scene_trace(o, d, 0.0, tmax, s);
}
#endif

// The geometry guide texel of surface s (core/guide.py: surface id, distance and plane offset from the
// camera, octahedral normal).
uniform vec3 camera_position;  // relative to the BVH's origin

uint guide_encode_normal(vec3 n) {
    float s = abs(n.x) + abs(n.y) + abs(n.z);
    s = s > 0.0 ? s : 1.0;
    vec3 q = n / s;
    vec2 f = (1.0 - abs(q.yx)) * vec2(q.x >= 0.0 ? 1.0 : -1.0, q.y >= 0.0 ? 1.0 : -1.0);
    vec2 uv = q.z < 0.0 ? f : q.xy;
    uvec2 c = uvec2(floor(clamp(uv * 0.5 + 0.5, 0.0, 1.0) * 65535.0 + 0.5));
    return c.x | (c.y << 16);
}

uvec4 surface_guide(Surface s) {
    vec3 r = s.p - camera_position;
    return uvec4(surface_id(s), floatBitsToUint(length(r)), floatBitsToUint(dot(s.nb, r)), guide_encode_normal(s.nb));
}

#if SCENE_REFLECTION_GRID
#include "guide_rule.glsl"
// The reflection grid (gpu/reflection_grid.py): what the mirror ray brings back at every anchor pixel (the
// output pixels whose frame coordinates are multiples of REFLECTION_GRID_SPACING) where a rough surface is
// (roughness REFLECTION_SHARP or more), and that surface's guide texel; drawn before the pass that finds
// the surfaces (pass_reflection_grid.glsl).
// A rough lobe blurs what it reflects over several pixels, so a pixel on a rough surface takes what its
// mirror ray would bring back from the anchors around it that lie on its surface (pixel_reflection), and
// traces its own ray where none does: one mirror ray and its shadow rays in 16 on rough surfaces, which
// were most of the pass's cost.
uniform sampler2D reflection_grid_value;   // reflection_anchor's value
uniform usampler2D reflection_grid_guide;  // the anchor's guide texel, GUIDE_NONE: no rough surface there
uniform int reflection_grid_ready;         // 1 where the grid holds this render's view
uniform ivec2 reflection_grid_first;       // the grid's first anchor, in anchors from the frame's origin
                                           // (gpu/reflection_grid.py: grid_range)

// Whether the grid reflects surface s of roughness `roughness`: a rough one (REFLECTION_SHARP or more) whose
// shading normal no image bends (a Normal Map or a Bump turns the mirror ray from pixel to pixel, which the
// anchors 4 pixels apart cannot follow: those pixels trace their own).
bool grid_reflects(Surface s, float roughness) {
    return roughness >= REFLECTION_SHARP && !material_normal_mapped(s.material);
}

// v / REFLECTION_GRID_SPACING rounded down (a window may start left of or below the frame).
ivec2 grid_floor(ivec2 v) {
    return ivec2(floor(vec2(v) / float(REFLECTION_GRID_SPACING)));
}

// The grid index of the anchor at or before output pixel `pixel` (frame coordinates over the spacing, from
// the grid's first anchor), and the pixel's offset past it in pixels.
ivec2 reflection_grid_index(ivec2 pixel, out ivec2 offset) {
    ivec2 f = pixel + ivec2(floor(window_origin));
    offset = f - grid_floor(f) * REFLECTION_GRID_SPACING;
    return grid_floor(f) - reflection_grid_first;
}

// The output pixel of anchor g (it may lie outside the window: the grid reaches past it, for the blur).
ivec2 reflection_anchor_pixel(ivec2 g) {
    return REFLECTION_GRID_SPACING * (g + reflection_grid_first) - ivec2(floor(window_origin));
}

// The reflection grid's texels at anchor g: a the share of the lobe that the surface its mirror ray hit
// stands for (lobe_blocked_share; 0: the ray escaped, the world stands for the lobe), rgb that surface's
// radiance times the share; the guide texel; and what the grid's blur needs (pass_reflection_blur.glsl):
// the lobe's GGX alpha (roughness squared), how far the ray went (0: it escaped), and the world size of a
// pixel at distance z from the camera, fo + fd z (|delta origin| and |delta direction| of the camera rays of
// neighbouring pixels: exact for a perspective and an orthographic camera).
// An anchor's mirror hit takes half a pixel's rays for its indirect light (HIT_RAYS): a pixel reads the
// bilinear mean of up to four anchors after the grid's blur, so it still sees at least twice a pixel's
// rays. On the interior at 640x400 the grid's pass took 128 ms with 16, 73 with 8 (FLIP against Cycles
// 0.0533 and 0.0531).
const int ANCHOR_HIT_RAYS = HIT_RAYS / 2;
vec4 reflection_anchor(ivec2 g, out uvec4 guide, out vec4 lobe) {
    ivec2 pixel = reflection_anchor_pixel(g);
    vec3 o, d;
    float tmax;
    camera_ray(vec2(pixel) + 0.5, o, d, tmax);
    Surface s;
#if SCENE_RASTER_PRIMARY
    bool inside = all(greaterThanEqual(pixel, ivec2(0))) && all(lessThan(pixel, textureSize(scene_visibility, 0)));
#else
    bool inside = true;  // (primary_surface traces)
#endif
    guide = uvec4(GUIDE_NONE, 0u, 0u, 0u);
    lobe = vec4(0.0);
    if (!(inside ? primary_surface(pixel, o, d, tmax, s) : scene_trace(o, d, 0.0, tmax, s))) return vec4(0.0);
    vec2 mr = surface_metal_rough(s);
    if (!grid_reflects(s, mr.y)) return vec4(0.0);
    guide = surface_guide(s);
    vec3 hit;
    float t, share;
    Mirror m = surface_mirror(s, d, surface_base(s).rgb, mr.x, mr.y);
    mirror_hit(s, d, m, mr.y, vec2(pixel) + 0.5, ANCHOR_HIT_RAYS, hit, t, share);
    vec3 o1, d1;
    float tmax1;
    camera_ray(vec2(pixel) + vec2(1.5, 0.5), o1, d1, tmax1);
    lobe = vec4(mr.y * mr.y, t, length(o1 - o), length(d1 - d));
    return vec4(hit * share, share);
}
#endif

// The reflection from the reflection grid alone (r); false where no anchor around the pixel lies on its
// surface, or the grid does not reflect the surface (grid_reflects), so the pixel traces its own ray.
bool grid_reflection(ivec2 pixel, Surface s, vec3 d, vec3 base, float metallic, float roughness, out vec3 r) {
    r = vec3(0.0);
#if SCENE_REFLECTION_GRID
    if (reflection_grid_ready != 0 && grid_reflects(s, roughness)) {
        ivec2 offset;
        ivec2 g0 = reflection_grid_index(pixel, offset);
        uvec4 own = surface_guide(s);
        vec3 own_n = guide_normal(own.w);
        vec3 sum = vec3(0.0);
        float total = 0.0, hits = 0.0;
        for (int j = 0; j <= min(offset.y, 1); ++j) {
            for (int i = 0; i <= min(offset.x, 1); ++i) {
                ivec2 g = g0 + ivec2(i, j);
                uvec4 a = texelFetch(reflection_grid_guide, g, 0);
                vec3 an = guide_normal(a.w);
                precise float c = (own_n.x * an.x + own_n.y * an.y) + own_n.z * an.z;
                if (same_surface_cos(own, a, c)) {
                    // bilinear weight, in spacing^2 units (exact integers)
                    float w = float((i == 0 ? REFLECTION_GRID_SPACING - offset.x : offset.x)
                                    * (j == 0 ? REFLECTION_GRID_SPACING - offset.y : offset.y));
                    vec4 v = texelFetch(reflection_grid_value, g, 0);
                    precise vec3 add = v.rgb * w;
                    sum += add;
                    hits += v.a * w;
                    total += w;
                }
            }
        }
        if (total > 0.0) {
            Mirror m = surface_mirror(s, d, base, metallic, roughness);
            precise vec3 world = (total - hits) * m.sky;
            precise vec3 hit = (sum + world) / total;
            r = mirror_reflection(m, hit);
            return true;
        }
    }
#endif
    return false;
}

// The reflection at output pixel `pixel` of surface s seen along d (surface_reflection), with what its mirror
// ray brings back taken from the reflection grid where it may be: the mean of the anchors' (the world's
// own for the share of an anchor's lobe that its hit does not stand for), while the lobe's reflectance and
// the world are the pixel's own (a texture's metallic or roughness edge on one surface stays sharp).
vec3 pixel_reflection(ivec2 pixel, Surface s, vec3 d, vec3 base, float metallic, float roughness) {
    vec3 r;
    if (grid_reflection(pixel, s, d, base, metallic, roughness, r)) return r;
    return surface_reflection(s, d, base, metallic, roughness, vec2(pixel) + 0.5);
}

// The camera-plane distance of point p (relative to the BVH origin): the Depth pass's.
float camera_depth(vec3 p) { return dot(p - camera_position, view_axis); }

// The shading texel of surface s seen along d, of metallic and roughness mr, that reflects `reflection`:
// rgb its reflection plus emission (what the composite adds), a its diffuse layer's share under the specular
// layer, its metallic and its dielectric F0 (encode_surface).
vec4 shading_texel(Surface s, vec3 d, vec2 mr, vec3 reflection) {
    float specular = material_specular(s.material);
    return vec4(reflection + surface_emission(s),
                encode_surface(surface_diffuse_share(s, d, mr.y, specular), mr.x, specular));
}

// Stores what the composite needs of output pixel `pixel` in the Albedo/Depth and shading images: surface s
// (where found) with its base colour, and in the shading texel its reflection plus emission (what the
// composite adds), its metallic, its dielectric F0 and the share its diffuse gets under the specular layer
// (encode_surface); else the background seen along d. Returns the shading texel it stored (a < 0: no
// surface, rgb the background).
vec4 store_surface(ivec2 pixel, bool found, Surface s, vec3 d, vec4 base, vec2 mr, vec3 reflection,
                   out vec4 light) {
    vec4 aux = vec4(0.0, 0.0, 0.0, SCENE_NO_DEPTH);
    vec4 shading;
    light = vec4(0.0);
    if (found) {
#if SCENE_DEMULTIPLEX
        vec3 base_d;
        float base_s;
        light_base(s, -d, mr.y, base_d, base_s);
        light = vec4(base_d, base_s);
#endif
        shading = shading_texel(s, d, mr, reflection);
        aux = vec4(base.rgb, camera_depth(s.p));
    } else {
        shading = vec4(scene_background(d).rgb, -1.0);
    }
    imageStore(scene_aux, pixel, aux);
    imageStore(scene_shading, pixel, shading);
#if SCENE_DEMULTIPLEX
    imageStore(scene_light_base, pixel, light);
#endif
    return shading;
}

// Finds the surface under output pixel `pixel` and stores what the composite needs (store_surface; `light`
// its light base): done by the first final pass of a render, or before it by the guide pass (pyramid_guide).
vec4 store_pixel_surface(ivec2 pixel, out Surface s, out vec4 base, out vec4 light) {
    vec3 o, d;
    float tmax;
    camera_ray(vec2(pixel) + 0.5, o, d, tmax);
    bool found = primary_surface(pixel, o, d, tmax, s);
    base = vec4(0.0);
    vec2 mr = vec2(0.0);
    vec3 reflection = vec3(0.0);
    if (found) {
        base = surface_base(s);
#if SCENE_DEMULTIPLEX
        mr = surface_metal_rough(s);
        reflection = pixel_reflection(pixel, s, d, base.rgb, mr.x, mr.y)
                     + surface_transmission(s, d, base.rgb, mr.y, vec2(pixel) + 0.5);
#endif
    }
    return store_surface(pixel, found, s, d, base, mr, reflection, light);
}

#if SCENE_RASTER_PRIMARY
// pixel_reflection where it needs no ray (r): from the grid, or none where nothing reflects; false where the
// pixel traces its mirror ray.
bool untraced_reflection(ivec2 pixel, Surface s, vec3 d, vec3 base, float metallic, float roughness, out vec3 r) {
    if (grid_reflection(pixel, s, d, base, metallic, roughness, r)) return true;
    return SCENE_REFLECTIONS == 0;  // (grid_reflection left r 0)
}

// store_pixel_surface where the pixel needs no traced ray: 1 it stored a surface (s), 0 the background; -1 it
// stored nothing, since the primary ray (rastered_surface) or the mirror ray must be traced.
int store_pixel_surface_untraced(ivec2 pixel, out Surface s) {
    vec3 o, d;
    float tmax;
    camera_ray(vec2(pixel) + 0.5, o, d, tmax);
    int r = rastered_surface(pixel, o, d, tmax, s);
    if (r < 0) return -1;
    vec4 base = vec4(0.0);
    vec2 mr = vec2(0.0);
    vec3 reflection = vec3(0.0);
    if (r > 0) {
#if SCENE_HAS_TRANSMISSION
        if (material_transmission(s.material) > 0.0) return -1;  // (its light through is traced)
#endif
        base = surface_base(s);
#if SCENE_DEMULTIPLEX
        mr = surface_metal_rough(s);
        if (!untraced_reflection(pixel, s, d, base.rgb, mr.x, mr.y, reflection)) return -1;
#endif
    }
    vec4 light;
    store_surface(pixel, r > 0, s, d, base, mr, reflection, light);
    return r;
}
#endif

// What a pixel without a surface shows, from its shading texel (the film's transparency applied).
vec4 background_of(vec4 shading) {
    return film_transparent != 0 ? vec4(0.0) : vec4(shading.rgb, 1.0);
}

// The geometry guide of an output pixel, for the guided pyramid's pass_guide. It also stores the pixel's
// surface for the composite (store_pixel_surface), so the final passes of the render composite from the
// images.
uvec4 pyramid_guide(ivec2 pixel) {
    Surface s;
    vec4 base, light;
    if (store_pixel_surface(pixel, s, base, light).a < 0.0) return uvec4(0xFFFFFFFFu, 0u, 0u, 0u);
    return surface_guide(s);
}

#if SCENE_RASTER_PRIMARY
// pyramid_guide where the pixel needs no traced ray (PYRAMID_GUIDE_UNTRACED; gpu/pyramid.py: _guide): false
// where it does, having stored nothing; the guide's deferred pass runs pyramid_guide at those pixels alone.
// On llvmpipe a fragment runs the code of every branch, taken or not, so rays traced at a few pixels (the
// outlines, the sharp reflections) cost a pass that holds them as much as if every pixel traced them.
bool pyramid_guide_untraced(ivec2 pixel, out uvec4 guide) {
    Surface s;
    int r = store_pixel_surface_untraced(pixel, s);
    guide = r > 0 ? surface_guide(s) : uvec4(0xFFFFFFFFu, 0u, 0u, 0u);
    return r >= 0;
}
#endif

// scene_compose from a stored shading texel (store_surface) and base colour: the same bits whether the
// texel was stored by an earlier pass or just now.
vec4 stored_compose(vec3 base, vec4 shading, vec4 value) {
    vec3 k = decoded_surface(shading.a);
    return scene_compose(base, k.x, k.y, k.z, vec3(0.0), value, shading.rgb);
}

vec4 pyramid_final(ivec2 pixel, vec4 value) {
#if BVH_COUNT_STEPS
    return value;  // the count passes through; no Albedo/Depth
#elif PYRAMID_FINAL_STORED
#if SCENE_DEMULTIPLEX
    vec4 shading = texelFetch(scene_shading_in, pixel, 0);
    if (shading.a < 0.0) return background_of(shading);
    vec4 light = value + texelFetch(light_base_in, pixel, 0);
    return stored_compose(texelFetch(scene_albedo_in, pixel, 0).rgb, shading, light);
#else
    return value;
#endif
#else
    Surface s;
    vec4 base, light;
    vec4 shading = store_pixel_surface(pixel, s, base, light);
#if SCENE_DEMULTIPLEX
    return shading.a < 0.0 ? background_of(shading) : stored_compose(base.rgb, shading, value + light);
#else
    return value;  // the pyramid carried the colour itself
#endif
#endif
}

#ifdef PYRAMID_ANTIALIAS_PASS
// Outline antialiasing (pass_outline_list.glsl, pass_outline.glsl; samplers/scene_reference.py: _antialias).
#include "guide_rule.glsl"

// Rotated-grid offsets of an outline pixel's extra camera rays from its centre, in pixels (samplers/scene.py).
const vec2 OUTLINE_OFFSETS[OUTLINE_SAMPLES] = vec2[](OUTLINE_OFFSET_LIST);

// The colour of surface s seen along camera ray d through outline pixel `pixel`, where no pixel around shows
// s's surface: s's own base colour, light base (its lights unshadowed: what an output pixel knows without a
// ray) and emission, with the outline pixel's light less its base (the pass's pyramid_value_at: the
// shadows and the indirect light there) and the blurred world in s's mirror direction (no mirror ray),
// composited as the final pass composites a stored surface (store_surface, stored_compose). (Shaded in full
// instead, with s's own shadow and indirect rays, the outdoor demo's FLIP against Cycles was the same,
// 0.0706 against 0.0705, and the outlines' pass took 6.6 times as long.)
vec4 outline_own_colour(ivec2 pixel, Surface s, vec3 d) {
    vec2 mr = surface_metal_rough(s);
    vec3 D;
    float S;
    light_base(s, -d, mr.y, D, S);
    vec4 light = pyramid_value_at(pixel) + vec4(D, S);
    vec4 base = surface_base(s);
    Mirror m = surface_mirror(s, d, base.rgb, mr.x, mr.y);
    return stored_compose(base.rgb, shading_texel(s, d, mr, m.weight * m.sky), light);
}

// The colour of outline pixel `pixel` (`colour`: its centre's): the mean of the centre's and of what
// OUTLINE_SAMPLES camera rays through the pixel see. A ray that hits the pixel's own surface (the geometry
// guide's rule, the pass's pyramid_guide_at) brings the centre's colour; one that hits another surface the
// colour (the pass's pyramid_colour_at, before this pass) of the pixel of the 3x3 around on that surface
// nearest the hit's distance (the first in row order among equals); one that escapes the background it
// sees. Those rays are not shaded: the outlines' pixels take their coverage. A ray whose surface no pixel
// around shows (geometry thinner than the pixels' spacing, a facet the pixels' centres miss) is shaded on
// its own (outline_own_colour). (Such rays were left out: 6.7% of the outdoor demo's, on its thin bright
// cones and its bushes' facets, and its outlines' pixels came out 5% darker than Cycles' in red; FLIP
// 0.093, with them 0.0705.) A ray whose colour is not finite is left out.
vec4 pyramid_antialias(ivec2 pixel, vec4 colour, ivec2 size) {
    vec4 acc = colour;
    float n = 1.0;
    ivec2 hi = size - 1;
    uvec4 own = pyramid_guide_at(pixel);
    for (int k = 0; k < OUTLINE_SAMPLES; ++k) {
        vec3 o, d;
        float tmax;
        camera_ray(vec2(pixel) + 0.5 + OUTLINE_OFFSETS[k], o, d, tmax);
        Surface s;
        if (!scene_trace(o, d, 0.0, tmax, s)) {
            acc += scene_background(d);
            n += 1.0;
            continue;
        }
        uvec4 g = surface_guide(s);
        if (same_surface(own, g)) {
            acc += colour;
            n += 1.0;
            continue;
        }
        ivec2 best = ivec2(-1);
        float best_gap = 3.0e38;
        float dist = uintBitsToFloat(g.y);
        for (int j = -1; j <= 1; ++j) {
            for (int i = -1; i <= 1; ++i) {
                ivec2 q = clamp(pixel + ivec2(i, j), ivec2(0), hi);
                uvec4 gq = pyramid_guide_at(q);
                float gap = abs(uintBitsToFloat(gq.y) - dist);
                if (same_surface(gq, g) && gap < best_gap) {
                    best_gap = gap;
                    best = q;
                }
            }
        }
        vec4 c = best.x >= 0 ? pyramid_colour_at(best) : outline_own_colour(pixel, s, d);
        if (!finite_v(c)) continue;
        acc += c;
        n += 1.0;
    }
    return acc / n;
}
#endif
