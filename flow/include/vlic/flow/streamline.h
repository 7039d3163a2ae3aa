// Streamline integration parameterised by arc length, in voxel units.
#pragma once

#include "vlic/flow/sampler.h"
#include "vlic/flow/volume.h"

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <cmath>
#include <cstdint>
#include <vector>

namespace vlic::flow {

/// Why a streamline ended. Integration outcomes are data: hot paths never throw.
enum class StreamlineStatus : std::uint8_t {
  kOk,              ///< reached the requested arc length
  kLeftDomain,      ///< the next step would leave the volume
  kCriticalPoint,   ///< speed below the threshold relative to the field's scale
  kNonFinite,       ///< the field gave NaN or infinity
  kStepLimit,       ///< hit the maximum number of steps
};

[[nodiscard]] const char* to_string(StreamlineStatus s);

/// The unit direction of a sampled field at voxel coordinates, with the checks that
/// make normalisation safe. Const methods are thread-safe.
class DirectionField {
 public:
  /// `critical_speed_rel`: a sample slower than this fraction of the field's largest
  /// speed counts as a critical point, in [0, 1).
  DirectionField(const VectorVolume& field, float field_scale, float critical_speed_rel = 1e-6f)
      : field_(&field), threshold_(field_scale * critical_speed_rel) {}

  [[nodiscard]] const Dims& dims() const { return field_->dims(); }

  /// True when `p` lies in the sampled domain [-0.5, n - 0.5] on every axis.
  [[nodiscard]] bool inside(glm::vec3 p) const {
    const Dims& d = field_->dims();
    return p.x >= -0.5f && p.y >= -0.5f && p.z >= -0.5f && p.x <= d.x - 0.5f &&
           p.y <= d.y - 0.5f && p.z <= d.z - 0.5f;
  }

  /// Unit direction of the field at `p`; kOk or the reason there is none.
  /// Scale-invariant: the same result for v, 1e-30 v and 1e30 v.
  [[nodiscard]] StreamlineStatus direction(glm::vec3 p, glm::vec3& dir) const {
    const glm::vec3 v = sample_trilinear(*field_, p);
    // Test each component: fmax would silently drop a NaN.
    if (!(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z))) {
      return StreamlineStatus::kNonFinite;
    }
    const float c = std::fmax(std::fabs(v.x), std::fmax(std::fabs(v.y), std::fabs(v.z)));
    const glm::vec3 u = c > 0.0f ? v / c : glm::vec3(0.0f);
    // |v| = c |u| with |u| in [1, sqrt 3]; compare without forming c |u| to avoid overflow.
    const float len_u = glm::length(u);
    if (c == 0.0f || c < threshold_ / len_u) return StreamlineStatus::kCriticalPoint;
    dir = u / len_u;
    return StreamlineStatus::kOk;
  }

 private:
  const VectorVolume* field_;  // not owned
  float threshold_;
};

/// One classic fourth-order Runge-Kutta step of arc length `h` (voxels, may be negative
/// for backward integration) along the unit direction field. On failure `p` is unchanged.
[[nodiscard]] inline StreamlineStatus rk4_step(const DirectionField& f, glm::vec3& p, float h) {
  glm::vec3 k1, k2, k3, k4;
  StreamlineStatus s;
  if ((s = f.direction(p, k1)) != StreamlineStatus::kOk) return s;
  if ((s = f.direction(p + 0.5f * h * k1, k2)) != StreamlineStatus::kOk) return s;
  // Keep the orientation of the first stage: near a critical point the trilinear field
  // can flip, and a flipped stage would fold the line back on itself.
  if (glm::dot(k1, k2) < 0.0f) return StreamlineStatus::kCriticalPoint;
  if ((s = f.direction(p + 0.5f * h * k2, k3)) != StreamlineStatus::kOk) return s;
  if ((s = f.direction(p + h * k3, k4)) != StreamlineStatus::kOk) return s;
  const glm::vec3 next = p + (h / 6.0f) * (k1 + 2.0f * k2 + 2.0f * k3 + k4);
  if (!f.inside(next)) return StreamlineStatus::kLeftDomain;
  p = next;
  return StreamlineStatus::kOk;
}

/// Options of a traced streamline. Units are voxels.
struct StreamlineOptions {
  float step_voxels = 0.5f;     // arc length per RK4 step, voxels, (0, 4]
  float length_voxels = 10.0f;  // arc length to trace in each direction, voxels, >= 0
  int max_steps = 100000;       // hard cap on steps per direction, >= 1
};

/// A traced streamline: points at equal arc-length spacing from the seed, forward.
struct Streamline {
  std::vector<glm::vec3> points;  // points[0] is the seed
  StreamlineStatus status = StreamlineStatus::kOk;
};

/// Traces from `seed` forward (direction +1) or backward (-1) for the given arc length.
[[nodiscard]] Streamline trace_streamline(const DirectionField& f, glm::vec3 seed, int direction,
                                          const StreamlineOptions& opt);

}  // namespace vlic::flow
