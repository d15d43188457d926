// The scene sampler's data and surfaces (samplers/scene.py uploads the buffers; scene/data.py packs them).
// Include after bvh_traverse.glsl. Coordinates are camera-relative, as in the BVH.
//
// Feature defines (only what the scene uses is compiled in; samplers/scene.py: SceneSampler.gl_defines):
//   SCENE_HAS_SMOOTH     corner normals are interpolated (otherwise the geometric normal shades)
//   SCENE_HAS_TEXTURES   base colour / alpha image textures through the UVs
//   SCENE_HAS_ENVIRONMENT an environment image lights the world (scene_world.glsl; its maps are textures)
//   SCENE_HAS_COLORS     per-corner colours (a colour attribute) multiply the base colour of materials that
//                        read them (material vec4 2, w)
//   SCENE_HAS_ALPHA      materials with alpha < 0.5 are holes for every ray (alpha-clip)
//   SCENE_HAS_EMISSION   emissive materials
//   SCENE_HAS_TRANSMISSION materials that let light through, refracted (scene_lighting.glsl: transmitted_light)
//   SCENE_EMPTY          no triangle at all: every ray misses, nothing is traced
// the SSBO bindings SCENE_*_BINDING (samplers/scene.py BINDINGS) and the vec4 per entry of each packed
// array: SCENE_TRIANGLE_VEC4, SCENE_MATERIAL_VEC4, SCENE_LIGHT_VEC4, SCENE_EMITTER_VEC4 (scene/data.py) and
// SCENE_NORMAL_MATRIX_VEC4 (samplers/scene.py).

layout(std430, binding = SCENE_ATTRIBUTES_BINDING) readonly restrict buffer SceneTriangleAttributes { vec4 scene_tri[]; };
layout(std430, binding = SCENE_MATERIALS_BINDING) readonly restrict buffer SceneMaterials { vec4 scene_mat[]; };
layout(std430, binding = SCENE_LIGHTS_BINDING) readonly restrict buffer SceneLights { vec4 scene_light[]; };
#if SCENE_HAS_TEXTURES || SCENE_HAS_ENVIRONMENT
layout(std430, binding = SCENE_TEXELS_BINDING) readonly restrict buffer SceneTexels { vec4 scene_texel[]; };
layout(std430, binding = SCENE_TEXTURE_HEADERS_BINDING) readonly restrict buffer SceneTextureHeaders { ivec4 scene_texture[]; };
#endif
#if SCENE_HAS_COLORS
layout(std430, binding = SCENE_COLORS_BINDING) readonly restrict buffer SceneTriangleColors { vec4 scene_color[]; };
#endif
layout(std430, binding = SCENE_NORMAL_MATRICES_BINDING) readonly restrict buffer SceneNormalMatrices { vec4 scene_normal_matrix[]; };

uniform mat4 camera_matrix;     // homogeneous NDC -> camera-relative world (scene/data.py Camera.ray_matrix)
uniform vec2 frame_size;        // the whole frame in pixels
uniform vec2 window_origin;     // the rendered window's first pixel in the frame (border render)
uniform vec3 view_axis;         // the camera's forward axis (depth is measured along it)
uniform vec3 world_color;       // the world's uniform radiance, or its environment image's multiplier
uniform int light_count;

const float SCENE_PI = 3.14159265358979;
const float SCENE_INF = uintBitsToFloat(0x7f800000u);
const int SCENE_ALPHA_LAYERS = 8;  // alpha-clipped layers a ray passes before it gives up

struct Surface {
    vec3 p;        // hit position
    vec3 ng;       // geometric normal, facing the incoming ray
    vec3 n;        // shading normal, same side as ng
    vec3 nb;       // the shading normal before a Normal Map: the surface's shape (the guide's and reuse's)
    vec3 ns;       // the specular lobes' normal: n as far turned toward ng as the view needs to reflect off
                   // the surface (valid_specular_normal)
    vec2 uv;
    int material;
    int instance;
    float t;
    vec4 color;    // the corner colours interpolated (white without SCENE_HAS_COLORS)
};

// Primary ray through output position pos of the window (scene/data.py Camera.rays).
void camera_ray(vec2 pos, out vec3 origin, out vec3 dir, out float tmax) {
    vec2 ndc = 2.0 * (pos + window_origin) / frame_size - 1.0;
    vec4 a = camera_matrix * vec4(ndc, -1.0, 1.0);
    vec4 b = camera_matrix * vec4(ndc, 1.0, 1.0);
    vec3 near = a.xyz / a.w;
    vec3 far = b.xyz / b.w;
    vec3 d = far - near;
    tmax = length(d);
    origin = near;
    dir = d / tmax;
}

vec4 material_vec(int m, int k) { return scene_mat[SCENE_MATERIAL_VEC4 * m + k]; }

float luminance(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }

// Texture lookup with the image node's extension and interpolation (rows bottom to top, as Blender's);
// extension 3 (an equirectangular panorama) repeats in u and extends in v.
#if SCENE_HAS_TEXTURES || SCENE_HAS_ENVIRONMENT
vec4 texel(ivec4 hdr, ivec2 q) {
    int ext = hdr.w & 3;
    ivec2 size = hdr.yz;
    if (ext == 0) {
        q = ((q % size) + size) % size;
    } else if (ext == 3) {
        q = ivec2(((q.x % size.x) + size.x) % size.x, clamp(q.y, 0, size.y - 1));
    } else if (ext == 2 && (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size)))) {
        return vec4(0.0);
    } else {
        q = clamp(q, ivec2(0), size - 1);
    }
    return scene_texel[hdr.x + q.y * size.x + q.x];
}

// sRGB-encoded to linear (core/colour.py: srgb_to_linear).
vec3 srgb_to_linear(vec3 c) {
    vec3 hi = pow((c + 0.055) / 1.055, vec3(2.4));
    return mix(hi, c / 12.92, lessThanEqual(c, vec3(0.04045)));
}

vec4 texture_lookup(int index, vec2 uv) {
    ivec4 hdr = scene_texture[index];
    if ((hdr.w & 16) != 0) {
        // a UDIM image (scene/data.py: pack_textures): the tile under uv, at the fraction of uv
        ivec2 t = ivec2(floor(uv));
        int want = 1001 + t.x + 10 * t.y;
        int found = -1;
        for (int k = 0; k < hdr.y && t.x >= 0 && t.x < 10 && t.y >= 0; ++k) {
            ivec4 row = scene_texture[hdr.x + k / 2];
            ivec2 pair = (k & 1) == 0 ? row.xy : row.zw;
            if (pair.x == want) found = pair.y;
        }
        if (found < 0) return vec4(0.0);
        hdr = scene_texture[found];
        uv -= vec2(t);
    }
    vec2 s = uv * vec2(hdr.yz) - 0.5;
    vec4 c;
    if ((hdr.w & 4) != 0) {
        c = texel(hdr, ivec2(floor(s + 0.5)));
    } else {
        vec2 f0 = floor(s);
        vec2 fr = s - f0;
        ivec2 i0 = ivec2(f0);
        vec4 c00 = texel(hdr, i0);
        vec4 c10 = texel(hdr, i0 + ivec2(1, 0));
        vec4 c01 = texel(hdr, i0 + ivec2(0, 1));
        vec4 c11 = texel(hdr, i0 + ivec2(1, 1));
        c = mix(mix(c00, c10, fr.x), mix(c01, c11, fr.x), fr.y);
    }
    // an sRGB byte image: decoded after interpolating, as Cycles does (scene/data.py: Texture)
    if ((hdr.w & 8) != 0) c.rgb = srgb_to_linear(max(c.rgb, vec3(0.0)));
    return c;
}
#endif

// The lookup of one of material m's images at the mesh's uv: its UV transform, (a, b, d, e) in vec4 k and
// (c, f) in vec4 k + 1 (scene/data.py: pack_materials).
vec2 material_uv(int m, int k, vec2 uv) {
    vec4 lin = material_vec(m, k);
    return vec2(dot(lin.xy, uv), dot(lin.zw, uv)) + material_vec(m, k + 1).xy;
}

// Base colour (rgb) and alpha of a material at uv.
vec4 material_base(int m, vec2 uv) {
    vec4 base = material_vec(m, 0);
#if SCENE_HAS_TEXTURES
    int tex = floatBitsToInt(material_vec(m, 1).w);
    if (tex >= 0) {
        vec4 t = texture_lookup(tex, material_uv(m, 3, uv));
        base.rgb *= t.rgb;
        if (material_vec(m, 2).z > 0.5) base.a *= t.a;
    }
#endif
    return base;
}

// The specular layer's F0: the dielectric's specular mixed towards the base colour by metallic.
vec3 layer_f0(vec3 base, float metallic, float specular) { return mix(vec3(specular), base, metallic); }

// colour = albedo * D + F0 * S + reflection + emission of a surface with base colour base, metallic and
// emission, lit by light (D rgb, S a); the albedo is the base colour times layer, the share of the light its
// diffuse gets under the specular layer (specular.glsl: diffuse_layer), F0 the dielectric's specular
// and the metal's base colour; reflection: the radiance it reflects in its mirror direction
// (scene_lighting.glsl: surface_reflection).
// Light is never negative; the pyramid's linear extrapolation past the frame's last row and column can
// overshoot below zero next to a shadow edge, so it is clamped here (scene_reference.py: _composite).
vec4 scene_compose(vec3 base, float layer, float metallic, float specular, vec3 emission, vec4 light_in,
                   vec3 reflection) {
    vec4 light = max(light_in, vec4(0.0));
    vec3 f0 = layer_f0(base, metallic, specular);
    vec3 c = base * layer * (1.0 - metallic) * light.rgb + f0 * light.a + reflection;
#if SCENE_HAS_EMISSION
    c += emission;
#endif
    return vec4(c, 1.0);
}

// The dielectric's reflectance at normal incidence, F0 (scene/data.py Material.specular).
float material_specular(int m) { return material_vec(m, 11).z; }

// The share of material m that lets light through, refracted (scene/data.py Material.transmission), and
// its index of refraction.
float material_transmission(int m) {
#if SCENE_HAS_TRANSMISSION
    return material_vec(m, 12).x;
#else
    return 0.0;
#endif
}
float material_ior(int m) { return material_vec(m, 12).y; }

// The emission of material m at uv: its colour times strength, times its image's colour where it reads one
// (scene/data.py: Material.emission_texture).
vec3 material_emission(int m, vec2 uv) {
#if SCENE_HAS_EMISSION
    vec3 e = material_vec(m, 1).rgb;
#if SCENE_HAS_TEXTURES
    int tex = floatBitsToInt(material_vec(m, 14).z);
    if (tex >= 0) e *= texture_lookup(tex, material_uv(m, 13, uv)).rgb;
#endif
    return e;
#else
    return vec3(0.0);
#endif
}

vec3 surface_emission(Surface s) { return material_emission(s.material, s.uv); }

// Metallic (x) and roughness (y) of material m at uv: its values, or where it reads them from an image
// (scene/data.py: Material.mr_texture), that image's channels (0-3 r, g, b, a; 4 the colour's luminance;
// 7 none: the value) through its own UV transform, times their scales.
float texel_channel(vec4 t, int c) { return c == 4 ? luminance(t.rgb) : t[min(c, 3)]; }

vec2 material_metal_rough(int m, vec2 uv) {
    vec2 mr = material_vec(m, 2).xy;
#if SCENE_HAS_TEXTURES
    vec4 h = material_vec(m, 4);
    int tex = floatBitsToInt(h.z);
    if (tex >= 0) {
        vec4 off = material_vec(m, 6);
        vec4 t = texture_lookup(tex, material_uv(m, 5, uv));
        int channels = int(h.w);
        int cr = channels & 7, cm = channels >> 3;
        if (cr != 7) mr.y = clamp(off.z * texel_channel(t, cr), 0.0, 1.0);
        if (cm != 7) mr.x = clamp(off.w * texel_channel(t, cm), 0.0, 1.0);
    }
#endif
    return mr;
}

vec2 surface_metal_rough(Surface s) { return material_metal_rough(s.material, s.uv); }

// A surface pixel's diffuse layer share (diffuse_layer, in 1/1023 steps), metallic (1/127 steps) and
// dielectric F0 (specular, in 1/SPECULAR_STEPS steps up to 127 of them: the material table holds it on
// those steps already) in one float of the stored shading image (its alpha): the integer 16384 x layer
// steps + 128 x metallic steps + specular steps (below 2^24, so exact; >= 0, where a < 0 is no surface).
// Every composite of a pixel rounds them so (surface_shares), so a pass that finds the surface and one
// that reads it stored give the same bits.
const float SPECULAR_STEPS = 500.0;  // scene/data.py SPECULAR_STEPS: F0 0.04 (IOR 1.5) is 20 steps
float encode_surface(float layer, float metallic, float specular) {
    return round(clamp(layer, 0.0, 1.0) * 1023.0) * 16384.0 + round(clamp(metallic, 0.0, 1.0) * 127.0) * 128.0
           + round(clamp(specular * SPECULAR_STEPS, 0.0, 127.0));
}
vec3 decoded_surface(float a) {
    float l = floor(a * (1.0 / 16384.0));
    float rest = a - l * 16384.0;
    float m = floor(rest * (1.0 / 128.0));
    return vec3(l / 1023.0, m / 127.0, (rest - m * 128.0) / SPECULAR_STEPS);
}
// (layer, metallic, specular) as a pixel's composite uses them.
vec3 surface_shares(float layer, float metallic, float specular) {
    return decoded_surface(encode_surface(layer, metallic, specular));
}

// Whether material m bends its shading normal by an image (a Normal Map or a Bump; see normal_mapped).
bool material_normal_mapped(int m) {
#if SCENE_HAS_NORMAL_MAP && SCENE_HAS_TEXTURES
    return floatBitsToInt(material_vec(m, 8).z) >= 0 || floatBitsToInt(material_vec(m, 11).x) >= 0;
#else
    return false;
#endif
}

// The normal of the specular lobes (reflection, highlights, the layer's Fresnel, refraction) at a surface of
// geometric normal ng and shading normal n seen from direction v (toward the viewer, on ng's side), as
// Cycles' bump map correction gives it to its glossy closures (ensure_valid_specular_reflection; the diffuse
// keeps n): n turned toward ng in their common plane just as far as its mirror direction of v needs to rise
// min(0.9 v.ng, 0.01) over the surface. A Normal Map's normal tilted away from a grazing view faces away
// from the viewer, and an interpolated normal does so at a smooth mesh's outline: their reflection turns
// into the surface (the mirror ray fell back to ng's, an image of what lies the other way: black patches on
// a normal-mapped metal; FLIP 0.228 -> 0.165 on the fidelity corpus's pbr_maps). With
// n' = sin(th) x + cos(th) ng (x: n's part along the surface), the mirror direction's height over the
// surface is vx sin(2 th) + vz cos(2 th) = r cos(2 th - a) (vx, vz: v along x and along ng; r, a: that
// vector's length and angle from ng), which the least turn from n brings down to the bound at
// 2 th = a + acos(bound / r) (at th = 0, ng itself, the height vz is above the bound).
vec3 valid_specular_normal(vec3 ng, vec3 v, vec3 n) {
    float vz = dot(v, ng);
    float bound = min(0.9 * vz, 0.01);
    if (!(vz > 0.0) || dot(reflect(-v, n), ng) >= bound) return n;
    vec3 x = n - dot(n, ng) * ng;
    float lx = length(x);
    if (!(lx > 0.0)) return n;
    x /= lx;
    float vx = dot(v, x);
    float r = sqrt(vx * vx + vz * vz);
    float th = 0.5 * (atan(vx, vz) + acos(clamp(bound / r, -1.0, 1.0)));
    return normalize(sin(th) * x + cos(th) * ng);
}

#if SCENE_HAS_NORMAL_MAP && SCENE_HAS_TEXTURES
// The shading normal of s through its material's tangent-space Normal Map and Bump from an image
// (scene/data.py: Material.normal_texture, bump_texture), both in the frame of the triangle's UVs (from its
// corners' positions and UVs; per triangle, where Blender interpolates MikkTSpace tangents per corner):
// - the Normal Map, combined in the object's own space as Cycles combines it (so a non-uniform scale bends
//   it as there): the image's colour as a normal in the UV tangent frame made orthogonal to the shading
//   normal, blended by its strength as Blender's node blends it, carried to world space as normals are;
// - then the Bump: the normal tilted against the height's gradient on the surface (central differences one
//   texel apart, carried to world space as gradients are) times the node's distance, N - distance grad h,
//   as Cycles' bump does for a height that varies linearly across a pixel, blended by its strength.
// Left as it was where the result would face away from the viewer.
vec3 normal_mapped(Surface s, Hit h, vec2 uv0, vec2 uv1, vec2 uv2) {
    vec4 v = material_vec(s.material, 8);
    int tex = floatBitsToInt(v.z);
    vec4 bump = material_vec(s.material, 11);
    int btex = floatBitsToInt(bump.x);
    if (tex < 0 && btex < 0) return s.n;
    ivec2 px = bvh_triangle_texel(h.instance, h.primitive);
    vec3 p0 = imageLoad(bvh_records, px).xyz;
    vec3 e1 = imageLoad(bvh_records, px + ivec2(1, 0)).xyz - p0;
    vec3 e2 = imageLoad(bvh_records, px + ivec2(2, 0)).xyz - p0;
    vec2 d1 = uv1 - uv0, d2 = uv2 - uv0;
    float det = d1.x * d2.y - d2.x * d1.y;
    if (!(abs(det) > 1e-20)) return s.n;  // no UV area: no tangent frame
    vec4 r0, r1, r2;
    bvh_instance_rows(h.instance, r0, r1, r2);  // world -> local rows
    mat3 world_to_local = transpose(mat3(r0.xyz, r1.xyz, r2.xyz));
    vec3 out_n = s.n;
    if (tex >= 0) {
        vec3 n = transpose(inverse(world_to_local)) * s.n;  // the shading normal in the object's space
        vec3 t = (e1 * d2.y - e2 * d1.y) / det;
        vec3 b = (e2 * d1.x - e1 * d2.x) / det;
        if (dot(n, n) > 0.0) {
            n = normalize(n);
            t = t - n * dot(n, t);
        }
        if (dot(n, n) > 0.0 && dot(t, t) > 0.0) {
            t = normalize(t);
            vec3 bt = cross(n, t) * (dot(cross(n, t), b) < 0.0 ? -1.0 : 1.0);
            vec3 c = texture_lookup(tex, material_uv(s.material, 7, s.uv)).rgb * 2.0 - 1.0;
            vec3 mapped = c.x * t + c.y * bt + c.z * n;
            if (dot(mapped, mapped) > 0.0) {
                mapped = transpose(world_to_local) * mix(n, normalize(mapped), max(v.w, 0.0));
                if (dot(mapped, mapped) > 0.0) out_n = normalize(mapped);
            }
        }
    }
    if (btex >= 0) {
        vec4 lin = material_vec(s.material, 9);
        vec4 off = material_vec(s.material, 10);  // (c, f, distance, strength)
        vec2 q = material_uv(s.material, 9, s.uv);
        vec2 step = 1.0 / vec2(scene_texture[btex].yz);  // one texel
        int ch = int(bump.y);
        float hu = (texel_channel(texture_lookup(btex, q + vec2(step.x, 0.0)), ch)
                    - texel_channel(texture_lookup(btex, q - vec2(step.x, 0.0)), ch)) / (2.0 * step.x);
        float hv = (texel_channel(texture_lookup(btex, q + vec2(0.0, step.y)), ch)
                    - texel_channel(texture_lookup(btex, q - vec2(0.0, step.y)), ch)) / (2.0 * step.y);
        vec2 g = vec2(hu * lin.x + hv * lin.z, hu * lin.y + hv * lin.w);  // d h / d (mesh u, v)
        vec3 nt = cross(e1, e2);
        float nn = dot(nt, nt);
        vec3 gu = (d1.x * cross(e2, nt) + d2.x * cross(nt, e1)) / nn;  // the surface gradients of u, v
        vec3 gv = (d1.y * cross(e2, nt) + d2.y * cross(nt, e1)) / nn;
        vec3 grad = transpose(world_to_local) * (g.x * gu + g.y * gv);
        vec3 bumped = out_n - off.z * grad;
        if (dot(bumped, bumped) > 0.0) {
            bumped = mix(out_n, normalize(bumped), max(off.w, 0.0));
            if (dot(bumped, bumped) > 0.0) out_n = normalize(bumped);
        }
    }
    return dot(out_n, s.ng) > 0.0 ? out_n : s.n;
}
#endif

Surface surface_at(vec3 o, vec3 d, Hit h) {
    Surface s;
    s.t = h.t;
    s.p = o + h.t * d;
    vec3 ng = hit_geometric_normal(h);
    int tri = mesh_triangle_base(instance_mesh(h.instance)) + h.primitive;
    vec4 a0 = scene_tri[SCENE_TRIANGLE_VEC4 * tri];
    vec4 a1 = scene_tri[SCENE_TRIANGLE_VEC4 * tri + 1];
    vec4 a2 = scene_tri[SCENE_TRIANGLE_VEC4 * tri + 2];
    vec4 a3 = scene_tri[SCENE_TRIANGLE_VEC4 * tri + 3];
    vec3 w = vec3(1.0 - h.uv.x - h.uv.y, h.uv.x, h.uv.y);
    s.uv = w.x * vec2(a0.w, a3.x) + w.y * vec2(a1.w, a3.y) + w.z * vec2(a2.w, a3.z);
    s.material = floatBitsToInt(a3.w);
    s.instance = h.instance;
#if SCENE_HAS_COLORS
    s.color = w.x * scene_color[3 * tri] + w.y * scene_color[3 * tri + 1] + w.z * scene_color[3 * tri + 2];
#else
    s.color = vec4(1.0);
#endif
    vec3 n = ng;
#if SCENE_HAS_SMOOTH
    vec3 nl = w.x * a0.xyz + w.y * a1.xyz + w.z * a2.xyz;
    if (dot(nl, nl) > 0.0) {
        vec3 r0 = scene_normal_matrix[SCENE_NORMAL_MATRIX_VEC4 * h.instance].xyz;
        vec3 r1 = scene_normal_matrix[SCENE_NORMAL_MATRIX_VEC4 * h.instance + 1].xyz;
        vec3 r2 = scene_normal_matrix[SCENE_NORMAL_MATRIX_VEC4 * h.instance + 2].xyz;
        vec3 nw = vec3(dot(r0, nl), dot(r1, nl), dot(r2, nl));
        if (dot(nw, nw) > 0.0) n = normalize(nw);
        if (dot(n, ng) < 0.0) n = -n;  // mirrored instances: keep the interpolated normal on ng's side
    }
#endif
    if (dot(ng, d) > 0.0) {
        ng = -ng;
        n = -n;
    }
    s.ng = ng;
    s.n = n;
    s.nb = n;
#if SCENE_HAS_NORMAL_MAP && SCENE_HAS_TEXTURES
    s.n = normal_mapped(s, h, vec2(a0.w, a3.x), vec2(a1.w, a3.y), vec2(a2.w, a3.z));
#endif
    s.ns = valid_specular_normal(ng, -d, s.n);
    return s;
}

// Base colour and alpha at surface s: the material's, times its vertex colour where it reads one.
vec4 surface_base(Surface s) {
    vec4 base = material_base(s.material, s.uv);
#if SCENE_HAS_COLORS
    if (material_vec(s.material, 2).w > 0.5) base.rgb *= s.color.rgb;
#endif
    return base;
}

float surface_alpha(Surface s) {
#if SCENE_HAS_ALPHA
    return surface_base(s).a;
#else
    return 1.0;
#endif
}

// Closest opaque hit: alpha-clipped surfaces (alpha < 0.5) are passed through.
bool scene_trace(vec3 o, vec3 d, float tmin, float tmax, out Surface s) {
#if SCENE_EMPTY
    return false;
#else
    Hit h;
#if SCENE_HAS_ALPHA
    vec3 start = o;
    float travelled = 0.0;
    for (int layer = 0; layer < SCENE_ALPHA_LAYERS; ++layer) {
        if (!trace_closest(start, d, tmin, tmax - travelled, h)) return false;
        s = surface_at(start, d, h);
        if (surface_alpha(s) >= 0.5) {
            s.t += travelled;
            return true;
        }
        travelled += h.t;
        start = offset_ray_origin(s.p, -s.ng);
        tmin = 0.0;
    }
    return false;
#else
    if (!trace_closest(o, d, tmin, tmax, h)) return false;
    s = surface_at(o, d, h);
    return true;
#endif
#endif
}

// Whether anything opaque lies on the ray between tmin and tmax (shadow and AO rays).
bool scene_occluded(vec3 o, vec3 d, float tmin, float tmax) {
#if SCENE_EMPTY
    return false;
#elif SCENE_HAS_ALPHA
    Surface s;
    return scene_trace(o, d, tmin, tmax, s);
#else
    return trace_any(o, d, tmin, tmax);
#endif
}
