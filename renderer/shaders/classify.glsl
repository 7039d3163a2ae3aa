#if VLIC_PAIRS || VLIC_AUX_PAIRS || VLIC_FUSION_AUX_PAIRS
// A volume as z-pairs (RayVolumeLayout::kZPairs; never masked): layer z holds voxel z,
// then voxel z + 1. The bilinear fetch at layer floor(z) gives both layers' bilinear values
// (x and y filtered by the sampler), and their mix at z's fraction is the trilinear sample:
// 4 texel reads instead of 8. z is clamped to the voxel centres, as clamp-to-edge does.
uniform float u_layers;  // the volume's depth in voxels
float pair_r(sampler2DArray s, vec3 tc) {
  float z = clamp(tc.z * u_layers - 0.5, 0.0, u_layers - 1.0);
  float z0 = floor(z);
  vec2 q = textureLod(s, vec3(tc.xy, z0), 0.0).rg;
  return mix(q.r, q.g, z - z0);
}
#endif
#if VLIC_PAIRS
uniform sampler2DArray u_volume;
float volume_r(vec3 tc) { return pair_r(u_volume, tc); }
#else
uniform sampler3D u_volume;
float volume_r(vec3 tc) { return textureLod(u_volume, tc, 0.0).r; }
#endif
uniform sampler1D u_lut;
#if VLIC_AUX_PAIRS && VLIC_AUX_MASKED
#error "a masked aux volume has no z-pairs"
#endif
#if VLIC_AUX_PAIRS
uniform sampler2DArray u_aux;  // the aux volume's z-pairs (its plain form only)
#elif VLIC_AUX_RANGE || VLIC_FUSION
uniform sampler3D u_aux;
#endif
#if VLIC_AUX_RANGE
uniform vec2 u_aux_range;
#endif
#if VLIC_FUSION
uniform sampler1D u_fusion_lut;
#endif
// VLIC_FUSION_AUX: fusion reads another aux volume than the range's (u_aux), in the same
// three forms.
#if VLIC_FUSION_AUX_PAIRS && VLIC_FUSION_AUX_MASKED
#error "a masked aux volume has no z-pairs"
#endif
#if VLIC_FUSION_AUX_PAIRS
uniform sampler2DArray u_fusion_aux;
#elif VLIC_FUSION_AUX
uniform sampler3D u_fusion_aux;
#endif
#if VLIC_AUX_MASKED || VLIC_FUSION_AUX_MASKED
// An aux volume whose byte 0 is undefined (RG8, the mask in G): the mean of the defined
// voxels only, undefined below half.
float masked_aux_r(sampler3D s, vec3 tc, out bool defined) {
  vec2 m = textureLod(s, tc, 0.0).rg;
  defined = m.g >= 0.5;
  return defined ? m.r / m.g : 0.0;
}
#endif
#if VLIC_ANIM
#if !VLIC_PACKED
uniform sampler3D u_subsets;    // subset index / 255 of the nearest voxel (GL_NEAREST), 0 for none
#endif
#if VLIC_TEXEL_LUT
uniform sampler1D u_anim_lut;   // (2^bits + 1) rows of 256: u_lut's, then each segment at 256 entries
#else
uniform sampler1D u_anim_lut;   // 512 entries: the animation table (2^bits segments of 256 >> bits), then u_lut's
#endif
uniform int u_anim_bits;
#endif
#if VLIC_PACKED
uniform float u_steps;          // tau_max / dt: the subset of tau / tau_max = t is floor(t * u_steps) + 1
#endif
#if VLIC_TAU
#if !VLIC_PACKED
uniform sampler3D u_tau;        // (mask * tau / tau_max, mask)
#endif
uniform vec2 u_tau_window;      // kept tau / tau_max
uniform int u_keep_inside;
#endif
#if VLIC_SOLID
uniform sampler3D u_solid;      // a clip solid: 1/2 + signed distance / (2 band), inside from 1/2
#if !VLIC_TAU
uniform int u_keep_inside;
#endif
#endif
// The table entry of LIC value v in [0, 1]. Animation: entry seg.x + v * seg.y of the
// animation texture, whose entries 0..255 are the animation table (2^bits segments of
// 2^(8 - bits) entries) and 256..511 the base table. Entry centres lie at i + 0.5, so the
// linear filter interpolates only inside the segment, between its own entries, as the
// paper's table lookup does.
//
// VLIC_TEXEL_LUT: entry k = round(255 v). Where v is a filtered R8 value that this GL
// returns on the 8-bit grid (k / 255: llvmpipe's 8-bit sampler, which slicing uses), the
// filtered lookup lands on entry k's centre, so one texelFetch of entry k is the same
// colour without the filter; where v comes from the float sampler (the ray caster's
// mirror-clamp sampler on llvmpipe) or is a masked volume's ratio R / G, it is the nearest
// entry, v rounded to the 8-bit grid as the 8-bit sampler rounds it. Animation: row `row`
// of the animation texture (0: the base table; r >= 1: segment r - 1 resampled to 256
// entries on the CPU, entry k its interpolation at v = k / 255, which is what the filter
// computes).
#if VLIC_TEXEL_LUT
vec4 lookup(float v, int row) {
#if VLIC_MASKED
  // A masked sample is the ratio R / G of two filtered values: above 1 by a rounding at
  // most, and the row has no entry 256.
  v = min(v, 1.0);
#endif
  int k = int(v * 255.0 + 0.5);
#if VLIC_ANIM
  return texelFetch(u_anim_lut, row * 256 + k, 0);
#else
  return texelFetch(u_lut, k, 0);
#endif
}
#else
vec4 lookup(float v, vec2 seg) {
#if VLIC_ANIM
  return textureLod(u_anim_lut, (seg.x + v * seg.y + 0.5) * (1.0 / 512.0), 0.0);
#else
  return textureLod(u_lut, (v * 255.0 + 0.5) * (1.0 / 256.0), 0.0);
#endif
}
#endif
vec4 classify(vec3 tc) {
#if VLIC_PACKED
  // One fetch: (LIC * mask, mask, tau / tau_max, tmask). The LIC pair is interpolated over
  // its own voxels only, like the masked LIC; tau is extended one voxel beyond the reached
  // region (upload_packed), so that where the sampled tmask is at least 1/2 the sampled
  // tau is a blend of reached values and their copies: no division.
  vec4 t4 = textureLod(u_volume, tc, 0.0);
  bool reached = t4.a >= 0.5;
  float tn = reached ? t4.b : 2.0;
#elif VLIC_TAU
  vec2 t2 = textureLod(u_tau, tc, 0.0).rg;
  bool reached = t2.g >= 0.5;
  float tn = reached ? t2.r / t2.g : 2.0;
#endif
#if VLIC_TAU
  bool inside = reached && tn >= u_tau_window.x && tn <= u_tau_window.y;
  if (inside != (u_keep_inside != 0)) return vec4(0.0);
#endif
#if VLIC_SOLID
  if ((textureLod(u_solid, tc, 0.0).r >= 0.5) != (u_keep_inside != 0)) return vec4(0.0);
#endif
#if VLIC_AUX_MASKED
  bool aux_defined;
  float a = masked_aux_r(u_aux, tc, aux_defined);
#elif VLIC_AUX_PAIRS
  float a = pair_r(u_aux, tc);
  const bool aux_defined = true;
#elif VLIC_AUX_RANGE || VLIC_FUSION
  float a = textureLod(u_aux, tc, 0.0).r;
  const bool aux_defined = true;
#endif
#if VLIC_AUX_RANGE
  if (!aux_defined || a < u_aux_range.x || a > u_aux_range.y) return vec4(0.0);
#endif
  // The animation texture's segment (offset, last entry): subset s >= 1 reads segment
  // (s - 1) mod 2^bits of the animation table, voxels without a subset (s = 0) the base table.
#if VLIC_TEXEL_LUT
  int seg = 0;  // the row: 0 the base table, r >= 1 segment r - 1
#else
  vec2 seg = vec2(0.0, 255.0);
#endif
#if VLIC_ANIM && !VLIC_TEXEL_LUT
  float width = float(256 >> u_anim_bits);
  seg = vec2(256.0, 255.0);
#endif
#if VLIC_ANIM && VLIC_PACKED
  // The Eulerian subset of the interpolated arrival time, s = floor(tn * u_steps) + 1: its
  // borders are the time surfaces themselves, iso-surfaces of tau. Whole numbers and a
  // power of two: the modulo is exact in float.
  if (reached && tn < 1.0) {
#if VLIC_TEXEL_LUT
    seg = (int(tn * u_steps) & ((1 << u_anim_bits) - 1)) + 1;  // tn >= 0: int() is floor()
#else
    float segments = float(1 << u_anim_bits);
    float x = floor(tn * u_steps);
    seg = vec2((x - segments * floor(x * (1.0 / segments))) * width, width - 1.0);
#endif
  }
#elif VLIC_ANIM
  uint s = uint(textureLod(u_subsets, tc, 0.0).r * 255.0 + 0.5);
#if VLIC_TEXEL_LUT
  if (s != 0u) seg = int((s - 1u) & uint((1 << u_anim_bits) - 1)) + 1;
#else
  if (s != 0u) seg = vec2(float((s - 1u) & uint((1 << u_anim_bits) - 1)) * width, width - 1.0);
#endif
#endif
  vec4 c = vec4(0.0);
#if VLIC_PACKED && VLIC_MASKED
  if (t4.g >= 0.5) c = lookup(t4.r / t4.g, seg);
#elif VLIC_PACKED
  c = lookup(t4.r, seg);  // no volume of interest: the mask channel is 1 everywhere
#elif VLIC_MASKED
  // Outside the volume of interest (mask below 1/2) the LIC draws nothing.
  vec2 m = textureLod(u_volume, tc, 0.0).rg;
  if (m.g >= 0.5) c = lookup(m.r / m.g, seg);
#else
  c = lookup(volume_r(tc), seg);
#endif
#if VLIC_FUSION
  // Fusion's value f: the range's aux sample, or its own volume's.
#if VLIC_FUSION_AUX_MASKED
  bool f_defined;
  float f = masked_aux_r(u_fusion_aux, tc, f_defined);
#elif VLIC_FUSION_AUX_PAIRS
  float f = pair_r(u_fusion_aux, tc);
  const bool f_defined = true;
#elif VLIC_FUSION_AUX
  float f = textureLod(u_fusion_aux, tc, 0.0).r;
  const bool f_defined = true;
#else
  float f = a;
  bool f_defined = aux_defined;
#endif
#if VLIC_TEXEL_LUT
  // The nearest entry, as lookup() reads the LIC's table (a masked aux sample, a ratio,
  // may exceed 1 by a rounding).
  if (f_defined) c += (1.0 - c.a) * texelFetch(u_fusion_lut, int(min(f, 1.0) * 255.0 + 0.5), 0);
#else
  if (f_defined) c += (1.0 - c.a) * textureLod(u_fusion_lut, (f * 255.0 + 0.5) / 256.0, 0.0);
#endif
#endif
  return c;
}
