#version 450 core
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_color;
layout(location = 3) in vec3 a_anchor;  // arrow plots: the arrow's start (unbound otherwise)
uniform mat4 u_mvp;
uniform vec4 u_clip[6];        // (normal, offset); unused planes keep everything
uniform float u_length_scale;  // arrow plots: the length animation's scale about a_anchor; else 1
uniform vec3 u_forward;        // the view direction: v_d is the depth that slicing's slabs cut
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
precise out float v_d;
out float gl_ClipDistance[6];
void main() {
  // At 1 the vertex is used as it is, bit for bit (anchor + (pos - anchor) may round).
  vec3 pos = u_length_scale == 1.0 ? a_pos : a_anchor + u_length_scale * (a_pos - a_anchor);
  v_pos = pos;
  v_normal = a_normal;
  v_color = a_color;
  v_d = dot(u_forward, pos);
  for (int i = 0; i < 6; ++i) gl_ClipDistance[i] = dot(u_clip[i].xyz, pos) - u_clip[i].w;
  gl_Position = u_mvp * vec4(pos, 1.0);
}
