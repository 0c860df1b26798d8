#version 430
// Axes, skeleton overlay: world-space lines with a colour per vertex.
layout(location = BINDING_ATTR_POSITION) in vec3 in_position;
layout(location = BINDING_ATTR_COLOR) in vec3 in_color;
uniform mat4 view_projection;
out vec3 color;
void main() {
    color = in_color;
    gl_Position = view_projection * vec4(in_position, 1.0);
}
