#version 430
// Blinn-Phong with the MTL's Ka, Kd (times map_Kd), Ks, Ns, Ke and d, one point
// light, in linear space; the result is encoded to sRGB here.
#include "srgb.glsl"
#ifndef TEXTURED
#define TEXTURED 1  // 0: a material without map_Kd (its texture would be white)
#endif

in vec3 world_position;
in vec3 world_normal;
in vec2 uv;

uniform vec3 ka;
uniform vec3 kd;
uniform vec3 ks;
uniform vec3 ke;
uniform float ns;
uniform float opacity;          // MTL d
uniform sampler2D diffuse_map;  // sRGB texture, white when the material has none
// Per axis (s, t): the texture wraps MIRRORED_REPEAT (glTF's 33648), which moderngl's
// samplers cannot set. The coordinate is folded here, 1 - |mod(u, 2) - 1| (the sampler
// clamps to the edge, which is what mirrored repeat samples next to an edge), and the
// texture read with the unfolded coordinate's derivatives, so the mip level is
// continuous across the folds: the same texels and level as GL_MIRRORED_REPEAT.
uniform bvec2 mirror;
uniform vec3 eye;
uniform vec3 light_position;
uniform vec3 light_color;
uniform vec3 ambient_light;     // multiplies Ka + Kd: a fill so the unlit side is not black

out vec4 frag_color;

void main() {
    vec3 n = normalize(world_normal);
    vec3 v = normalize(eye - world_position);
    // Light the side we see: flip the normal only when it faces away from the viewer
    // (the back of a single-sided sheet). The winding is no guide: a clockwise mesh
    // with correct normals would be lit from the inside by a !gl_FrontFacing flip.
    if (dot(n, v) < 0.0) {
        n = -n;
    }
    vec3 to_light = light_position - world_position;
    float dist2 = max(dot(to_light, to_light), 1e-12);
    vec3 l = to_light * inversesqrt(dist2);
    vec3 h = normalize(l + v);
#if TEXTURED
    vec4 tex;
    if (any(mirror)) {
        vec2 folded = 1.0 - abs(mod(uv, 2.0) - 1.0);
        tex = textureGrad(diffuse_map, mix(uv, folded, vec2(mirror)), dFdx(uv), dFdy(uv));
    } else {
        tex = texture(diffuse_map, uv);
    }
#else
    vec4 tex = vec4(1.0);
#endif
    vec3 albedo = kd * tex.rgb;
    float lambert = max(dot(n, l), 0.0);
    // Times N.L: the highlight fades out at the terminator instead of ending on an
    // edge there (with Ns 0 or 1 pow() is still large where N.L reaches 0).
    float spec = lambert * pow(max(dot(n, h), 0.0), max(ns, 1.0));
    vec3 color = ke + ambient_light * (ka + albedo)
               + light_color * (albedo * lambert + ks * spec);
    frag_color = vec4(linear_to_srgb(color), opacity * tex.a);
}
