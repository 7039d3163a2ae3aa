#include "vlic/flow/field.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace vlic::flow {

glm::dvec3 cavity_velocity(const glm::dvec3& p) {
  constexpr double pi = std::numbers::pi;
  constexpr double e = 0.5;  // strength of the secondary cell relative to the primary
  const double sx = std::sin(pi * p.x), cx = std::cos(pi * p.x);
  const double sy = std::sin(pi * p.y), cy = std::cos(pi * p.y);
  const double sz = std::sin(pi * p.z), cz = std::cos(pi * p.z);
  return {sx * cy, -cx * sy + e * sy * cz, -e * cy * sz};
}

std::optional<AnalyticField> analytic_field(std::string_view name) {
  if (name == "cavity") return AnalyticField{cavity_velocity};
  return std::nullopt;
}

std::vector<std::string> analytic_field_names() { return {"cavity"}; }

VectorVolume sample_field(const AnalyticField& f, Dims dims, const Placement& placement) {
  VectorVolume out(dims);
  tbb::parallel_for(tbb::blocked_range<int>(0, dims.z), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k != r.end(); ++k) {
      for (int j = 0; j < dims.y; ++j) {
        for (int i = 0; i < dims.x; ++i) {
          const glm::dvec3 p = placement.origin + (glm::dvec3(i, j, k) + 0.5) * placement.spacing;
          out.at(i, j, k) = glm::vec3(f(p));
        }
      }
    }
  });
  return out;
}

float max_speed(const VectorVolume& field) {
  const auto& v = field.values();
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, v.size()), 0.0f,
      [&](const tbb::blocked_range<std::size_t>& r, float m) {
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
          const glm::vec3& a = v[n];
          // Scale by the largest component first so that |v| neither overflows nor
          // underflows for magnitudes from 1e-30 to 1e30.
          const float c = std::max({std::abs(a.x), std::abs(a.y), std::abs(a.z)});
          if (!std::isfinite(c) || c == 0.0f) continue;
          const float s = c * glm::length(a / c);
          if (std::isfinite(s)) m = std::max(m, s);
        }
        return m;
      },
      [](float a, float b) { return std::max(a, b); });
}

}  // namespace vlic::flow
