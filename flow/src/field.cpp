#include "vlic/flow/field.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace vlic::flow {

namespace {

// sin and cos of the last argument seen, one per axis and thread. sample_field walks x
// fastest, so along a row the y and z arguments repeat and their sines are looked up, not
// recomputed: the cavity and ABC fields cost one sincos per voxel instead of three. Exact:
// the same argument gives the same values.
struct SinCos {
  double arg = std::numeric_limits<double>::quiet_NaN();  // never equal: the first call computes
  double s = 0.0, c = 0.0;
  void at(double a) {
    if (a == arg && std::signbit(a) == std::signbit(arg)) return;
    arg = a;
    s = std::sin(a);
    c = std::cos(a);
  }
};

struct SinCos3 {
  SinCos x, y, z;
};

SinCos3& sincos_memo() {
  thread_local SinCos3 m;
  return m;
}

}  // namespace

glm::dvec3 cavity_velocity(const glm::dvec3& p) {
  constexpr double pi = std::numbers::pi;
  constexpr double e = 0.5;  // strength of the secondary cell relative to the primary
  SinCos3& m = sincos_memo();
  m.x.at(pi * p.x);
  m.y.at(pi * p.y);
  m.z.at(pi * p.z);
  const double sx = m.x.s, cx = m.x.c, sy = m.y.s, cy = m.y.c, sz = m.z.s, cz = m.z.c;
  return {sx * cy, -cx * sy + e * sy * cz, -e * cy * sz};
}

double hill_stream_function(const glm::dvec3& p, const glm::dvec3& c, double a, double U) {
  const glm::dvec3 q = p - c;
  const double r2 = q.x * q.x + q.y * q.y;
  const double R2 = r2 + q.z * q.z;
  if (R2 < a * a) return 3.0 * U / (4.0 * a * a) * r2 * (a * a - R2);
  return 0.5 * U * r2 * (1.0 - a * a * a / (R2 * std::sqrt(R2)));
}

namespace {

glm::dvec3 hill_velocity(const glm::dvec3& p, const glm::dvec3& c, double a, double U) {
  const glm::dvec3 q = p - c;
  const double r2 = q.x * q.x + q.y * q.y;
  const double R2 = r2 + q.z * q.z;
  // Cylindrical (u_r, u_z) from the stream function; u_r / r times (x, y) avoids 1/r.
  double ur_over_r, uz;
  if (R2 < a * a) {
    const double k = 3.0 * U / (2.0 * a * a);
    ur_over_r = k * q.z;
    uz = k * (a * a - 2.0 * r2 - q.z * q.z);
  } else {
    const double R5 = R2 * R2 * std::sqrt(R2);
    const double a3 = a * a * a;
    ur_over_r = -1.5 * U * a3 * q.z / R5;
    uz = U * (1.0 - a3 / (R2 * std::sqrt(R2))) + 1.5 * U * a3 * r2 / R5;
  }
  return {ur_over_r * q.x, ur_over_r * q.y, uz};
}

// Crawfis' gen_tornado (the synthetic tornado of VTK's and many papers' examples), on the
// unit cube; `t` is its time parameter.
glm::dvec3 tornado_velocity(const glm::dvec3& p, double t) {
  const double x = p.x, y = p.y, z = p.z;
  const double xc = 0.5 + 0.1 * std::sin(0.04 * t + 10.0 * z);
  const double yc = 0.5 + 0.1 * std::cos(0.03 * t + 3.0 * z);
  const double r = 0.1 + 0.4 * z * z + 0.1 * z * std::sin(8.0 * z);
  const double r2 = 0.4 + 0.1 * z;
  double temp = std::sqrt((y - yc) * (y - yc) + (x - xc) * (x - xc));
  double scale = std::abs(r - temp);
  scale = scale > r2 ? 0.8 - scale : 1.0;
  const double z0 = std::max(0.0, 0.1 * (0.1 - temp * z));
  temp = std::sqrt(temp * temp + z0 * z0);
  scale = (r + r2 - temp) * scale / (temp + 1e-8);
  scale = scale / (1.0 + z);
  return {scale * (y - yc) + 0.1 * (x - xc), scale * -(x - xc) + 0.1 * (y - yc), scale * z0};
}

struct Spec {
  const char* name;
  FieldParams defaults;
};

const std::vector<Spec>& specs() {
  static const std::vector<Spec> s = {
      {"cavity", {}},
      {"uniform", {{"vx", 1.0}, {"vy", 0.0}, {"vz", 0.0}}},
      {"rotation", {{"omega", 1.0}}},
      {"abc", {{"A", std::sqrt(3.0)}, {"B", std::sqrt(2.0)}, {"C", 1.0}}},
      {"hill", {{"radius", -1.0}, {"U", 1.0}}},  // radius < 0: 0.35 of the smallest side
      {"saddle", {}},
      {"tornado", {{"time", 1000.0}}},
      {"cylinder", {{"radius", -1.0}, {"U", 1.0}}},  // radius < 0: 0.15 of the xy extent
      {"stiff", {{"k", 1000.0}}},
  };
  return s;
}

}  // namespace

std::vector<std::string> analytic_field_names() {
  std::vector<std::string> n;
  for (const auto& s : specs()) n.emplace_back(s.name);
  return n;
}

std::optional<AnalyticField> analytic_field(std::string_view name) {
  return analytic_field(name, {}, glm::dvec3(0.0), glm::dvec3(1.0));
}

std::optional<AnalyticField> analytic_field(std::string_view name, const FieldParams& params, const glm::dvec3& lo,
                                            const glm::dvec3& hi, std::string* error) {
  const Spec* spec = nullptr;
  for (const auto& s : specs()) {
    if (name == s.name) spec = &s;
  }
  auto fail = [&](const std::string& e) -> std::optional<AnalyticField> {
    if (error) *error = e;
    return std::nullopt;
  };
  if (!spec) return fail("unknown analytic field \"" + std::string(name) + "\"");
  FieldParams p = spec->defaults;
  for (const auto& [k, v] : params) {
    if (!p.count(k)) return fail("field \"" + std::string(name) + "\" has no parameter \"" + k + "\"");
    if (!std::isfinite(v)) return fail("parameter \"" + k + "\" is not finite");
    p[k] = v;
  }
  const glm::dvec3 c = 0.5 * (lo + hi);
  const glm::dvec3 size = hi - lo;
  // Maps the box onto the unit cube, for fields defined there.
  auto unit = [lo, size](const glm::dvec3& x) { return (x - lo) / size; };
  const std::string n(name);
  if (n == "cavity") return AnalyticField{[unit](const glm::dvec3& x) { return cavity_velocity(unit(x)); }};
  if (n == "uniform") {
    const glm::dvec3 v(p["vx"], p["vy"], p["vz"]);
    return AnalyticField{[v](const glm::dvec3&) { return v; }};
  }
  if (n == "rotation") {
    const double w = p["omega"];
    return AnalyticField{[c, w](const glm::dvec3& x) { return glm::dvec3(-w * (x.y - c.y), w * (x.x - c.x), 0.0); }};
  }
  if (n == "abc") {
    const double A = p["A"], B = p["B"], C = p["C"];
    constexpr double tau = 2.0 * std::numbers::pi;
    return AnalyticField{[=](const glm::dvec3& x) {
      const glm::dvec3 q = tau * unit(x);
      SinCos3& m = sincos_memo();
      m.x.at(q.x);
      m.y.at(q.y);
      m.z.at(q.z);
      return glm::dvec3(A * m.z.s + C * m.y.c, B * m.x.s + A * m.z.c, C * m.y.s + B * m.x.c);
    }};
  }
  if (n == "hill") {
    const double a = p["radius"] > 0 ? p["radius"] : 0.35 * std::min({size.x, size.y, size.z});
    const double U = p["U"];
    return AnalyticField{[=](const glm::dvec3& x) { return hill_velocity(x, c, a, U); }};
  }
  if (n == "saddle") {
    return AnalyticField{[c](const glm::dvec3& x) { return glm::dvec3(x.x - c.x, x.y - c.y, -2.0 * (x.z - c.z)); }};
  }
  if (n == "tornado") {
    const double t = p["time"];
    return AnalyticField{[unit, t](const glm::dvec3& x) { return tornado_velocity(unit(x), t); }};
  }
  if (n == "cylinder") {
    const double R = p["radius"] > 0 ? p["radius"] : 0.15 * std::min(size.x, size.y);
    const double U = p["U"];
    return AnalyticField{[=](const glm::dvec3& x) {
      const double dx = x.x - c.x, dy = x.y - c.y;
      const double r2 = dx * dx + dy * dy;
      if (r2 <= R * R) return glm::dvec3(0.0);
      // Complex potential U (z + R^2 / z): u - i v = U (1 - R^2 / z^2).
      const double q = R * R / (r2 * r2);
      return glm::dvec3(U * (1.0 - q * (dx * dx - dy * dy)), -U * q * 2.0 * dx * dy, 0.0);
    }};
  }
  if (n == "stiff") {
    const double k = p["k"];
    return AnalyticField{[c, k](const glm::dvec3& x) { return glm::dvec3(1.0, -k * (x.y - c.y), 0.0); }};
  }
  return fail("unknown analytic field \"" + n + "\"");
}

void sample_field_planes(const AnalyticField& f, const Placement& placement, int k0, int k1, VectorVolume& out) {
  const Dims dims = out.dims();
  if (k0 < 0 || k1 > dims.z || k0 > k1) throw std::invalid_argument("sample_field_planes: planes out of range");
  tbb::parallel_for(tbb::blocked_range<int>(k0, k1), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k != r.end(); ++k) {
      for (int j = 0; j < dims.y; ++j) {
        for (int i = 0; i < dims.x; ++i) {
          const glm::dvec3 p = placement.origin + (glm::dvec3(i, j, k) + 0.5) * placement.spacing;
          out.at(i, j, k) = glm::vec3(f(p));
        }
      }
    }
  });
}

VectorVolume sample_field(const AnalyticField& f, Dims dims, const Placement& placement) {
  VectorVolume out(dims);
  sample_field_planes(f, placement, 0, dims.z, out);
  return out;
}

float max_speed(const VectorVolume& field) {
  return max_speed_planes(field, 0, field.dims().z);
}

float max_speed_planes(const VectorVolume& field, int k0, int k1) {
  if (k0 < 0 || k1 > field.dims().z || k0 > k1) throw std::invalid_argument("max_speed_planes: planes out of range");
  const auto& v = field.values();
  const std::size_t plane = static_cast<std::size_t>(field.dims().x) * field.dims().y;
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(plane * k0, plane * k1), 0.0f,
      [&](const tbb::blocked_range<std::size_t>& r, float m) {
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
          const glm::vec3& a = v[n];
          // Scale by the largest component first so that |v| neither overflows nor
          // underflows for magnitudes from 1e-30 to 1e30.
          const float c = std::max({std::abs(a.x), std::abs(a.y), std::abs(a.z)});
          if (!std::isfinite(c) || c == 0.0f) continue;
          const float s = c * glm::length(a / c);
          if (std::isfinite(s)) m = std::max(m, s);
        }
        return m;
      },
      [](float a, float b) { return std::max(a, b); });
}

}  // namespace vlic::flow
