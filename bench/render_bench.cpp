// Render and encode benchmark of the walking skeleton: frame time of the slicing renderer
// on the default scene at 640x400, PNG/JPEG encode times, and the bare reference slicer
// of shared/reference-bench (volbench) measured in the same run for a ratio.
// Writes a Markdown section to stdout; bench/run.sh puts it into docs/performance.md.
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"
#include "vlic/server/image_encode.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace vlic;
using clock_type = std::chrono::steady_clock;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

template <class F>
std::vector<double> time_ms(int warmup, int runs, F&& f) {
  for (int i = 0; i < warmup; ++i) f(i);
  std::vector<double> t;
  for (int i = 0; i < runs; ++i) {
    const auto t0 = clock_type::now();
    f(i);
    t.push_back(std::chrono::duration<double, std::milli>(clock_type::now() - t0).count());
  }
  return t;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown CPU";
}

// Runs the reference program and returns its fps_med, or NaN.
double run_volbench(const std::string& bin, int n, double* ms) {
  const std::string cmd = bin + " -N " + std::to_string(n) + " -m slice -lut dense 2>/dev/null";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return NAN;
  char buf[4096];
  double fps = NAN;
  while (std::fgets(buf, sizeof buf, p)) {
    const std::string s(buf);
    const auto a = s.find("fps_med=");
    const auto b = s.find("ms_med=");
    if (a != std::string::npos) fps = std::stod(s.substr(a + 8));
    if (b != std::string::npos && ms) *ms = std::stod(s.substr(b + 7));
  }
  ::pclose(p);
  return fps;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic render benchmark"};
  std::string scene_file = "scenes/cavity.json";
  std::string cache = "build/bundles";
  std::string volbench;
  int frames = 30;
  app.add_option("--scene", scene_file)->capture_default_str();
  app.add_option("--cache", cache)->capture_default_str();
  app.add_option("--frames", frames)->capture_default_str();
  app.add_option("--volbench", volbench, "path of the built shared/reference-bench/volbench");
  CLI11_PARSE(app, argc, argv);

  const scene::SceneDesc desc = scene::load_scene_file(scene_file);
  const scene::Bundle bundle = scene::load_or_bake(desc, cache);
  renderer::EglContext ctx;
  renderer::VolumeRenderer r(ctx);
  const renderer::GpuVolume vol = r.upload(bundle.lic8, bundle.placement);
  const auto d = bundle.lic8.dims();

  renderer::ViewState view;
  view.camera = {desc.view.eye, desc.view.target, desc.view.up, desc.view.fov_deg};
  const glm::dvec3 centre = desc.view.target;
  const double radius = glm::length(desc.view.eye - desc.view.target);
  // An orbit, so that every frame has a different slice set.
  auto orbit = [&](int i) {
    const double a = 0.7 + 2.0 * 3.14159265358979 * i / std::max(frames, 1);
    view.camera.eye = centre + radius * glm::dvec3(std::cos(a) * 0.8, 0.35, std::sin(a) * 0.8);
  };

  struct Row {
    std::string what;
    double ms;
  };
  std::vector<Row> rows;
  renderer::Image last;
  for (const float spacing : {1.0f, 1.651f}) {
    view.slice_spacing_voxels = spacing;
    const auto t = time_ms(3, frames, [&](int i) {
      orbit(i);
      last = r.render(vol, view);
    });
    char name[128];
    std::snprintf(name, sizeof name, "vlic slicing, slice spacing %.3g voxel%s", spacing,
                  spacing == 1.0f ? " (default)" : " (the reference's slice count)");
    rows.push_back({name, median(t)});
  }
  using server::encode_image;
  rows.push_back({"PNG encode, zlib level 1 (server default)",
                  median(time_ms(2, 15, [&](int) { (void)encode_image(last, protocol::ImageFormat::kPng, {90, 1}); }))});
  rows.push_back({"PNG encode, zlib level 6",
                  median(time_ms(2, 15, [&](int) { (void)encode_image(last, protocol::ImageFormat::kPng, {90, 6}); }))});
  rows.push_back({"JPEG encode, quality 90",
                  median(time_ms(2, 15, [&](int) { (void)encode_image(last, protocol::ImageFormat::kJpeg, {90, 1}); }))});

  double ref_ms = NAN;
  const double ref_fps = volbench.empty() ? NAN : run_volbench(volbench, d.x, &ref_ms);

  std::cout << "## Render and encode (`bench/run.sh`)\n\n";
  std::cout << "Machine: " << cpu_model() << ", " << std::thread::hardware_concurrency()
            << " hardware threads; GL: " << ctx.info().renderer << " (" << ctx.info().version
            << ", EGL " << ctx.info().platform << "). Scene `" << desc.name << "`, " << d.x << "x"
            << d.y << "x" << d.z << " voxels, 640x400, " << frames
            << " frames of an orbit, medians.\n\n";
  std::cout << "| what | median ms | fps |\n|---|---:|---:|\n";
  char buf[256];
  for (const auto& row : rows) {
    std::snprintf(buf, sizeof buf, "| %s | %.2f | %.1f |\n", row.what.c_str(), row.ms, 1000.0 / row.ms);
    std::cout << buf;
  }
  if (!std::isnan(ref_fps)) {
    std::snprintf(buf, sizeof buf, "| bare reference slicer (volbench -N %d -m slice -lut dense) | %.2f | %.1f |\n",
                  d.x, ref_ms, ref_fps);
    std::cout << buf;
    std::snprintf(buf, sizeof buf,
                  "\nRatio at equal slice count: vlic takes %.2fx the reference's frame time "
                  "(vlic's figure includes the read-back and row flip of every frame).\n",
                  rows[1].ms / ref_ms);
    std::cout << buf;
  }
  std::cout << "\n";
  return 0;
}
