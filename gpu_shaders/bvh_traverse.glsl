// Ray casting through the two-level 4-wide scene BVH of core/bvh.py (uploaded by gpu/tracer.py).
// Include after #version (430 or later) in a compute shader. Defines (GPUTracer.glsl_defines):
//   BVH_STACK_SIZE              traversal stack entries (computed from the built trees)
//   BVH_RECORD_VEC4             vec4 (texels) per record (core/bvh.py RECORD_VEC4)
//   BVH_INSTANCE_VEC4           vec4 per entry of the instance table (core/bvh.py INSTANCE_VEC4)
//   BVH_RECORD_IMAGE_UNIT       image unit of the records (rgba32f image2D, BVH_RECORD_VEC4 texels per record)
//   BVH_RECORDS_PER_ROW_LOG2    log2 of the records per image row
//   BVH_INSTANCE_BINDING, BVH_MESH_BINDING, BVH_TRIANGLE_INDEX_BINDING   SSBO bindings
//   BVH_ROBUST_SCALE            1 + 2 gamma(3) in float32
//   BVH_SINGLE_INSTANCE         1 when the scene has one instance: traversal starts in its BLAS
//   BVH_COUNT_STEPS             1: count the loop steps of every traversal in bvh_steps (a cost model for
//                               benchmarks: bench scene --work)
//
// Coordinates are camera-relative (world minus SceneBVH.origin). t is measured in units of the ray's
// direction vector (which need not be normalised) and is the same in world and local space.
//
// Records (core/bvh.py RECORD_VEC4): a node holds its 4 children's boxes (lo_x, hi_x, lo_y, hi_y,
// lo_z, hi_z: 4 children per vec4) and their refs; a leaf two triangles (v0, v1, v2; v0.w holds the
// original triangle index, -1 for an unused slot); an instance its world -> local rows and (BLAS root
// ref, instance). A ref is (record << 2) | type (0 node, 1 leaf, 2 instance); -1 is empty.
//
// Why this shape (Mesa llvmpipe, where this runs without a GPU, executes every branch of an `if`
// whatever the SIMD mask, and an imageLoad costs about a third of an SSBO load): each step of the
// loop reads one record with seven imageLoads and computes all three interpretations, then keeps the
// one its type asks for. On a GPU the same code is a plain stack traversal.
//
// The triangle test is Woop, Benthin & Wald (2013), "Watertight Ray/Triangle Intersection"; the box
// test scales the far distance by 1 + 2 gamma(3) (Ize 2013, "Robust BVH Ray Traversal"). Both are
// `precise`, so the compiler cannot fuse them differently for two triangles sharing an edge.
// core/bvh.py: intersect_watertight is the numpy reference of bvh_intersect_triangle.

#ifndef BVH_STACK_SIZE
#define BVH_STACK_SIZE 64
#endif
#if !defined(BVH_RECORD_VEC4) || !defined(BVH_INSTANCE_VEC4)
#error "BVH_RECORD_VEC4 and BVH_INSTANCE_VEC4 come from GPUTracer.glsl_defines (the layouts of core/bvh.py)"
#endif
#ifndef BVH_RECORD_IMAGE_UNIT
#define BVH_RECORD_IMAGE_UNIT 8
#endif
#ifndef BVH_RECORDS_PER_ROW_LOG2
#define BVH_RECORDS_PER_ROW_LOG2 11
#endif
#ifndef BVH_INSTANCE_BINDING
#define BVH_INSTANCE_BINDING 4
#endif
#ifndef BVH_MESH_BINDING
#define BVH_MESH_BINDING 5
#endif
#ifndef BVH_TRIANGLE_INDEX_BINDING
#define BVH_TRIANGLE_INDEX_BINDING 6
#endif
#ifndef BVH_SINGLE_INSTANCE
#define BVH_SINGLE_INSTANCE 0
#endif
#ifndef BVH_COUNT_STEPS
#define BVH_COUNT_STEPS 0
#endif
#if BVH_COUNT_STEPS
uint bvh_steps = 0u;  // loop steps of this invocation's traversals so far
#endif
#ifndef BVH_ROBUST_SCALE
#define BVH_ROBUST_SCALE 1.0000003576278687
#endif

layout(binding = BVH_RECORD_IMAGE_UNIT, rgba32f) readonly restrict uniform image2D bvh_records;
layout(std430, binding = BVH_INSTANCE_BINDING) readonly restrict buffer BvhInstances { vec4 bvh_instances[]; };
layout(std430, binding = BVH_MESH_BINDING) readonly restrict buffer BvhMeshes { ivec4 bvh_meshes[]; };
layout(std430, binding = BVH_TRIANGLE_INDEX_BINDING) readonly restrict buffer BvhTriangleIndex {
    int bvh_triangle_index[];
};

struct Hit {
    float t;        // distance in units of the ray direction; the closest found so far
    int instance;   // instance index (SceneGeometry order), -1 on a miss
    int primitive;  // ORIGINAL triangle index within the instance's mesh, -1 on a miss
    vec2 uv;        // barycentrics of v1 and v2: p = (1 - u - v) v0 + u v1 + v v2
};

// A ray prepared for one space (the world, or an instance's local space).
struct BvhRay {
    vec3 o;
    vec3 inv_d;
    bvec3 neg;      // direction sign per axis: which box plane is near
    ivec3 k;        // watertight test: kx, ky, kz
    vec3 shear;     // Sx, Sy, Sz
};

ivec2 bvh_texel(int record) {
    return ivec2((record & ((1 << BVH_RECORDS_PER_ROW_LOG2) - 1)) * BVH_RECORD_VEC4, record >> BVH_RECORDS_PER_ROW_LOG2);
}

// The world -> local rows of an instance (camera-relative world, as the traversal uses them).
void bvh_instance_rows(int instance, out vec4 r0, out vec4 r1, out vec4 r2) {
    r0 = bvh_instances[BVH_INSTANCE_VEC4 * instance];
    r1 = bvh_instances[BVH_INSTANCE_VEC4 * instance + 1];
    r2 = bvh_instances[BVH_INSTANCE_VEC4 * instance + 2];
}

// The record texel of triangle `primitive` (original index) of `instance`; its v0, v1, v2 are there and at
// +1, +2 in x. ivec2(-1) when the BVH dropped the triangle or the instance has none in the TLAS.
ivec2 bvh_triangle_texel(int instance, int primitive) {
    ivec4 info = floatBitsToInt(bvh_instances[BVH_INSTANCE_VEC4 * instance + 3]);
    if (info.w < 0) return ivec2(-1);
    int slot = bvh_triangle_index[info.z + primitive];
    if (slot < 0) return ivec2(-1);
    return bvh_texel(slot >> 1) + ivec2(3 * (slot & 1), 0);
}

// The barycentrics of v1 and v2 from the watertight test's (V, W, det).
vec2 bvh_barycentrics(vec3 vwd) {
    precise vec2 uv = vec2(vwd.x / vwd.z, vwd.y / vwd.z);
    return uv;
}

float bvh_pick(vec3 a, int i) {
    return i == 0 ? a.x : (i == 1 ? a.y : a.z);
}

BvhRay bvh_make_ray(vec3 o, vec3 d) {
    BvhRay r;
    r.o = o;
    // No zero components: 1/0 = inf times a zero plane distance would be NaN.
    bvec3 tiny = lessThan(abs(d), vec3(1e-30));
    vec3 dd = vec3(tiny.x ? (d.x < 0.0 ? -1e-30 : 1e-30) : d.x,
                   tiny.y ? (d.y < 0.0 ? -1e-30 : 1e-30) : d.y,
                   tiny.z ? (d.z < 0.0 ? -1e-30 : 1e-30) : d.z);
    r.inv_d = 1.0 / dd;
    r.neg = lessThan(d, vec3(0.0));
    vec3 ad = abs(d);
    int kz = (ad.x >= ad.y) ? (ad.x >= ad.z ? 0 : 2) : (ad.y >= ad.z ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    float dz = bvh_pick(d, kz);
    bool swap = dz < 0.0;
    r.k = ivec3(swap ? ky : kx, swap ? kx : ky, kz);
    precise float sx = bvh_pick(d, r.k.x) / dz;
    precise float sy = bvh_pick(d, r.k.y) / dz;
    precise float sz = 1.0 / dz;
    r.shear = vec3(sx, sy, sz);
    return r;
}

// The watertight test against one triangle, without branches: true (and t set) for a hit with
// tmin < t < tmax. vwd = (V, W, det): the barycentrics of v1 and v2 are V / det and W / det, divided
// only for the closest hit.
bool bvh_intersect_triangle(BvhRay r, vec3 p0, vec3 p1, vec3 p2, float tmin, float tmax,
                            out float t, out vec3 vwd) {
    precise vec3 a = p0 - r.o;
    precise vec3 b = p1 - r.o;
    precise vec3 c = p2 - r.o;
    precise float az = bvh_pick(a, r.k.z);
    precise float bz = bvh_pick(b, r.k.z);
    precise float cz = bvh_pick(c, r.k.z);
    precise float ax = bvh_pick(a, r.k.x) - r.shear.x * az;
    precise float ay = bvh_pick(a, r.k.y) - r.shear.y * az;
    precise float bx = bvh_pick(b, r.k.x) - r.shear.x * bz;
    precise float by = bvh_pick(b, r.k.y) - r.shear.y * bz;
    precise float cx = bvh_pick(c, r.k.x) - r.shear.x * cz;
    precise float cy = bvh_pick(c, r.k.y) - r.shear.y * cz;
    precise float U = cx * by - cy * bx;
    precise float V = ax * cy - ay * cx;
    precise float W = bx * ay - by * ax;
    bool outside = (U < 0.0 || V < 0.0 || W < 0.0) && (U > 0.0 || V > 0.0 || W > 0.0);
    precise float det = U + V + W;
    precise float T = U * (r.shear.z * az) + V * (r.shear.z * bz) + W * (r.shear.z * cz);
    precise float tt = T / det;
    t = tt;
    vwd = vec3(V, W, det);
    return !outside && det != 0.0 && tt > tmin && tt < tmax;
}

// World -> local through the rows of a 3x4 matrix, in a fixed order (w = 1 for points, 0 for
// directions); core/bvh.py: _affine is the numpy mirror.
vec3 bvh_affine(vec4 m0, vec4 m1, vec4 m2, vec3 p, float w) {
    precise vec3 r = vec3(((m0.x * p.x + m0.y * p.y) + m0.z * p.z) + m0.w * w,
                          ((m1.x * p.x + m1.y * p.y) + m1.z * p.z) + m1.w * w,
                          ((m2.x * p.x + m2.y * p.y) + m2.z * p.z) + m2.w * w);
    return r;
}

// Sort two (key, value) pairs by key.
void bvh_sort2(inout float ka, inout int va, inout float kb, inout int vb) {
    bool s = kb < ka;
    float k = ka;
    int x = va;
    ka = s ? kb : ka;
    va = s ? vb : va;
    kb = s ? k : kb;
    vb = s ? x : vb;
}

// A node record (r0..r5: child boxes, r6: child refs) against a ray: the children it enters, nearest
// first, with their entry distances (inf for the missed ones, which sort to the back).
int bvh_node_children(BvhRay ray, vec4 r0, vec4 r1, vec4 r2, vec4 r3, vec4 r4, vec4 r5, vec4 r6,
                      float tmin, float tmax, out float k0, out int c0, out float k1, out int c1,
                      out float k2, out int c2, out float k3, out int c3) {
    precise vec4 tnx = ((ray.neg.x ? r1 : r0) - ray.o.x) * ray.inv_d.x;
    precise vec4 tfx = ((ray.neg.x ? r0 : r1) - ray.o.x) * ray.inv_d.x;
    precise vec4 tny = ((ray.neg.y ? r3 : r2) - ray.o.y) * ray.inv_d.y;
    precise vec4 tfy = ((ray.neg.y ? r2 : r3) - ray.o.y) * ray.inv_d.y;
    precise vec4 tnz = ((ray.neg.z ? r5 : r4) - ray.o.z) * ray.inv_d.z;
    precise vec4 tfz = ((ray.neg.z ? r4 : r5) - ray.o.z) * ray.inv_d.z;
    vec4 tn = max(max(tnx, tny), max(tnz, vec4(tmin)));
    precise vec4 tf = min(min(tfx, tfy), tfz) * BVH_ROBUST_SCALE;
    bvec4 in_box = lessThanEqual(tn, min(tf, vec4(tmax)));
    vec4 key = mix(vec4(uintBitsToFloat(0x7f800000u)), tn, in_box);
    ivec4 child = floatBitsToInt(r6);
    k0 = key.x;
    k1 = key.y;
    k2 = key.z;
    k3 = key.w;
    c0 = child.x;
    c1 = child.y;
    c2 = child.z;
    c3 = child.w;
    bvh_sort2(k0, c0, k1, c1);
    bvh_sort2(k2, c2, k3, c3);
    bvh_sort2(k0, c0, k2, c2);
    bvh_sort2(k1, c1, k3, c3);
    bvh_sort2(k1, c1, k2, c2);
    return int(in_box.x) + int(in_box.y) + int(in_box.z) + int(in_box.w);
}

// Push the far children of a node (farthest first); the stack has slack for the unconditional writes.
#define BVH_PUSH_FAR(hits)          \
    stack_ref[sp] = c3;             \
    stack_t[sp] = k3;               \
    sp += (hits) > 3 ? 1 : 0;       \
    stack_ref[sp] = c2;             \
    stack_t[sp] = k2;               \
    sp += (hits) > 2 ? 1 : 0;       \
    stack_ref[sp] = c1;             \
    stack_t[sp] = k1;               \
    sp += (hits) > 1 ? 1 : 0;

// Pop down to `floor` the next entry in front of the closest hit into `ref` (-1 when none is left).
#define BVH_POP(ref, floor)                 \
    ref = -1;                               \
    while (sp > (floor)) {                  \
        sp--;                               \
        if (stack_t[sp] <= hit.t) {         \
            ref = 0;                        \
            break;                          \
        }                                   \
    }                                       \
    ref = ref == 0 ? stack_ref[sp] : -1;

#define BVH_LOAD_RECORD(ref)                                        \
    ivec2 px = bvh_texel((ref) >> 2);                               \
    vec4 r0 = imageLoad(bvh_records, px);                           \
    vec4 r1 = imageLoad(bvh_records, px + ivec2(1, 0));             \
    vec4 r2 = imageLoad(bvh_records, px + ivec2(2, 0));             \
    vec4 r3 = imageLoad(bvh_records, px + ivec2(3, 0));             \
    vec4 r4 = imageLoad(bvh_records, px + ivec2(4, 0));             \
    vec4 r5 = imageLoad(bvh_records, px + ivec2(5, 0));             \
    vec4 r6 = imageLoad(bvh_records, px + ivec2(6, 0));

// Depth first, nearest child first, with a stack of (ref, entry distance) that skips entries behind
// the closest hit. The TLAS and each instance's BLAS have their own loops, so the BLAS loop, where the
// time goes, carries no instance code (llvmpipe would run it on every step). Shared by
// trace_closest (any_hit false) and trace_any (true).
bool bvh_traverse(vec3 origin, vec3 dir, float tmin, float tmax, const bool any_hit, inout Hit hit) {
    int stack_ref[BVH_STACK_SIZE];
    float stack_t[BVH_STACK_SIZE];
    int sp = 0;
    hit.t = tmax;
    hit.instance = -1;
    hit.primitive = -1;
    hit.uv = vec2(0.0);
    bool found = false;
    float k0, k1, k2, k3;
    int c0, c1, c2, c3;
    vec3 vwd = vec3(0.0, 0.0, 1.0);
#if BVH_SINGLE_INSTANCE
    // One instance: the TLAS root's first child is its record (or empty: no triangles).
    int ref = floatBitsToInt(imageLoad(bvh_records, bvh_texel(0) + ivec2(6, 0))).x;
#else
    BvhRay world = bvh_make_ray(origin, dir);
    int ref = 0;  // the TLAS root node
#endif
#if BVH_SINGLE_INSTANCE
    if (ref < 0) return false;
    {
#else
    while (ref >= 0) {
#endif
#if !BVH_SINGLE_INSTANCE
        // TLAS nodes until this ray reaches an instance (or runs out).
        while (ref >= 0 && (ref & 3) == 0) {
#if BVH_COUNT_STEPS
            bvh_steps++;
#endif
            BVH_LOAD_RECORD(ref)
            int hits = bvh_node_children(world, r0, r1, r2, r3, r4, r5, r6, tmin, hit.t, k0, c0, k1, c1, k2, c2, k3, c3);
            BVH_PUSH_FAR(hits)
            ref = c0;
            if (hits == 0) {
                BVH_POP(ref, 0)
            }
        }
        if (ref < 0) break;
#endif
        // Enter the instance: its local ray, then its BLAS.
        int instance;
        BvhRay ray;
        {
            ivec2 ipx = bvh_texel(ref >> 2);
            vec4 m0 = imageLoad(bvh_records, ipx);
            vec4 m1 = imageLoad(bvh_records, ipx + ivec2(1, 0));
            vec4 m2 = imageLoad(bvh_records, ipx + ivec2(2, 0));
            ivec4 info = floatBitsToInt(imageLoad(bvh_records, ipx + ivec2(3, 0)));
            ray = bvh_make_ray(bvh_affine(m0, m1, m2, origin, 1.0), bvh_affine(m0, m1, m2, dir, 0.0));
            instance = info.y;
            ref = info.x;
        }
        int blas_sp = sp;
        while (ref >= 0) {
#if BVH_COUNT_STEPS
            bvh_steps++;
#endif
            BVH_LOAD_RECORD(ref)
            // As a node: the four child boxes (empty slots are inverted boxes and never hit).
            int hits = bvh_node_children(ray, r0, r1, r2, r3, r4, r5, r6, tmin, hit.t, k0, c0, k1, c1, k2, c2, k3, c3);
            // As a leaf: two triangles.
            float ta, tb;
            vec3 qa, qb;
            bool ha = bvh_intersect_triangle(ray, r0.xyz, r1.xyz, r2.xyz, tmin, hit.t, ta, qa);
            bool hb = bvh_intersect_triangle(ray, r3.xyz, r4.xyz, r5.xyz, tmin, hit.t, tb, qb);
            bool pop = true;
            if ((ref & 3) == 0) {
                BVH_PUSH_FAR(hits)
                pop = hits == 0;
                ref = c0;
            } else {
                bool take_b = hb && (!ha || tb < ta);
                if (ha || hb) {
                    hit.t = take_b ? tb : ta;
                    vwd = take_b ? qb : qa;
                    hit.primitive = floatBitsToInt(take_b ? r3.w : r0.w);
                    hit.instance = instance;
                    found = true;
                }
                if (any_hit && found) break;
            }
            if (pop) {
                BVH_POP(ref, blas_sp)
            }
        }
#if !BVH_SINGLE_INSTANCE
        if (any_hit && found) break;
        // The instance is done: back to the TLAS entries.
        BVH_POP(ref, 0)
#endif
    }
    hit.uv = found ? bvh_barycentrics(vwd) : vec2(0.0);
    return found;
}

bool trace_closest(vec3 origin, vec3 dir, float tmin, float tmax, out Hit hit) {
    hit.t = tmax;
    return bvh_traverse(origin, dir, tmin, tmax, false, hit);
}

bool trace_any(vec3 origin, vec3 dir, float tmin, float tmax) {
    Hit hit;
    return bvh_traverse(origin, dir, tmin, tmax, true, hit);
}

// The ray against one given triangle (the original triangle `primitive` of `instance`), with the same
// float32 records, world -> local rows and watertight test as a traversal, so a hit is exactly what
// trace_closest reports when that triangle is the closest (gpu/raster.py finds which one it is). False for
// a miss, or a triangle the BVH dropped (non-finite or degenerate).
bool hit_instance_triangle(vec3 origin, vec3 dir, int instance, int primitive, float tmax, out Hit hit) {
    hit.t = tmax;
    hit.instance = -1;
    hit.primitive = -1;
    hit.uv = vec2(0.0);
    ivec2 px = bvh_triangle_texel(instance, primitive);
    if (px.x < 0) return false;
    vec4 r0, r1, r2;
    bvh_instance_rows(instance, r0, r1, r2);
    BvhRay ray = bvh_make_ray(bvh_affine(r0, r1, r2, origin, 1.0), bvh_affine(r0, r1, r2, dir, 0.0));
    float t;
    vec3 vwd;
    if (!bvh_intersect_triangle(ray, imageLoad(bvh_records, px).xyz, imageLoad(bvh_records, px + ivec2(1, 0)).xyz,
                                imageLoad(bvh_records, px + ivec2(2, 0)).xyz, 0.0, tmax, t, vwd)) {
        return false;
    }
    hit.t = t;
    hit.instance = instance;
    hit.primitive = primitive;
    hit.uv = bvh_barycentrics(vwd);
    return true;
}

int instance_mesh(int instance) {
    return floatBitsToInt(bvh_instances[BVH_INSTANCE_VEC4 * instance + 3]).y;
}

int mesh_triangle_base(int mesh) {
    return bvh_meshes[mesh].x;
}

// World-space (camera-relative frame) geometric normal of a hit, normalised. It follows the mesh's
// winding (counter-clockwise v0, v1, v2 seen from the front), not the ray.
vec3 hit_geometric_normal(Hit hit) {
    ivec2 px = bvh_triangle_texel(hit.instance, hit.primitive);
    vec3 p0 = imageLoad(bvh_records, px).xyz;
    vec3 n = cross(imageLoad(bvh_records, px + ivec2(1, 0)).xyz - p0, imageLoad(bvh_records, px + ivec2(2, 0)).xyz - p0);
    // Normals transform with the inverse transpose of local -> world: the transpose of the stored
    // world -> local rows.
    vec4 r0, r1, r2;
    bvh_instance_rows(hit.instance, r0, r1, r2);
    return normalize(n.x * r0.xyz + n.y * r1.xyz + n.z * r2.xyz);
}

// Start point for a secondary ray leaving a surface at p with normal n (facing the side the new ray
// goes to): Waechter & Binder, "A Fast and Robust Method for Avoiding Self-Intersection", Ray
// Tracing Gems ch. 6. The offset is a few float32 ulps of p, so it scales with the hit's magnitude;
// near zero, where ulps vanish, a small absolute offset takes over.
vec3 offset_ray_origin(vec3 p, vec3 n) {
    const float origin_limit = 1.0 / 32.0;
    const float float_scale = 1.0 / 65536.0;
    const float int_scale = 256.0;
    ivec3 of_i = ivec3(int_scale * n);
    ivec3 bits = floatBitsToInt(p);
    vec3 p_i = intBitsToFloat(ivec3(p.x < 0.0 ? bits.x - of_i.x : bits.x + of_i.x,
                                    p.y < 0.0 ? bits.y - of_i.y : bits.y + of_i.y,
                                    p.z < 0.0 ? bits.z - of_i.z : bits.z + of_i.z));
    return mix(p_i, p + float_scale * n, lessThan(abs(p), vec3(origin_limit)));
}
