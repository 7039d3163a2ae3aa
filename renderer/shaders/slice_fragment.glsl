in vec3 v_tex;
out vec4 frag;
#if VLIC_OFFAXIS
in vec3 v_ray;
uniform vec3 u_view_dir;  // unit
vec4 off_axis(vec4 c) {
  float k = length(v_ray) / dot(v_ray, u_view_dir);
  float a = c.a;
  // r = a' / a. Below a = 1e-3 the series k (1 - (k - 1) a / 2), relative error under
  // (k - 1)(k - 2) a^2 / 6: there 1 - a in float would round the faintest samples away, and
  // a = 0 needs no division. At a = 1, pow(0, k) = 0 and r = 1; never NaN.
  float r = a < 1e-3 ? k * (1.0 - 0.5 * (k - 1.0) * a) : (1.0 - pow(max(1.0 - a, 0.0), k)) / a;
  return c * r;
}
#endif
void main() {
#if VLIC_OFFAXIS
  frag = off_axis(classify(v_tex));
#else
  frag = classify(v_tex);
#endif
}
