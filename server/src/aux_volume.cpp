#include "vlic/server/aux_volume.h"

#include "vlic/flow/field.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vlic::server {

namespace {

// The byte of `x` on [lo, hi] (0 for a non-finite x or an empty range).
std::uint8_t quantise(double x, double lo, double hi) {
  if (!(std::isfinite(x) && hi > lo)) return 0;
  return static_cast<std::uint8_t>(std::lround(255.0 * std::clamp((x - lo) / (hi - lo), 0.0, 1.0)));
}

}  // namespace

AuxVolume speed_volume(const flow::VectorVolume& field) {
  AuxVolume a;
  a.bytes = flow::ByteVolume(field.dims());
  const auto& v = field.values();
  a.hi = flow::max_speed(field);
  for (std::size_t i = 0; i < v.size(); ++i) {
    // In double: a float |v|^2 could overflow for extreme but finite fields.
    const double s = std::hypot(double(v[i].x), double(v[i].y), double(v[i].z));
    if (!std::isfinite(s)) ++a.undefined;
    const std::uint8_t b = quantise(s, a.lo, a.hi);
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
  auto counted = [&](std::size_t i) { return std::isfinite(v[i]); };
  a.lo = std::numeric_limits<double>::infinity();
  a.hi = -a.lo;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!counted(i)) continue;
    a.lo = std::min(a.lo, double(v[i]));
    a.hi = std::max(a.hi, double(v[i]));
  }
  if (a.lo > a.hi) a.lo = a.hi = 0.0;  // nothing counted
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) ++a.undefined;
    const std::uint8_t b = counted(i) ? quantise(v[i], a.lo, a.hi) : 0;
    a.bytes.values()[i] = b;
    ++a.histogram[b];
  }
  return a;
}

AuxVolume scene_aux_volume(const scene::SceneDesc& desc, const scene::FieldSource& source) {
  if (source.scalar) return scalar_volume(desc.field.scalar_grid, *source.scalar);
  return speed_volume(source.field);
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

}  // namespace vlic::server
