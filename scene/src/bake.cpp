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

// The 8-bit LIC of b.lic inside b.mask, its window and histogram.
void quantize_lic(const SceneDesc& s, Bundle& b) {
  const flow::ByteVolume* m = b.mask ? &*b.mask : nullptr;
  // White noise gives a LIC close to a Gaussian; sparse noise a background and streaks.
  b.window = s.noise.kind == "sparse" ? flow::tail_window(b.lic, 0.999, m) : flow::contrast_window(b.lic, 2.5f, m);
  b.lic8 = flow::quantize(b.lic, b.window, m);
  b.histogram = flow::histogram(b.lic8);
}

// Bytes a slab bake holds whatever its slabs: the float LIC, the 8-bit LIC and the
// defined and VOI masks, a voxel each.
constexpr std::uint64_t kSlabWholeBytes = 4 + 1 + 2;
// And a voxel of its window: the field (3 floats) and the noise.
constexpr std::uint64_t kSlabWindowBytes = 12 + 4;

// "31.0 GiB", or "188.2 MiB" below a GiB.
std::string size_text(std::uint64_t b) {
  char buf[32];
  if (b < (std::uint64_t{1} << 30)) {
    std::snprintf(buf, sizeof buf, "%.1f MiB", static_cast<double>(b) / (1u << 20));
  } else {
    std::snprintf(buf, sizeof buf, "%.1f GiB", static_cast<double>(b) / (1u << 30));
  }
  return buf;
}

std::string dims_text(const flow::Dims& d) {
  return std::to_string(d.x) + "x" + std::to_string(d.y) + "x" + std::to_string(d.z);
}

// The LIC, mask and noise of a bake by slabs of `planes` planes (bakes_by_slabs(s)),
// into `b`: the same bits as the whole bake's. Pass 1 samples the field slab by slab for
// its largest speed and the masks; pass 2 samples each slab's window again, with its
// noise, and computes the slab's LIC planes, giving back the planes it is done with.
void lic_by_slabs(const SceneDesc& s, int planes, Bundle& b,
                  const std::function<void(std::string_view, double)>& report) {
  using clock = std::chrono::steady_clock;
  std::string why;
  const auto f = flow::analytic_field(s.field.name, s.field.params, s.box_min, s.box_max, &why);
  if (!f) throw SceneError("field: " + why);
  b.placement = s.placement();
  const flow::Dims d = s.resolution;
  const bool fast = s.lic.method == "fast";
  const int reach = flow::lic_reach_planes(s.lic.options, fast);
  double field_s = 0, noise_s = 0, lic_s = 0;
  auto timed = [](double& acc, auto&& fn) {
    const auto t0 = clock::now();
    fn();
    acc += std::chrono::duration<double>(clock::now() - t0).count();
  };

  flow::VectorVolume field = flow::VectorVolume::uncommitted(d);
  flow::ByteVolume defined = flow::ByteVolume::uncommitted(d);
  std::optional<flow::ByteVolume> range;
  if (!s.voi.scalar.empty()) range = flow::ByteVolume::uncommitted(d);
  float scale = 0.0f;
  report("field", 0.0);
  for (int k0 = 0; k0 < d.z; k0 += planes) {
    const int k1 = std::min(d.z, k0 + planes);
    timed(field_s, [&] {
      flow::sample_field_planes(*f, b.placement, k0, k1, field);
      flow::defined_mask_planes(field, std::nullopt, k0, k1, defined);
      if (range) flow::speed_mask_planes(field, s.voi.min, s.voi.max, k0, k1, *range);
      scale = std::max(scale, flow::max_speed_planes(field, k0, k1));
      field.release_planes(k0, k1);
    });
    report("field", static_cast<double>(k1) / d.z);
  }
  // The whole bake's masks: the speed range where the scene has a VOI, else the defined
  // voxels where some are not.
  std::optional<flow::ByteVolume> mask;
  if (range) {
    mask = std::move(range);
  } else if (flow::mask_count(defined) != defined.size()) {
    mask = defined;
  }
  if (mask && flow::mask_count(*mask) == 0) {
    throw SceneError(s.name + ": the volume of interest is empty (no defined voxel inside it)");
  }

  flow::ScalarVolume noise = flow::ScalarVolume::uncommitted(d);
  b.lic = flow::ScalarVolume(d);
  const glm::dvec3 inv = 1.0 / b.placement.spacing;
  const double m = std::max({inv.x, inv.y, inv.z});
  // The window's vectors are zeroed where the mask is 0 as it is filled (field_masked), so
  // that the LIC makes no masked copy of the whole field.
  const flow::LicInput in{&field, &noise, mask ? &*mask : nullptr, glm::vec3(inv / m), scale, true};
  int filled = 0, released = 0;  // planes [released, filled) of the window are held
  double lines = 0, steps = 0, hits = 0, counted = 0, fewest = -1;
  report("lic", 0.0);
  for (int k0 = 0; k0 < d.z; k0 += planes) {
    const int k1 = std::min(d.z, k0 + planes);
    const int lo = std::max(0, k0 - reach), hi = std::min(d.z, k1 + reach);
    field.release_planes(released, lo);
    noise.release_planes(released, lo);
    released = std::max(released, lo);
    const int from = std::max(filled, lo);
    if (hi > from) {
      timed(field_s, [&] {
        flow::sample_field_planes(*f, b.placement, from, hi, field);
        flow::defined_mask_planes(field, std::nullopt, from, hi, defined);  // zeroes the undefined
        if (mask) {
          const std::size_t plane = static_cast<std::size_t>(d.x) * d.y;
          for (std::size_t q = plane * from; q < plane * hi; ++q) {
            if (!mask->values()[q]) field.values()[q] = glm::vec3(0.0f);
          }
        }
      });
      timed(noise_s, [&] {
        if (s.noise.kind == "sparse") {
          flow::sparse_noise_planes(s.noise.seed, s.noise.density, s.noise.spot_radius, from, hi, noise);
        } else {
          flow::white_noise_planes(s.noise.seed, from, hi, noise);
        }
        if (s.noise.levels > 0) flow::reduce_levels_planes(s.noise.levels, from, hi, noise);
      });
      filled = hi;
    }
    flow::LicStats st;
    timed(lic_s, [&] { flow::lic_planes(in, s.lic.options, fast, k0, k1, b.lic, {}, &st); });
    // The whole LIC's statistics from the slabs': sums, the fewest hits over the slabs
    // with voxels to hit, the mean over all of those voxels.
    const std::size_t plane = static_cast<std::size_t>(d.x) * d.y;
    const double in_mask =
        mask ? static_cast<double>(std::count(mask->values().begin() + static_cast<std::ptrdiff_t>(plane * k0),
                                              mask->values().begin() + static_cast<std::ptrdiff_t>(plane * k1),
                                              std::uint8_t{1}))
             : static_cast<double>(plane * (k1 - k0));
    lines += st.streamlines;
    steps += st.steps;
    hits += static_cast<double>(std::llround(st.mean_hits * in_mask));  // a whole count
    counted += in_mask;
    if (in_mask > 0) fewest = fewest < 0 ? st.min_hits : std::min(fewest, st.min_hits);
    report("lic", static_cast<double>(k1) / d.z);
  }
  b.lic_stats.streamlines = lines;
  b.lic_stats.steps = steps;
  if (fast) {
    b.lic_stats.min_hits = fewest < 0 ? 0 : fewest;
    b.lic_stats.mean_hits = counted > 0 ? hits / counted : 0;
  }
  b.mask = std::move(mask);
  b.slab_planes = planes;
  b.timings.push_back({"field", field_s});
  b.timings.push_back({"noise", noise_s});
  b.timings.push_back({"lic", lic_s});
}

}  // namespace

bool bakes_by_slabs(const SceneDesc& s) {
  return s.field.kind != "vdb" && !s.time_surfaces;
}

std::uint64_t slab_bake_memory_bytes(const SceneDesc& s, int planes) {
  const flow::Dims d = s.resolution;
  const int reach = flow::lic_reach_planes(s.lic.options, s.lic.method == "fast");
  const std::uint64_t plane = static_cast<std::uint64_t>(d.x) * d.y;
  const std::uint64_t window = std::min<std::uint64_t>(d.z, static_cast<std::uint64_t>(planes) + 2 * reach);
  return static_cast<std::uint64_t>(d.count()) * kSlabWholeBytes + window * plane * kSlabWindowBytes;
}

std::uint64_t bake_memory_bytes(const SceneDesc& s) {
  std::uint64_t per_voxel = 12 + 4 + 4 + 1 + 2;
  if (s.field.kind == "vdb") per_voxel += 12;
  if (s.time_surfaces) per_voxel += 8;
  return static_cast<std::uint64_t>(s.resolution.count()) * per_voxel;
}

void check_bake_memory(const SceneDesc& s, std::uint64_t available) {
  const std::uint64_t need = bake_memory_bytes(s);
  if (need <= available) return;
  throw SceneError(s.name + ": the bake of " + dims_text(s.resolution) + " voxels needs about " + size_text(need) +
                   ", more than the " + size_text(available) +
                   " of memory this machine has available; lower \"resolution\"");
}

namespace {

// Planes per slab for a bake of `s` under `opt` (0: whole), or SceneError when nothing fits.
int plan_slabs(const SceneDesc& s, const BakeOptions& opt) {
  const int block = s.lic.method == "fast" ? s.lic.options.block_voxels : 1;
  auto on_blocks = [&](int p) { return std::min(s.resolution.z, (p + block - 1) / block * block); };
  if (opt.slab_planes > 0) {
    if (!bakes_by_slabs(s)) {
      throw SceneError(s.name + ": cannot bake by slabs (" + (s.time_surfaces ? "time surfaces" : "a VDB field") +
                       " need the whole field)");
    }
    return on_blocks(std::min(opt.slab_planes, s.resolution.z));
  }
  // A limit of the bake's own, but never more than the machine has.
  const std::uint64_t available = available_memory_bytes();
  const bool own = opt.memory_limit > 0 && (available == 0 || opt.memory_limit <= available);
  const std::uint64_t limit = own ? opt.memory_limit : available;
  if (limit == 0 || bake_memory_bytes(s) <= limit) return 0;
  const std::string of = s.name + ": the bake of " + dims_text(s.resolution) + " voxels";
  const std::string limit_text =
      size_text(limit) + (own ? " of its memory limit" : " of memory this machine has available");
  if (!bakes_by_slabs(s)) {
    throw SceneError(of + " needs about " + size_text(bake_memory_bytes(s)) + ", more than the " + limit_text +
                     ", and cannot go by slabs (" + (s.time_surfaces ? "time surfaces" : "a VDB field") +
                     " need the whole field); lower \"resolution\"");
  }
  // Without a limit of its own, slabs take at most three quarters of the available memory:
  // the rest is the libraries', the bundle write's and the machine's.
  const std::uint64_t slab_limit = own ? limit : limit / 4 * 3;
  int planes = 0;  // the most planes on FastLIC's blocks that fit
  for (int p = block; p <= s.resolution.z + block - 1; p += block) {
    if (slab_bake_memory_bytes(s, on_blocks(p)) > slab_limit) break;
    planes = on_blocks(p);
  }
  if (planes == 0) {
    throw SceneError(of + " needs about " + size_text(slab_bake_memory_bytes(s, block)) + " even by slabs of " +
                     std::to_string(block) + " plane" + (block > 1 ? "s" : "") + ", more than the " +
                     (own ? limit_text : size_text(slab_limit) + " (three quarters of the " + limit_text + ")") +
                     "; lower \"resolution\"");
  }
  return planes;
}

}  // namespace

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
  const int slab_planes = plan_slabs(s, opt);  // before any allocation
  if (slab_planes > 0) {
    lic_by_slabs(s, slab_planes, b, report);
    timed("quantize", [&] { quantize_lic(s, b); });
    if (field_out) *field_out = flow::VectorVolume();
    return b;
  }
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
  timed("quantize", [&] { quantize_lic(s, b); });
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
