// Linear <-> sRGB transfer functions (IEC 61966-2-1), so the framebuffer can be a
// plain RGBA8 one: offscreen targets and window framebuffers alike.
//
// Above the linear toe, 1.055 c^(1/2.4) - 0.055 is evaluated as a fit in sqrt(c),
// c^(1/4), c^(1/8) and c (max error 3.2e-5, 0.008 of an 8-bit level: the stored
// byte differs by at most one level, and only at rounding borders). Three square
// roots cost a software rasteriser far less than pow's log2 and exp2 per channel,
// and this encode runs for every fragment.
vec3 linear_to_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    vec3 s1 = sqrt(c);
    vec3 s2 = sqrt(s1);
    vec3 s3 = sqrt(s2);
    vec3 curve = 0.65394905 * s1 + 0.68880058 * s2 - 0.31854958 * s3 - 0.0201825 * c
               - 0.00404905;
    return mix(c * 12.92, curve, step(0.0031308, c));
}
