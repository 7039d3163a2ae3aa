// What a scene costs to serve from its cached bundle: the host and GPU bytes a voxel and the
// time from load_scene to the first frame, with its extras (the vector field, the scalars'
// volumes, the surface) built at the load, as every load did before they waited, against
// built when a session first needs them (frame::LazyExtras), for the plain and the
// animated cavity at each size. Prints a Markdown section; `--update FILE` puts it in FILE
// in place of the section of the same title.
//
//   vlic-bench-load [--scenes DIR] [--cache DIR] [--sizes 256,512] [--rounds 3] [--update docs/performance.md]
#include "timing.h"
#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/render_service.h"
#include "vlic/frame/view_doc.h"
#include "vlic/scene/scene_desc.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace vlic;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::uint64_t sum(const std::vector<protocol::MemoryPart>& parts) {
  std::uint64_t n = 0;
  for (const auto& p : parts) n += p.bytes;
  return n;
}

std::string parts_text(const std::vector<protocol::MemoryPart>& parts, double voxels) {
  std::string out;
  for (const auto& p : parts) {
    out += fmt::format("{}{} {:.2f}", out.empty() ? "" : ", ", p.part, static_cast<double>(p.bytes) / voxels);
  }
  return out;
}

struct Load {
  double load_s = 0, frame_s = 0, extras_s = 0;  // extras_s: their build at first use (lazy only)
  std::vector<protocol::MemoryPart> host, gpu;
};

// One load of `desc`'s cached bundle and its first frame (the scene's own view, 640x400
// PNG), then, lazily loaded, the first use of its extras.
Load load_once(frame::RenderService& svc, const scene::SceneDesc& desc, const fs::path& cache, bool eager) {
  Load out;
  frame::PrepareOptions opt;
  opt.eager_extras = eager;
  const auto t0 = std::chrono::steady_clock::now();
  bool baked = false;
  std::shared_ptr<const frame::LoadedScene> s = frame::prepare_scene(desc, cache, {}, &baked, opt);
  out.load_s = seconds_since(t0);
  if (baked) throw std::runtime_error(desc.name + ": not cached: it baked again");
  const frame::EncodedFrame f = svc.render_now(frame::view_doc_job(s, protocol::ViewDoc{}, 4096));
  out.frame_s = seconds_since(t0) - out.load_s;
  out.host = frame::host_memory(*s);
  out.gpu = f.gpu_memory;
  if (!eager) {
    const auto t1 = std::chrono::steady_clock::now();
    (void)s->extras.get();
    out.extras_s = seconds_since(t1);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic scene load benchmark: memory a voxel and load_scene to first frame, extras at load or lazy"};
  std::string scenes_dir = "scenes", cache = "build/bundles", update;
  std::vector<int> sizes = {256, 512};
  int rounds = 3;
  app.add_option("--scenes", scenes_dir, "where cavity.json and cavity-animated.json are")->capture_default_str();
  app.add_option("--cache", cache, "bundle cache (baked there once, when missing)")->capture_default_str();
  app.add_option("--sizes", sizes, "volume sides")->delimiter(',')->capture_default_str();
  app.add_option("--rounds", rounds, "loads of each way, alternating")->check(CLI::Range(1, 20))->capture_default_str();
  app.add_option("--update", update, "replace this section in FILE (docs/performance.md)");
  CLI11_PARSE(app, argc, argv);
  spdlog::set_level(spdlog::level::warn);  // the loads' own lines would go into the section

  frame::RenderService svc({});
  const std::string gl = svc.gl_info().renderer;
  std::ostringstream rows, detail;
  for (const int n : sizes) {
    for (const char* file : {"cavity.json", "cavity-animated.json"}) {
      scene::SceneDesc desc = scene::load_scene_file(fs::path(scenes_dir) / file);
      desc.resolution = {n, n, n};
      desc.name = fmt::format("load-bench-{}-{}", desc.name, n);
      const double voxels = static_cast<double>(desc.resolution.count());
      // Baked (or found) once; the bake is not what this measures.
      const auto tb = std::chrono::steady_clock::now();
      bool baked = false;
      (void)frame::prepare_scene(desc, cache, {}, &baked, {});
      std::fprintf(stderr, "vlic-bench-load: %s %s in %.1f s\n", desc.name.c_str(), baked ? "baked" : "found",
                   seconds_since(tb));
      std::vector<double> load[2], frame[2], total[2], extras;
      Load last[2];
      for (int r = 0; r < rounds; ++r) {
        for (const int way : {r % 2, 1 - r % 2}) {  // 0: eager, 1: lazy; the first way alternates
          last[way] = load_once(svc, desc, cache, way == 0);
          load[way].push_back(last[way].load_s);
          frame[way].push_back(last[way].frame_s);
          total[way].push_back(last[way].load_s + last[way].frame_s);
          if (way == 1) extras.push_back(last[way].extras_s);
        }
      }
      const bool animated = desc.time_surfaces.has_value();
      for (const int way : {0, 1}) {
        rows << fmt::format(
            "| {}³ | {} | {} | {:.2f} | {:.2f} | {:.3f} | {:.3f} | {:.3f} | {} |\n", n, animated ? "animated" : "plain",
            way == 0 ? "at the load (before)" : "lazy (after)", static_cast<double>(sum(last[way].host)) / voxels,
            static_cast<double>(sum(last[way].gpu)) / voxels, bench::median(load[way]), bench::median(frame[way]),
            bench::median(total[way]), way == 1 ? fmt::format("{:.3f}", bench::median(extras)) : std::string("–"));
        detail << fmt::format("- {}³ {}, {}: host {}; GPU {}.\n", n, animated ? "animated" : "plain",
                              way == 0 ? "extras at the load" : "lazy", parts_text(last[way].host, voxels),
                              parts_text(last[way].gpu, voxels));
      }
    }
  }

  std::ostringstream out;
  out << "## Scene memory and load time (`vlic-bench-load`)\n\n"
      << fmt::format("Written by `vlic-bench-load` on this machine ({}, GL {}), {} rounds. ", bench::cpu_model(), gl,
                     rounds)
      << "The default cavity (`scenes/cavity.json`, direct LIC) and the animated one (`scenes/cavity-animated.json`, "
         "16 time surfaces) at each size, from their cached bundles. Each round loads every scene both ways, "
         "alternating which goes first: its extras (the vector field, the scalars' 8-bit volumes for voi and "
         "fusion, the surface) built at the load, as every load did before, or left for the first session that "
         "draws one of them. **load** is `prepare_scene` (the `load_scene` work: the bundle's read, and the "
         "extras' where they are built); **first frame** is the scene's own view at 640×400, PNG, its upload "
         "included; medians over the rounds. Bytes a voxel as the first frame left them (host: "
         "`frame::host_memory`; GPU: the frame's `gpu_memory`); the extras' first use is their build "
         "(`LazyExtras::get`) after the lazy way's first frame: what the first session that needs them waits, once "
         "per scene, while the render service's builder thread builds them (the other frames go on). "
         "Both ways drop the float LIC at the load; the load before the extras waited also kept it, 4 bytes a "
         "voxel more than the first rows show.\n\n"
      << "| size | scene | extras built | host bytes/voxel | GPU bytes/voxel | load s | first frame s | load→first "
         "frame s | extras' first use s |\n"
      << "|---|---|---|---:|---:|---:|---:|---:|---:|\n"
      << rows.str() << "\nBy part, bytes a voxel:\n\n"
      << detail.str();
  const std::string section = out.str();
  std::cout << section;
  if (!update.empty()) {
    bench::replace_section(update, "## Scene memory and load time (", section);
    std::fprintf(stderr, "vlic-bench-load: updated %s\n", update.c_str());
  }
  return 0;
}
