#version 430
// Line colours are given in sRGB already (pure axis colours), written as they are.
in vec3 color;
out vec4 frag_color;
void main() {
    frag_color = vec4(color, 1.0);
}
