uniform vec3 u_eye;
uniform vec3 u_right;   // perspective: camera right * tan(fov / 2) * aspect; orthographic: right * half width
uniform vec3 u_up;      // perspective: camera up * tan(fov / 2); orthographic: up * half height
uniform int u_ortho;
uniform vec3 u_forward;
uniform float u_near;
uniform vec2 u_viewport;
uniform vec3 u_box_min;
uniform vec3 u_box_size;
uniform vec3 u_ray_lo;  // where rays run: the box, or with skipping the occupied bricks' box
uniform vec3 u_ray_hi;
uniform float u_step;
uniform int u_max_steps;
#if VLIC_CLIP
uniform int u_clip_count;
uniform vec4 u_clip[6];
#endif
#if VLIC_DEPTH
uniform sampler2D u_depth;   // depth of the opaque meshes drawn first
#endif
#if VLIC_DEPTH || VLIC_LAYERS
uniform vec2 u_near_far;
uniform int u_depth_ortho;
// A depth buffer value back to eye depth, then to the distance along `dir`.
float depth_to_t(float d, vec3 dir) {
  float n = u_near_far.x, f = u_near_far.y;
  float z = u_depth_ortho != 0 ? n + d * (f - n) : 2.0 * n * f / ((f + n) - (2.0 * d - 1.0) * (f - n));
  return z / dot(dir, u_forward);
}
#endif
#if VLIC_LAYERS
// The translucent meshes' fragments of this pixel, from its list (mesh_list_fragment.glsl):
// the nearest kLayers of the first kWalk, sorted near to far, as distances along the ray
// and premultiplied colours. Each is composited when the ray reaches it.
layout(binding = 0, r32ui) uniform readonly uimage2D u_heads;
layout(std430, binding = 0) readonly buffer Nodes {
  uvec4 nodes[];
};
const int kLayers = VLIC_MAX_LAYERS, kWalk = VLIC_MAX_WALK;
const float kNoLayer = 3.0e38;
float layer_t[kLayers];
vec4 layer_c[kLayers];
int layer_n = 0;
void gather_layers(vec3 dir) {
  uint i = imageLoad(u_heads, ivec2(gl_FragCoord.xy)).r;
  for (int w = 0; w < kWalk && i != 0xFFFFFFFFu; ++w) {
    uvec4 node = nodes[i];
    i = node.x;
    float t = depth_to_t(uintBitsToFloat(node.z), dir);
    if (layer_n == kLayers && !(t < layer_t[kLayers - 1])) continue;
    // Insertion: shift the farther ones back (the farthest falls off a full list).
    int k = min(layer_n, kLayers - 1);
    while (k > 0 && layer_t[k - 1] > t) {
      layer_t[k] = layer_t[k - 1];
      layer_c[k] = layer_c[k - 1];
      --k;
    }
    layer_t[k] = t;
    layer_c[k] = unpackUnorm4x8(node.y);
    layer_n = min(layer_n + 1, kLayers);
  }
}
float layer_distance(int layer) {
  return layer < layer_n ? layer_t[layer] : kNoLayer;
}
// Composites, front to back, every layer nearer than t.
void composite_layers(float t, inout int layer, inout float next_t, inout vec4 acc) {
  while (next_t <= t) {
    acc += (1.0 - acc.a) * layer_c[layer];
    ++layer;
    next_t = layer_distance(layer);
  }
}
#endif
#if VLIC_SKIP
uniform usampler3D u_occupancy;
uniform vec3 u_brick_world;   // one brick's size, world units
uniform ivec3 u_bricks;
#endif
out vec4 frag;

void main() {
  vec2 ndc = gl_FragCoord.xy / u_viewport * 2.0 - 1.0;
  vec3 origin = u_eye;
  vec3 dir;
  if (u_ortho != 0) {
    origin += ndc.x * u_right + ndc.y * u_up;
    dir = u_forward;
  } else {
    dir = normalize(u_forward + ndc.x * u_right + ndc.y * u_up);
  }
  // No zero components: 1/0 would give inf * 0 = NaN on a face through the eye.
  vec3 d = mix(vec3(-1e-20), vec3(1e-20), greaterThanEqual(dir, vec3(0.0)));
  dir = mix(dir, d, lessThan(abs(dir), vec3(1e-20)));
  vec3 inv = 1.0 / dir;
  vec3 ta = (u_ray_lo - origin) * inv, tb = (u_ray_hi - origin) * inv;
  vec3 tmin = min(ta, tb), tmax = max(ta, tb);
  float t0 = max(max(tmin.x, tmin.y), tmin.z);
  float t1 = min(min(tmax.x, tmax.y), tmax.z);
  t0 = max(t0, u_near / max(dot(dir, u_forward), 1e-6));
#if VLIC_DEPTH
  {
    // The ray ends at the first surface: its depth buffer value back to eye depth.
    float d = texelFetch(u_depth, ivec2(gl_FragCoord.xy), 0).r;
    if (d < 1.0) t1 = min(t1, depth_to_t(d, dir));
  }
#endif
#if VLIC_CLIP
  for (int i = 0; i < u_clip_count; ++i) {
    float s = dot(u_clip[i].xyz, origin) - u_clip[i].w;
    float v = dot(u_clip[i].xyz, dir);
    if (v == 0.0) {
      if (s < 0.0) t1 = -1.0;
    } else if (v > 0.0) {
      t0 = max(t0, -s / v);
    } else {
      t1 = min(t1, -s / v);
    }
  }
#endif
  vec4 acc = vec4(0.0);
  float k = ceil(t0 / u_step);
#if VLIC_LAYERS
  // The next layer to composite and its distance (kNoLayer once none is left).
  gather_layers(dir);
  int layer = 0;
  float next_t = layer_distance(0);
#define VLIC_LAYERS_BEFORE(T) composite_layers(T, layer, next_t, acc);
#else
#define VLIC_LAYERS_BEFORE(T)
#endif
  // Texture coordinates of sample k: tc0 + k * dtc, one multiply-add per axis (p itself is
  // needed only to find a brick).
  vec3 inv_size = 1.0 / u_box_size;
  vec3 tc0 = (origin - u_box_min) * inv_size, dtc = (u_step * inv_size) * dir;
  for (int n = 0; n < u_max_steps; ++n) {
    float t = k * u_step;
    // One exit test an iteration: past the exit, or opaque (early termination). llvmpipe
    // keeps a lane mask for every break; a second break after the blend cost the sparse
    // 128^3 frame 11% (development A/B runs).
    if (!(t < t1) || acc.a > 0.998) break;
    vec3 tc = tc0 + k * dtc;
#if VLIC_SKIP
    vec3 p = origin + t * dir;
    ivec3 b = clamp(ivec3(floor((p - u_box_min) / u_brick_world)), ivec3(0), u_bricks - 1);
    if (texelFetch(u_occupancy, b, 0).r == 0u) {
      vec3 lo = u_box_min + vec3(b) * u_brick_world;
      vec3 far_face = mix(lo, lo + u_brick_world, greaterThan(dir, vec3(0.0)));
      vec3 te = (far_face - origin) * inv;
      k = max(k + 1.0, ceil(min(min(te.x, te.y), te.z) / u_step));
      continue;
    }
#endif
#if VLIC_SKIP
    VLIC_LAYERS_BEFORE(t)
    acc += (1.0 - acc.a) * classify(tc);
    k += 1.0;
#else
    // Two samples an iteration, k and k + 1: their fetches are independent, and
    // llvmpipe's loop and lane-mask upkeep runs half as often. Sample k + 1 counts only
    // where the loop above would have reached it (before the exit, not terminated): the
    // same positions and sums, so the same image as one sample an iteration. Not with
    // skipping: there lanes that jump wait for lanes that classify, and two samples made
    // them wait twice as long (1.5x instead of 2x from skipping).
    vec4 c0 = classify(tc);
    vec4 c1 = classify(tc0 + (k + 1.0) * dtc);
    VLIC_LAYERS_BEFORE(t)
    acc += (1.0 - acc.a) * c0;
    if (acc.a > 0.998 || !((k + 1.0) * u_step < t1)) c1 = vec4(0.0);
    VLIC_LAYERS_BEFORE((k + 1.0) * u_step)
    acc += (1.0 - acc.a) * c1;
    k += 2.0;
#endif
  }
  // Layers beyond the volume's exit (or the whole ray's, where it misses the box).
  VLIC_LAYERS_BEFORE(1.0e38)
  // Premultiplied, blended over what is already there (background, meshes).
  frag = acc;
}
