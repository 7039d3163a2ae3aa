// Eight lanes at once: rk4_lanes_step for DirectionField (eight RK4 steps with trilinear
// sampling) and, for FastLIC, internal::sample_trilinear_lanes (noise),
// internal::sample_trilinear_gradient_lanes (noise and its gradient) and
// internal::locate_lanes (nearest voxel and tent weight). On x86-64 CPUs with AVX2 (checked
// once, at run time) a register holds one coordinate of all lanes; each corner vec3 is one
// unaligned 16-byte load per lane, transposed into registers (gathers measured slower on
// the AMD EPYC this was tuned on). The arithmetic is that of the scalar code (rk4_step,
// sample_trilinear, internal::locate), operation for operation and in the same order,
// without FMA (the target enables AVX2 only), so results do not depend on the CPU or the
// path taken. Lanes that leave unit_direction's fast path (|v|^2 outside [1e-30, 1e30],
// non-finite samples) are redone by the scalar direction(). Elsewhere the portable loops
// run.
#include "vlic/flow/internal/lanes.h"
#include "vlic/flow/streamline.h"

#include <algorithm>
#include <cstddef>

// GCC only: clang ignores `#pragma GCC target` (its build, scripts/fuzz.sh's, takes the
// portable loops, which give the same bytes).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#include <immintrin.h>
#define VLIC_LANES_AVX2 1
#endif

namespace vlic::flow {

namespace {

#ifdef VLIC_LANES_AVX2

constexpr int N = kRk4Lanes;
static_assert(N == 8, "one AVX2 register of floats");

bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}

// Everything up to pop_options is compiled for AVX2 (not FMA) and runs only after
// cpu_has_avx2(); lambdas inside inherit the target, which an attribute would not give.
#pragma GCC push_options
#pragma GCC target("avx2")

struct V8 {
  __m256 x, y, z;
};

V8 load_soa(const glm::vec3 (&p)[N]) {
  alignas(32) float x[N], y[N], z[N];
  for (int l = 0; l < N; ++l) x[l] = p[l].x, y[l] = p[l].y, z[l] = p[l].z;
  return {_mm256_load_ps(x), _mm256_load_ps(y), _mm256_load_ps(z)};
}

void store_soa(const V8& v, glm::vec3 (&p)[N]) {
  alignas(32) float x[N], y[N], z[N];
  _mm256_store_ps(x, v.x);
  _mm256_store_ps(y, v.y);
  _mm256_store_ps(z, v.z);
  for (int l = 0; l < N; ++l) p[l] = glm::vec3(x[l], y[l], z[l]);
}

__m256 lane_mask(unsigned bits) {
  const __m256i b = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
  return _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(static_cast<int>(bits)), b), b));
}

V8 madd(const V8& p, __m256 s, const V8& k) {  // p + s * k, as two roundings
  return {_mm256_add_ps(p.x, _mm256_mul_ps(s, k.x)), _mm256_add_ps(p.y, _mm256_mul_ps(s, k.y)),
          _mm256_add_ps(p.z, _mm256_mul_ps(s, k.z))};
}

V8 masked(const V8& v, __m256 m) {
  return {_mm256_and_ps(v.x, m), _mm256_and_ps(v.y, m), _mm256_and_ps(v.z, m)};
}

__m256 lerp(__m256 a, __m256 b, __m256 t) {  // sample_trilinear's a + (b - a) * t
  return _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), t));
}

V8 lerp(const V8& a, const V8& b, __m256 t) {
  return {lerp(a.x, b.x, t), lerp(a.y, b.y, t), lerp(a.z, b.z, t)};
}

// One axis of sample_trilinear: the clamped coordinate's cell [i0, i1] and fraction t.
void axis(__m256 v, int n, __m256i& i0, __m256i& i1, __m256& t) {
  const __m256 hi = _mm256_set1_ps(static_cast<float>(n - 1));
  const __m256i last = _mm256_set1_epi32(n - 1);
  // std::clamp(v, 0, hi): max_ps(a, b) is a > b ? a : b and min_ps(a, b) is a < b ? a : b,
  // so these operand orders give clamp's results, signed zeros included.
  const __m256 f = _mm256_min_ps(hi, _mm256_max_ps(_mm256_setzero_ps(), v));
  i0 = _mm256_min_epi32(_mm256_cvttps_epi32(f), last);
  i1 = _mm256_min_epi32(_mm256_add_epi32(i0, _mm256_set1_epi32(1)), last);
  t = _mm256_sub_ps(f, _mm256_cvtepi32_ps(i0));
}

// The trilinear cell of eight points in a grid of nx * ny * nz voxels: corner indices and
// weights per axis, and the offset (k * ny + j) * nx of a row.
struct Cell8 {
  __m256i i0, i1, j0, j1, k0, k1;
  __m256 tx, ty, tz;
  __m256i nx, ny;
  [[nodiscard]] __m256i row(__m256i j, __m256i k) const {
    return _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(k, ny), j), nx);
  }
};

Cell8 cell8(const V8& p, int nx, int ny, int nz) {
  Cell8 c;
  axis(p.x, nx, c.i0, c.i1, c.tx);
  axis(p.y, ny, c.j0, c.j1, c.ty);
  axis(p.z, nz, c.k0, c.k1, c.tz);
  c.nx = _mm256_set1_epi32(nx);
  c.ny = _mm256_set1_epi32(ny);
  return c;
}

// The sampled field and the constants of its direction().
struct Field8 {
  const float* base;  // the volume's floats, 3 per voxel
  int nx, ny, nz;
  int last;  // index of the last voxel
  float threshold;
  glm::vec3 scale;
  bool anisotropic;
};

// Transposes the 16-byte loads ld(0..7), one per lane, each a vec3 and one more float,
// into coordinates.
template <class Load>
[[gnu::always_inline]] inline V8 transpose_vec3(Load&& ld) {
  const __m256 a0 = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(0)), ld(4), 1);
  const __m256 a1 = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(1)), ld(5), 1);
  const __m256 a2 = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(2)), ld(6), 1);
  const __m256 a3 = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(3)), ld(7), 1);
  const __m256 t0 = _mm256_unpacklo_ps(a0, a1);  // x0 x1 y0 y1 | x4 x5 y4 y5
  const __m256 t1 = _mm256_unpackhi_ps(a0, a1);  // z0 z1 . .   | z4 z5 . .
  const __m256 t2 = _mm256_unpacklo_ps(a2, a3);  // x2 x3 y2 y3 | x6 x7 y6 y7
  const __m256 t3 = _mm256_unpackhi_ps(a2, a3);  // z2 z3 . .   | z6 z7 . .
  return {_mm256_shuffle_ps(t0, t2, 0x44), _mm256_shuffle_ps(t0, t2, 0xEE), _mm256_shuffle_ps(t1, t3, 0x44)};
}

// The vec3s of voxels `voxel`, lane by lane. kSafe: three loads per vec3, for calls where
// a lane reads the last voxel; otherwise one 16-byte load (the 4th float belongs to the
// next voxel).
template <bool kSafe>
[[gnu::always_inline]] inline V8 load_voxels(const Field8& f, __m256i voxel) {
  alignas(32) int o[N];
  _mm256_store_si256(reinterpret_cast<__m256i*>(o), _mm256_mullo_epi32(voxel, _mm256_set1_epi32(3)));
  return transpose_vec3([&](int l) {
    const float* q = f.base + o[l];
    if constexpr (kSafe) {
      return _mm_setr_ps(q[0], q[1], q[2], 0.0f);
    } else {
      return _mm_loadu_ps(q);
    }
  });
}

// sample_trilinear at every lane, any cell.
template <bool kSafe>
[[gnu::always_inline]] inline V8 trilinear(const Field8& f, const __m256i (&row)[4], __m256i i0, __m256i i1, __m256 tx,
                                           __m256 ty, __m256 tz) {
  const auto at = [&](int r, __m256i i) { return load_voxels<kSafe>(f, _mm256_add_epi32(row[r], i)); };
  const V8 c00 = lerp(at(0, i0), at(0, i1), tx);  // rows: (j0,k0) (j1,k0) (j0,k1) (j1,k1)
  const V8 c10 = lerp(at(1, i0), at(1, i1), tx);
  const V8 c01 = lerp(at(2, i0), at(2, i1), tx);
  const V8 c11 = lerp(at(3, i0), at(3, i1), tx);
  return lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
}

// The same where every lane's cell has i1 = i0 + 1, j1 = j0 + 1, k1 = k0 + 1 and does not
// reach the last voxel: the corners lie at fixed strides from voxel (i0, j0, k0), so one
// offset per lane addresses all eight.
[[gnu::always_inline]] inline V8 trilinear_interior(const Field8& f, __m256i voxel000, __m256 tx, __m256 ty,
                                                    __m256 tz) {
  alignas(32) int o[N];
  _mm256_store_si256(reinterpret_cast<__m256i*>(o), _mm256_mullo_epi32(voxel000, _mm256_set1_epi32(3)));
  const float* q[N];
  for (int l = 0; l < N; ++l) q[l] = f.base + o[l];
  const std::ptrdiff_t R = 3 * static_cast<std::ptrdiff_t>(f.nx), P = R * f.ny;  // floats per row, plane
  const auto at = [&](std::ptrdiff_t off) { return transpose_vec3([&](int l) { return _mm_loadu_ps(q[l] + off); }); };
  // lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz), one half after the other (fewer
  // registers live).
  const V8 c0 = lerp(lerp(at(0), at(3), tx), lerp(at(R), at(R + 3), tx), ty);
  const V8 c1 = lerp(lerp(at(P), at(P + 3), tx), lerp(at(R + P), at(R + P + 3), tx), ty);
  return lerp(c0, c1, tz);
}

// unit_direction's fast path: v / |v| where |v|^2 lies in [1e-30, 1e30]; `fast` gets the
// lanes that took it, `critical` those of them with |v|^2 < thr2.
V8 unit_fast(const V8& v, __m256 thr2, __m256& fast, __m256& critical) {
  const __m256 len2 =
      _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(v.x, v.x), _mm256_mul_ps(v.y, v.y)), _mm256_mul_ps(v.z, v.z));
  fast = _mm256_and_ps(_mm256_cmp_ps(len2, _mm256_set1_ps(1e-30f), _CMP_GE_OQ),
                       _mm256_cmp_ps(len2, _mm256_set1_ps(1e30f), _CMP_LE_OQ));
  critical = _mm256_and_ps(fast, _mm256_cmp_ps(len2, thr2, _CMP_LT_OQ));
  const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), _mm256_sqrt_ps(len2));
  return {_mm256_mul_ps(v.x, inv), _mm256_mul_ps(v.y, inv), _mm256_mul_ps(v.z, inv)};
}

// One stage of the eight lanes: DirectionField::direction at their points.
struct Stage {
  V8 dir;                 // zero where a lane fails
  unsigned ok = 0;        // lanes with status kOk
  unsigned slow = 0;      // lanes redone by direction(); their statuses in s
  StreamlineStatus s[N];  // for slow lanes; a failed lane that is not slow is critical
  [[nodiscard]] StreamlineStatus status(int l) const {
    if (ok >> l & 1u) return StreamlineStatus::kOk;
    return slow >> l & 1u ? s[l] : StreamlineStatus::kCriticalPoint;
  }
};

// The lanes `slow` off unit_direction's fast path, by the scalar direction().
[[gnu::noinline, gnu::cold]] void redo_slow_lanes(const DirectionField& df, const V8& p, Stage& st) {
  glm::vec3 pa[N], da[N];
  store_soa(p, pa);
  store_soa(st.dir, da);
  for (int l = 0; l < N; ++l) {
    if (!(st.slow >> l & 1u)) continue;
    st.s[l] = df.direction(pa[l], da[l]);
    if (st.s[l] == StreamlineStatus::kOk) st.ok |= 1u << l;
  }
  st.dir = load_soa(da);
}

// DirectionField::direction at the eight points `p`.
[[gnu::always_inline]] inline void direction8(const DirectionField& df, const Field8& f, const V8& p, Stage& st) {
  // Volume::index, (k * ny + j) * nx + i; 3 * index fits an int by the caller's check.
  const Cell8 c = cell8(p, f.nx, f.ny, f.nz);
  const auto& [i0, i1, j0, j1, k0, k1, tx, ty, tz, nx_, ny_] = c;
  const __m256i r00 = c.row(j0, k0), r11 = c.row(j1, k1);
  // (i1, j1, k1) is the largest index a lane reads.
  const __m256i reads_last = _mm256_cmpeq_epi32(_mm256_add_epi32(r11, i1), _mm256_set1_epi32(f.last));
  const __m256i edge = _mm256_or_si256(_mm256_or_si256(_mm256_cmpeq_epi32(i0, i1), _mm256_cmpeq_epi32(j0, j1)),
                                       _mm256_or_si256(_mm256_cmpeq_epi32(k0, k1), reads_last));
  V8 v;
  if (_mm256_testz_si256(edge, edge)) [[likely]] {
    v = trilinear_interior(f, _mm256_add_epi32(r00, i0), tx, ty, tz);
  } else {
    const __m256i rows[4] = {r00, c.row(j1, k0), c.row(j0, k1), r11};
    v = _mm256_testz_si256(reads_last, reads_last) ? trilinear<false>(f, rows, i0, i1, tx, ty, tz)
                                                   : trilinear<true>(f, rows, i0, i1, tx, ty, tz);
  }

  __m256 fast, critical;
  st.dir = unit_fast(v, _mm256_set1_ps(f.threshold * f.threshold), fast, critical);
  unsigned fast_bits = static_cast<unsigned>(_mm256_movemask_ps(fast));
  const unsigned crit_bits = static_cast<unsigned>(_mm256_movemask_ps(critical));
  if (f.anisotropic) {
    // direction()'s second normalisation, threshold 0: never critical. A lane off its
    // fast path after passing the first is slow too.
    const V8 w{_mm256_mul_ps(st.dir.x, _mm256_set1_ps(f.scale.x)), _mm256_mul_ps(st.dir.y, _mm256_set1_ps(f.scale.y)),
               _mm256_mul_ps(st.dir.z, _mm256_set1_ps(f.scale.z))};
    __m256 fast2, never;
    st.dir = unit_fast(w, _mm256_setzero_ps(), fast2, never);
    fast_bits &= static_cast<unsigned>(_mm256_movemask_ps(fast2)) | crit_bits;
  }
  st.slow = ~fast_bits & 0xffu;
  st.ok = fast_bits & ~crit_bits;
  if (st.slow) [[unlikely]]
    redo_slow_lanes(df, p, st);
  if (st.ok != 0xffu) st.dir = masked(st.dir, lane_mask(st.ok));
}

__m256 in_axis(__m256 v, int n) {  // v in [-0.5, n - 0.5]
  return _mm256_and_ps(_mm256_cmp_ps(v, _mm256_set1_ps(-0.5f), _CMP_GE_OQ),
                       _mm256_cmp_ps(v, _mm256_set1_ps(static_cast<float>(n) - 0.5f), _CMP_LE_OQ));
}

void rk4_lanes_avx2(const DirectionField& df, glm::vec3 (&p)[N], const float (&h)[N], StreamlineStatus (&st)[N]) {
  const VectorVolume& vol = df.field();
  const Dims& d = vol.dims();
  const Field8 f{reinterpret_cast<const float*>(vol.data()),
                 d.x,
                 d.y,
                 d.z,
                 static_cast<int>(vol.size() - 1),
                 df.threshold(),
                 df.voxel_scale(),
                 df.anisotropic()};
  const V8 P = load_soa(p);
  const __m256 H = _mm256_loadu_ps(h);
  const __m256 half_h = _mm256_mul_ps(_mm256_set1_ps(0.5f), H);
  Stage s1, s2, s3, s4;
  direction8(df, f, P, s1);
  direction8(df, f, madd(P, half_h, s1.dir), s2);
  direction8(df, f, madd(P, half_h, s2.dir), s3);
  direction8(df, f, madd(P, H, s3.dir), s4);
  const V8 &k1 = s1.dir, &k2 = s2.dir, &k3 = s3.dir, &k4 = s4.dir;
  const __m256 two = _mm256_set1_ps(2.0f);
  // glm::dot's order: (x x + y y) + z z. A stage turned more than 45 degrees from the first:
  // rk4_single's fold, checked in its order below.
  const auto turned = [&](const V8& k) {
    const __m256 dot =
        _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(k1.x, k.x), _mm256_mul_ps(k1.y, k.y)), _mm256_mul_ps(k1.z, k.z));
    return static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(dot, _mm256_set1_ps(kRk4FoldCos), _CMP_LT_OQ)));
  };
  const unsigned turned2 = turned(k2), turned3 = turned(k3), turned4 = turned(k4);
  // detail::rk4_unstable: 4 |k3 - k2|^2 > 2.5^2 max(|k2 - k1|^2, kRk4StiffMinTurn2), in its order.
  const V8 d21{_mm256_sub_ps(k2.x, k1.x), _mm256_sub_ps(k2.y, k1.y), _mm256_sub_ps(k2.z, k1.z)};
  const V8 d32{_mm256_sub_ps(k3.x, k2.x), _mm256_sub_ps(k3.y, k2.y), _mm256_sub_ps(k3.z, k2.z)};
  const __m256 n32 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(d32.x, d32.x), _mm256_mul_ps(d32.y, d32.y)),
                                   _mm256_mul_ps(d32.z, d32.z));
  const __m256 n21 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(d21.x, d21.x), _mm256_mul_ps(d21.y, d21.y)),
                                   _mm256_mul_ps(d21.z, d21.z));
  const __m256 lhs = _mm256_mul_ps(_mm256_set1_ps(4.0f), n32);
  const __m256 rhs = _mm256_mul_ps(_mm256_set1_ps(kRk4StableHRho * kRk4StableHRho),
                                   _mm256_max_ps(n21, _mm256_set1_ps(kRk4StiffMinTurn2)));
  const unsigned unstable = static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(lhs, rhs, _CMP_GT_OQ)));
  const unsigned flipped = turned2 | turned3 | unstable | turned4;
  // p + (h / 6) * (k1 + 2 k2 + 2 k3 + k4), summed left to right as in rk4_step.
  const auto sum = [&](__m256 a, __m256 b, __m256 c, __m256 e) {
    return _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(a, _mm256_mul_ps(two, b)), _mm256_mul_ps(two, c)), e);
  };
  const V8 incr{sum(k1.x, k2.x, k3.x, k4.x), sum(k1.y, k2.y, k3.y, k4.y), sum(k1.z, k2.z, k3.z, k4.z)};
  const V8 next = madd(P, _mm256_div_ps(H, _mm256_set1_ps(6.0f)), incr);
  // DirectionField::inside: [-0.5, n - 0.5] on every axis.
  const unsigned inside = static_cast<unsigned>(_mm256_movemask_ps(
      _mm256_and_ps(_mm256_and_ps(in_axis(next.x, d.x), in_axis(next.y, d.y)), in_axis(next.z, d.z))));
  const unsigned moved = s1.ok & s2.ok & ~flipped & s3.ok & s4.ok & inside;
  const __m256 m = lane_mask(moved);
  store_soa({_mm256_blendv_ps(P.x, next.x, m), _mm256_blendv_ps(P.y, next.y, m), _mm256_blendv_ps(P.z, next.z, m)}, p);
  // The cell one more step ahead (next + h k4), prefetched: the next call's later stages
  // sample there, and lanes far apart (FastLIC's) would otherwise wait for it. Its four
  // rows as direction8 reads them (clamped, so every address lies in the volume). Only a
  // hint: the results are the same without it.
  {
    const Cell8 c = cell8(madd(next, H, k4), f.nx, f.ny, f.nz);
    const __m256i three = _mm256_set1_epi32(3);
    alignas(32) int o[4][N];
    const __m256i rows[4] = {c.row(c.j0, c.k0), c.row(c.j1, c.k0), c.row(c.j0, c.k1), c.row(c.j1, c.k1)};
    for (int r = 0; r < 4; ++r) {
      _mm256_store_si256(reinterpret_cast<__m256i*>(o[r]), _mm256_mullo_epi32(_mm256_add_epi32(rows[r], c.i0), three));
    }
    for (int l = 0; l < N; ++l) {
      for (int r = 0; r < 4; ++r) __builtin_prefetch(f.base + o[r][l]);
    }
  }
  for (int l = 0; l < N; ++l) {
    if (moved >> l & 1u) {
      st[l] = StreamlineStatus::kOk;
      continue;
    }
    // rk4_step's order: the first failing stage, the flip after stage 2, the domain.
    StreamlineStatus s = s1.status(l);
    if (s == StreamlineStatus::kOk) s = s2.status(l);
    // A stage's failure, then its fold, stage by stage, as rk4_single checks them.
    const auto bit = [l](unsigned mask) { return (mask >> l & 1u) != 0; };
    const bool ok3 = s3.status(l) == StreamlineStatus::kOk, ok4 = s4.status(l) == StreamlineStatus::kOk;
    if (s == StreamlineStatus::kOk &&
        (bit(turned2) || (ok3 && (bit(turned3) || bit(unstable) || (ok4 && bit(turned4)))))) {
      // Folded: what rk4_step does after its single step (substeps), for this lane alone.
      st[l] = detail::rk4_refined(df, p[l], h[l]);
      continue;
    }
    if (s == StreamlineStatus::kOk) s = s3.status(l);
    if (s == StreamlineStatus::kOk) s = s4.status(l);
    st[l] = s == StreamlineStatus::kOk ? StreamlineStatus::kLeftDomain : s;
  }
}

// The float pairs (v[o], v[o + 1]) at offsets `off`, lane by lane, as a and b. kSafe: no
// read past v[last], for calls where a lane's o is the last index (b is unused there).
template <bool kSafe>
[[gnu::always_inline]] inline void load_pairs(const float* v, int last, __m256i off, __m256& a, __m256& b) {
  alignas(32) int o[N];
  _mm256_store_si256(reinterpret_cast<__m256i*>(o), off);
  auto ld = [&](int l0, int l1) {  // a_l0 b_l0 a_l1 b_l1
    if constexpr (kSafe) {
      return _mm_setr_ps(v[o[l0]], v[std::min(o[l0] + 1, last)], v[o[l1]], v[std::min(o[l1] + 1, last)]);
    } else {
      // _mm_loadl_epi64 reads through an unaligned type: a float pair at an odd index is no
      // aligned double (_mm_load_sd's read of one is undefined, found by UBSan). Same bits.
      const __m128 x = _mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(v + o[l0])));
      return _mm_loadh_pi(x, reinterpret_cast<const __m64*>(v + o[l1]));
    }
  };
  const __m256 lo = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(0, 1)), ld(4, 5), 1);  // a0 b0 a1 b1 | a4..
  const __m256 hi = _mm256_insertf128_ps(_mm256_castps128_ps256(ld(2, 3)), ld(6, 7), 1);  // a2 b2 a3 b3 | a6..
  a = _mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0));
  b = _mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(3, 1, 3, 1));
}

template <bool kSafe>
[[gnu::always_inline]] inline __m256 trilinear_scalar(const float* v, int last, const __m256i (&row)[4], __m256i i0,
                                                      __m256 x_edge, __m256 tx, __m256 ty, __m256 tz) {
  __m256 c[4];
  for (int r = 0; r < 4; ++r) {  // rows: (j0,k0) (j1,k0) (j0,k1) (j1,k1)
    __m256 a, b;
    load_pairs<kSafe>(v, last, _mm256_add_epi32(row[r], i0), a, b);
    c[r] = lerp(a, _mm256_blendv_ps(b, a, x_edge), tx);  // at the last x, i1 = i0
  }
  return lerp(lerp(c[0], c[1], ty), lerp(c[2], c[3], ty), tz);
}

// The trilinear cells of eight points in a scalar volume as trilinear_scalar and
// trilinear_gradient read them: the offsets of their four rows, and where a lane's last
// corner is the volume's last voxel (no float follows it in memory).
struct ScalarCell8 {
  Cell8 c;
  __m256i rows[4];
  int last;         // index of the last voxel
  bool reads_last;  // some lane reads it
  __m256 x_edge;    // lanes at the last x (i1 = i0)
};

ScalarCell8 scalar_cell8(const ScalarVolume& vol, const V8& p) {
  const Dims& d = vol.dims();
  ScalarCell8 s;
  s.c = cell8(p, d.x, d.y, d.z);
  const Cell8& c = s.c;
  s.rows[0] = c.row(c.j0, c.k0);
  s.rows[1] = c.row(c.j1, c.k0);
  s.rows[2] = c.row(c.j0, c.k1);
  s.rows[3] = c.row(c.j1, c.k1);
  s.last = static_cast<int>(vol.size() - 1);
  s.reads_last =
      _mm256_movemask_epi8(_mm256_cmpeq_epi32(_mm256_add_epi32(s.rows[3], c.i1), _mm256_set1_epi32(s.last))) != 0;
  s.x_edge = _mm256_castsi256_ps(_mm256_cmpeq_epi32(c.i0, c.i1));
  return s;
}

void sample_lanes_avx2(const ScalarVolume& vol, const glm::vec3 (&p)[N], float (&out)[N]) {
  const ScalarCell8 s = scalar_cell8(vol, load_soa(p));
  const Cell8& c = s.c;
  const __m256 v = s.reads_last ? trilinear_scalar<true>(vol.data(), s.last, s.rows, c.i0, s.x_edge, c.tx, c.ty, c.tz)
                                : trilinear_scalar<false>(vol.data(), s.last, s.rows, c.i0, s.x_edge, c.tx, c.ty, c.tz);
  _mm256_storeu_ps(out, v);
}

// trilinear_scalar with the interpolant's gradient (sample_trilinear_gradient's
// operations, in its order) into g; p: the points, whose negative coordinates zero their
// component.
template <bool kSafe>
[[gnu::always_inline]] inline __m256 trilinear_gradient(const float* v, int last, const __m256i (&row)[4], __m256i i0,
                                                        __m256 x_edge, __m256 tx, __m256 ty, __m256 tz, const V8& p,
                                                        V8& g) {
  __m256 c[4], dx[4];
  for (int r = 0; r < 4; ++r) {
    __m256 a, b;
    load_pairs<kSafe>(v, last, _mm256_add_epi32(row[r], i0), a, b);
    dx[r] = _mm256_sub_ps(_mm256_blendv_ps(b, a, x_edge), a);
    c[r] = _mm256_add_ps(a, _mm256_mul_ps(dx[r], tx));
  }
  const __m256 y0 = lerp(c[0], c[1], ty), y1 = lerp(c[2], c[3], ty);
  const __m256 zero = _mm256_setzero_ps();
  const auto keep = [&](__m256 coord, __m256 x) { return _mm256_andnot_ps(_mm256_cmp_ps(coord, zero, _CMP_LT_OQ), x); };
  g.x = keep(p.x, lerp(lerp(dx[0], dx[1], ty), lerp(dx[2], dx[3], ty), tz));
  g.y = keep(p.y, lerp(_mm256_sub_ps(c[1], c[0]), _mm256_sub_ps(c[3], c[2]), tz));
  g.z = keep(p.z, _mm256_sub_ps(y1, y0));
  return lerp(y0, y1, tz);
}

void sample_gradient_lanes_avx2(const ScalarVolume& vol, const glm::vec3 (&p)[N], float (&out)[N], glm::vec3 (&g)[N]) {
  const V8 P = load_soa(p);
  const ScalarCell8 s = scalar_cell8(vol, P);
  const Cell8& c = s.c;
  V8 grad;
  const __m256 v =
      s.reads_last ? trilinear_gradient<true>(vol.data(), s.last, s.rows, c.i0, s.x_edge, c.tx, c.ty, c.tz, P, grad)
                   : trilinear_gradient<false>(vol.data(), s.last, s.rows, c.i0, s.x_edge, c.tx, c.ty, c.tz, P, grad);
  _mm256_storeu_ps(out, v);
  store_soa(grad, g);
}

// std::lround of each coordinate inside the domain (|x| < 2^23): trunc, then one up (or
// down) where the fraction, exact in float, reaches +0.5 (-0.5).
__m256i nearest8(__m256 x) {
  const __m256i t = _mm256_cvttps_epi32(x);
  const __m256 f = _mm256_sub_ps(x, _mm256_cvtepi32_ps(t));
  const __m256i up = _mm256_castps_si256(_mm256_cmp_ps(f, _mm256_set1_ps(0.5f), _CMP_GE_OQ));     // -1 or 0
  const __m256i down = _mm256_castps_si256(_mm256_cmp_ps(f, _mm256_set1_ps(-0.5f), _CMP_LE_OQ));  // -1 or 0
  return _mm256_add_epi32(_mm256_sub_epi32(t, up), down);
}

// 1 - 2 |x - i|: the tent along one axis.
__m256 tent8(__m256 x, __m256i i) {
  const __m256 d = _mm256_sub_ps(x, _mm256_cvtepi32_ps(i));
  const __m256 a = _mm256_andnot_ps(_mm256_set1_ps(-0.0f), d);
  return _mm256_sub_ps(_mm256_set1_ps(1.0f), _mm256_mul_ps(_mm256_set1_ps(2.0f), a));
}

// i in [lo, hi)
__m256i in_range8(__m256i i, int lo, int hi) {
  return _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(lo), i),
                             _mm256_cmpgt_epi32(_mm256_set1_epi32(hi), i));
}

void locate_lanes_avx2(const internal::LaneBox& b, const glm::vec3 (&p)[N], int (&voxel)[N], float (&w)[N]) {
  const V8 P = load_soa(p);
  const __m256i vi = nearest8(P.x), vj = nearest8(P.y), vk = nearest8(P.z);
  const __m256i inside = _mm256_and_si256(_mm256_and_si256(in_range8(vi, b.i0, b.i1), in_range8(vj, b.j0, b.j1)),
                                          in_range8(vk, b.k0, b.k1));
  // (k - k0) * ny + (j - j0), times nx, plus (i - i0): the x-fastest index in the box.
  const __m256i local = _mm256_add_epi32(
      _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(_mm256_sub_epi32(vk, _mm256_set1_epi32(b.k0)),
                                                             _mm256_set1_epi32(b.j1 - b.j0)),
                                          _mm256_sub_epi32(vj, _mm256_set1_epi32(b.j0))),
                         _mm256_set1_epi32(b.i1 - b.i0)),
      _mm256_sub_epi32(vi, _mm256_set1_epi32(b.i0)));
  _mm256_storeu_si256(
      reinterpret_cast<__m256i*>(voxel),
      _mm256_or_si256(_mm256_and_si256(inside, local), _mm256_andnot_si256(inside, _mm256_set1_epi32(-1))));
  _mm256_storeu_ps(w, _mm256_mul_ps(_mm256_mul_ps(tent8(P.x, vi), tent8(P.y, vj)), tent8(P.z, vk)));
}

#pragma GCC pop_options

#endif  // VLIC_LANES_AVX2

}  // namespace

void rk4_lanes_step(const DirectionField& f, glm::vec3 (&p)[kRk4Lanes], const float (&h)[kRk4Lanes],
                    StreamlineStatus (&st)[kRk4Lanes]) {
#ifdef VLIC_LANES_AVX2
  // 32-bit float offsets: 3 per voxel.
  if (cpu_has_avx2() && f.field().size() < (std::size_t{1} << 31) / 3) {
    rk4_lanes_avx2(f, p, h, st);
    return;
  }
#endif
  rk4_lanes_step<DirectionField>(f, p, h, st);
}

namespace internal {

void sample_trilinear_lanes(const ScalarVolume& vol, const glm::vec3 (&p)[kRk4Lanes], float (&out)[kRk4Lanes]) {
#ifdef VLIC_LANES_AVX2
  if (cpu_has_avx2() && vol.size() <= (std::size_t{1} << 31)) {
    sample_lanes_avx2(vol, p, out);
    return;
  }
#endif
  for (int l = 0; l < kRk4Lanes; ++l) out[l] = sample_trilinear(vol, p[l]);
}

void sample_trilinear_gradient_lanes(const ScalarVolume& vol, const glm::vec3 (&p)[kRk4Lanes], float (&out)[kRk4Lanes],
                                     glm::vec3 (&g)[kRk4Lanes]) {
#ifdef VLIC_LANES_AVX2
  if (cpu_has_avx2() && vol.size() <= (std::size_t{1} << 31)) {
    sample_gradient_lanes_avx2(vol, p, out, g);
    return;
  }
#endif
  for (int l = 0; l < kRk4Lanes; ++l) out[l] = sample_trilinear_gradient(vol, p[l], g[l]);
}

void locate_lanes(const LaneBox& box, const glm::vec3 (&p)[kRk4Lanes], int (&voxel)[kRk4Lanes], float (&w)[kRk4Lanes]) {
#ifdef VLIC_LANES_AVX2
  if (cpu_has_avx2()) {
    locate_lanes_avx2(box, p, voxel, w);
    return;
  }
#endif
  for (int l = 0; l < kRk4Lanes; ++l) voxel[l] = locate(box, p[l], w[l]);
}

}  // namespace internal

}  // namespace vlic::flow
