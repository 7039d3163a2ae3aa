#include "vlic/renderer/view_state.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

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

Camera frame_box(const glm::dvec3& lo, const glm::dvec3& hi, const Camera& like, double aspect) {
  if (!(aspect > 0.0) || !std::isfinite(aspect)) aspect = 1.0;
  Camera c = like;
  const glm::dvec3 centre = 0.5 * (lo + hi);
  const double radius = std::max(0.5 * glm::length(hi - lo), 1e-9);
  glm::dvec3 dir = like.eye - like.target;
  const double len = glm::length(dir);
  if (!(len > 0.0) || !std::isfinite(len)) {
    const Camera standard;
    dir = standard.eye - standard.target;
  }
  dir = glm::normalize(dir);
  // The distance at which a sphere of this radius is tangent to the view cone: the whole
  // box is in view at any rotation, and the eye is outside it.
  double distance = 3.0 * radius;
  if (c.projection == Projection::kOrthographic) {
    c.ortho_height = 2.0 * radius / std::min(1.0, aspect);  // a portrait view: the width must hold it
  } else {
    const double half_y = 0.5 * glm::radians(std::clamp(c.fov_deg, 1e-3, 179.0));
    const double half_x = std::atan(std::tan(half_y) * aspect);
    distance = radius / std::sin(std::min(half_y, half_x));
  }
  c.target = centre;
  c.eye = centre + distance * dir;
  // An up parallel to the view direction makes no camera: take the axis least along it.
  const double up_len = glm::length(c.up);
  if (!(up_len > 0.0) || !std::isfinite(up_len) || std::abs(glm::dot(c.up / up_len, dir)) > 0.999) {
    const glm::dvec3 a = glm::abs(dir);
    c.up = a.y <= a.x && a.y <= a.z ? glm::dvec3(0, 1, 0) : a.z <= a.x ? glm::dvec3(0, 0, 1) : glm::dvec3(1, 0, 0);
  }
  return c;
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
    case RenderMethod::kSlicing:
      return "slicing";
    case RenderMethod::kRayCasting:
      return "raycast";
  }
  return "?";
}

}  // namespace vlic::renderer

namespace vlic::renderer {

namespace {
void check_bits(int bits) {
  if (bits < 1 || bits > 7) throw std::invalid_argument("animation bits must be in [1, 7]");
}
}  // namespace

Lut animation_table(const Lut& table, int bits, int frame) {
  check_bits(bits);
  const int segments = 1 << bits, width = 256 >> bits;
  const int k = ((frame % segments) + segments) % segments;
  Lut out{};
  for (int j = 0; j < segments; ++j) {
    const int from = ((j - k) % segments + segments) % segments;
    for (int i = 0; i < width; ++i) out[j * width + i] = table[from * width + i];
  }
  return out;
}

Lut make_animation_table(const Lut& base, int bits, AnimationStyle style) {
  check_bits(bits);
  const int segments = 1 << bits, width = 256 >> bits;
  Lut out{};
  for (int j = 0; j < segments; ++j) {
    // Hue j / segments at full saturation, as HSV with value 1.
    const double h = 6.0 * j / segments;
    const double f = h - std::floor(h);
    const double rgb[6][3] = {{1, f, 0}, {1 - f, 1, 0}, {0, 1, f}, {0, 1 - f, 1}, {f, 0, 1}, {1, 0, 1 - f}};
    const double* hue = rgb[static_cast<int>(std::floor(h)) % 6];
    for (int i = 0; i < width; ++i) {
      // The LIC value this entry stands for, and what the base table gives it.
      const int v = width > 1 ? static_cast<int>(std::lround(i * 255.0 / (width - 1))) : 255;
      const glm::u8vec4 b = base[static_cast<std::size_t>(std::max(v, 1))];
      glm::u8vec4& o = out[static_cast<std::size_t>(j * width + i)];
      if (style == AnimationStyle::kColour) {
        const double l = (b.r + b.g + b.b) / (3.0 * 255.0);
        for (int c = 0; c < 3; ++c) {
          o[c] = static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(l * (0.35 + 0.65 * hue[c]), 0.0, 1.0)));
        }
        o.a = b.a;
      } else {
        // The LA table: the first segment at the base opacity, the two before it (the
        // last segments, cyclically: the subsets the pulse has just left) at 1/2 and 1/4.
        const int behind = (segments - j) % segments;  // 0 for the first segment
        const double w = behind == 0 ? 1.0 : behind == 1 ? 0.5 : behind == 2 ? 0.25 : 0.0;
        o = b;
        o.a = static_cast<std::uint8_t>(std::lround(w * b.a));
      }
    }
  }
  return out;
}

}  // namespace vlic::renderer
