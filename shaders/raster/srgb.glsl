// Linear <-> sRGB transfer functions (IEC 61966-2-1), so the framebuffer can be a
// plain RGBA8 one: offscreen targets and window framebuffers alike.
vec3 linear_to_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}
