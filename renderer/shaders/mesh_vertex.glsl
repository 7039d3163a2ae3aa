#version 450 core
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_color;
uniform mat4 u_mvp;
uniform vec4 u_clip[6];  // (normal, offset); unused planes keep everything
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
out float gl_ClipDistance[6];
void main() {
  v_pos = a_pos;
  v_normal = a_normal;
  v_color = a_color;
  for (int i = 0; i < 6; ++i) gl_ClipDistance[i] = dot(u_clip[i].xyz, a_pos) - u_clip[i].w;
  gl_Position = u_mvp * vec4(a_pos, 1.0);
}
