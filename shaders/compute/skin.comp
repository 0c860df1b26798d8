#version 430
// Rigid (segmented) skinning of every animated instance of the scene, one thread per
// output vertex, one dispatch per frame. Python (engine/gpu/skin.py) defines the
// BINDING_* indices (engine/gpu/bindings.py) and overrides the defaults below.
//
// absolute form (INCREMENTAL 0): v* = S v_rest with S = G W_j W_rest^-1, n* = R n_rest
//   (R the upper 3x3 of S, renormalised so a scaled G still gives unit normals).
// incremental form (INCREMENTAL 1), the seed's: the output is read back as the input,
//   v* = M_G v, and the normal is moved to the vertex's tip and back:
//   N = v + n, N* = M_G N, n* = N* - v*.
#ifndef WORKGROUP_SIZE
#define WORKGROUP_SIZE 64
#endif
#ifndef INCREMENTAL
#define INCREMENTAL 0
#endif
#ifndef PACKED_NORMALS
#define PACKED_NORMALS 0
#endif
#ifndef SLOT_GROUPS
#define SLOT_GROUPS 0
#endif
// WEIGHTED 1: every vertex blends INFLUENCES (4 or 8) palette slots, by linear blend
// (LBS: the weighted sum of the matrices) or, for groups flagged DQS, by dual quaternions
// (Kavan et al. 2007). Absolute form only. WEIGHTED 0 is the rigid one-slot path above,
// compiled without any of this, so rigid scenes pay nothing for it.
#ifndef WEIGHTED
#define WEIGHTED 0
#endif
#ifndef INFLUENCES
#define INFLUENCES 4
#endif
// MORPH 1 (weighted passes only): morph targets are blended into the rest vertex and
// normal before skinning, p += sum w_t dp_t, n += sum w_t dn_t, over each instance's
// list of active targets (weight != 0), so a target at weight 0 costs nothing.
#ifndef MORPH
#define MORPH 0
#endif
#ifndef PALETTE_TEXTURE
#define PALETTE_TEXTURE 0
#endif
#ifndef PALETTE_TEXTURE_WIDTH
#define PALETTE_TEXTURE_WIDTH 4096
#endif

layout(local_size_x = WORKGROUP_SIZE) in;

// Rest pose of every model, one uvec4 per vertex: xyz = position (float bits),
// w = palette slot. Stored as uint so the slot never passes through a float register.
layout(std430, binding = BINDING_SSBO_REST) readonly restrict buffer RestPositions {
    uvec4 rest[];
};

// Rest normals: xyz float32 tightly packed (a vec3[] would be padded to 16 bytes
// by std430), or one snorm 10:10:10:2 word per vertex.
layout(std430, binding = BINDING_SSBO_REST_NORMALS) readonly restrict buffer RestNormals {
    uint rest_normal[];
};

// Per workgroup: x = its first rest vertex, y = how many vertices it skins (at most
// WORKGROUP_SIZE), z = its first output vertex, w = its instance's first palette matrix
// (with SLOT_GROUPS: its one matrix). A group never straddles two instances (nor, with
// SLOT_GROUPS, two slots), so no thread searches for its instance. The instance's
// offsets are folded in here rather than read from a per-instance table: on llvmpipe
// every SSBO load is a loop over the SIMD lanes, and one load fewer a vertex is ~10%.
layout(std430, binding = BINDING_SSBO_GROUPS) readonly restrict buffer Groups {
    uvec4 groups[];
};

// The frame's matrices, instances * slots of them, as their top three rows (numpy
// row-major, acting on column vectors): palette[3k + i] is row i of matrix k. The
// fourth row is (0, 0, 0, 1) for every rigid-times-scale matrix, so it is not sent.
layout(std430, binding = BINDING_SSBO_PALETTE) readonly restrict buffer Palette {
    vec4 palette[];
};

#if PALETTE_TEXTURE
// PALETTE_TEXTURE 1 (rigid passes): the same rows also in an RGBA32F texture,
// PALETTE_TEXTURE_WIDTH texels a row, row i of matrix k at texel 3k + i. On llvmpipe an
// SSBO load whose index differs across the SIMD lanes is a loop over the lanes, one
// component at a time, with a bounds check each; a texel fetch is one gather for all of
// them.
uniform sampler2D palette_texture;
vec4 palette_row(uint t) {
    return texelFetch(palette_texture, ivec2(int(t % uint(PALETTE_TEXTURE_WIDTH)),
                                             int(t / uint(PALETTE_TEXTURE_WIDTH))), 0);
}
mat3x4 load_matrix(uint k) {
    return mat3x4(palette_row(3u * k), palette_row(3u * k + 1u), palette_row(3u * k + 2u));
}
// The rest data as RGBA32UI texels: 2v = rest[v] (position bits, slot), 2v + 1 = the
// vertex's normal words (three float bits, or the packed word in x).
uniform usampler2D rest_texture;
uvec4 rest_texel(uint t) {
    return texelFetch(rest_texture, ivec2(int(t % uint(PALETTE_TEXTURE_WIDTH)),
                                          int(t / uint(PALETTE_TEXTURE_WIDTH))), 0);
}
#else
mat3x4 load_matrix(uint k) {
    return mat3x4(palette[3u * k], palette[3u * k + 1u], palette[3u * k + 2u]);
}
#endif

#if WEIGHTED
// Per vertex its slots, relative to the instance's first matrix, two 16-bit slots a word
// (uvec2 for 4 influences, uvec4 for 8), and its weights (one vec4 a 4 influences).
// Unused influences have weight 0 and a valid slot, so no thread branches on them.
#if INFLUENCES == 8
layout(std430, binding = BINDING_SSBO_JOINTS) readonly restrict buffer Joints {
    uvec4 joints[];
};
#else
layout(std430, binding = BINDING_SSBO_JOINTS) readonly restrict buffer Joints {
    uvec2 joints[];
};
#endif
layout(std430, binding = BINDING_SSBO_WEIGHTS) readonly restrict buffer Weights {
    vec4 weights[];
};
#if MORPH
// Deltas of every target of every morphing layout: entry d is position (2d) and normal
// (2d + 1), xyz; a layout's target t, GPU vertex v is entry base + t * V + v.
layout(std430, binding = BINDING_SSBO_MORPH_DELTAS) readonly restrict buffer MorphDeltas {
    vec4 morph_delta[];
};
// Per frame: [instance of each dispatched group] [per instance: first active entry,
// active count, delta base minus the layout's first rest vertex (mod 2^32), V]
// [active entries: target, weight bits].
layout(std430, binding = BINDING_SSBO_MORPH_TABLE) readonly restrict buffer MorphTable {
    uint morph_table[];
};
uniform uint morph_header_base;
#endif
// Groups flagged SKIN_FLAG_DQS (a bit of groups[].y above SKIN_COUNT_MASK; both
// defined by Python from the skin methods table, engine/skinning/methods.py) read each
// palette entry as a unit dual quaternion instead of a matrix: row 0 the real part
// (w, x, y, z), row 1 the dual part, row 2 x the instance's uniform scale, applied to
// the rest vertex first.
#endif

// The skinned vertices, bound as the raster pass's VBO: per vertex position xyz then
// normal xyz as float bits (24 bytes: three uvec2, so a vertex is three stores), or
// position xyz then one packed normal word (16 bytes: one uvec4 store).
#if PACKED_NORMALS
layout(std430, binding = BINDING_SSBO_OUT) restrict buffer Skinned {
    uvec4 skinned[];
};
#else
layout(std430, binding = BINDING_SSBO_OUT) restrict buffer Skinned {
    uvec2 skinned[];
};
#endif

#if PACKED_NORMALS
vec3 unpack_normal(uint w) {
    ivec3 q = ivec3(bitfieldExtract(int(w), 0, 10), bitfieldExtract(int(w), 10, 10),
                    bitfieldExtract(int(w), 20, 10));
    return max(vec3(q) / 511.0, vec3(-1.0));
}
uint pack_normal(vec3 n) {
    ivec3 q = ivec3(round(clamp(n, -1.0, 1.0) * 511.0));
    return uint(q.x & 0x3ff) | (uint(q.y & 0x3ff) << 10) | (uint(q.z & 0x3ff) << 20);
}
vec3 load_rest_normal(uint v) { return unpack_normal(rest_normal[v]); }
void load_vertex(uint i, out vec3 p, out vec3 n) {
    uvec4 w = skinned[i];
    p = uintBitsToFloat(w.xyz);
    n = unpack_normal(w.w);
}
void store_vertex(uint i, vec3 p, vec3 n) {
    skinned[i] = uvec4(floatBitsToUint(p), pack_normal(n));
}
#else
vec3 load_rest_normal(uint v) {
    return uintBitsToFloat(uvec3(rest_normal[3u * v], rest_normal[3u * v + 1u],
                                 rest_normal[3u * v + 2u]));
}
void load_vertex(uint i, out vec3 p, out vec3 n) {
    uvec2 a = skinned[3u * i], b = skinned[3u * i + 1u], c = skinned[3u * i + 2u];
    p = uintBitsToFloat(uvec3(a, b.x));
    n = uintBitsToFloat(uvec3(b.y, c));
}
void store_vertex(uint i, vec3 p, vec3 n) {
    uvec3 pw = floatBitsToUint(p), nw = floatBitsToUint(n);
    skinned[3u * i] = pw.xy;
    skinned[3u * i + 1u] = uvec2(pw.z, nw.x);
    skinned[3u * i + 2u] = nw.yz;
}
#endif

#if WEIGHTED
void main() {
    uint group = gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x;
    if (group >= uint(groups.length())) {
        return;
    }
    uvec4 g = groups[group];
    uint local = gl_LocalInvocationID.x;
    if (local >= (g.y & SKIN_COUNT_MASK)) {
        return;
    }
    uint src = g.x + local;
    uint dst = g.z + local;
    vec4 v = vec4(uintBitsToFloat(rest[src].xyz), 1.0);
    vec3 n = load_rest_normal(src);
#if MORPH
    {
        uint h = morph_header_base + 4u * morph_table[group];
        uint first = morph_table[h], count = morph_table[h + 1u];
        uint base = morph_table[h + 2u] + src, nv = morph_table[h + 3u];
        for (uint k = 0u; k < count; ++k) {
            uint e = first + 2u * k;
            float wt = uintBitsToFloat(morph_table[e + 1u]);
            uint d = base + morph_table[e] * nv;
            v.xyz += wt * morph_delta[2u * d].xyz;
            n += wt * morph_delta[2u * d + 1u].xyz;
        }
    }
#endif
#if INFLUENCES == 8
    uvec4 jw = joints[src];
    uint slot[8] = uint[8](jw.x & 0xffffu, jw.x >> 16, jw.y & 0xffffu, jw.y >> 16,
                           jw.z & 0xffffu, jw.z >> 16, jw.w & 0xffffu, jw.w >> 16);
    vec4 wa = weights[2u * src], wb = weights[2u * src + 1u];
    float w[8] = float[8](wa.x, wa.y, wa.z, wa.w, wb.x, wb.y, wb.z, wb.w);
#else
    uvec2 jw = joints[src];
    uint slot[4] = uint[4](jw.x & 0xffffu, jw.x >> 16, jw.y & 0xffffu, jw.y >> 16);
    vec4 wa = weights[src];
    float w[4] = float[4](wa.x, wa.y, wa.z, wa.w);
#endif
    vec3 p, nn;
    if ((g.y & SKIN_FLAG_DQS) == 0u) {
        mat3x4 m = w[0] * load_matrix(g.w + slot[0]);
        for (int k = 1; k < INFLUENCES; ++k) {
            // Most vertices use two or three influences: skip the loads of the others
            // (on llvmpipe an SSBO load costs a loop over the active lanes).
            if (w[k] > 0.0) {
                m += w[k] * load_matrix(g.w + slot[k]);
            }
        }
        p = vec3(dot(m[0], v), dot(m[1], v), dot(m[2], v));
        nn = vec3(dot(m[0].xyz, n), dot(m[1].xyz, n), dot(m[2].xyz, n));
    } else {
        uint k0 = 3u * (g.w + slot[0]);
        vec4 r0 = palette[k0];
        vec4 br = w[0] * r0, bd = w[0] * palette[k0 + 1u];
        float s = palette[k0 + 2u].x;
        for (int k = 1; k < INFLUENCES; ++k) {
            uint kk = 3u * (g.w + slot[k]);
            vec4 r = palette[kk];
            float ws = dot(r, r0) < 0.0 ? -w[k] : w[k];  // the shorter way round
            br += ws * r;
            bd += ws * palette[kk + 1u];
        }
        float inv = inversesqrt(max(dot(br, br), 1e-30));
        br *= inv;
        bd *= inv;
        vec3 q = br.yzw, qd = bd.yzw;
        vec3 ps = s * v.xyz;
        p = ps + 2.0 * cross(q, cross(q, ps) + br.x * ps)
              + 2.0 * (br.x * qd - bd.x * q + cross(q, qd));
        nn = n + 2.0 * cross(q, cross(q, n) + br.x * n);
    }
    nn *= inversesqrt(max(dot(nn, nn), 1e-30));
    store_vertex(dst, p, nn);
}
#else
void main() {
    uint group = gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x;
    if (group >= uint(groups.length())) {
        return;
    }
    uvec4 g = groups[group];
    uint local = gl_LocalInvocationID.x;
    if (local >= g.y) {
        return;
    }
    uint src = g.x + local;
    uint dst = g.z + local;
#if PALETTE_TEXTURE
    uvec4 r = rest_texel(2u * src);
#else
    uvec4 r = rest[src];
#endif
#if SLOT_GROUPS
    mat3x4 m = load_matrix(g.w);
#else
    mat3x4 m = load_matrix(g.w + r.w);
#endif

#if INCREMENTAL
    vec3 v, n;
    load_vertex(dst, v, n);
    vec3 p = vec3(dot(m[0], vec4(v, 1.0)), dot(m[1], vec4(v, 1.0)), dot(m[2], vec4(v, 1.0)));
    vec4 tip = vec4(v + n, 1.0);
    vec3 nn = vec3(dot(m[0], tip), dot(m[1], tip), dot(m[2], tip)) - p;
#else
    vec4 v = vec4(uintBitsToFloat(r.xyz), 1.0);
#if PALETTE_TEXTURE && PACKED_NORMALS
    vec3 n = unpack_normal(rest_texel(2u * src + 1u).x);
#elif PALETTE_TEXTURE
    vec3 n = uintBitsToFloat(rest_texel(2u * src + 1u).xyz);
#else
    vec3 n = load_rest_normal(src);
#endif
    vec3 p = vec3(dot(m[0], v), dot(m[1], v), dot(m[2], v));
    vec3 nn = vec3(dot(m[0].xyz, n), dot(m[1].xyz, n), dot(m[2].xyz, n));
    nn *= inversesqrt(max(dot(nn, nn), 1e-30));
#endif
    store_vertex(dst, p, nn);
}
#endif
