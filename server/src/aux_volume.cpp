#include "vlic/server/aux_volume.h"

#include "vlic/flow/field.h"

#include <algorithm>
#include <cmath>

namespace vlic::server {

AuxVolume speed_volume(const flow::VectorVolume& field) {
  AuxVolume a;
  a.bytes = flow::ByteVolume(field.dims());
  const auto& v = field.values();
  auto speed = [](const glm::vec3& u) {
    // In double: a float |v|^2 could overflow for extreme but finite fields.
    const double s = std::hypot(double(u.x), double(u.y), double(u.z));
    return std::isfinite(s) ? s : 0.0;
  };
  a.scale = flow::max_speed(field);
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double t = a.scale > 0.0 ? speed(v[i]) / a.scale : 0.0;
    const auto b = static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(t, 0.0, 1.0)));
    a.bytes.values()[i] = b;
    ++a.histogram[b];
  }
  return a;
}

scene::TriangleMesh scene_surface(const scene::Bundle& bundle, const flow::VectorVolume& field) {
  if (bundle.mask) return scene::region_surface(*bundle.mask, bundle.placement);
  flow::ByteVolume still(field.dims());
  std::size_t n = 0;
  for (std::size_t i = 0; i < field.values().size(); ++i) {
    const glm::vec3& v = field.values()[i];
    if (v.x == 0.0f && v.y == 0.0f && v.z == 0.0f) {
      still.values()[i] = 1;
      ++n;
    }
  }
  if (n < 8) return {};
  return scene::region_surface(still, bundle.placement);
}

}  // namespace vlic::server
