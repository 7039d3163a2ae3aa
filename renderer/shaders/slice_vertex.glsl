layout(location = 0) in vec3 a_pos;
uniform mat4 u_mvp;
uniform vec3 u_box_min;
uniform vec3 u_box_size;
out vec3 v_tex;
#if VLIC_CLIP
uniform vec4 u_clip[6];  // (normal, offset); unused planes keep everything
out float gl_ClipDistance[6];
#endif
#if VLIC_OFFAXIS
uniform vec3 u_eye_pos;
out vec3 v_ray;  // from the eye to the vertex: interpolated perspective-correctly, exact on a slice
#endif
void main() {
  v_tex = (a_pos - u_box_min) / u_box_size;
#if VLIC_OFFAXIS
  v_ray = a_pos - u_eye_pos;
#endif
#if VLIC_CLIP
  for (int i = 0; i < 6; ++i) gl_ClipDistance[i] = dot(u_clip[i].xyz, a_pos) - u_clip[i].w;
#endif
  gl_Position = u_mvp * vec4(a_pos, 1.0);
}
