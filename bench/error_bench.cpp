// Error against run time of the flow core: streamline position error of RK4 and
// DP5(4) on fields with known answers, and LIC error of the direct method and FastLIC
// against the LIC built from exact streamlines; and image error of both GL render
// methods against the CPU reference renderer. Writes docs/error-vs-runtime.md and the
// plots in docs/images/. Rerun: build/bin/vlic-bench-error --out docs
#include "plot.h"
#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/flow/sampler.h"
#include "vlic/flow/streamline.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"

#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <iostream>
#include <sstream>
#include <thread>

using namespace vlic;
using namespace vlic::flow;
using clk = std::chrono::steady_clock;

namespace {

double seconds(const std::function<void()>& f, int repeats) {
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = clk::now();
    f();
    t.push_back(std::chrono::duration<double>(clk::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Row {
  std::string method, param;
  double error = 0, evals = 0, micros = 0;
};

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// Table of rows with the observed order between consecutive rows of a method, taken
// against field evaluations (order p: error ~ evals^-p).
std::string table(const std::vector<Row>& rows, const char* err_name) {
  std::ostringstream os;
  os << "| method | parameter | " << err_name << " | field evaluations | wall time (µs) | observed order |\n";
  os << "|---|---|---:|---:|---:|---:|\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Row& r = rows[i];
    std::string order = "";
    if (i > 0 && rows[i - 1].method == r.method && r.error > 0 && rows[i - 1].error > 0 &&
        r.evals != rows[i - 1].evals) {
      order = fmt("%.2f", -std::log(r.error / rows[i - 1].error) / std::log(r.evals / rows[i - 1].evals));
    }
    os << "| " << r.method << " | " << r.param << " | " << fmt("%.3e", r.error) << " | "
       << fmt("%.0f", r.evals) << " | " << fmt("%.1f", r.micros) << " | " << order << " |\n";
  }
  return os.str();
}

std::vector<bench::Series> series_of(const std::vector<Row>& rows, bool x_is_time) {
  std::vector<bench::Series> out;
  std::string last;
  for (const Row& r : rows) {
    if (r.method != last) {
      out.push_back({});
      out.back().rgb = bench::kPalette[(out.size() - 1) % bench::kPalette.size()];
      last = r.method;
    }
    out.back().x.push_back(x_is_time ? r.micros : r.evals);
    out.back().y.push_back(std::max(r.error, 1e-16));
  }
  return out;
}

std::string legend(const std::vector<Row>& rows) {
  std::string s, last;
  std::size_t k = 0;
  for (const Row& r : rows) {
    if (r.method == last) continue;
    s += (s.empty() ? "" : ", ") + std::string(bench::palette_name(k++)) + ": " + r.method;
    last = r.method;
  }
  return s;
}

// ---- streamline studies ---------------------------------------------------------------

template <class Exact>
std::vector<Row> streamline_study(const AnalyticDirectionField& f, const glm::dvec3& seed, double S,
                                  Exact&& error_of) {
  std::vector<Row> rows;
  for (const double h : {4.0, 2.0, 1.0, 0.5, 0.25, 0.125}) {
    StreamlineOptions o;
    o.step_voxels = static_cast<float>(h);
    o.length_voxels = static_cast<float>(S);
    BasicStreamline<glm::dvec3> line;
    const double t = seconds([&] { line = trace(f, seed, +1, o); }, 5);
    rows.push_back({"RK4", "h = " + fmt("%g", h), error_of(line), double(line.evaluations), t * 1e6});
  }
  for (const double tol : {1e-3, 1e-5, 1e-7, 1e-9, 1e-11}) {
    StreamlineOptions o;
    o.integrator = Integrator::kDp54;
    o.step_voxels = static_cast<float>(S);  // one output point: the controller picks the steps
    o.length_voxels = static_cast<float>(S);
    o.dp54.atol = o.dp54.rtol = tol;
    o.dp54.h_max = 64;
    o.dp54.h_init = 1.0;
    BasicStreamline<glm::dvec3> line;
    const double t = seconds([&] { line = trace(f, seed, +1, o); }, 5);
    rows.push_back({"DP5(4)", "tol = " + fmt("%g", tol), error_of(line), double(line.evaluations), t * 1e6});
  }
  return rows;
}

// ---- LIC study ------------------------------------------------------------------------

// LIC of `noise` with exact circular streamlines of the rotation about (c, c) at points
// i * h of arc length, i = -n..n, truncated where the circle leaves the domain (like the
// integrators): the reference.
ScalarVolume exact_rotation_lic(const ScalarVolume& noise, double h, int n) {
  const Dims d = noise.dims();
  const double c = (d.x - 1) / 2.0;
  ScalarVolume out(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = i - c, y = j - c, r = std::hypot(x, y), th = std::atan2(y, x);
        double sum = noise.at(i, j, k);
        int count = 1;
        for (const int sign : {1, -1}) {
          for (int s = 1; s <= n; ++s) {
            const double a = th + sign * s * h / std::max(r, 1e-12);
            const glm::vec3 p(float(c + r * std::cos(a)), float(c + r * std::sin(a)), float(k));
            if (p.x < -0.5f || p.y < -0.5f || p.x > d.x - 0.5f || p.y > d.y - 0.5f) break;
            sum += sample_trilinear(noise, p);
            ++count;
          }
        }
        out.at(i, j, k) = float(sum / count);
      }
  return out;
}

// ---- rendering ---------------------------------------------------------------------------

// Image error of slicing and ray casting against the CPU reference (double precision,
// 0.02-voxel steps) at several slice / sample spacings, against the GL frame time.
void render_study(std::ostringstream& md, const std::string& out_dir) {
  md << "## Rendering: both GL methods against the CPU reference\n\n";
  std::unique_ptr<renderer::EglContext> ctx;
  try {
    ctx = std::make_unique<renderer::EglContext>();
  } catch (const renderer::RendererError& e) {
    md << "Skipped: no EGL display (" << e.what() << ").\n\n";
    return;
  }
  const scene::Bundle b = scene::bake(scene::parse_scene(
      R"({"name":"err","resolution":[96,96,96],"lic":{"method":"fast","length_voxels":8}})"));
  renderer::VolumeRenderer r(*ctx);
  const renderer::GpuVolume vol = r.upload(b.lic8, b.placement);
  renderer::ViewState v;
  v.width = 320;
  v.height = 200;
  const auto t0 = clk::now();
  const renderer::ImageF ref = renderer::render_reference(b.lic8, b.placement, v, {}, {0.02});
  const double ref_s = std::chrono::duration<double>(clk::now() - t0).count();
  md << "The 96³ `cavity` LIC (FastLIC, L = 8), default table and camera, " << v.width << "×" << v.height
     << "; GL: " << ctx->info().renderer << ". The reference ray casts every pixel centre in double "
     << "precision with 0.02-voxel steps (" << fmt("%.1f", ref_s) << " s on all threads). Errors over RGB in "
     << "units of full scale; frame time is the median of 9 frames including the read-back. The 8-bit "
     << "output alone limits the RMSE to about 0.0011 (PSNR 59 dB).\n\n"
     << "| method | spacing (voxels) | RMSE | PSNR (dB) | max | pixels off by > 8/255 | frame (ms) |\n"
     << "|---|---:|---:|---:|---:|---:|---:|\n";
  std::vector<Row> rows;
  for (const auto m : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    for (const float sp : {4.0f, 2.0f, 1.0f, 0.5f, 0.25f, 0.125f}) {
      v.method = m;
      v.slice_spacing_voxels = sp;
      renderer::Image img = r.render(vol, v);
      std::vector<double> t;
      for (int i = 0; i < 9; ++i) {
        const auto a = clk::now();
        img = r.render(vol, v);
        t.push_back(std::chrono::duration<double, std::milli>(clk::now() - a).count());
      }
      std::sort(t.begin(), t.end());
      const renderer::ImageError e = renderer::compare(img, ref);
      md << "| " << renderer::to_string(m) << " | " << fmt("%g", sp) << " | " << fmt("%.5f", e.rmse) << " | "
         << fmt("%.1f", e.psnr_db) << " | " << fmt("%.3f", e.max_abs) << " | " << fmt("%.2f%%", 100 * e.frac_over)
         << " | " << fmt("%.2f", t[4]) << " |\n";
      rows.push_back({renderer::to_string(m), fmt("%g", sp), e.rmse, 0, t[4] * 1000.0});
    }
  }
  bench::write_loglog_png(out_dir + "/images/error-render.png", series_of(rows, true));
  md << "\n![Image error against frame time](images/error-render.png)\n\n"
     << "Log-log: RMSE against frame time (µs); " << legend(rows)
     << ". Both methods converge to the reference as the spacing shrinks until the 8-bit output "
     << "and the 8-bit LIC value set the floor (on llvmpipe slicing filters the volume on the 8-bit "
     << "sampler, the ray caster on the float sampler and rounds the value to the table's entry).\n\n";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic error-against-run-time study"};
  std::string out_dir = "docs";
  app.add_option("--out", out_dir, "docs folder to write into")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  std::filesystem::create_directories(out_dir + "/images");  // the plots go there

  std::ostringstream md;
  md << "# Error against run time\n\n"
     << "Written by `build/bin/vlic-bench-error --out docs` (source `bench/error_bench.cpp`). "
     << "Wall times are medians of 5 runs on one core of this machine ("
     << std::thread::hardware_concurrency() << " hardware threads); errors are exact where a "
     << "closed form exists. Observed orders are slopes of error against field evaluations "
     << "(for RK4 at fixed step, error ~ h^4 ~ evals^-4).\n\n";

  // Rotation: exact circles.
  {
    const Dims d{64, 64, 64};
    const AnalyticDirectionField f(*analytic_field("rotation", {}, glm::dvec3(0), glm::dvec3(64)), d,
                                   {glm::dvec3(0), glm::dvec3(1)});
    const glm::dvec3 c = f.to_voxel(glm::dvec3(32));
    const double r0 = 20, S = 100;
    const auto rows = streamline_study(f, c + glm::dvec3(r0, 0, 0), S, [&](const BasicStreamline<glm::dvec3>& l) {
      const glm::dvec3 e = c + r0 * glm::dvec3(std::cos(S / r0), std::sin(S / r0), 0);
      return glm::length(l.points.back() - e);
    });
    md << "## Streamlines: rigid rotation (exact circles)\n\n"
       << "Radius 20 voxels, arc length 100 voxels; error = distance from the exact end point, voxels.\n\n"
       << table(rows, "position error (voxels)") << "\n";
    bench::write_loglog_png(out_dir + "/images/error-rotation.png", series_of(rows, false));
    md << "![error against field evaluations, rotation](images/error-rotation.png)\n\n"
       << "Log-log: error (" << bench::decades([&] { std::vector<double> v; for (auto& r : rows) v.push_back(std::max(r.error, 1e-16)); return v; }())
       << ") against field evaluations; " << legend(rows) << ".\n\n";
  }
  // Hill's vortex: the stream function is conserved.
  {
    const Dims d{64, 64, 64};
    const Placement pl{glm::dvec3(0), glm::dvec3(1.0 / 64)};
    const AnalyticDirectionField f(*analytic_field("hill"), d, pl);
    const glm::dvec3 seedw(0.62, 0.5, 0.45), c(0.5);
    const double a = 0.35, psi0 = hill_stream_function(seedw, c, a, 1.0);
    const auto rows = streamline_study(f, f.to_voxel(seedw), 80, [&](const BasicStreamline<glm::dvec3>& l) {
      return std::abs(hill_stream_function(f.to_world(l.points.back()), c, a, 1.0) - psi0) / std::abs(psi0);
    });
    md << "## Streamlines: Hill's spherical vortex (stream function invariant)\n\n"
       << "Seed inside the vortex, arc length 80 voxels of a 64³ grid; error = relative drift of the "
       << "Stokes stream function ψ, which is exactly constant along streamlines.\n\n"
       << table(rows, "relative ψ drift") << "\n";
    bench::write_loglog_png(out_dir + "/images/error-hill.png", series_of(rows, false));
    md << "![error against field evaluations, Hill](images/error-hill.png)\n\n" << legend(rows) << ".\n\n";
  }
  // ABC: reference DP5(4) at tolerance 1e-12.
  {
    const Dims d{64, 64, 64};
    const Placement pl{glm::dvec3(0), glm::dvec3(1.0 / 64)};
    const AnalyticDirectionField f(*analytic_field("abc"), d, pl);
    const glm::dvec3 seed = f.to_voxel(glm::dvec3(0.45, 0.52, 0.48));
    const double S = 25;
    StreamlineOptions ro;
    ro.integrator = Integrator::kDp54;
    ro.step_voxels = ro.length_voxels = float(S);
    ro.dp54.atol = ro.dp54.rtol = 1e-13;
    ro.dp54.h_max = 0.05;
    ro.max_steps = 10000000;
    const glm::dvec3 ref = trace(f, seed, +1, ro).points.back();
    const auto rows = streamline_study(f, seed, S, [&](const BasicStreamline<glm::dvec3>& l) {
      return glm::length(l.points.back() - ref);
    });
    md << "## Streamlines: ABC flow (reference: DP5(4), tolerance 1e-13, steps ≤ 0.05 voxel)\n\n"
       << "Arc length 25 voxels from near the centre of a 64³ grid over one period.\n\n"
       << table(rows, "position error (voxels)") << "\n";
    bench::write_loglog_png(out_dir + "/images/error-abc.png", series_of(rows, false));
    md << "![error against field evaluations, ABC](images/error-abc.png)\n\n" << legend(rows) << ".\n\n";
  }
  // LIC against exact streamlines of the rotation.
  {
    const Dims d{64, 64, 16};
    const Placement pl{glm::dvec3(0), glm::dvec3(1)};
    // Sampled rotation about the grid's centre line: trilinear interpolation of a linear
    // field is exact, so all error is integration (and FastLIC's deposit) error.
    const VectorVolume field = sample_field(
        *analytic_field("rotation", {}, glm::dvec3(0), glm::dvec3(64, 64, 16)), d, pl);
    const ScalarVolume noise = white_noise(d, 5);
    std::vector<Row> rows;
    const float L = 10.0f;
    for (const char* method : {"direct RK4", "FastLIC RK4", "direct DP5(4) tol 1e-6"}) {
      for (const float h : {2.0f, 1.0f, 0.5f, 0.25f}) {
        LicOptions o;
        o.length_voxels = L;
        o.step_voxels = h;
        if (std::string(method).find("DP5") != std::string::npos) {
          o.integrator = Integrator::kDp54;
          o.dp54.atol = o.dp54.rtol = 1e-6;
        }
        const bool fast = std::string(method).rfind("FastLIC", 0) == 0;
        const LicInput in{&field, &noise, nullptr, glm::vec3(1)};
        ScalarVolume lic;
        LicStats st;
        const double t = seconds([&] { lic = fast ? lic_fast(in, o, {}, &st) : lic_direct(in, o, {}, &st); }, 3);
        const int n = std::max(1, int(std::lround(L / h)));
        const ScalarVolume ref = exact_rotation_lic(noise, h, n);
        // RMS over voxels at radius 3..28 (away from the centre's critical line).
        double s2 = 0;
        long cnt = 0;
        const double c = (d.x - 1) / 2.0;
        for (int k = 0; k < d.z; ++k)
          for (int j = 0; j < d.y; ++j)
            for (int i = 0; i < d.x; ++i) {
              const double r = std::hypot(i - c, j - c);
              if (r < 3 || r > 28) continue;
              const double e = lic.at(i, j, k) - ref.at(i, j, k);
              s2 += e * e;
              ++cnt;
            }
        rows.push_back({method, "h = " + fmt("%g", h), std::sqrt(s2 / cnt), st.steps, t * 1e6});
      }
    }
    md << "## LIC: rotation field against the LIC of exact circles\n\n"
       << "64×64×16 voxels, L = 10 voxels, white noise; RMS difference (noise units, the noise is "
       << "uniform in [0, 1]) from the LIC whose sample points lie exactly on the circles at the "
       << "same arc-length spacing h, over voxels 3 to 28 voxels from the axis. The evaluations "
       << "column counts integrator steps; wall time is the whole LIC on all threads.\n\n"
       << table(rows, "RMS LIC error") << "\n";
    bench::write_loglog_png(out_dir + "/images/error-lic.png", series_of(rows, true));
    md << "![LIC error against wall time](images/error-lic.png)\n\n"
       << "Log-log: RMS error against wall time (µs); " << legend(rows)
       << ". FastLIC's error floor is its nearest-voxel deposit (values taken up to half a voxel "
       << "from the voxel centre), independent of h.\n\n";
  }
  render_study(md, out_dir);
  std::ofstream(out_dir + "/error-vs-runtime.md") << md.str();
  std::cout << "wrote " << out_dir << "/error-vs-runtime.md\n";
  return 0;
}
