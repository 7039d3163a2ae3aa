// The bake by slabs (issue 21, part 2): its time and peak memory against the whole bake's,
// side by side, and the large bakes it makes possible. Every bake is a `vlic-server bake`
// process of its own, so that its peak RSS (wait4's ru_maxrss) is the bake's alone; its
// time is the sum of its bake stages as it logs them (the process start and the bundle's
// write left out). The slab runs must give the whole runs' bytes: their manifests (window,
// histogram, LIC statistics) are compared, all but the timings and the VDB file's digest
// (OpenVDB writes a UUID into each file). Prints a Markdown section; `--update FILE`
// puts it in FILE in place of the section of the same title.
//
//   vlic-bench-slabs [--sizes 256] [--rounds 3] [--big 512,1024] [--update docs/performance.md]
#include "timing.h"

#include <fmt/format.h>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace fs = std::filesystem;

namespace {

struct Run {
  double bake_s = 0;    // the sum of its bake stages
  double peak_mib = 0;  // the process's peak RSS
  int slab_planes = 0;  // 0: whole
  nlohmann::json manifest;
};

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// One `vlic-server bake SCENE --out DIR ARGS...`, its log into DIR.log.
Run bake(const fs::path& server, const fs::path& scene, const fs::path& dir, const std::vector<std::string>& args) {
  fs::remove_all(dir);
  const fs::path log = dir.string() + ".log";
  std::vector<std::string> words = {server.string(), "bake", scene.string(), "--out", dir.string()};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid = -1;
  const int err = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (err != 0) throw std::runtime_error("cannot start " + server.string());
  int status = 0;
  rusage ru{};
  while (::wait4(pid, &status, 0, &ru) < 0) {
  }
  const std::string text = read_text(log);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw std::runtime_error("the bake failed:\n" + text);
  Run r;
  r.peak_mib = static_cast<double>(ru.ru_maxrss) / 1024.0;  // KiB on Linux
  static const std::regex stage(R"(bake stage (field|noise|lic|quantize|time_surfaces): ([0-9.]+) s)");
  static const std::regex slabs(R"(baked by slabs of ([0-9]+) planes)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), stage); it != std::sregex_iterator(); ++it) {
    r.bake_s += std::stod((*it)[2]);
  }
  std::smatch m;
  if (std::regex_search(text, m, slabs)) r.slab_planes = std::stoi(m[1]);
  r.manifest = nlohmann::json::parse(read_text(dir / "manifest.json"));
  r.manifest.erase("timings");
  r.manifest.erase("files");  // sizes and digests of the files: the VDB file's holds a UUID
  fs::remove_all(dir);
  fs::remove(log);
  return r;
}

fs::path scene_file(const fs::path& dir, int n, const std::string& method) {
  const fs::path p = dir / fmt::format("slab-{}-{}.json", n, method);
  std::ofstream(p) << fmt::format(R"({{"name":"slab-{}-{}","resolution":[{},{},{}],"lic":{{"method":"{}"}}}})", n,
                                  method, n, n, n, method);
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic bake-by-slabs benchmark: time and peak memory against the whole bake, and large bakes"};
  std::vector<int> sizes = {256}, big;
  int rounds = 3;
  std::string update, server, work = "build/slab-bench";
  app.add_option("--sizes", sizes, "sides baked whole and by slabs of a quarter of the planes, side by side")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--rounds", rounds, "bakes of each way, alternating")->check(CLI::Range(1, 20))->capture_default_str();
  app.add_option("--big", big, "sides baked once each way the default memory limit decides (512, 1024: long)")
      ->delimiter(',');
  app.add_option("--server", server, "the vlic-server to run (default: beside this program)");
  app.add_option("--work", work, "folder for the scenes and bundles (emptied)")->capture_default_str();
  app.add_option("--update", update, "replace this section in FILE (docs/performance.md)");
  CLI11_PARSE(app, argc, argv);
  if (server.empty()) server = (fs::read_symlink("/proc/self/exe").parent_path() / "vlic-server").string();
  fs::create_directories(work);

  std::ostringstream side, large;
  // The section as measured so far, printed and (with --update) written after every row,
  // so that a long run stopped early keeps what it measured.
  auto write_section = [&](bool print) {
    std::ostringstream out;
    out << "## Bake by slabs (`vlic-bench-slabs`)\n\n"
        << fmt::format("Written by `vlic-bench-slabs` on this machine ({}, {} hardware threads), {} rounds. ",
                       vlic::bench::cpu_model(), std::thread::hardware_concurrency(), rounds)
        << "The cavity, L = 10, white noise, each bake a `vlic-server bake --out` process of its own: **bake s** is "
           "the sum of its logged stages (field, noise, LIC, quantisation; not the process start or the bundle's "
           "write), **peak RSS** the process's (`wait4`), the libraries' ~140 MiB and the bundle's write included. "
           "Side by side: whole against `--slab-planes` (a quarter of the planes, on FastLIC's blocks of 32), rounds "
           "alternating which goes first, medians; **same bytes**: every round's manifests agree (window, histogram, "
           "LIC statistics; not the timings, nor the VDB file's digest, which holds a UUID).\n\n"
        << "| size | method | whole bake s | by slabs s | slabs ÷ whole | planes a slab | whole peak RSS MiB | slabs "
           "peak RSS MiB | same bytes |\n|---|---|---:|---:|---:|---:|---:|---:|---|\n"
        << side.str();
    if (!large.str().empty()) {
      out << "\nLarge bakes, once each, whole or by slabs as the default memory limit decides (the available memory "
             "for the whole bake, three quarters of it for slabs):\n\n"
          << "| size | method | bake s | peak RSS MiB | how |\n|---|---|---:|---:|---|\n"
          << large.str();
    }
    const std::string section = out.str();
    if (print) std::cout << section;
    if (!update.empty()) {
      vlic::bench::replace_section(update, "## Bake by slabs (", section);
      std::fprintf(stderr, "vlic-bench-slabs: updated %s\n", update.c_str());
    }
  };
  for (const int n : sizes) {
    for (const std::string method : {"direct", "fast"}) {
      const fs::path scene = scene_file(work, n, method);
      const int planes = std::max(32, n / 4 / 32 * 32);  // on FastLIC's blocks of 32
      std::vector<double> t[2], rss[2];
      Run last[2];
      bool same = true;
      for (int r = 0; r < rounds; ++r) {
        for (const int way : {r % 2, 1 - r % 2}) {  // 0: whole, 1: slabs; the first way alternates
          last[way] = bake(server, scene, fs::path(work) / "bundle",
                           way == 0 ? std::vector<std::string>{}
                                    : std::vector<std::string>{"--slab-planes", std::to_string(planes)});
          t[way].push_back(last[way].bake_s);
          rss[way].push_back(last[way].peak_mib);
          std::fprintf(stderr, "vlic-bench-slabs: %d^3 %s %s %.2f s %.0f MiB\n", n, method.c_str(),
                       way ? "slabs" : "whole", last[way].bake_s, last[way].peak_mib);
        }
        same = same && last[0].manifest == last[1].manifest;
      }
      side << fmt::format("| {}³ | {} | {:.2f} | {:.2f} | {:.3f} | {} | {:.0f} | {:.0f} | {} |\n", n, method,
                          vlic::bench::median(t[0]), vlic::bench::median(t[1]),
                          vlic::bench::median(t[1]) / vlic::bench::median(t[0]), last[1].slab_planes,
                          vlic::bench::median(rss[0]), vlic::bench::median(rss[1]), same ? "yes" : "**no**");
      write_section(false);
    }
  }
  for (const int n : big) {
    for (const std::string method : {"fast", "direct"}) {
      const Run r = bake(server, scene_file(work, n, method), fs::path(work) / "bundle", {});
      std::fprintf(stderr, "vlic-bench-slabs: %d^3 %s %.1f s %.0f MiB\n", n, method.c_str(), r.bake_s, r.peak_mib);
      large << fmt::format("| {}³ | {} | {:.1f} | {:.0f} | {} |\n", n, method, r.bake_s, r.peak_mib,
                           r.slab_planes > 0 ? fmt::format("slabs of {} planes", r.slab_planes) : "whole");
      write_section(false);
    }
  }

  write_section(true);
  return 0;
}
