#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/flow/voi.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/bundle.h"

#include <algorithm>
#include <chrono>

namespace vlic::scene {

Bundle bake(const SceneDesc& s, const BakeProgress& progress) {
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
  FieldSource src;
  timed("field", [&] { src = load_field(s); });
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
    b.window = flow::contrast_window(b.lic, 2.5f, m);
    b.lic8 = flow::quantize(b.lic, b.window, m);
    b.histogram = flow::histogram(b.lic8);
  });
  return b;
}

}  // namespace vlic::scene
