#include "vlic/renderer/view_state.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::renderer {

Lut default_lut() {
  Lut lut{};
  for (int i = 0; i < 256; ++i) {
    // Luminance ramp from 48 to 208 (of 255): the quantisation puts the LIC's mean at
    // 128 and +-2.5 sigma at the ends, so the ramp covers the main histogram peak.
    const double t = std::clamp((i - 48) / 160.0, 0.0, 1.0);
    const auto l = [&](double tint) {
      return static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(t * tint, 0.0, 1.0)));
    };
    // Opacity per voxel length: 0.35 hides all but the first few voxels below the surface
    // (opaque look), slightly lower at the dark end so that dark gaps let depth through.
    const auto a = static_cast<std::uint8_t>(std::lround(255.0 * (0.20 + 0.15 * t)));
    lut[i] = {l(1.0), l(0.97), l(0.90), a};
  }
  // Value 0 means "outside the volume of interest" (flow::quantize with a mask).
  lut[0].a = 0;
  return lut;
}

Lut shift_lut(const Lut& lut, int shift) {
  const int s = ((shift % 255) + 255) % 255;
  if (s == 0) return lut;
  Lut out;
  out[0] = lut[0];
  for (int i = 1; i < 256; ++i) out[i] = lut[1 + ((i - 1 - s + 255) % 255)];
  return out;
}

CameraRay camera_ray(const Camera& cam, double aspect, double nx, double ny) {
  const glm::dvec3 f = glm::normalize(cam.target - cam.eye);
  const glm::dvec3 r = glm::normalize(glm::cross(f, cam.up));
  const glm::dvec3 u = glm::cross(r, f);
  if (cam.projection == Projection::kOrthographic) {
    const double hh = 0.5 * cam.ortho_height, hw = hh * aspect;
    return {cam.eye + nx * hw * r + ny * hh * u, f};
  }
  const double ty = std::tan(glm::radians(cam.fov_deg) * 0.5), tx = ty * aspect;
  return {cam.eye, glm::normalize(f + nx * tx * r + ny * ty * u)};
}

const char* to_string(RenderMethod m) {
  switch (m) {
    case RenderMethod::kSlicing: return "slicing";
    case RenderMethod::kRayCasting: return "raycast";
  }
  return "?";
}

}  // namespace vlic::renderer
