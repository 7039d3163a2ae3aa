// Speed of the LIC: Mvoxel/s of direct LIC and FastLIC at 128^3 and 256^3 with 1 and 2
// threads, and FastLIC's speed-up over the direct method at L = 5, 10, 20, 40 voxels, on
// the ABC field (RK4, h = 0.5 voxel), beside the bare reference program
// shared/reference-bench/licbench in the same run. Times are medians of --repeat runs.
// Prints a Markdown section.
#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/scene/bundle.h"

#include <tbb/global_control.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <string>
#include <vector>

using namespace vlic;
using namespace vlic::flow;
using clk = std::chrono::steady_clock;

namespace {

double run_seconds(const std::function<void()>& f) {
  const auto t0 = clk::now();
  f();
  return std::chrono::duration<double>(clk::now() - t0).count();
}

double median(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  return t.size() % 2 ? t[t.size() / 2] : 0.5 * (t[t.size() / 2 - 1] + t[t.size() / 2]);
}

// Median wall time of `repeat` runs of f.
double median_seconds(int repeat, const std::function<void()>& f) {
  std::vector<double> t;
  for (int r = 0; r < repeat; ++r) t.push_back(run_seconds(f));
  return median(t);
}

// Runs licbench once (-what both) and reads its DIRECT and FAST time_s.
void reference_seconds(const std::string& bin, int n, int threads, double& direct, double& fast) {
  direct = fast = NAN;
  if (bin.empty()) return;
  const std::string cmd =
      bin + " -N " + std::to_string(n) + " -what both -T " + std::to_string(threads) + " 2>/dev/null";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) {
    const std::string s(buf);
    const auto a = s.find("time_s=");
    if (a == std::string::npos) continue;
    if (s.rfind("DIRECT ", 0) == 0) direct = std::stod(s.substr(a + 7));
    if (s.rfind("FAST ", 0) == 0) fast = std::stod(s.substr(a + 7));
  }
  ::pclose(p);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic LIC speed benchmark"};
  std::string licbench;
  bool quick = false;
  int repeat = 3;
  app.add_option("--licbench", licbench, "path of the built shared/reference-bench/licbench");
  app.add_flag("--quick", quick, "128^3 only");
  app.add_option("--repeat", repeat, "runs per figure; the median is printed")->check(CLI::Range(1, 99));
  LicOptions base;
  std::vector<std::string> only;
  app.add_option("--extension", base.extension, "FastLIC: streamline extension, in units of L")->capture_default_str();
  app.add_option("--block", base.block_voxels, "FastLIC: block side, voxels")->capture_default_str();
  app.add_option("--deposit", base.deposit, "FastLIC: deposit (nearest or gradient; the table below has both)")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, FastDeposit>{{"nearest", FastDeposit::kNearest}, {"gradient", FastDeposit::kGradient}}))
      ->capture_default_str();
  app.add_option("--case", only, "run only these cases, N,L,THREADS (repeatable); no bake, no reference");
  CLI11_PARSE(app, argc, argv);

  std::printf("## LIC speed (`bench/run.sh`, program `vlic-bench-lic`)\n\n");
  std::printf(
      "ABC field sampled on N³, white noise, RK4 with h = 0.5 voxel, FastLIC with its default (gradient) "
      "deposit; times are medians of %d runs "
      "(the LIC is deterministic; a run is seconds long), direct and FastLIC runs alternating; "
      "Mvoxel/s = N³ / wall time; steps: RK4 steps per voxel (4 field samples each), counted, so "
      "the same on every machine; speed-up: the median of the per-pair time ratios.\n\n",
      repeat);
  std::printf(
      "| N | L | threads | direct (s) | direct Mvox/s | FastLIC (s) | FastLIC Mvox/s | FastLIC hits/voxel | direct "
      "steps/voxel | FastLIC steps/voxel | step ratio | speed-up |\n");
  std::printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  struct Case {
    int n;
    float L;
    int threads;
  };
  std::vector<Case> cases = {{128, 10, 1}, {128, 10, 2}, {128, 5, 2}, {128, 20, 2}, {128, 40, 2}};
  if (!quick) {
    cases.push_back({256, 10, 1});
    cases.push_back({256, 10, 2});
  }
  if (!only.empty()) {
    cases.clear();
    for (const auto& c : only) {
      Case k{};
      if (std::sscanf(c.c_str(), "%d,%f,%d", &k.n, &k.L, &k.threads) != 3) {
        std::fprintf(stderr, "--case must be N,L,THREADS\n");
        return 1;
      }
      cases.push_back(k);
    }
    quick = true;
  }
  double bake256 = NAN;
  for (const Case& c : cases) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, c.threads);
    const Dims d{c.n, c.n, c.n};
    const Placement pl{glm::dvec3(0), glm::dvec3(1.0 / c.n)};
    const VectorVolume f = sample_field(*analytic_field("abc"), d, pl);
    const ScalarVolume noise = white_noise(d, 1);
    LicOptions o = base;
    o.length_voxels = c.L;
    const LicInput in{&f, &noise, nullptr, glm::vec3(1)};
    LicStats sd, sf;
    // Direct and FastLIC runs alternate, so that a slow spell of a shared machine
    // falls on both; the speed-up is the median of the per-pair ratios.
    std::vector<double> tds, tfs, ratios;
    for (int r = 0; r < repeat; ++r) {
      tds.push_back(run_seconds([&] { (void)lic_direct(in, o, {}, &sd); }));
      tfs.push_back(run_seconds([&] { (void)lic_fast(in, o, {}, &sf); }));
      ratios.push_back(tds.back() / tfs.back());
    }
    const double td = median(tds), tf = median(tfs), speedup = median(ratios);
    const double mv = double(d.count()) / 1e6, voxels = double(d.count());
    std::printf("| %d | %.0f | %d | %.2f | %.2f | %.2f | %.2f | %.2f | %.1f | %.1f | %.1f× | %.1f× |\n", c.n, c.L,
                c.threads, td, mv / td, tf, mv / tf, sf.mean_hits, sd.steps / voxels, sf.steps / voxels,
                sd.steps / sf.steps, speedup);
    std::fflush(stdout);
  }
  if (!quick) {
    // The whole bake of a 256^3 scene with FastLIC at L = 10 on all threads.
    const auto s = scene::parse_scene(
        R"({"name":"b256","field":{"name":"abc"},"resolution":[256,256,256],"lic":{"method":"fast","length_voxels":10}})");
    bake256 = median_seconds(repeat, [&] { (void)scene::bake(s); });
    std::printf(
        "\nWhole bake of a 256³ ABC scene with FastLIC, L = 10, all threads (field, noise, LIC, "
        "quantisation; median of %d): **%.2f s**.\n",
        repeat, bake256);
  }
  if (!only.empty()) return 0;
  {
    // FastLIC's accuracy floor and what its knobs buy: RMS difference from the direct LIC in
    // units of the direct LIC's standard deviation, against the speed-up, at 128^3, L = 10,
    // all threads, for both deposits (FastDeposit). More hits per voxel average more
    // deposits (each up to half a voxel from the centre); a shorter extension traces
    // shorter lines.
    const int n = 128;
    const Dims d{n, n, n};
    const VectorVolume f = sample_field(*analytic_field("abc"), d, {glm::dvec3(0), glm::dvec3(1.0 / n)});
    const ScalarVolume noise = white_noise(d, 1);
    const LicInput in{&f, &noise, nullptr, glm::vec3(1)};
    LicOptions o = base;
    o.length_voxels = 10.0f;
    ScalarVolume direct;
    const double td = median_seconds(repeat, [&] { direct = lic_direct(in, o); });
    double mean = 0, var = 0;
    for (const float x : direct.values()) mean += x;
    mean /= double(direct.size());
    for (const float x : direct.values()) var += (x - mean) * (x - mean);
    const double sigma = std::sqrt(var / double(direct.size()));
    std::printf(
        "\n### FastLIC: error against speed-up\n\nABC on 128³, L = 10, h = 0.5, all threads; error: "
        "RMS difference from the direct LIC over all voxels, in units of the direct LIC's standard "
        "deviation (%.4f); speed-up: the direct method's median time (%.2f s) over FastLIC's "
        "median of %d. The aim of 0.15 σ at no less than 4× is ",
        sigma, td, repeat);
    struct Knob {
      FastDeposit deposit;
      int min_hits;
      float extension;
    };
    constexpr FastDeposit kN = FastDeposit::kNearest, kG = FastDeposit::kGradient;
    const std::vector<Knob> knobs = {Knob{kN, 1, 3.0f},  Knob{kN, 2, 3.0f}, Knob{kN, 4, 3.0f}, Knob{kN, 8, 3.0f},
                                     Knob{kN, 16, 3.0f}, Knob{kN, 1, 1.0f}, Knob{kN, 1, 8.0f}, Knob{kG, 1, 3.0f},
                                     Knob{kG, 2, 3.0f},  Knob{kG, 4, 3.0f}, Knob{kG, 8, 3.0f}, Knob{kG, 16, 3.0f},
                                     Knob{kG, 1, 1.0f},  Knob{kG, 1, 8.0f}};
    auto options = [&](const Knob& k) {
      LicOptions fo = o;
      fo.deposit = k.deposit;
      fo.min_hits = k.min_hits;
      fo.extension = k.extension;
      return fo;
    };
    // Times: the knobs interleaved, run by run, so that a slow spell of a shared machine
    // falls on all of them; then each knob's median.
    std::vector<std::vector<double>> times(knobs.size());
    for (int r = 0; r < repeat; ++r) {
      for (std::size_t q = 0; q < knobs.size(); ++q) {
        times[q].push_back(run_seconds([&] { (void)lic_fast(in, options(knobs[q])); }));
      }
    }
    std::string rows;
    bool met = false;
    for (std::size_t q = 0; q < knobs.size(); ++q) {
      const Knob& k = knobs[q];
      LicStats st;
      const ScalarVolume fast = lic_fast(in, options(k), {}, &st);
      const double tf = median(times[q]);
      double s2 = 0;
      for (std::size_t i = 0; i < fast.size(); ++i)
        s2 += double(fast.values()[i] - direct.values()[i]) * (fast.values()[i] - direct.values()[i]);
      const double err = std::sqrt(s2 / double(fast.size())) / sigma;
      met = met || (err <= 0.15 && td / tf >= 4.0);
      char b[256];
      std::snprintf(b, sizeof b, "| %s | %d | %g | %.2f | %.3f | %.2f | %.1f× |\n",
                    k.deposit == kN ? "nearest" : "gradient", k.min_hits, double(k.extension), st.mean_hits, err, tf,
                    td / tf);
      rows += b;
    }
    std::printf(
        "%s by any row. Deposits: `nearest`, the value at the streamline point, tent-weighted by "
        "its offset from the voxel centre (Stalling & Hege's); `gradient` (the default), that value "
        "moved to the centre to first order by the kernel mean of the noise gradient, weighted by "
        "1 / (1e-4 + offset³).\n\n"
        "| deposit | min_hits | extension (L) | hits/voxel | error (σ) | FastLIC (s) | speed-up |\n"
        "|---|---:|---:|---:|---:|---:|---:|\n%s",
        met ? "met" : "not met", rows.c_str());
  }
  const int rn = 128;
  double ref_direct, ref_fast;
  reference_seconds(licbench, rn, 2, ref_direct, ref_fast);
  if (!std::isnan(ref_direct)) {
    std::printf(
        "\nReference `licbench -N %d -what both -T 2` in the same run: direct %.2f s, simple "
        "FastLIC %.2f s (its L = 10, h = 0.5, ABC on a periodic grid).\n",
        rn, ref_direct, ref_fast);
  }
  std::printf("\n");
  return 0;
}
