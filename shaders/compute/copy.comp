#version 430
// gpu_copy, the benchmark floor of the skin pass: the same workgroup table, the same rest
// loads and the same output stores as skin.comp's rigid absolute form, with no palette
// read and no arithmetic. What llvmpipe needs just to move a skinned vertex's bytes.
#ifndef WORKGROUP_SIZE
#define WORKGROUP_SIZE 64
#endif

layout(local_size_x = WORKGROUP_SIZE) in;

layout(std430, binding = BINDING_SSBO_REST) readonly restrict buffer RestPositions {
    uvec4 rest[];
};
layout(std430, binding = BINDING_SSBO_REST_NORMALS) readonly restrict buffer RestNormals {
    uint rest_normal[];
};
layout(std430, binding = BINDING_SSBO_GROUPS) readonly restrict buffer Groups {
    uvec4 groups[];
};
layout(std430, binding = BINDING_SSBO_OUT) restrict buffer Skinned {
    uvec2 skinned[];
};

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
    uvec3 pw = rest[src].xyz;
    uvec3 nw = uvec3(rest_normal[3u * src], rest_normal[3u * src + 1u],
                     rest_normal[3u * src + 2u]);
    skinned[3u * dst] = pw.xy;
    skinned[3u * dst + 1u] = uvec2(pw.z, nw.x);
    skinned[3u * dst + 2u] = nw.yz;
}
