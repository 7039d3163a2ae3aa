#version 450 core
precise in float v_d;
uniform float u_plane;  // this slice
uniform float u_prev;   // the previous one
void main() {
  if (!(v_d >= u_plane && v_d < u_prev)) discard;
}
