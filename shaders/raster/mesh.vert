#version 430
// Vertex stage of the mesh pass. Skinned models read the compute pass's output
// SSBO bound as this VBO (already in world space); static models a VBO laid out
// the same way, placed once at upload.
#ifndef PACKED_NORMALS
#define PACKED_NORMALS 0
#endif

layout(location = BINDING_ATTR_POSITION) in vec3 in_position;
#if PACKED_NORMALS
// snorm 10:10:10:2, x in the low bits (engine/gpu/skin.py pack_normals)
layout(location = BINDING_ATTR_NORMAL) in uint in_normal;
#else
layout(location = BINDING_ATTR_NORMAL) in vec3 in_normal;
#endif
layout(location = BINDING_ATTR_UV) in vec2 in_uv;

uniform mat4 view_projection;

out vec3 world_position;
out vec3 world_normal;
out vec2 uv;

void main() {
#if PACKED_NORMALS
    int w = int(in_normal);
    vec3 n = max(vec3(bitfieldExtract(w, 0, 10), bitfieldExtract(w, 10, 10),
                      bitfieldExtract(w, 20, 10)) / 511.0, vec3(-1.0));
#else
    vec3 n = in_normal;
#endif
    world_position = in_position;
    world_normal = n;
    uv = in_uv;
    gl_Position = view_projection * vec4(in_position, 1.0);
}
