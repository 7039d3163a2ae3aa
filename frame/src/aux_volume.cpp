#include "vlic/frame/aux_volume.h"

#include "vlic/flow/field.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

namespace vlic::frame {

namespace {

// The byte of `x` on `s` (0 for a non-finite x).
std::uint8_t quantise(double x, const AuxScale& s) {
  if (!std::isfinite(x)) return 0;
  const double t = s.hi > s.lo ? std::clamp((x - s.lo) / (s.hi - s.lo), 0.0, 1.0) : 0.0;
  return static_cast<std::uint8_t>(s.undefined_zero ? 1 + std::lround(254.0 * t) : std::lround(255.0 * t));
}

}  // namespace

AuxVolume speed_volume(const flow::VectorVolume& field) {
  AuxVolume a;
  a.bytes = flow::ByteVolume(field.dims());
  const auto& v = field.values();
  a.scale.hi = flow::max_speed(field);
  for (std::size_t i = 0; i < v.size(); ++i) {
    // In double: a float |v|^2 could overflow for extreme but finite fields.
    const double s = std::hypot(double(v[i].x), double(v[i].y), double(v[i].z));
    if (!std::isfinite(s)) ++a.undefined;  // speed 0: outside any range above 0
    const std::uint8_t b = quantise(s, a.scale);
    a.bytes.values()[i] = b;
    ++a.histogram[b];
  }
  return a;
}

AuxVolume scalar_volume(std::string name, const flow::ScalarVolume& scalar) {
  AuxVolume a;
  a.name = std::move(name);
  a.bytes = flow::ByteVolume(scalar.dims());
  const auto& v = scalar.values();
  a.scale.undefined_zero = true;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const float x : v) {
    if (!std::isfinite(x)) continue;
    lo = std::min(lo, double(x));
    hi = std::max(hi, double(x));
  }
  if (lo > hi) lo = hi = 0.0;  // nothing defined
  a.scale.lo = lo;
  a.scale.hi = hi;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) ++a.undefined;
    const std::uint8_t b = quantise(v[i], a.scale);
    a.bytes.values()[i] = b;
    ++a.histogram[b];
  }
  return a;
}

SceneScalar scene_scalar(const AuxVolume& a) {
  return {a.name, a.scale, std::vector<std::uint64_t>(a.histogram.begin(), a.histogram.end())};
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

renderer::GpuMesh upload_clip_volume(renderer::VolumeRenderer& r, const flow::TriMesh& mesh) {
  std::vector<glm::vec3> positions(mesh.positions.begin(), mesh.positions.end());
  std::vector<std::uint32_t> indices;
  indices.reserve(mesh.triangles.size() * 3);
  for (const auto& t : mesh.triangles) indices.insert(indices.end(), t.begin(), t.end());
  return r.upload_clip_mesh(positions, indices);
}

renderer::GpuVolume upload_scene_volume(renderer::VolumeRenderer& r, const scene::Bundle& b) {
  if (!b.time) return r.upload(b.lic8, b.placement);
  const scene::TimeData& t = *b.time;
  const double tau_max = std::max(1, t.surfaces.steps()) * t.surfaces.dt;
  // Packed, tau has 8 bits: subset borders within 1/255 of tau_max, a sixteenth of a step
  // at 16 steps; beyond 32 steps the separate 16-bit texture keeps them in place.
  if (!t.lagrangian && t.surfaces.steps() <= 32) {
    return r.upload_packed(b.lic8, b.placement, t.tau, tau_max, t.surfaces.dt);
  }
  renderer::GpuVolume v = r.upload(b.lic8, b.placement);
  r.upload_subsets(v, t.subsets);  // the scene's own (Lagrangian or Eulerian) subsets
  r.upload_arrival(v, t.tau, tau_max);
  return v;
}

scene::ClipVolume clip_volume_of(const scene::Bundle& bundle, const ClipVolumeKey& key) {
  if (!bundle.time) throw ViewError("clip_geometry: this scene has no time surfaces");
  const glm::dvec3 size = glm::dvec3(bundle.lic8.dims().vec()) * bundle.placement.spacing;
  return key.box ? scene::box_clip_volume(*bundle.time, key.first, bundle.placement, glm::length(size))
                 : scene::clip_volume(*bundle.time, key.first, key.width, glm::length(size));
}

}  // namespace vlic::frame
