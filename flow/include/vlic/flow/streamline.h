// Streamline integration parameterised by arc length, in voxel units: direction fields,
// the fixed-step RK4 and the adaptive Dormand-Prince 5(4) integrators, and tracing with
// output at equal arc-length spacing.
#pragma once

#include "vlic/flow/field.h"
#include "vlic/flow/sampler.h"
#include "vlic/flow/volume.h"

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace vlic::flow {

/// Why a streamline ended. Integration outcomes are data: hot paths never throw.
enum class StreamlineStatus : std::uint8_t {
  kOk,             ///< reached the requested arc length
  kLeftDomain,     ///< the next step would leave the volume
  kCriticalPoint,  ///< speed below the threshold relative to the field's scale, or the direction
                   ///< reverses within a step (RK4: a fold at every cut; DP5(4): at h_min)
  kNonFinite,      ///< the field gave NaN or infinity
  kStepLimit,      ///< hit the maximum number of steps
};

[[nodiscard]] const char* to_string(StreamlineStatus s);

namespace detail {
// Unit direction of `v` after scaling to voxel units, or why there is none. Scales by the
// largest component first so that neither |v|^2 overflows nor underflows: the same
// direction for v, 1e-30 v and 1e30 v.
template <class Vec, class Real>
[[gnu::always_inline]] inline StreamlineStatus unit_direction(const Vec& v, Real threshold, Vec& dir) {
  // Fast path: |v|^2 within [1e-30, 1e30] is finite, cannot have overflowed or
  // underflowed (for float or double), and NaN fails the comparison. Most samples take it.
  const Real len2 = v.x * v.x + v.y * v.y + v.z * v.z;
  if (len2 >= Real(1e-30) && len2 <= Real(1e30)) {
    if (len2 < threshold * threshold) return StreamlineStatus::kCriticalPoint;
    dir = v * (Real(1) / std::sqrt(len2));
    return StreamlineStatus::kOk;
  }
  if (!(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z))) {
    return StreamlineStatus::kNonFinite;  // fmax below would silently drop a NaN
  }
  const Real c = std::fmax(std::fabs(v.x), std::fmax(std::fabs(v.y), std::fabs(v.z)));
  if (c == Real(0)) return StreamlineStatus::kCriticalPoint;
  const Vec u = v / c;
  const Real len_u = glm::length(u);  // in [1, sqrt 3]
  // |v| = c |u|; compare without forming c |u|, which could overflow.
  if (c < threshold / len_u) return StreamlineStatus::kCriticalPoint;
  dir = u / len_u;
  return StreamlineStatus::kOk;
}
}  // namespace detail

/// Streamlines advanced together by rk4_lanes_step: enough independent work per stage for
/// the out-of-order core to overlap the field loads of one lane with those of the others,
/// and one AVX2 register of floats.
inline constexpr int kRk4Lanes = 8;

/// The unit direction, in voxel space, of a sampled field (trilinear). The field's vectors
/// are in world units; `voxel_scale` = 1 / spacing maps them to voxels per unit time, so
/// anisotropic spacing bends nothing. Const methods are thread-safe.
class DirectionField {
 public:
  using vec = glm::vec3;
  using real = float;

  /// `critical_speed_rel`: a sample slower than this fraction of `field_scale` (the
  /// field's largest speed) counts as a critical point, in [0, 1).
  DirectionField(const VectorVolume& field, float field_scale, float critical_speed_rel = 1e-6f,
                 glm::vec3 voxel_scale = glm::vec3(1.0f))
      : field_(&field),
        threshold_(field_scale * critical_speed_rel),
        scale_(voxel_scale),
        anisotropic_(voxel_scale != glm::vec3(voxel_scale.x)) {}

  [[nodiscard]] const Dims& dims() const { return field_->dims(); }

  /// True when `p` lies in the sampled domain [-0.5, n - 0.5] on every axis.
  [[nodiscard]] bool inside(const vec& p) const {
    const Dims& d = field_->dims();
    return p.x >= -0.5f && p.y >= -0.5f && p.z >= -0.5f && p.x <= d.x - 0.5f && p.y <= d.y - 0.5f && p.z <= d.z - 0.5f;
  }

  /// Unit direction of the field at `p`; kOk or the reason there is none.
  [[nodiscard]] [[gnu::always_inline]] StreamlineStatus direction(const vec& p, vec& dir) const {
    // The threshold applies to the world-space speed; scale after testing finiteness.
    const glm::vec3 v = sample_trilinear(*field_, p);
    if (!anisotropic_) return detail::unit_direction(v, threshold_, dir);
    glm::vec3 d;
    const StreamlineStatus s = detail::unit_direction(v, threshold_, d);
    if (s != StreamlineStatus::kOk) return s;
    return detail::unit_direction(d * scale_, 0.0f, dir);
  }

  [[nodiscard]] const VectorVolume& field() const { return *field_; }
  [[nodiscard]] float threshold() const { return threshold_; }
  [[nodiscard]] glm::vec3 voxel_scale() const { return scale_; }
  [[nodiscard]] bool anisotropic() const { return anisotropic_; }

 private:
  const VectorVolume* field_;  // not owned
  float threshold_;
  glm::vec3 scale_;
  bool anisotropic_;  // isotropic spacing needs no second normalisation
};

/// The unit direction, in voxel space, of an analytic field evaluated exactly (double
/// precision) at voxel coordinates of a placed grid: the reference for error studies.
class AnalyticDirectionField {
 public:
  using vec = glm::dvec3;
  using real = double;

  AnalyticDirectionField(AnalyticField f, Dims dims, Placement placement, double threshold = 0.0)
      : f_(std::move(f)), dims_(dims), pl_(placement), threshold_(threshold) {}

  [[nodiscard]] bool inside(const vec& p) const {
    return p.x >= -0.5 && p.y >= -0.5 && p.z >= -0.5 && p.x <= dims_.x - 0.5 && p.y <= dims_.y - 0.5 &&
           p.z <= dims_.z - 0.5;
  }
  [[nodiscard]] vec to_world(const vec& p) const { return pl_.origin + (p + 0.5) * pl_.spacing; }
  [[nodiscard]] vec to_voxel(const vec& w) const { return (w - pl_.origin) / pl_.spacing - 0.5; }

  [[nodiscard]] StreamlineStatus direction(const vec& p, vec& dir) const {
    vec d;
    const StreamlineStatus s = detail::unit_direction(f_(to_world(p)), threshold_, d);
    if (s != StreamlineStatus::kOk) return s;
    return detail::unit_direction(d / pl_.spacing, 0.0, dir);
  }

 private:
  AnalyticField f_;
  Dims dims_;
  Placement pl_;
  double threshold_;
};

/// The most RK4 substeps one step of rk4_step is cut into where a single step folds.
inline constexpr int kRk4MaxSubsteps = 64;
/// A step "folds" when its second stage turns from the first by more than 45 degrees (the
/// cosine of the angle between their unit directions is below this): the step does not
/// resolve the field there (a stiff field, a critical point).
inline constexpr float kRk4FoldCos = 0.70710678f;
/// A step is beyond RK4's stability bound where h rho exceeds this, rho being the field's
/// local rate of change estimated from the stages (Hairer's stiffness detection): the
/// stages sit at y2 = p + h/2 k1 and y3 = p + h/2 k2, so h rho = h |k3 - k2| / |y3 - y2| =
/// 2 |k3 - k2| / |k2 - k1|, exactly h lambda on a linear decay y' = -lambda y. RK4's real
/// stability interval ends at 2.785; 2.5 keeps a margin.
inline constexpr float kRk4StableHRho = 2.5f;
/// |k2 - k1|^2 below this (a turn of under 1e-3 radians in half a step) is too small to
/// tell a rate from rounding: no stiffness is read from it.
inline constexpr float kRk4StiffMinTurn2 = 1e-6f;

namespace detail {

/// Whether stages k1, k2, k3 put the step beyond RK4's stability bound (kRk4StableHRho),
/// as 4 |k3 - k2|^2 > (2.5)^2 max(|k2 - k1|^2, kRk4StiffMinTurn2), dot products in glm's
/// order (the lanes compute the same bits).
template <class V>
[[nodiscard]] inline bool rk4_unstable(const V& k1, const V& k2, const V& k3) {
  using R = typename V::value_type;
  const V d21 = k2 - k1, d32 = k3 - k2;
  const R a = glm::dot(d32, d32), b = glm::dot(d21, d21);
  return R(4) * a > R(kRk4StableHRho * kRk4StableHRho) * std::max(b, R(kRk4StiffMinTurn2));
}

/// One classic RK4 step of arc length `h`; `folded` is set when the step does not
/// resolve the field: a stage turns against the first by more than 45 degrees, or (with
/// `check_stable`) the step is beyond RK4's stability bound. The status is then
/// kCriticalPoint. On failure `p` is unchanged.
template <class F>
[[nodiscard]] inline StreamlineStatus rk4_single(const F& f, typename F::vec& p, typename F::real h, long* evals,
                                                 bool& folded, bool check_stable = true) {
  using V = typename F::vec;
  using R = typename F::real;
  V k1, k2, k3, k4;
  StreamlineStatus s;
  folded = false;
  if (evals) *evals += 4;
  if ((s = f.direction(p, k1)) != StreamlineStatus::kOk) return s;
  if ((s = f.direction(p + R(0.5) * h * k1, k2)) != StreamlineStatus::kOk) return s;
  // Keep the orientation of the first stage: a flipped stage would fold the line back on
  // itself.
  if (glm::dot(k1, k2) < R(kRk4FoldCos)) {
    folded = true;
    return StreamlineStatus::kCriticalPoint;
  }
  if ((s = f.direction(p + R(0.5) * h * k2, k3)) != StreamlineStatus::kOk) return s;
  if (glm::dot(k1, k3) < R(kRk4FoldCos) || (check_stable && rk4_unstable(k1, k2, k3))) {
    folded = true;
    return StreamlineStatus::kCriticalPoint;
  }
  if ((s = f.direction(p + h * k3, k4)) != StreamlineStatus::kOk) return s;
  if (glm::dot(k1, k4) < R(kRk4FoldCos)) {
    folded = true;
    return StreamlineStatus::kCriticalPoint;
  }
  const V next = p + (h / R(6)) * (k1 + R(2) * k2 + R(2) * k3 + k4);
  if (!f.inside(next)) return StreamlineStatus::kLeftDomain;
  p = next;
  return StreamlineStatus::kOk;
}

/// The step of arc length `h` once a single step folded or was unstable: n = 2, 4, ...,
/// kRk4MaxSubsteps equal substeps, the first n at which none folds or is unstable (at the
/// last n only folds count: the finest cut is taken as it is). A fold at every n is a
/// critical point: the direction reverses within h / kRk4MaxSubsteps.
template <class F>
[[nodiscard]] inline StreamlineStatus rk4_refined(const F& f, typename F::vec& p, typename F::real h,
                                                  long* evals = nullptr) {
  using R = typename F::real;
  for (int n = 2; n <= kRk4MaxSubsteps; n *= 2) {
    typename F::vec q = p;
    StreamlineStatus s = StreamlineStatus::kOk;
    bool folded = false;
    const bool check_stable = n < kRk4MaxSubsteps;
    for (int i = 0; i < n && s == StreamlineStatus::kOk; ++i) {
      s = rk4_single(f, q, h / R(n), evals, folded, check_stable);
    }
    if (s == StreamlineStatus::kOk) {
      p = q;
      return s;
    }
    if (!folded) return s;  // a substep's own end: the domain, a slow or non-finite field
  }
  return StreamlineStatus::kCriticalPoint;
}

}  // namespace detail

/// One classic fourth-order Runge-Kutta step of arc length `h` (voxels; negative for
/// backward integration) along the unit direction field. On failure `p` is unchanged.
/// `evals`, when given, counts field evaluations.
///
/// Where the second stage turns against the first, the single step would fold the line
/// back on itself. That happens near a critical point, and also where the fixed step is
/// beyond RK4's stability bound (a stiff field: on v = (1, -k y) with k = 1000 on 64 voxels
/// the direction turns over 0.06 voxel, and a step of 0.5 folded across the attracting
/// line, ending lines as "critical points" at full speed). A step beyond the bound that
/// does not fold at once (h lambda a little above 2.785) would let the line drift off the
/// attracting line until it did: the stages' estimate of h rho (rk4_unstable) catches it
/// first. The step is then cut into 2, 4, ..., 64 substeps of the same total arc length,
/// so that the points of a line keep their spacing; only a fold at every cut ends the
/// line, as a critical point.
template <class F>
[[nodiscard]] inline StreamlineStatus rk4_step(const F& f, typename F::vec& p, typename F::real h,
                                               long* evals = nullptr) {
  bool folded = false;
  const StreamlineStatus s = detail::rk4_single(f, p, h, evals, folded);
  return folded ? detail::rk4_refined(f, p, h, evals) : s;
}

/// One RK4 step in each of kRk4Lanes lanes, stage by stage across the lanes: lane l does
/// exactly what rk4_step(f, p[l], h[l]) does, with the same arithmetic, so the same bits
/// and statuses, and writes that status to st[l]. A lane whose step fails keeps its point.
/// Every p[l] must be finite (an idle lane passes h = 0 and any finite point).
/// One RK4 step with trilinear sampling is latency-bound; interleaving eight lets the
/// out-of-order core overlap their loads (docs/performance.md).
template <class F>
inline void rk4_lanes_step(const F& f, typename F::vec (&p)[kRk4Lanes], const typename F::real (&h)[kRk4Lanes],
                           StreamlineStatus (&st)[kRk4Lanes]) {
  using V = typename F::vec;
  using R = typename F::real;
  constexpr int N = kRk4Lanes;
  constexpr auto ok = StreamlineStatus::kOk;
  V k1[N], k2[N], k3[N], k4[N];
  StreamlineStatus s1[N], s2[N], s3[N], s4[N];
  // A failed stage gives a zero direction, so that later stages sample at finite points;
  // its status decides the lane's outcome below, as rk4_step's early returns do.
  for (int l = 0; l < N; ++l) {
    s1[l] = f.direction(p[l], k1[l]);
    if (s1[l] != ok) k1[l] = V(R(0));
  }
  for (int l = 0; l < N; ++l) {
    s2[l] = f.direction(p[l] + R(0.5) * h[l] * k1[l], k2[l]);
    if (s2[l] != ok) k2[l] = V(R(0));
  }
  for (int l = 0; l < N; ++l) {
    s3[l] = f.direction(p[l] + R(0.5) * h[l] * k2[l], k3[l]);
    if (s3[l] != ok) k3[l] = V(R(0));
  }
  for (int l = 0; l < N; ++l) {
    s4[l] = f.direction(p[l] + h[l] * k3[l], k4[l]);
    if (s4[l] != ok) k4[l] = V(R(0));
  }
  for (int l = 0; l < N; ++l) {
    StreamlineStatus s = s1[l];
    if (s == ok) s = s2[l];
    // rk4_single's order: a stage's failure, then its fold, stage by stage. Folded: what
    // rk4_step does after its single step, for this lane alone.
    const bool folded =
        s == ok &&
        (glm::dot(k1[l], k2[l]) < R(kRk4FoldCos) ||
         (s3[l] == ok && (glm::dot(k1[l], k3[l]) < R(kRk4FoldCos) || detail::rk4_unstable(k1[l], k2[l], k3[l]) ||
                          (s4[l] == ok && glm::dot(k1[l], k4[l]) < R(kRk4FoldCos)))));
    if (folded) {
      st[l] = detail::rk4_refined(f, p[l], h[l]);
      continue;
    }
    if (s == ok) s = s3[l];
    if (s == ok) s = s4[l];
    if (s == ok) {
      const V next = p[l] + (h[l] / R(6)) * (k1[l] + R(2) * k2[l] + R(2) * k3[l] + k4[l]);
      if (f.inside(next)) {
        p[l] = next;
      } else {
        s = StreamlineStatus::kLeftDomain;
      }
    }
    st[l] = s;
  }
}

/// rk4_lanes_step for the sampled field, with the same results (defined in lanes.cpp).
/// On x86-64 CPUs with AVX2 (checked at run time) one register holds a coordinate of all
/// eight lanes; elsewhere, and for volumes of 2^31 / 3 voxels or more, it runs the
/// template above.
void rk4_lanes_step(const DirectionField& f, glm::vec3 (&p)[kRk4Lanes], const float (&h)[kRk4Lanes],
                    StreamlineStatus (&st)[kRk4Lanes]);

/// Error control of the Dormand-Prince 5(4) integrator. Units are voxels.
struct Dp54Options {
  double atol = 1e-6;   // absolute tolerance on position, voxels, > 0
  double rtol = 1e-6;   // relative tolerance on position (Hairer's scale), >= 0
  double h_min = 1e-4;  // smallest step, voxels, > 0; a step forced at h_min is accepted
  double h_max = 4.0;   // largest step, voxels, >= h_min
  double h_init = 0.5;  // first trial step, voxels
};

/// Adaptive Dormand-Prince 5(4) integration along the unit direction field with
/// first-same-as-last stages. Output points are hit exactly (a step is shortened to land
/// on the next one) rather than interpolated, so they carry the method's full fifth-order
/// accuracy. One instance per streamline.
template <class F>
class Dp54Stepper {
 public:
  using V = typename F::vec;
  using R = typename F::real;

  Dp54Stepper(const F& f, const Dp54Options& opt, int direction)
      : f_(f), opt_(opt), sign_(direction < 0 ? R(-1) : R(1)), h_(R(opt.h_init)) {}

  /// Starts at `p`; returns kOk or why no step can be taken there.
  StreamlineStatus start(const V& p) {
    p0_ = p;
    ++evals_;
    return f_.direction(p0_, k1_);
  }

  /// Takes one accepted step from the current point, of at most `h_cap` arc length.
  StreamlineStatus step(R h_cap) {
    const R h_free = h_;  // the controller's proposal, kept across a capped step
    for (;;) {
      const R h = std::min(h_, h_cap);
      V k[7];
      k[0] = k1_;
      static constexpr R a[6][6] = {{R(1) / 5},
                                    {R(3) / 40, R(9) / 40},
                                    {R(44) / 45, R(-56) / 15, R(32) / 9},
                                    {R(19372) / 6561, R(-25360) / 2187, R(64448) / 6561, R(-212) / 729},
                                    {R(9017) / 3168, R(-355) / 33, R(46732) / 5247, R(49) / 176, R(-5103) / 18656},
                                    {R(35) / 384, R(0), R(500) / 1113, R(125) / 192, R(-2187) / 6784, R(11) / 84}};
      static constexpr R e[7] = {R(71) / 57600,      R(0),        R(-71) / 16695, R(71) / 1920,
                                 R(-17253) / 339200, R(22) / 525, R(-1) / 40};
      StreamlineStatus st = StreamlineStatus::kOk;
      V p1 = p0_;
      for (int i = 1; i < 7 && st == StreamlineStatus::kOk; ++i) {
        V q = p0_;
        for (int j = 0; j < i; ++j) q += (sign_ * h * a[i - 1][j]) * k[j];
        if (i == 6) p1 = q;
        ++evals_;
        st = f_.direction(q, k[i]);
        if (st == StreamlineStatus::kOk && glm::dot(k[0], k[i]) < R(0) && h <= R(opt_.h_min)) {
          st = StreamlineStatus::kCriticalPoint;
        }
      }
      bool reject = st != StreamlineStatus::kOk;
      R err = R(0);
      if (!reject) {
        V ev(R(0));
        for (int i = 0; i < 7; ++i) ev += (sign_ * h * e[i]) * k[i];
        for (int c = 0; c < 3; ++c) {
          const R sc = R(opt_.atol) + R(opt_.rtol) * std::max(std::fabs(p0_[c]), std::fabs(p1[c]));
          err = std::max(err, std::fabs(ev[c]) / sc);
        }
        reject = err > R(1) || !f_.inside(p1);
      }
      if (reject && h > R(opt_.h_min)) {
        // Shrink: by the error estimate where there is one, by half at a boundary,
        // critical point or non-finite sample (to approach it closely).
        const R shrink = (st == StreamlineStatus::kOk && f_.inside(p1) && err > R(0))
                             ? std::clamp(R(0.9) * std::pow(err, R(-0.2)), R(0.2), R(0.9))
                             : R(0.5);
        h_ = std::max(R(opt_.h_min), h * shrink);
        continue;
      }
      if (st != StreamlineStatus::kOk) return st;
      if (!f_.inside(p1)) return StreamlineStatus::kLeftDomain;
      // Accepted (at h_min the error may exceed the tolerance: accepted anyway, so that
      // the integration ends).
      s0_ += h;
      p0_ = p1;
      k1_ = k[6];  // FSAL: the last stage is the derivative at the new point
      const R grow = err > R(0) ? std::clamp(R(0.9) * std::pow(err, R(-0.2)), R(0.2), R(5)) : R(5);
      h_ = std::clamp(h * grow, R(opt_.h_min), R(opt_.h_max));
      // A step shortened only by the cap says nothing against the free proposal.
      if (h == h_cap && h_cap < h_free && err <= R(1)) h_ = std::max(h_, h_free);
      return StreamlineStatus::kOk;
    }
  }

  [[nodiscard]] R arc_length() const { return s0_; }
  [[nodiscard]] const V& point() const { return p0_; }
  [[nodiscard]] long evaluations() const { return evals_; }

 private:
  const F& f_;
  Dp54Options opt_;
  R sign_;
  R h_;
  R s0_ = R(0);
  V p0_{}, k1_{};
  long evals_ = 0;
};

enum class Integrator : std::uint8_t { kRk4, kDp54 };

/// Options of a traced streamline. Units are voxels.
struct StreamlineOptions {
  float step_voxels = 0.5f;     // RK4 step and output spacing of arc length, voxels, (0, 4]
  float length_voxels = 10.0f;  // arc length to trace in each direction, voxels, >= 0
  int max_steps = 100000;       // hard cap on integrator steps per direction, >= 1
  Integrator integrator = Integrator::kRk4;
  Dp54Options dp54;  // used when integrator == kDp54
};

/// A traced streamline: points at equal arc-length spacing from the seed.
template <class V>
struct BasicStreamline {
  std::vector<V> points;  // points[0] is the seed
  StreamlineStatus status = StreamlineStatus::kOk;
  long evaluations = 0;  // field evaluations spent
};
using Streamline = BasicStreamline<glm::vec3>;

/// Traces from `seed` forward (direction +1) or backward (-1) for opt.length_voxels,
/// emitting points every opt.step_voxels of arc length. Never loops endlessly (max_steps)
/// and, from a finite seed, never emits a non-finite point (points[0] is the seed as given).
template <class F>
[[nodiscard]] BasicStreamline<typename F::vec> trace(const F& f, const typename F::vec& seed, int direction,
                                                     const StreamlineOptions& opt) {
  using V = typename F::vec;
  using R = typename F::real;
  BasicStreamline<V> line;
  line.points.push_back(seed);
  const R spacing = R(opt.step_voxels);
  const auto wanted = static_cast<long>(std::ceil(opt.length_voxels / opt.step_voxels - 1e-4f));
  if (opt.integrator == Integrator::kRk4) {
    const long steps = std::min<long>(wanted, opt.max_steps);
    V p = seed;
    const R h = direction < 0 ? -spacing : spacing;
    for (long n = 0; n < steps; ++n) {
      const StreamlineStatus s = rk4_step(f, p, h, &line.evaluations);
      if (s != StreamlineStatus::kOk) {
        line.status = s;
        return line;
      }
      line.points.push_back(p);
    }
    line.status = steps < wanted ? StreamlineStatus::kStepLimit : StreamlineStatus::kOk;
    return line;
  }
  Dp54Stepper<F> st(f, opt.dp54, direction);
  StreamlineStatus s = st.start(seed);
  long n_out = 1, steps = 0;
  while (s == StreamlineStatus::kOk && n_out <= wanted) {
    if (steps++ >= opt.max_steps) {
      s = StreamlineStatus::kStepLimit;
      break;
    }
    const R target = R(n_out) * spacing;
    s = st.step(target - st.arc_length());
    if (s != StreamlineStatus::kOk) break;
    // Landed on the output point (up to rounding of the accumulated arc length)?
    if (st.arc_length() >= target - R(1e-9) * spacing) {
      line.points.push_back(st.point());
      ++n_out;
    }
  }
  line.evaluations = st.evaluations();
  line.status = n_out > wanted ? StreamlineStatus::kOk : s;
  return line;
}

/// Float tracing through a sampled field (kept for callers of the skeleton).
[[nodiscard]] inline Streamline trace_streamline(const DirectionField& f, glm::vec3 seed, int direction,
                                                 const StreamlineOptions& opt) {
  return trace(f, seed, direction, opt);
}

}  // namespace vlic::flow
