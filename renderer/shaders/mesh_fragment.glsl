#version 450 core
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_color;
uniform vec3 u_eye;
uniform int u_lit;
out vec4 frag;
void main() {
  float k = 1.0;
  if (u_lit != 0) {
    vec3 n = normalize(v_normal);
    vec3 l = normalize(u_eye - v_pos);
    k = 0.3 + 0.7 * abs(dot(n, l));
  }
  frag = vec4(v_color * k, 1.0);
}
