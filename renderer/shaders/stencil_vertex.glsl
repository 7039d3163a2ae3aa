#version 450 core
layout(location = 0) in vec3 a_pos;
uniform mat4 u_mvp;
uniform vec3 u_forward;
precise out float v_d;
void main() {
  v_d = dot(u_forward, a_pos);
  gl_Position = u_mvp * vec4(a_pos, 1.0);
}
