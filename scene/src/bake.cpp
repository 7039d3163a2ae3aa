#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/scene/bundle.h"

#include <chrono>

namespace vlic::scene {

Bundle bake(const SceneDesc& s, const BakeProgress& progress) {
  using clock = std::chrono::steady_clock;
  Bundle b;
  b.scene_name = s.name;
  b.hash = bake_hash(s);
  b.placement = s.placement();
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

  const auto field_fn = flow::analytic_field(s.field.name);
  if (!field_fn) throw SceneError("field.name: unknown analytic field \"" + s.field.name + "\"");
  flow::VectorVolume field;
  flow::ScalarVolume noise;
  timed("field", [&] { field = flow::sample_field(*field_fn, s.resolution, b.placement); });
  timed("noise", [&] { noise = flow::white_noise(s.resolution, s.noise.seed); });
  timed("lic", [&] {
    b.lic = flow::lic_direct(field, noise, s.lic, [&](double f) { report("lic", f); });
  });
  timed("quantize", [&] {
    b.window = flow::contrast_window(b.lic);
    b.lic8 = flow::quantize(b.lic, b.window);
    b.histogram = flow::histogram(b.lic8);
  });
  return b;
}

}  // namespace vlic::scene
