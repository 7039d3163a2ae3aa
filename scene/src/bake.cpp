#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/flow/subset.h"
#include "vlic/flow/time_surface.h"
#include "vlic/flow/voi.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/field_source.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <stdexcept>

namespace vlic::scene {

namespace {

// Time surfaces, arrival time and subsets of the sampled field (paper §6): the scene's
// subset form, and with `compare` the other one too and how far the two agree.
TimeData bake_time_data(const TimeSurfacesDesc& d, const FieldSource& src, const std::string& name, bool compare,
                        const std::function<void(std::string_view, double)>& report, std::vector<StageTiming>& parts) {
  using clock = std::chrono::steady_clock;
  auto part = [&](const char* what, double done, auto&& fn) {
    const auto t0 = clock::now();
    fn();
    parts.push_back({std::string("time_surfaces.") + what, std::chrono::duration<double>(clock::now() - t0).count()});
    report("time_surfaces", done);
  };
  const flow::Dims dims = src.field.dims();
  const flow::Placement& placement = src.placement;
  TimeData t;
  t.bits = d.bits;
  t.simplify = d.simplify;
  try {
    const flow::VelocityField v = flow::sampled_velocity(src.field, placement);
    const flow::Box box = flow::domain_box(dims, placement);
    flow::TimeSurfaceOptions opt = d.options;
    if (opt.max_edge <= 0.0) {
      // The scene left it out: four voxels of the smallest spacing.
      opt.max_edge = 4.0 * std::min({placement.spacing.x, placement.spacing.y, placement.spacing.z});
    }
    const flow::SeedShape seed = d.seed_auto ? flow::seed_through(v, d.seed_point, box, d.seed_resolution) : d.seed;
    const bool closed = seed.closed();
    part("advect", 0.3, [&] { t.surfaces = flow::advect_time_surfaces(flow::seed_mesh(seed), v, box, opt, closed); });
    part("arrival_time", 0.6, [&] {
      // The sampled field's own overload: the same result as through `v`, 4-5 times faster.
      t.tau = flow::arrival_time(src.field, placement, seed, box, dims, placement,
                                 {opt.dt, opt.substeps, opt.steps * opt.dt});
    });
    flow::ByteVolume eulerian = flow::eulerian_subsets(t.tau, opt.dt, opt.steps);
    flow::ByteVolume lagrangian;
    if (d.lagrangian_subsets || compare) {
      part("lagrangian_subsets", compare ? 0.9 : 1.0,
           [&] { lagrangian = flow::lagrangian_subsets(t.surfaces, dims, placement, d.priority); });
    }
    if (compare) {
      part("compare_subsets", 1.0,
           [&] { t.agreement = flow::compare_subsets(lagrangian, eulerian, t.tau, v, opt.dt, placement); });
    }
    t.subsets = d.lagrangian_subsets ? std::move(lagrangian) : std::move(eulerian);
    t.lagrangian = d.lagrangian_subsets;
  } catch (const std::invalid_argument& e) {
    throw SceneError(name + ": time_surfaces: " + e.what());
  }
  return t;
}

}  // namespace

std::uint64_t bake_memory_bytes(const SceneDesc& s) {
  std::uint64_t per_voxel = 12 + 4 + 4 + 1 + 2;
  if (s.field.kind == "vdb") per_voxel += 12;
  if (s.time_surfaces) per_voxel += 8;
  return static_cast<std::uint64_t>(s.resolution.count()) * per_voxel;
}

void check_bake_memory(const SceneDesc& s, std::uint64_t available) {
  const std::uint64_t need = bake_memory_bytes(s);
  if (need <= available) return;
  auto gib = [](std::uint64_t b) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f GiB", static_cast<double>(b) / (1u << 30));
    return std::string(buf);
  };
  throw SceneError(s.name + ": the bake of " + std::to_string(s.resolution.x) + "x" + std::to_string(s.resolution.y) +
                   "x" + std::to_string(s.resolution.z) + " voxels needs about " + gib(need) + ", more than the " +
                   gib(available) + " of memory this machine has available; lower \"resolution\"");
}

std::uint64_t available_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  std::uint64_t kib = 0;
  std::string unit;
  while (in >> key >> kib >> unit) {
    if (key == "MemAvailable:") return kib * 1024;
  }
  return 0;
}

Bundle bake(const SceneDesc& s, const BakeProgress& progress, flow::VectorVolume* field_out, const BakeOptions& opt) {
  using clock = std::chrono::steady_clock;
  Bundle b;
  b.scene_name = s.name;
  b.hash = bake_hash(s);
  auto report = [&](std::string_view stage, double f) {
    if (progress) progress(stage, f);
  };
  auto timed = [&](const char* stage, auto&& fn) {
    report(stage, 0.0);
    const auto t0 = clock::now();
    fn();
    b.timings.push_back({stage, std::chrono::duration<double>(clock::now() - t0).count()});
    report(stage, 1.0);
  };

  try {
    flow::check_lic_options(s.lic.options);  // before any allocation
  } catch (const std::invalid_argument& e) {
    throw SceneError(s.name + ": " + e.what());
  }
  if (const std::uint64_t available = available_memory_bytes(); available > 0) check_bake_memory(s, available);
  FieldSource src;
  timed("field", [&] { src = load_field(s, /*with_scalar=*/false); });
  b.placement = src.placement;
  flow::ByteVolume defined = flow::defined_mask(src.field, std::nullopt);
  std::optional<flow::ByteVolume> mask;
  if (src.mask) mask = flow::mask_and(*src.mask, defined);
  if (!s.voi.scalar.empty()) {
    // VOI from a scalar range: the speed, or a scalar grid beside the field.
    const flow::ByteVolume r = src.voi_scalar ? flow::range_mask(*src.voi_scalar, s.voi.min, s.voi.max)
                                              : flow::speed_mask(src.field, s.voi.min, s.voi.max);
    mask = mask ? flow::mask_and(*mask, r) : r;
  }
  if (!mask && flow::mask_count(defined) != defined.size()) mask = std::move(defined);
  if (mask && flow::mask_count(*mask) == 0) {
    throw SceneError(s.name + ": the volume of interest is empty (no defined voxel inside it)");
  }

  flow::ScalarVolume noise;
  timed("noise", [&] {
    noise = s.noise.kind == "sparse"
                ? flow::sparse_noise(s.resolution, s.noise.seed, s.noise.density, s.noise.spot_radius)
                : flow::white_noise(s.resolution, s.noise.seed);
    if (s.noise.levels > 0) noise = flow::reduce_levels(noise, s.noise.levels);
  });
  timed("lic", [&] {
    const glm::dvec3 inv = 1.0 / b.placement.spacing;
    const double m = std::max({inv.x, inv.y, inv.z});
    const flow::LicInput in{&src.field, &noise, mask ? &*mask : nullptr, glm::vec3(inv / m)};
    auto prog = [&](double f) { report("lic", f); };
    b.lic = s.lic.method == "fast" ? flow::lic_fast(in, s.lic.options, prog, &b.lic_stats)
                                   : flow::lic_direct(in, s.lic.options, prog, &b.lic_stats);
  });
  b.mask = std::move(mask);
  timed("quantize", [&] {
    const flow::ByteVolume* m = b.mask ? &*b.mask : nullptr;
    // White noise gives a LIC close to a Gaussian; sparse noise a background and streaks.
    b.window = s.noise.kind == "sparse" ? flow::tail_window(b.lic, 0.999, m) : flow::contrast_window(b.lic, 2.5f, m);
    b.lic8 = flow::quantize(b.lic, b.window, m);
    b.histogram = flow::histogram(b.lic8);
  });
  if (s.time_surfaces) {
    // The outer stage's time includes its parts, which are listed after it as
    // "time_surfaces.<part>".
    std::vector<StageTiming> parts;
    timed("time_surfaces",
          [&] { b.time = bake_time_data(*s.time_surfaces, src, s.name, opt.compare_subsets, report, parts); });
    b.timings.insert(b.timings.end(), parts.begin(), parts.end());
  }
  if (field_out) *field_out = std::move(src.field);
  return b;
}

}  // namespace vlic::scene
