// The shading of a mesh fragment (a piece: after the #version line): a head-light,
// ambient 0.3 plus diffuse 0.7 from the eye, both faces lit, premultiplied by the
// mesh's opacity.
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_color;
precise in float v_d;
uniform vec3 u_eye;
uniform int u_lit;
uniform float u_opacity;  // 1: opaque; below: premultiplied, blended over the frame
vec4 shade() {
  float k = 1.0;
  if (u_lit != 0) {
    vec3 n = normalize(v_normal);
    vec3 l = normalize(u_eye - v_pos);
    k = 0.3 + 0.7 * abs(dot(n, l));
  }
  return vec4(v_color * (k * u_opacity), u_opacity);
}
