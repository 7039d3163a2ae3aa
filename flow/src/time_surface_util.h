// Private to flow: what the seed meshes (seed_mesh.cpp) and the advection, refinement and
// mesh checks (time_surface.cpp) share.
#pragma once

#include <glm/vec3.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>

namespace vlic::flow::internal {

using Tri = std::array<std::uint32_t, 3>;

inline bool finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
inline bool finite(double x) {
  return std::isfinite(x);
}

/// The key of the undirected edge a-b: the same either way round.
inline std::uint64_t edge_key(std::uint32_t a, std::uint32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | b;
}

[[noreturn]] inline void bad(const std::string& what) {
  throw std::invalid_argument(what);
}

}  // namespace vlic::flow::internal
