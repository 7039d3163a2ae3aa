#include "vlic/flow/voi.h"

#include "vlic/flow/internal/parallel.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace vlic::flow {

namespace {
using internal::for_each_index;

bool is_undefined(float x, double u) {
  return std::abs(static_cast<double>(x) - u) <= 1e-6 * std::abs(u);
}
}  // namespace

void speed_mask_planes(const VectorVolume& field, double lo, double hi, int k0, int k1, ByteVolume& out) {
  const std::size_t plane = static_cast<std::size_t>(field.dims().x) * field.dims().y;
  if (!(out.dims() == field.dims()) || k0 < 0 || k1 > field.dims().z || k0 > k1) {
    throw std::invalid_argument("speed_mask_planes: planes or volumes out of range");
  }
  for_each_index(plane * (k1 - k0), [&](std::size_t n) {
    const std::size_t i = plane * k0 + n;
    const glm::vec3 v = field.values()[i];
    if (!(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z))) {
      out.values()[i] = 0;
      return;
    }
    const double c = std::max({std::abs(double(v.x)), std::abs(double(v.y)), std::abs(double(v.z))});
    const double s = c > 0 ? c * glm::length(glm::dvec3(v) / c) : 0.0;
    out.values()[i] = s >= lo && s <= hi;
  });
}

ByteVolume speed_mask(const VectorVolume& field, double lo, double hi) {
  ByteVolume m(field.dims());
  speed_mask_planes(field, lo, hi, 0, field.dims().z, m);
  return m;
}

ByteVolume range_mask(const ScalarVolume& scalar, double lo, double hi) {
  ByteVolume m(scalar.dims());
  for_each_index(scalar.size(), [&](std::size_t i) {
    const double v = scalar.values()[i];
    m.values()[i] = std::isfinite(v) && v >= lo && v <= hi;
  });
  return m;
}

void defined_mask_planes(VectorVolume& field, std::optional<double> undefined_value, int k0, int k1, ByteVolume& out) {
  const std::size_t plane = static_cast<std::size_t>(field.dims().x) * field.dims().y;
  if (!(out.dims() == field.dims()) || k0 < 0 || k1 > field.dims().z || k0 > k1) {
    throw std::invalid_argument("defined_mask_planes: planes or volumes out of range");
  }
  for_each_index(plane * (k1 - k0), [&](std::size_t n) {
    const std::size_t i = plane * k0 + n;
    glm::vec3& v = field.values()[i];
    bool ok = std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
    if (ok && undefined_value) {
      ok = !is_undefined(v.x, *undefined_value) && !is_undefined(v.y, *undefined_value) &&
           !is_undefined(v.z, *undefined_value);
    }
    out.values()[i] = ok;
    if (!ok) v = glm::vec3(0.0f);
  });
}

ByteVolume defined_mask(VectorVolume& field, std::optional<double> undefined_value) {
  ByteVolume m(field.dims());
  defined_mask_planes(field, undefined_value, 0, field.dims().z, m);
  return m;
}

ByteVolume mask_and(const ByteVolume& a, const ByteVolume& b) {
  if (!(a.dims() == b.dims())) throw std::invalid_argument("mask_and: masks differ in size");
  ByteVolume m(a.dims());
  for_each_index(a.size(), [&](std::size_t i) { m.values()[i] = a.values()[i] && b.values()[i]; });
  return m;
}

std::size_t mask_count(const ByteVolume& m) {
  return static_cast<std::size_t>(
      std::count_if(m.values().begin(), m.values().end(), [](std::uint8_t v) { return v != 0; }));
}

}  // namespace vlic::flow
