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
#include "vlic/flow/subset.h"
#include "vlic/flow/time_surface.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/scene_desc.h"

#include <openvdb/openvdb.h>
#include <tbb/parallel_for.h>
#include <unistd.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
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
  bool fixed_step = false;  // an order is defined between consecutive fixed steps only
  double tol = 0;           // DP5(4): the tolerance asked for (0: none)
};

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// Where an observed order means something: errors in the asymptotic range, below
// `ceiling` (beyond it the method has not settled: a chaotic line goes elsewhere) and at
// least 10 times above `floor` (the round-off or interpolation floor, where the error stops
// falling with the step).
struct OrderRange {
  double floor = 0, ceiling = 0;
  std::map<std::string, double> floors;  // a method's own floor, where above `floor`
  [[nodiscard]] double floor_of(const std::string& method) const {
    const auto it = floors.find(method);
    return it == floors.end() ? floor : std::max(floor, it->second);
  }
  [[nodiscard]] bool holds(const std::string& method, double e) const {
    return e >= 10 * floor_of(method) && e <= ceiling;
  }
};

// Table of rows: the observed order between consecutive fixed-step rows of a method,
// taken against `evals_name` (order p: error ~ evals^-p), where both errors lie in
// `range`; and for DP5(4) rows the error achieved against the tolerance asked for.
std::string table(const std::vector<Row>& rows, const char* err_name, const char* evals_name, OrderRange range) {
  std::ostringstream os;
  const bool ratios = std::any_of(rows.begin(), rows.end(), [](const Row& r) { return r.tol > 0; });
  os << "| method | parameter | " << err_name << " | " << evals_name << " | wall time (µs) | observed order |"
     << (ratios ? " error / tolerance |" : "") << "\n";
  os << "|---|---|---:|---:|---:|---:|" << (ratios ? "---:|" : "") << "\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Row& r = rows[i];
    std::string order;
    if (i > 0 && r.fixed_step && rows[i - 1].method == r.method && range.holds(r.method, r.error) &&
        range.holds(r.method, rows[i - 1].error) && r.evals != rows[i - 1].evals) {
      order = fmt("%.2f", -std::log(r.error / rows[i - 1].error) / std::log(r.evals / rows[i - 1].evals));
    }
    const std::string ratio = r.tol > 0 ? fmt("%.3g", r.error / r.tol) : "";
    os << "| " << r.method << " | " << r.param << " | " << fmt("%.3e", r.error) << " | " << fmt("%.0f", r.evals)
       << " | " << fmt("%.1f", r.micros) << " | " << order << " |" << (ratios ? " " + ratio + " |" : "") << "\n";
  }
  return os.str();
}

// The range of the orders `table` prints for fixed-step method `method`, as "a–b" (or
// "none" when no pair lies in the range).
std::string order_span(const std::vector<Row>& rows, const std::string& method, OrderRange range) {
  double lo = 1e300, hi = -1e300;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const Row &a = rows[i - 1], &b = rows[i];
    if (b.method != method || a.method != method || !b.fixed_step || !range.holds(method, a.error) ||
        !range.holds(method, b.error) || a.evals == b.evals) {
      continue;
    }
    const double p = -std::log(b.error / a.error) / std::log(b.evals / a.evals);
    lo = std::min(lo, p);
    hi = std::max(hi, p);
  }
  return lo > hi ? std::string("none") : fmt("%.2f", lo) + "–" + fmt("%.2f", hi);
}

// The study's order range: `ceiling`, and per method as floor the larger of `round_off`
// and the smallest error of a fixed-step pair below the ceiling whose error fell by less
// than an order of 2 (halving the step stopped paying: a floor, not convergence).
OrderRange order_range(const std::vector<Row>& rows, double round_off, double ceiling) {
  OrderRange r{round_off, ceiling, {}};
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const Row &a = rows[i - 1], &b = rows[i];
    if (b.method != a.method || !b.fixed_step || a.error > ceiling || b.error > ceiling || a.evals == b.evals) {
      continue;
    }
    const double p = -std::log(std::max(b.error, 1e-300) / std::max(a.error, 1e-300)) / std::log(b.evals / a.evals);
    if (p < 2.0) r.floors[b.method] = std::max(r.floors[b.method], std::min(a.error, b.error));
  }
  return r;
}

// The sentence that says which orders a table prints for `rk4`, and what they were.
std::string order_note(const std::vector<Row>& rows, const std::string& rk4, OrderRange range) {
  return "Orders of " + rk4 + " are printed for errors from " + fmt("%.1e", 10 * range.floor_of(rk4)) +
         " (10 times its floor) to " + fmt("%.1e", range.ceiling) +
         "; its orders there: " + order_span(rows, rk4, range) + ".";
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

// `distance_error`: the error is a distance, comparable with DP5(4)'s position tolerance
// (its rows then give error / tolerance).
template <class Exact>
std::vector<Row> streamline_study(const AnalyticDirectionField& f, const glm::dvec3& seed, double S, Exact&& error_of,
                                  bool distance_error = true) {
  std::vector<Row> rows;
  for (const double h : {4.0, 2.0, 1.0, 0.5, 0.25, 0.125}) {
    StreamlineOptions o;
    o.step_voxels = static_cast<float>(h);
    o.length_voxels = static_cast<float>(S);
    BasicStreamline<glm::dvec3> line;
    const double t = seconds([&] { line = trace(f, seed, +1, o); }, 5);
    rows.push_back({"RK4", "h = " + fmt("%g", h), error_of(line), double(line.evaluations), t * 1e6, true, 0});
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
    rows.push_back({"DP5(4)", "tol = " + fmt("%g", tol), error_of(line), double(line.evaluations), t * 1e6, false,
                    distance_error ? tol : 0.0});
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

// ---- stiff and extreme fields -----------------------------------------------------------

// The sampled field in double precision: trilinear as sample_trilinear, the same
// critical-point threshold and voxel scale as the LIC's DirectionField. The reference's
// integrator runs on it at a tight tolerance, so what a row's error measures is its own
// integration (and FastLIC's deposit), not the field's sampling.
class DoubleSampledField {
 public:
  using vec = glm::dvec3;
  using real = double;
  DoubleSampledField(const VectorVolume& f, double threshold, glm::dvec3 scale)
      : f_(&f), threshold_(threshold), scale_(scale), anisotropic_(scale != glm::dvec3(scale.x)) {}
  [[nodiscard]] bool inside(const vec& p) const {
    const Dims& d = f_->dims();
    return p.x >= -0.5 && p.y >= -0.5 && p.z >= -0.5 && p.x <= d.x - 0.5 && p.y <= d.y - 0.5 && p.z <= d.z - 0.5;
  }
  [[nodiscard]] StreamlineStatus direction(const vec& p, vec& dir) const {
    const Dims& d = f_->dims();
    const double fx = std::clamp(p.x, 0.0, d.x - 1.0), fy = std::clamp(p.y, 0.0, d.y - 1.0),
                 fz = std::clamp(p.z, 0.0, d.z - 1.0);
    const int i0 = std::min(int(fx), d.x - 1), j0 = std::min(int(fy), d.y - 1), k0 = std::min(int(fz), d.z - 1);
    const int i1 = std::min(i0 + 1, d.x - 1), j1 = std::min(j0 + 1, d.y - 1), k1 = std::min(k0 + 1, d.z - 1);
    const double tx = fx - i0, ty = fy - j0, tz = fz - k0;
    auto at = [&](int i, int j, int k) { return glm::dvec3(f_->at(i, j, k)); };
    auto lerp = [](const glm::dvec3& a, const glm::dvec3& b, double t) { return a + (b - a) * t; };
    const glm::dvec3 v =
        lerp(lerp(lerp(at(i0, j0, k0), at(i1, j0, k0), tx), lerp(at(i0, j1, k0), at(i1, j1, k0), tx), ty),
             lerp(lerp(at(i0, j0, k1), at(i1, j0, k1), tx), lerp(at(i0, j1, k1), at(i1, j1, k1), tx), ty), tz);
    if (!anisotropic_) return detail::unit_direction(v, threshold_, dir);
    glm::dvec3 u;
    const StreamlineStatus s = detail::unit_direction(v, threshold_, u);
    if (s != StreamlineStatus::kOk) return s;
    return detail::unit_direction(u * scale_, 0.0, dir);
  }

 private:
  const VectorVolume* f_;
  double threshold_;
  glm::dvec3 scale_;
  bool anisotropic_;
};

struct ExtremeCase {
  std::string name;
  VectorVolume field;  // zero where `mask` is 0, as the LIC takes a masked field
  glm::vec3 voxel_scale{1.0f};
  double lambda = 0;               // stiff: the decay rate across the attracting line, per voxel of arc length
  std::optional<ByteVolume> mask;  // the defined voxels, where a scene's loader gives one
};

struct LicVariant {
  std::string name;
  bool fast = false;
  LicOptions opt;
};

// The seeds the half-line statistics and the reference use: every voxel of a small volume,
// else a fixed lattice of about 4096.
std::vector<glm::ivec3> seeds_of(const Dims& d, const ByteVolume* mask = nullptr) {
  const double n = double(d.x) * d.y * d.z;
  const int step = std::max(1, int(std::ceil(std::cbrt(n / 4096.0))));
  std::vector<glm::ivec3> s;
  for (int k = std::min(step / 2, d.z - 1); k < d.z; k += step)
    for (int j = std::min(step / 2, d.y - 1); j < d.y; j += step)
      for (int i = std::min(step / 2, d.x - 1); i < d.x; i += step) {
        if (!mask || mask->at(i, j, k)) s.push_back({i, j, k});
      }
  return s;
}

struct VariantResult {
  double len_median = 0, len_p5 = 0;  // kernel length reached over length asked (direct only)
  std::array<long, 5> status{};       // half-lines ending with each StreamlineStatus
  double rms = 0;                     // against the reference, over the seeds
  long non_finite = 0;                // NaN or Inf voxels of the whole LIC
  double ms = 0;                      // the whole LIC, median of 3 runs on all threads
  double evals_per_step = 0;          // field evaluations over steps taken, over the half-lines
};

// The reference LIC value at each seed: both half-lines by DP5(4) at tolerance 1e-10 in
// double precision through the same sampled field, at the variant's output spacing; the
// mean of the noise at the seed and at every point, as the direct method takes it.
std::vector<double> reference_lic(const ExtremeCase& c, const ScalarVolume& noise, const LicOptions& opt,
                                  const std::vector<glm::ivec3>& seeds) {
  const DoubleSampledField f(c.field, double(max_speed(c.field)) * opt.critical_speed_rel, glm::dvec3(c.voxel_scale));
  StreamlineOptions so;
  so.step_voxels = opt.step_voxels;
  const int n = std::max(1, int(std::lround(opt.length_voxels / opt.step_voxels)));
  so.length_voxels = n * opt.step_voxels;
  so.integrator = Integrator::kDp54;
  so.dp54.atol = so.dp54.rtol = 1e-10;
  so.dp54.h_min = 1e-7;
  so.max_steps = 2000000;
  std::vector<double> out(seeds.size());
  tbb::parallel_for(std::size_t{0}, seeds.size(), [&](std::size_t q) {
    const glm::dvec3 seed(seeds[q]);
    double sum = noise.at(seeds[q].x, seeds[q].y, seeds[q].z);
    long count = 1;
    for (const int sign : {1, -1}) {
      const auto line = trace(f, seed, sign, so);
      for (std::size_t i = 1; i < line.points.size(); ++i) sum += sample_trilinear(noise, glm::vec3(line.points[i]));
      count += long(line.points.size()) - 1;
    }
    out[q] = sum / double(count);
  });
  return out;
}

VariantResult run_variant(const ExtremeCase& c, const ScalarVolume& noise, const LicVariant& v,
                          const std::vector<glm::ivec3>& seeds, const std::vector<double>& ref) {
  VariantResult r;
  const LicInput in{&c.field, &noise, c.mask ? &*c.mask : nullptr, c.voxel_scale};
  ScalarVolume lic;
  r.ms = 1e3 * seconds([&] { lic = v.fast ? lic_fast(in, v.opt) : lic_direct(in, v.opt); }, 3);
  for (const float x : lic.values()) r.non_finite += std::isfinite(x) ? 0 : 1;
  double s2 = 0;
  for (std::size_t q = 0; q < seeds.size(); ++q) {
    const double e = lic.at(seeds[q].x, seeds[q].y, seeds[q].z) - ref[q];
    s2 += std::isfinite(e) ? e * e : 1.0;  // a non-finite value counts as an error of the noise's range
  }
  r.rms = std::sqrt(s2 / double(seeds.size()));
  if (v.fast) return r;  // FastLIC's kernels are pieces of long lines: no half-line per voxel
  // The direct method's half-lines, traced as lic_direct traces them (its DirectionField,
  // its point budget for DP5(4)).
  const DirectionField dir(c.field, max_speed(c.field), v.opt.critical_speed_rel, c.voxel_scale);
  StreamlineOptions so;
  so.step_voxels = v.opt.step_voxels;
  const int n = std::max(1, int(std::lround(v.opt.length_voxels / v.opt.step_voxels)));
  so.length_voxels = n * v.opt.step_voxels;
  so.integrator = v.opt.integrator;
  so.dp54 = v.opt.dp54;
  if (so.integrator == Integrator::kDp54) so.max_steps = 8 * n + 64;
  std::vector<double> reached;
  double evals = 0, steps = 0;
  for (const glm::ivec3& sd : seeds) {
    for (const int sign : {1, -1}) {
      const auto line = trace(dir, glm::vec3(sd), sign, so);
      reached.push_back(double(line.points.size() - 1) / n);
      ++r.status[static_cast<std::size_t>(line.status)];
      evals += double(line.evaluations);
      steps += double(line.points.size() - 1);
    }
  }
  std::sort(reached.begin(), reached.end());
  r.len_median = reached[reached.size() / 2];
  r.len_p5 = reached[reached.size() / 20];
  r.evals_per_step = steps > 0 ? evals / steps : -1;  // -1: no step taken
  return r;
}

std::vector<LicVariant> lic_variants() {
  std::vector<LicVariant> v;
  LicOptions o;  // the scene defaults: L = 10, h = 0.5, RK4
  v.push_back({"direct RK4, h 0.5", false, o});
  o.step_voxels = 0.125f;
  v.push_back({"direct RK4, h 0.125", false, o});
  o = LicOptions{};
  o.integrator = Integrator::kDp54;
  v.push_back({"direct DP5(4), tol 1e-6", false, o});
  o.dp54.atol = o.dp54.rtol = 1e-7;
  v.push_back({"direct DP5(4), tol 1e-7", false, o});
  o = LicOptions{};
  v.push_back({"FastLIC RK4, h 0.5", true, o});
  o.step_voxels = 0.25f;
  v.push_back({"FastLIC RK4, h 0.25", true, o});
  return v;
}

// A fixed pseudo-random choice of about `fraction` of the cells.
bool picked(std::size_t i, std::uint64_t salt, double fraction) {
  return noise_value(salt, i) < fraction;
}

// GrADS-style undefined values: a VDB file (written to `dir`) whose vector grid `wind`
// and scalar grid `temp` hold -2.56e33 over a block of "land" (x < 0.25 of the box),
// read through the scene's loader with `undefined_value`, as a scene file would.
scene::FieldSource grads_style_field(const std::filesystem::path& dir) {
  openvdb::initialize();
  const int n = 32;
  auto wind = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  auto temp = openvdb::FloatGrid::create(0.0f);
  wind->setName("wind");
  temp->setName("temp");
  const auto xf = openvdb::math::Transform::createLinearTransform(1.0 / n);
  wind->setTransform(xf);
  temp->setTransform(xf->copy());
  auto wa = wind->getAccessor();
  auto ta = temp->getAccessor();
  const AnalyticField cavity = *analytic_field("cavity");
  const float fill = -2.56e33f;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::dvec3 w((i + 0.5) / n, (j + 0.5) / n, (k + 0.5) / n);
        const glm::dvec3 v = cavity(w);
        const bool land = w.x < 0.25;
        wa.setValue({i, j, k}, land ? openvdb::Vec3s(fill) : openvdb::Vec3s(float(v.x), float(v.y), float(v.z)));
        ta.setValue({i, j, k}, land ? fill : float(280.0 + 20.0 * w.y));
      }
  const std::filesystem::path file = dir / "grads-style.vdb";
  openvdb::io::File(file.string()).write({wind, temp});
  const scene::SceneDesc s = scene::parse_scene(
      R"({"name":"g","field":{"kind":"vdb","file":")" + file.string() +
      R"(","grid":"wind","scalar_grid":"temp","undefined_value":-2.56e33},"resolution":[32,32,32]})");
  return scene::load_field(s, /*with_scalar=*/true);
}

std::vector<ExtremeCase> extreme_cases(const scene::FieldSource& grads) {
  std::vector<ExtremeCase> cs;
  const Dims d{32, 32, 32};
  const Placement unit{glm::dvec3(0), glm::dvec3(1.0 / 32)};
  auto sampled = [&](const AnalyticField& f) { return sample_field(f, d, unit); };
  const AnalyticField cavity = *analytic_field("cavity");
  // Stiff: v = (1, -k (y - cy), 0) on 64 x 64 x 8 voxels of the unit box: lambda = k / 64.
  for (const double k : {10.0, 100.0, 300.0, 1000.0, 5000.0}) {
    const Dims sd{64, 64, 8};
    const Placement pl{glm::dvec3(0), glm::dvec3(1.0 / 64)};
    cs.push_back({"stiff k = " + fmt("%g", k),
                  sample_field(*analytic_field("stiff", {{"k", k}}, glm::dvec3(0), glm::dvec3(1)), sd, pl),
                  glm::vec3(1.0f), k / 64.0});
  }
  {
    VectorVolume f = sampled(cavity);
    const float inf = std::numeric_limits<float>::infinity();
    for (std::size_t i = 0; i < f.size(); ++i) {
      if (picked(i, 11, 0.01)) f.values()[i] = glm::vec3(NAN, 0.0f, 0.0f);
      if (picked(i, 12, 0.01)) f.values()[i] = glm::vec3(inf, -inf, 0.0f);
    }
    cs.push_back({"cavity with 1% NaN and 1% Inf cells", std::move(f)});
  }
  cs.push_back({"zero field", VectorVolume(d, glm::vec3(0.0f))});
  const glm::dvec3 c(0.5);
  cs.push_back(
      {"centre (rotation)", sampled([c](const glm::dvec3& p) { return glm::dvec3(-(p.y - c.y), p.x - c.x, 0.0); })});
  cs.push_back({"saddle", sampled(*analytic_field("saddle"))});
  cs.push_back({"source", sampled([c](const glm::dvec3& p) { return p - c; })});
  cs.push_back({"sink", sampled([c](const glm::dvec3& p) { return c - p; })});
  cs.push_back({"spiral (inflowing)", sampled([c](const glm::dvec3& p) {
                  const glm::dvec3 q = p - c;
                  return glm::dvec3(-q.y - 0.2 * q.x, q.x - 0.2 * q.y, -0.2 * q.z);
                })});
  for (const double scale : {1e-30, 1.0, 1e30}) {
    cs.push_back({"cavity scaled by " + fmt("%g", scale),
                  sampled([cavity, scale](const glm::dvec3& p) { return scale * cavity(p); })});
  }
  cs.push_back({"cavity, speed 1e-8 to 1e8 along x",
                sampled([cavity](const glm::dvec3& p) { return std::pow(10.0, -8.0 + 16.0 * p.x) * cavity(p); })});
  {
    // One voxel thick: the cavity's slice at z = 0.5, 32 x 32 x 1.
    const Placement thin{glm::dvec3(0, 0, 0.5 - 0.5 / 32), glm::dvec3(1.0 / 32)};
    cs.push_back({"one voxel thick (32 x 32 x 1)", sample_field(cavity, {32, 32, 1}, thin)});
  }
  {
    // 1:10 spacing: the cavity on [0,1]^2 x [0, 0.1], 32^3 voxels, z spacing a tenth of x's.
    const Placement an{glm::dvec3(0), glm::dvec3(1.0 / 32, 1.0 / 32, 0.1 / 32)};
    const AnalyticField f = *analytic_field("cavity", {}, glm::dvec3(0), glm::dvec3(1, 1, 0.1));
    cs.push_back({"1:10 anisotropic spacing", sample_field(f, d, an), glm::vec3(0.1f, 0.1f, 1.0f)});
  }
  cs.push_back(
      {"GrADS-style -2.56e33 over a quarter (VDB, undefined_value)", grads.field, glm::vec3(1.0f), 0, grads.mask});
  return cs;
}

void extreme_study(std::ostringstream& md, const std::string& out_dir) {
  const std::filesystem::path tmp =
      std::filesystem::temp_directory_path() / ("vlic-bench-error-" + std::to_string(::getpid()));
  std::filesystem::create_directories(tmp);
  const scene::FieldSource grads = grads_style_field(tmp);
  std::filesystem::remove_all(tmp);
  md << "## Stiff and extreme fields\n\n"
     << "Each case is a sampled field; each method runs the whole LIC (L = 10 voxels, white noise) and is "
     << "measured against a reference of the same kernel: both half-lines traced by DP5(4) at tolerance "
     << "1e-10 in double precision through the same trilinear field, at the method's output spacing h. "
     << "Columns: the kernel length reached over the length asked, median and 5th percentile over the "
     << "half-lines of the seed voxels (all voxels, or a lattice of about 4096), traced as the direct "
     << "method traces them; how many of those half-lines ended with each status (ok, left the domain, "
     << "critical point, non-finite field, step limit); the RMS difference from the reference over the "
     << "seeds (a non-finite value would count as 1; noise units: the noise is uniform in [0, 1], a LIC of it has a "
        "standard deviation near "
     << "0.06); NaN or Inf voxels in the whole LIC; the LIC's wall time (median of 3, all threads). "
     << "FastLIC's kernels are pieces of long lines, so it has no half-line per voxel: its length and "
     << "status cells are empty. A critical point is a sample slower than critical_speed_rel (1e-6) of "
     << "the field's largest speed.\n\n"
     << "Stiff rows: v = (1, −k (y − c), 0) on 64×64×8 voxels of the unit box. Across the attracting "
     << "line the direction decays at λ = k/64 per voxel of arc length; RK4 at step h is stable on it "
     << "only for hλ ≤ 2.785 (‡ marks the rows beyond). A step is cut into up to " << kRk4MaxSubsteps
     << " substeps where a stage folds (turns over 45°) or the stages' estimate of hρ exceeds " << kRk4StableHRho
     << ".\n\n"
     << "| case | method | length reached (median / p5) | ok / left / critical / non-finite / limit | RMS vs "
        "reference | NaN/Inf voxels | wall time (ms) |\n"
     << "|---|---|---:|---:|---:|---:|---:|\n";
  const std::vector<LicVariant> vars = lic_variants();
  const std::vector<ExtremeCase> cases = extreme_cases(grads);
  std::size_t mixed_index = 0;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    if (cases[i].name.find("1e-8 to 1e8") != std::string::npos) mixed_index = i;
  }
  std::string cost;  // the default RK4's field evaluations per step, case by case
  for (const ExtremeCase& c : cases) {
    const ScalarVolume noise = white_noise(c.field.dims(), 3);
    const std::vector<glm::ivec3> seeds = seeds_of(c.field.dims(), c.mask ? &*c.mask : nullptr);
    std::map<float, std::vector<double>> refs;  // by output spacing
    for (const LicVariant& v : vars) {
      if (!refs.count(v.opt.step_voxels)) refs[v.opt.step_voxels] = reference_lic(c, noise, v.opt, seeds);
      const VariantResult r = run_variant(c, noise, v, seeds, refs[v.opt.step_voxels]);
      if (&v == &vars.front()) {
        cost += (cost.empty() ? "" : "; ") + c.name + " " +
                (r.evals_per_step < 0 ? std::string("(no step)") : fmt("%.3f", r.evals_per_step));
      }
      std::string method = v.name;
      if (c.lambda > 0 && v.opt.integrator == Integrator::kRk4 && v.opt.step_voxels * c.lambda > 2.785) {
        method += " ‡ (hλ = " + fmt("%.3g", v.opt.step_voxels * c.lambda) + ")";
      }
      const std::string len = v.fast ? "" : fmt("%.3f", r.len_median) + " / " + fmt("%.3f", r.len_p5);
      std::string st;
      if (!v.fast) {
        for (std::size_t i = 0; i < r.status.size(); ++i) st += (i ? " / " : "") + std::to_string(r.status[i]);
      }
      md << "| " << c.name << " | " << method << " | " << len << " | " << st << " | " << fmt("%.3e", r.rms) << " | "
         << r.non_finite << " | " << fmt("%.1f", r.ms) << " |\n";
    }
  }
  md << "\nWhat the cut steps cost: field evaluations per step of the default RK4 (h 0.5) over the seeds' "
        "half-lines, 4 where no step is cut (a line's last step, the one that fails, counts too): "
     << cost << ".\n";
  {
    const ExtremeCase& mixed = cases[mixed_index];
    const double limit = 1e-6 * double(max_speed(mixed.field));
    long slow = 0;
    for (const glm::vec3& v : mixed.field.values()) slow += glm::length(glm::dvec3(v)) < limit ? 1 : 0;
    md << "\nIn the case of speeds from 1e-8 to 1e8, critical_speed_rel is relative to the largest speed, so "
       << fmt("%.1f", 100.0 * double(slow) / double(mixed.field.size()))
       << "% of its voxels (the slow end) count as critical points: lines there end at once, and their LIC "
          "is the noise itself. A scene with such a range sets `lic.critical_speed_rel` lower (0 leaves only "
          "exact zeros critical).\n\n";
  }
  {
    // The scalar grid of the GrADS-style file: the fill value must become NaN, not a value.
    const ScalarVolume& t = grads.scalars.at(0).second;
    long nan = 0;
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const float x : t.values()) {
      if (!std::isfinite(x)) {
        ++nan;
        continue;
      }
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
    long masked = 0;
    for (const std::uint8_t m : grads.mask->values()) masked += m ? 0 : 1;
    md << "GrADS-style file: the loader masked " << masked << " of " << grads.mask->size()
       << " voxels of the vector grid (their vectors zeroed, so lines stop at the land); its scalar grid has " << nan
       << " NaN voxels and the rest span [" << fmt("%.2f", lo) << ", " << fmt("%.2f", hi)
       << "] (the file's defined values run from 280.31 to 299.69; a fill value blended into a "
       << "neighbour would reach -2.56e33).\n\n";
  }

  // Error against run time on the stiff field, k = 1000: RK4 at several steps, DP5(4) at
  // several tolerances (output spacing 0.5), each against the reference of its spacing.
  const ExtremeCase& stiff = cases[3];  // k = 1000
  const ScalarVolume noise = white_noise(stiff.field.dims(), 3);
  const std::vector<glm::ivec3> seeds = seeds_of(stiff.field.dims());
  std::vector<Row> rows;
  std::map<float, std::vector<double>> refs;
  for (const float h : {2.0f, 1.0f, 0.5f, 0.25f, 0.125f, 0.0625f}) {
    LicVariant v{"direct RK4", false, LicOptions{}};
    v.opt.step_voxels = h;
    refs[h] = reference_lic(stiff, noise, v.opt, seeds);
    const VariantResult r = run_variant(stiff, noise, v, seeds, refs[h]);
    rows.push_back({"direct RK4", "h = " + fmt("%g", h), r.rms, 0, r.ms * 1e3, true, 0});
  }
  for (const double tol : {1e-3, 1e-4, 1e-5, 1e-6, 1e-7}) {
    LicVariant v{"direct DP5(4), h 0.5", false, LicOptions{}};
    v.opt.integrator = Integrator::kDp54;
    v.opt.dp54.atol = v.opt.dp54.rtol = tol;
    const VariantResult r = run_variant(stiff, noise, v, seeds, refs[0.5f]);
    rows.push_back({"direct DP5(4), h 0.5", "tol = " + fmt("%g", tol), r.rms, 0, r.ms * 1e3, false, 0});
  }
  md << "### Stiff field (k = 1000): error against run time\n\n"
     << "RK4 at steps 2 to 1/16 voxel (hλ from " << fmt("%.3g", 2.0 * stiff.lambda) << " to "
     << fmt("%.3g", 0.0625 * stiff.lambda) << "; each against the reference at its own spacing) and "
     << "DP5(4) at output spacing 0.5 for tolerances 1e-3 to 1e-7, the RMS LIC error against the whole "
     << "LIC's wall time.\n\n"
     << "| method | parameter | RMS vs reference | wall time (ms) |\n|---|---|---:|---:|\n";
  for (const Row& r : rows) {
    md << "| " << r.method << " | " << r.param << " | " << fmt("%.3e", r.error) << " | " << fmt("%.1f", r.micros / 1e3)
       << " |\n";
  }
  bench::write_loglog_png(out_dir + "/images/error-stiff.png", series_of(rows, true));
  md << "\n![Stiff field: LIC error against wall time](images/error-stiff.png)\n\n"
     << "Log-log: RMS error (" << bench::decades([&] {
          std::vector<double> v;
          for (auto& r : rows) v.push_back(r.error);
          return v;
        }())
     << ") against wall time (µs, " << bench::decades([&] {
          std::vector<double> v;
          for (auto& r : rows) v.push_back(r.micros);
          return v;
        }())
     << "); " << legend(rows) << ". " <<
      [&] {
        // Which method is the better buy: a DP5(4) row is beaten where an RK4 row is both
        // at least as accurate and faster.
        int dp = 0, beaten = 0;
        double dp_lo = 1e300, dp_hi = 0;
        for (const Row& d : rows) {
          if (d.fixed_step) continue;
          ++dp;
          dp_lo = std::min(dp_lo, d.micros);
          dp_hi = std::max(dp_hi, d.micros);
          beaten += std::any_of(rows.begin(), rows.end(), [&](const Row& r) {
            return r.fixed_step && r.error <= d.error && r.micros < d.micros;
          });
        }
        return "RK4 reaches the error of " + std::to_string(beaten) + " of the " + std::to_string(dp) +
               " DP5(4) rows in less time; DP5(4) takes " + fmt("%.0f", dp_lo / 1e3) + " to " +
               fmt("%.0f", dp_hi / 1e3) +
               " ms over its tolerances (it steps to every output point, 0.5 voxel "
               "apart, whatever the tolerance; compare its rows of the smooth k = 10 field above).";
      }()
     << "\n\n";
}

// ---- time surfaces, arrival times, subsets -----------------------------------------------

void time_study(std::ostringstream& md) {
  md << "## Time surfaces, arrival times and subsets\n\n"
     << "Against exact answers. Rigid rotation v = (−(y − 0.5), x − 0.5, 0) turns every point of the unit "
     << "box about the axis x = y = 0.5 by the angle t; uniform flow v = (1, 0, 0) moves it by t along x.\n\n";
  const glm::dvec3 c(0.5, 0.5, 0.5);
  const VelocityField rotation = [c](const glm::dvec3& p) { return glm::dvec3(-(p.y - c.y), p.x - c.x, 0.0); };
  const VelocityField uniform = [](const glm::dvec3&) { return glm::dvec3(1.0, 0.0, 0.0); };
  const Box box{glm::dvec3(0.0), glm::dvec3(1.0)};
  // The seed: the half-plane y = 0.5, x from 0.55 to 0.95 (normal +y, downstream of the
  // rotation there), 0.1 to 0.9 in z.
  SeedShape seed;
  seed.centre = {0.75, 0.5, 0.5};
  seed.normal = {0.0, 1.0, 0.0};
  seed.u_axis = {1.0, 0.0, 0.0};
  seed.extent = {0.4, 0.8};
  seed.resolution = {8, 8};
  {
    md << "### Time-surface vertices (rotation, 16 surfaces 0.05 apart, no refinement)\n\n"
       << "Error: the largest distance of any vertex of any surface from its exact place, world units "
       << "(the box is 1 wide). Observed orders as in the streamline tables.\n\n";
    std::vector<Row> rows;
    for (const int sub : {1, 2, 4, 8, 16}) {
      TimeSurfaceOptions o;
      o.substeps = sub;
      o.max_edge = std::numeric_limits<double>::infinity();
      TimeSurfaces ts;
      const double t = seconds([&] { ts = advect_time_surfaces(seed_mesh(seed), rotation, box, o); }, 5);
      double worst = 0;
      for (int k = 0; k <= ts.steps(); ++k) {
        const double a = k * o.dt, ca = std::cos(a), sa = std::sin(a);
        for (std::size_t v = 0; v < ts.positions[k].size(); ++v) {
          const glm::dvec3 q = ts.positions[0][v] - c;
          const glm::dvec3 exact = c + glm::dvec3(ca * q.x - sa * q.y, sa * q.x + ca * q.y, q.z);
          worst = std::max(worst, glm::length(ts.positions[k][v] - exact));
        }
      }
      rows.push_back({"RK4", "substeps = " + std::to_string(sub), worst,
                      double(ts.positions[0].size()) * o.steps * sub * 4, t * 1e6, true, 0});
    }
    const OrderRange range = order_range(rows, 1e-15, 1e-2);
    md << order_note(rows, "RK4", range) << "\n\n"
       << table(rows, "largest vertex error", "field evaluations", range) << "\n";
  }
  {
    md << "### Arrival time τ (16 surfaces 0.05 apart, 32³ voxels)\n\n"
       << "Exact τ: uniform flow from the seed plane x = 0.2, τ = x − 0.2; rotation from the half-plane "
       << "above, τ = the angle from it (counter-clockwise), for voxels that the seed reaches within 0.8. "
       << "Error: RMS and largest |τ − exact| over those voxels; misses: voxels reached in the exact flow "
       << "but not found (or found but not reached), of all reached.\n\n"
       << "| flow | substeps | RMS τ error | largest | misses | wall time (ms) |\n|---|---:|---:|---:|---:|---:|\n";
    const Dims d{32, 32, 32};
    const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 32)};
    SeedShape plane;
    plane.centre = {0.2, 0.5, 0.5};
    plane.normal = {1.0, 0.0, 0.0};
    plane.u_axis = {0.0, 1.0, 0.0};
    plane.extent = {2.0, 2.0};  // wider than the box: every voxel downstream is reached
    for (const bool rot : {false, true}) {
      for (const int sub : {1, 4, 16}) {
        ArrivalOptions o;
        o.substeps = sub;
        ScalarVolume tau;
        const double t =
            seconds([&] { tau = arrival_time(rot ? rotation : uniform, rot ? seed : plane, box, d, pl, o); }, 3);
        double s2 = 0, worst = 0;
        long n = 0, misses = 0;
        for (int k = 0; k < d.z; ++k)
          for (int j = 0; j < d.y; ++j)
            for (int i = 0; i < d.x; ++i) {
              const glm::dvec3 p = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
              double exact = -1;
              if (!rot) {
                exact = p.x - 0.2;
              } else {
                const glm::dvec3 q = p - c;
                const double r = std::hypot(q.x, q.y);
                double a = std::atan2(q.y, q.x);
                if (a < 0) a += 2 * std::numbers::pi;
                // Reached when the radius lies on the seed's x extent and z inside it.
                if (r >= 0.05 && r <= 0.45 && p.z >= 0.1 && p.z <= 0.9) exact = a;
              }
              const bool reach = exact >= 0 && exact <= o.t_max;
              const float got = tau.at(i, j, k);
              const bool found = std::isfinite(got);
              if (reach != found) {
                ++misses;
                continue;
              }
              if (!reach) continue;
              const double e = got - exact;
              s2 += e * e;
              worst = std::max(worst, std::abs(e));
              ++n;
            }
        md << "| " << (rot ? "rotation" : "uniform") << " | " << sub << " | "
           << fmt("%.3e", std::sqrt(s2 / std::max(1L, n))) << " | " << fmt("%.3e", worst) << " | " << misses << " of "
           << n + misses << " | " << fmt("%.1f", t * 1e3) << " |\n";
      }
    }
    md << "\nVoxels within rounding of the seed's edges or of t_max can fall either way; such misses are "
       << "counted, not hidden.\n\n";
  }
  {
    md << "### Subsets against voxel resolution (rotation, 16 surfaces 0.05 apart)\n\n"
       << "The exact subset of a voxel is floor(τ / 0.05) + 1 from the exact τ above. Lagrangian subsets "
       << "voxelize the closed time volumes of the advected surfaces (refined at max_edge 0.05), Eulerian "
       << "ones come from the computed τ. Misclassified: voxels whose subset differs from the exact one, of "
       << "the voxels with a subset in either.\n\n"
       << "| N³ | Lagrangian misclassified | Eulerian misclassified | wall time (ms, both) |\n|---:|---:|---:|---:|\n";
    for (const int n : {16, 32, 64}) {
      const Dims d{n, n, n};
      const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / n)};
      TimeSurfaceOptions to;
      ArrivalOptions ao;
      ByteVolume lag, eul;
      const double t = seconds(
          [&] {
            const TimeSurfaces ts = advect_time_surfaces(seed_mesh(seed), rotation, box, to);
            lag = lagrangian_subsets(ts, d, pl);
            eul = eulerian_subsets(arrival_time(rotation, seed, box, d, pl, ao), ao.dt, to.steps);
          },
          1);
      long any = 0, bad_l = 0, bad_e = 0;
      for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
          for (int i = 0; i < n; ++i) {
            const glm::dvec3 p = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
            const glm::dvec3 q = p - c;
            const double r = std::hypot(q.x, q.y);
            double a = std::atan2(q.y, q.x);
            if (a < 0) a += 2 * std::numbers::pi;
            int exact = kNoSubset;
            if (r >= 0.05 && r <= 0.45 && p.z >= 0.1 && p.z <= 0.9 && a < to.steps * to.dt) {
              exact = int(std::floor(a / to.dt)) + 1;
            }
            const int l = lag.at(i, j, k), e = eul.at(i, j, k);
            if (exact == kNoSubset && l == kNoSubset && e == kNoSubset) continue;
            ++any;
            bad_l += l != exact;
            bad_e += e != exact;
          }
      md << "| " << n << " | " << fmt("%.2f%%", 100.0 * bad_l / std::max(1L, any)) << " | "
         << fmt("%.2f%%", 100.0 * bad_e / std::max(1L, any)) << " | " << fmt("%.0f", t * 1e3) << " |\n";
    }
    md << "\nThe time surfaces of a rotation are planes, which the triangles hold exactly; the side walls "
       << "that the seed's border sweeps are chords of circles, at most r (1 − cos(dt / 2)) = 1.4e-4 from "
       << "them at r = 0.45. A voxel is misclassified only where its centre lies that close to a wall or "
       << "within rounding of a surface.\n\n";
  }
}

// ---- rendering ---------------------------------------------------------------------------

// Image error of slicing and ray casting against the CPU reference (double precision,
// 0.02-voxel steps) at several slice / sample spacings, against the GL frame time.
// A frame of `v` and the median of 9 timed renders of it, read-back included; its row of
// the rendering tables against `ref`, and its error.
renderer::ImageError render_row(renderer::VolumeRenderer& r, const renderer::GpuVolume& vol,
                                const renderer::ViewState& v, const renderer::ImageF& ref, std::ostringstream& md,
                                double& ms) {
  renderer::Image img = r.render(vol, v);
  std::vector<double> t;
  for (int i = 0; i < 9; ++i) {
    const auto a = clk::now();
    img = r.render(vol, v);
    t.push_back(std::chrono::duration<double, std::milli>(clk::now() - a).count());
  }
  std::sort(t.begin(), t.end());
  ms = t[4];
  const renderer::ImageError e = renderer::compare(img, ref);
  md << "| " << renderer::to_string(v.method) << " | " << fmt("%g", v.slice_spacing_voxels) << " | "
     << fmt("%.5f", e.rmse) << " | " << fmt("%.1f", e.psnr_db) << " | " << fmt("%.3f", e.max_abs) << " | "
     << fmt("%.2f%%", 100 * e.frac_over) << " | " << fmt("%.2f", ms) << " |\n";
  return e;
}

void render_study(std::ostringstream& md, const std::string& out_dir) {
  md << "## Rendering: both GL methods against the CPU reference\n\n";
  std::unique_ptr<renderer::EglContext> ctx;
  try {
    ctx = std::make_unique<renderer::EglContext>();
  } catch (const renderer::RendererError& e) {
    md << "Skipped: no EGL display (" << e.what() << ").\n\n";
    return;
  }
  const scene::Bundle b = scene::bake(
      scene::parse_scene(R"({"name":"err","resolution":[96,96,96],"lic":{"method":"fast","length_voxels":8}})"));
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
      double ms = 0;
      const renderer::ImageError e = render_row(r, vol, v, ref, md, ms);
      rows.push_back({renderer::to_string(m), fmt("%g", sp), e.rmse, 0, ms * 1000.0});
    }
  }
  bench::write_loglog_png(out_dir + "/images/error-render.png", series_of(rows, true));
  md << "\n![Image error against frame time](images/error-render.png)\n\n"
     << "Log-log: RMSE against frame time (µs); " << legend(rows)
     << ". Both methods converge to the reference as the spacing shrinks until the 8-bit output "
     << "and the 8-bit LIC value set the floor (on llvmpipe slicing filters the volume on the 8-bit "
     << "sampler, the ray caster on the float sampler and rounds the value to the table's entry).\n\n";

  // The semi-transparent preset of the same volume: most of it clear, streaks in depth.
  v.lut = renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, b.histogram));
  const renderer::ImageF ref_semi = renderer::render_reference(b.lic8, b.placement, v, {}, {0.02});
  md << "### The semi-transparent preset\n\n"
     << "The same volume, camera and reference renderer, through the `semi-transparent` preset placed from its "
        "histogram.\n\n"
     << "| method | spacing (voxels) | RMSE | PSNR (dB) | max | pixels off by > 8/255 | frame (ms) |\n"
     << "|---|---:|---:|---:|---:|---:|---:|\n";
  for (const auto m : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    for (const float sp : {1.0f, 0.5f, 0.25f}) {
      v.method = m;
      v.slice_spacing_voxels = sp;
      double ms = 0;
      (void)render_row(r, vol, v, ref_semi, md, ms);
    }
  }
  md << "\nThe colour-table animation and clipping by time volumes have no CPU reference yet (the "
        "reference renderer classifies by one table and clips by planes only), so their image error is not "
        "measured here; their GL tests check them against constructed expectations.\n\n";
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
     << "Written by `build/bin/vlic-bench-error --out docs` (source `bench/error_bench.cpp`) on a machine "
     << "with " << std::thread::hardware_concurrency() << " hardware threads. Wall times: a streamline row is "
     << "the median of 5 traces of one streamline on one thread; a LIC row the median of 3 runs of the whole "
     << "LIC on all threads; a rendering row the median of 9 frames. Errors are exact where a closed form "
     << "exists.\n\n"
     << "Observed orders are slopes of error against field evaluations (order p: error ~ evals^-p) between "
     << "consecutive fixed steps, printed only where both errors lie in the study's asymptotic range: below "
     << "its ceiling (a larger error has not settled; a chaotic line goes elsewhere) and at least 10 times "
     << "above its floor (the larger of round-off and the error at which halving the step stopped paying, "
     << "an order below 2), the floor taken per method. RK4's global error is O(h^4), so its orders should "
     << "lie near 4 (an invariant's drift, Hill's ψ, can fall faster). The LIC table counts integrator steps "
     << "instead of evaluations. DP5(4) chooses its own steps, so it has no order: where its error is a "
     << "distance, its rows give the error achieved over the position tolerance asked for (atol = rtol).\n\n";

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
    const OrderRange range = order_range(rows, 1e-13, 0.1);
    md << "## Streamlines: rigid rotation (exact circles)\n\n"
       << "Radius 20 voxels, arc length 100 voxels; error = distance from the exact end point, voxels. "
       << order_note(rows, "RK4", range) << "\n\n"
       << table(rows, "position error (voxels)", "field evaluations", range) << "\n";
    bench::write_loglog_png(out_dir + "/images/error-rotation.png", series_of(rows, false));
    md << "![error against field evaluations, rotation](images/error-rotation.png)\n\n"
       << "Log-log: error (" << bench::decades([&] {
            std::vector<double> v;
            for (auto& r : rows) v.push_back(std::max(r.error, 1e-16));
            return v;
          }())
       << ") against field evaluations; " << legend(rows) << ".\n\n";
  }
  // Hill's vortex: the stream function is conserved.
  {
    const Dims d{64, 64, 64};
    const Placement pl{glm::dvec3(0), glm::dvec3(1.0 / 64)};
    const AnalyticDirectionField f(*analytic_field("hill"), d, pl);
    const glm::dvec3 seedw(0.62, 0.5, 0.45), c(0.5);
    const double a = 0.35, psi0 = hill_stream_function(seedw, c, a, 1.0);
    const auto rows = streamline_study(
        f, f.to_voxel(seedw), 80,
        [&](const BasicStreamline<glm::dvec3>& l) {
          return std::abs(hill_stream_function(f.to_world(l.points.back()), c, a, 1.0) - psi0) / std::abs(psi0);
        },
        /*distance_error=*/false);
    const OrderRange range = order_range(rows, 1e-14, 1e-2);
    md << "## Streamlines: Hill's spherical vortex (stream function invariant)\n\n"
       << "Seed inside the vortex, arc length 80 voxels of a 64³ grid; error = relative drift of the "
       << "Stokes stream function ψ, which is exactly constant along streamlines. " << order_note(rows, "RK4", range)
       << "\n\n"
       << table(rows, "relative ψ drift", "field evaluations", range) << "\n";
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
    const auto rows = streamline_study(
        f, seed, S, [&](const BasicStreamline<glm::dvec3>& l) { return glm::length(l.points.back() - ref); });
    const OrderRange range = order_range(rows, 1e-11, 0.1);
    md << "## Streamlines: ABC flow (reference: DP5(4), tolerance 1e-13, steps ≤ 0.05 voxel)\n\n"
       << "Arc length 25 voxels from near the centre of a 64³ grid over one period; the flow is chaotic, "
       << "so steps of 2 and 4 voxels end on other lines. " << order_note(rows, "RK4", range) << "\n\n"
       << table(rows, "position error (voxels)", "field evaluations", range) << "\n";
    bench::write_loglog_png(out_dir + "/images/error-abc.png", series_of(rows, false));
    md << "![error against field evaluations, ABC](images/error-abc.png)\n\n" << legend(rows) << ".\n\n";
  }
  // LIC against exact streamlines of the rotation.
  {
    const Dims d{64, 64, 16};
    const Placement pl{glm::dvec3(0), glm::dvec3(1)};
    // Sampled rotation about the grid's centre line: trilinear interpolation of a linear
    // field is exact, so all error is integration (and FastLIC's deposit) error.
    const VectorVolume field =
        sample_field(*analytic_field("rotation", {}, glm::dvec3(0), glm::dvec3(64, 64, 16)), d, pl);
    const ScalarVolume noise = white_noise(d, 5);
    std::vector<Row> rows;
    const float L = 10.0f;
    for (const char* method : {"direct RK4", "FastLIC RK4", "FastLIC RK4, nearest deposit", "direct DP5(4) tol 1e-6"}) {
      for (const float h : {2.0f, 1.0f, 0.5f, 0.25f}) {
        LicOptions o;
        o.length_voxels = L;
        o.step_voxels = h;
        if (std::string(method).find("nearest") != std::string::npos) o.deposit = FastDeposit::kNearest;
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
        // Fixed steps for RK4 (an order may exist); DP5(4)'s tolerance is on positions, not
        // LIC values, so no ratio either.
        rows.push_back({method, "h = " + fmt("%g", h), std::sqrt(s2 / cnt), st.steps, t * 1e6,
                        o.integrator == Integrator::kRk4, 0});
      }
    }
    // The LIC is accumulated in float: round-off of the order of 1e-7 noise units.
    const OrderRange range = order_range(rows, 1e-7, 1e-2);
    md << "## LIC: rotation field against the LIC of exact circles\n\n"
       << "64×64×16 voxels, L = 10 voxels, white noise; RMS difference (noise units, the noise is "
       << "uniform in [0, 1]) from the LIC whose sample points lie exactly on the circles at the "
       << "same arc-length spacing h, over voxels 3 to 28 voxels from the axis. The steps column counts "
       << "integrator steps (an RK4 step evaluates the field 4 times, more where a step that folds or is "
       << "unstable is cut into substeps; a DP5(4) attempt 6, rejected ones included); wall time is the "
       << "whole LIC on all threads. FastLIC computes its values at streamline points up to half a voxel "
       << "from the voxel centres; its default (gradient) deposit moves each to the centre to first order, "
       << "the nearest deposit takes it as it is. The LIC sums in float, and FastLIC's offsets remain: "
       << "each has a floor that h does not lower. " << order_note(rows, "direct RK4", range) << "\n\n"
       << table(rows, "RMS LIC error", "integrator steps", range) << "\n";
    bench::write_loglog_png(out_dir + "/images/error-lic.png", series_of(rows, true));
    md << "![LIC error against wall time](images/error-lic.png)\n\n"
       << "Log-log: RMS error against wall time (µs); " << legend(rows)
       << ". FastLIC's error floor is that of its deposit (values taken up to half a voxel "
       << "from the voxel centre, moved there to first order or not at all), independent of h.\n\n";
  }
  extreme_study(md, out_dir);
  time_study(md);
  render_study(md, out_dir);
  std::ofstream(out_dir + "/error-vs-runtime.md") << md.str();
  std::cout << "wrote " << out_dir << "/error-vs-runtime.md\n";
  return 0;
}
