#include "vlic/flow/subset.h"

#include "vlic/flow/internal/parallel.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlic::flow {

namespace {

using internal::for_each_index;

bool finite(const glm::dvec3& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

void check_placement(const Placement& placement, const char* who) {
  const glm::dvec3& s = placement.spacing;
  if (!finite(placement.origin) || !finite(s) || !(s.x > 0.0 && s.y > 0.0 && s.z > 0.0))
    throw std::invalid_argument(std::string(who) + ": placement needs a finite origin and spacing > 0");
}

// ---------------------------------------------------------------------------------------
// Voxelization by +x rays, one per (j, k) column of voxel centres.
//
// Vertices are mapped once to grid coordinates, in which the centre of voxel (i, j, k) is
// the integer point (i, j, k); a column is then the line (y, z) = (j, k), exactly. Whether
// a column passes through a triangle's yz-projection is decided by the three edge
// functions. Each edge function is computed from the edge's endpoints in a canonical
// order (lexicographic in (y, z)) and negated as needed, so the two triangles that share
// an edge get exactly opposite values: a column is on the same side of the edge for both.
// A column exactly on an edge (value 0) belongs to the triangle for which the edge,
// traversed counter-clockwise, points "down-left" (d.z < 0, or d.z == 0 and d.y > 0):
// of the two triangles on either side of a shared edge exactly one takes it, and at a
// vertex shared by a fan exactly one triangle does (the top-left rule of rasterizers). A
// triangle seen edge-on (every edge function zero) takes no column. Along x the crossing
// counts for the centres before it: centre i is inside when an odd number of crossings
// lie at x > i.

// Vertices in grid coordinates. Checked in parallel; on failure the first bad vertex or
// triangle is named (the same one whatever the thread count).
std::vector<glm::dvec3> to_grid(const TriMesh& mesh, const Placement& placement, const char* who) {
  const std::size_t nv = mesh.positions.size();
  std::vector<glm::dvec3> g(nv);
  std::atomic<bool> bad{false};
  for_each_index(nv, [&](std::size_t n) {
    g[n] = (mesh.positions[n] - placement.origin) / placement.spacing - 0.5;
    if (!finite(mesh.positions[n]) || !finite(g[n])) bad.store(true, std::memory_order_relaxed);
  });
  if (bad)
    for (std::size_t n = 0; n < nv; ++n)
      if (!finite(mesh.positions[n]) || !finite(g[n]))
        throw std::invalid_argument(std::string(who) + ": vertex " + std::to_string(n) + " is not finite" +
                                    (finite(mesh.positions[n]) ? " in grid units" : ""));
  for_each_index(mesh.triangles.size(), [&](std::size_t t) {
    for (std::uint32_t idx : mesh.triangles[t])
      if (idx >= nv) bad.store(true, std::memory_order_relaxed);
  });
  if (bad)
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
      for (std::uint32_t idx : mesh.triangles[t])
        if (idx >= nv)
          throw std::invalid_argument(std::string(who) + ": triangle " + std::to_string(t) + " uses vertex " +
                                      std::to_string(idx) + " of " + std::to_string(nv));
  return g;
}

bool yz_less(const glm::dvec3& a, const glm::dvec3& b) {
  return a.y < b.y || (a.y == b.y && a.z < b.z);
}

// Twice the signed area of (a, b, p) in the yz plane, with (a, b) in canonical order so
// that the value for (b, a) is exactly its negation. Also reports whether a column on the
// edge belongs to the side where the value is positive (the edge traversed a -> b with
// the triangle on its left).
struct EdgeValue {
  double e;
  bool takes_tie_if_left;  // the rule for the direction a -> b
};

EdgeValue edge_value(const glm::dvec3& a, const glm::dvec3& b, double py, double pz) {
  const bool swap = yz_less(b, a);
  const glm::dvec3& lo = swap ? b : a;
  const glm::dvec3& hi = swap ? a : b;
  const double dy = hi.y - lo.y;
  const double dz = hi.z - lo.z;
  const double e = dy * (pz - lo.z) - dz * (py - lo.y);
  // Down-left rule for the direction lo -> hi; the direction hi -> lo gets the opposite.
  const bool rule = dz < 0.0 || (dz == 0.0 && dy > 0.0);
  return {swap ? -e : e, swap ? !rule : rule};
}

// The x at which column (py, pz) crosses triangle (a, b, c), if it does.
bool column_crossing(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c, double py, double pz, double& x) {
  const EdgeValue ea = edge_value(b, c, py, pz);  // opposite a: a's weight
  const EdgeValue eb = edge_value(c, a, py, pz);
  const EdgeValue ec = edge_value(a, b, py, pz);
  // Orientation: the sign the non-zero values share; mixed signs mean outside.
  int sign = 0;
  for (double e : {ea.e, eb.e, ec.e}) {
    if (e == 0.0) continue;
    const int s = e > 0.0 ? 1 : -1;
    if (sign == 0)
      sign = s;
    else if (s != sign)
      return false;
  }
  if (sign == 0) return false;  // edge-on, or degenerate
  // Ties: for a counter-clockwise (sign > 0) triangle the edge runs a -> b as stored; for
  // a clockwise one, counter-clockwise traversal runs it b -> a, the opposite rule.
  for (const EdgeValue& ev : {ea, eb, ec})
    if (ev.e == 0.0 && (sign > 0 ? !ev.takes_tie_if_left : ev.takes_tie_if_left)) return false;
  const double wa = sign * ea.e, wb = sign * eb.e, wc = sign * ec.e;
  const double w = wa + wb + wc;
  // Relative to a, and clamped to the triangle's x range: exact for a face of constant x
  // (a face on a centre plane keeps the half-open rule along x).
  x = a.x + (wb * (b.x - a.x) + wc * (c.x - a.x)) / w;
  x = std::clamp(x, std::min({a.x, b.x, c.x}), std::max({a.x, b.x, c.x}));
  return std::isfinite(x);
}

int clamp_floor(double v, int lo, int hi) {
  if (!(v >= lo)) return lo - 1;
  if (v >= hi) return hi;
  return static_cast<int>(std::floor(v));
}
int clamp_ceil(double v, int lo, int hi) {
  if (v <= lo) return lo;
  if (!(v <= hi)) return hi + 1;
  return static_cast<int>(std::ceil(v));
}

// Calls set(index) for every voxel centre inside `mesh`; each voxel at most once, every
// z slice by one task (so `set` may write the voxel without synchronisation).
template <class Set>
void for_each_inside(const TriMesh& mesh, Dims dims, const Placement& placement, const char* who, Set&& set) {
  check_dims(dims);
  check_placement(placement, who);
  const std::vector<glm::dvec3> g = to_grid(mesh, placement, who);

  // Triangles per z slice (CSR), each with its column range.
  struct Span {
    int j0, j1, k0, k1;
  };
  const std::size_t nt = mesh.triangles.size();
  std::vector<Span> span(nt);
  for_each_index(nt, [&](std::size_t t) {
    const auto& tri = mesh.triangles[t];
    const glm::dvec3& a = g[tri[0]];
    const glm::dvec3& b = g[tri[1]];
    const glm::dvec3& c = g[tri[2]];
    Span s;
    s.j0 = clamp_ceil(std::min({a.y, b.y, c.y}), 0, dims.y - 1);
    s.j1 = clamp_floor(std::max({a.y, b.y, c.y}), 0, dims.y - 1);
    s.k0 = clamp_ceil(std::min({a.z, b.z, c.z}), 0, dims.z - 1);
    s.k1 = clamp_floor(std::max({a.z, b.z, c.z}), 0, dims.z - 1);
    if (s.j0 > s.j1 || s.k0 > s.k1) s.k1 = s.k0 - 1;  // touches no column
    span[t] = s;
  });
  std::vector<std::size_t> start(static_cast<std::size_t>(dims.z) + 1, 0);
  for (std::size_t t = 0; t < nt; ++t)
    for (int k = span[t].k0; k <= span[t].k1; ++k) ++start[static_cast<std::size_t>(k) + 1];
  for (std::size_t k = 0; k < static_cast<std::size_t>(dims.z); ++k) start[k + 1] += start[k];
  std::vector<std::uint32_t> list(start.back());
  {
    std::vector<std::size_t> fill(start.begin(), start.end() - 1);
    for (std::size_t t = 0; t < nt; ++t)
      for (int k = span[t].k0; k <= span[t].k1; ++k)
        list[fill[static_cast<std::size_t>(k)]++] = static_cast<std::uint32_t>(t);
  }

  tbb::parallel_for(tbb::blocked_range<int>(0, dims.z, 1), [&](const tbb::blocked_range<int>& r) {
    std::vector<std::vector<double>> cross(static_cast<std::size_t>(dims.y));
    for (int k = r.begin(); k != r.end(); ++k) {
      for (auto& c : cross) c.clear();
      for (std::size_t n = start[static_cast<std::size_t>(k)]; n < start[static_cast<std::size_t>(k) + 1]; ++n) {
        const std::uint32_t t = list[n];
        const auto& tri = mesh.triangles[t];
        for (int j = span[t].j0; j <= span[t].j1; ++j) {
          double x;
          if (column_crossing(g[tri[0]], g[tri[1]], g[tri[2]], j, k, x))
            cross[static_cast<std::size_t>(j)].push_back(x);
        }
      }
      for (int j = 0; j < dims.y; ++j) {
        std::vector<double>& xs = cross[static_cast<std::size_t>(j)];
        if (xs.empty()) continue;
        std::sort(xs.begin(), xs.end());
        // Centre i is inside when the number of crossings at x > i is odd.
        std::size_t below = 0;  // crossings at x <= i
        const std::size_t row = (static_cast<std::size_t>(k) * dims.y + j) * dims.x;
        for (int i = 0; i < dims.x; ++i) {
          while (below < xs.size() && xs[below] <= i) ++below;
          if (below == xs.size()) break;
          if ((xs.size() - below) % 2 == 1) set(row + static_cast<std::size_t>(i));
        }
      }
    }
  });
}

// ---------------------------------------------------------------------------------------
// Arrival time.

bool inside_box(const glm::dvec3& p, const Box& box) {
  return p.x >= box.lo.x && p.x <= box.hi.x && p.y >= box.lo.y && p.y <= box.hi.y && p.z >= box.lo.z && p.z <= box.hi.z;
}

// The seed as a test on one step of a path: the fraction of the step at which it is
// first crossed (into the sphere, or through the rectangle within its extents).
struct SeedTest {
  SeedShape::Kind kind;
  glm::dvec3 c, n, u, w;
  double half_u = 0, half_w = 0, r = 0;  // box: r is half its diagonal
  glm::dvec3 half{0.0};                  // box: half sides along u, w, n

  [[nodiscard]] glm::dvec3 local(const glm::dvec3& d) const { return {glm::dot(d, u), glm::dot(d, w), glm::dot(d, n)}; }

  // On the seed: on the rectangle, or inside the sphere or the box.
  [[nodiscard]] bool on_seed(const glm::dvec3& p) const {
    if (kind == SeedShape::Kind::kSphere) return glm::dot(p - c, p - c) <= r * r;
    if (kind == SeedShape::Kind::kBox) {
      const glm::dvec3 l = local(p - c);
      return std::abs(l.x) <= half.x && std::abs(l.y) <= half.y && std::abs(l.z) <= half.z;
    }
    const glm::dvec3 d = p - c;
    return glm::dot(d, n) == 0.0 && within(d);
  }
  [[nodiscard]] bool within(const glm::dvec3& d) const {
    return std::abs(glm::dot(d, u)) <= half_u && std::abs(glm::dot(d, w)) <= half_w;
  }
  // Fraction f in (0, 1] of the step p -> q at which the path meets the seed, or < 0.
  [[nodiscard]] double crossing(const glm::dvec3& p, const glm::dvec3& q) const {
    if (kind == SeedShape::Kind::kRectangle) {
      const double d0 = glm::dot(p - c, n);
      const double d1 = glm::dot(q - c, n);
      if (d0 == 0.0) return -1.0;                              // left the plane: taken before
      if (d1 != 0.0 && (d0 > 0.0) == (d1 > 0.0)) return -1.0;  // same side
      const double f = d0 / (d0 - d1);
      return within(p + f * (q - p) - c) ? f : -1.0;
    }
    if (kind == SeedShape::Kind::kBox) {
      // Slabs: the entry is the latest of the three entries, if before every exit.
      const glm::dvec3 a = local(p - c), d = local(q - p);
      double t0 = 0.0, t1 = 1.0;
      for (int k = 0; k < 3; ++k) {
        if (d[k] == 0.0) {
          if (std::abs(a[k]) > half[k]) return -1.0;
          continue;
        }
        double e0 = (-half[k] - a[k]) / d[k], e1 = (half[k] - a[k]) / d[k];
        if (e0 > e1) std::swap(e0, e1);
        t0 = std::max(t0, e0);
        t1 = std::min(t1, e1);
        if (t0 > t1) return -1.0;
      }
      return t0 > 0.0 ? t0 : -1.0;  // p is outside (on_seed was false), so t0 > 0 on a hit
    }
    // Chord p -> q against the sphere: smallest f in [0, 1] with |p + f (q - p) - c| = r.
    const glm::dvec3 d = q - p;
    const glm::dvec3 m = p - c;
    const double a = glm::dot(d, d);
    const double b = glm::dot(m, d);
    const double cc = glm::dot(m, m) - r * r;  // > 0: p is outside
    if (a == 0.0) return -1.0;
    const double disc = b * b - a * cc;
    if (disc < 0.0) return -1.0;
    // Entry root, written to avoid cancellation: f = cc / (-b + sqrt(disc)).
    const double den = -b + std::sqrt(disc);
    if (!(den > 0.0)) return -1.0;
    const double f = cc / den;
    return f <= 1.0 ? f : -1.0;
  }
};

SeedTest make_seed_test(const SeedShape& seed) {
  SeedTest s;
  s.kind = seed.kind;
  s.c = seed.centre;
  if (!finite(seed.centre)) throw std::invalid_argument("arrival_time: seed centre is not finite");
  if (seed.kind == SeedShape::Kind::kSphere) {
    if (!(seed.radius > 0.0) || !std::isfinite(seed.radius))
      throw std::invalid_argument("arrival_time: sphere radius must be finite and > 0");
    s.r = seed.radius;
    return s;
  }
  if (seed.kind != SeedShape::Kind::kRectangle && seed.kind != SeedShape::Kind::kBox)
    throw std::invalid_argument("arrival_time: unknown seed kind");
  const double nl = glm::length(seed.normal);
  if (!finite(seed.normal) || !(nl > 0.0) || !std::isfinite(nl))
    throw std::invalid_argument("arrival_time: rectangle normal must be finite and non-zero");
  s.n = seed.normal / nl;
  const glm::dvec3 u = seed.u_axis - glm::dot(seed.u_axis, s.n) * s.n;
  const double ul = glm::length(u);
  if (!finite(seed.u_axis) || !(ul > 1e-12 * glm::length(seed.u_axis)))
    throw std::invalid_argument("arrival_time: rectangle u_axis must be finite and not parallel to the normal");
  s.u = u / ul;
  s.w = glm::cross(s.n, s.u);
  if (!(seed.extent.x > 0.0 && seed.extent.y > 0.0) || !std::isfinite(seed.extent.x) || !std::isfinite(seed.extent.y))
    throw std::invalid_argument("arrival_time: rectangle extents must be finite and > 0");
  if (seed.kind == SeedShape::Kind::kBox) {
    if (!(seed.size.x > 0.0 && seed.size.y > 0.0 && seed.size.z > 0.0) || !finite(seed.size))
      throw std::invalid_argument("arrival_time: box size must be finite and > 0");
    s.half = 0.5 * seed.size;
    s.r = glm::length(s.half);
    return s;
  }
  s.half_u = 0.5 * seed.extent.x;
  s.half_w = 0.5 * seed.extent.y;
  return s;
}

}  // namespace

ByteVolume voxelize_closed(const TriMesh& closed, Dims dims, const Placement& placement) {
  check_dims(dims);
  ByteVolume out(dims);
  std::uint8_t* data = out.data();
  for_each_inside(closed, dims, placement, "voxelize_closed", [data](std::size_t n) { data[n] = 1; });
  return out;
}

std::vector<int> priority_order(const SubsetPriority& p, int steps) {
  std::vector<bool> listed(static_cast<std::size_t>(std::max(steps, 0)), false);
  std::vector<int> order;
  order.reserve(listed.size());
  for (const int k : p.first) {
    if (k < 0 || k >= steps) {
      throw std::invalid_argument("subset priority: volume " + std::to_string(k) + " outside [0, " +
                                  std::to_string(steps - 1) + "]");
    }
    if (listed[static_cast<std::size_t>(k)])
      throw std::invalid_argument("subset priority: volume " + std::to_string(k) + " listed twice");
    listed[static_cast<std::size_t>(k)] = true;
    order.push_back(k);
  }
  const bool latest = p.rule == SubsetPriority::Rule::kLatest;
  for (int i = 0; i < steps; ++i) {
    const int k = latest ? steps - 1 - i : i;
    if (!listed[static_cast<std::size_t>(k)]) order.push_back(k);
  }
  return order;
}

ByteVolume lagrangian_subsets(const TimeSurfaces& ts, Dims dims, const Placement& placement,
                              const SubsetPriority& priority) {
  const int steps = ts.steps();
  if (steps > 254)
    throw std::invalid_argument("lagrangian_subsets: " + std::to_string(steps) + " time volumes, at most 254");
  const std::vector<int> order = priority_order(priority, steps);
  check_dims(dims);
  ByteVolume out(dims);
  std::uint8_t* data = out.data();
  for (const int k : order) {
    const TriMesh vol = closed_time_volume(ts, k, k + 1);
    const auto value = static_cast<std::uint8_t>(k + 1);
    // In priority order: only voxels no volume before it took.
    for_each_inside(vol, dims, placement, "lagrangian_subsets", [data, value](std::size_t n) {
      if (data[n] == kNoSubset) data[n] = value;
    });
  }
  return out;
}

namespace {

// Checks the arguments (in the order arrival_time always has), and makes the seed's test.
SeedTest check_arrival(bool has_field, const SeedShape& seed, const Box& box, Dims dims, const Placement& placement,
                       const ArrivalOptions& opt) {
  check_dims(dims);
  check_placement(placement, "arrival_time");
  if (!has_field) throw std::invalid_argument("arrival_time: no velocity field");
  if (!(opt.dt > 0.0) || !std::isfinite(opt.dt)) throw std::invalid_argument("arrival_time: dt must be finite and > 0");
  if (opt.substeps < 1 || opt.substeps > 1024) throw std::invalid_argument("arrival_time: substeps outside [1, 1024]");
  if (!(opt.t_max >= 0.0) || !std::isfinite(opt.t_max))
    throw std::invalid_argument("arrival_time: t_max must be finite and >= 0");
  if (!finite(box.lo) || !finite(box.hi) || !(box.lo.x <= box.hi.x && box.lo.y <= box.hi.y && box.lo.z <= box.hi.z))
    throw std::invalid_argument("arrival_time: box must be finite with lo <= hi");
  if (opt.t_max / (opt.dt / opt.substeps) > 1e8)
    throw std::invalid_argument("arrival_time: t_max / (dt / substeps) exceeds 1e8 steps");
  return make_seed_test(seed);
}

// The field behind a VelocityField: no bound on its speed is known.
struct FunctionSampler {
  static constexpr int kLanes = 1;  // v is called exactly as often as one path needs
  const VelocityField& v;
  glm::dvec3 operator()(const glm::dvec3& p) const { return v(p); }
};

// sampled_velocity() without the std::function: voxel (i, j, k) centred at
// origin + (i + 0.5) spacing, clamped to the edge voxels, trilinear in float as
// sample_trilinear does it (the same operations: the same velocities), inlined.
struct VolumeSampler {
  static constexpr int kLanes = 8;
  const glm::vec3* data;
  glm::dvec3 origin, inv, top;  // top: the last voxel's coordinates
  glm::ivec3 last;
  std::ptrdiff_t sy, sz;  // strides of j and k
  VolumeSampler(const VectorVolume& f, const Placement& placement)
      : data(f.data()),
        origin(placement.origin),
        inv(1.0 / placement.spacing),
        top(glm::dvec3(f.dims().vec()) - 1.0),
        last(f.dims().vec() - 1),
        sy(f.dims().x),
        sz(std::ptrdiff_t(f.dims().x) * f.dims().y) {}
  glm::dvec3 operator()(const glm::dvec3& p) const {
    if (!finite(p)) return glm::dvec3(std::numeric_limits<double>::quiet_NaN());
    // Voxel coordinates, centres at integers. Clamping before the narrowing gives the
    // float that sampled_velocity's two clamps give (rounding is monotonic, the ends are
    // whole numbers).
    const glm::vec3 f(glm::clamp((p - origin) * inv - 0.5, glm::dvec3(0.0), top));
    const glm::ivec3 i0(f);  // f >= 0: truncation is floor
    const glm::vec3 w = f - glm::vec3(i0);
    const std::ptrdiff_t dx = i0.x < last.x ? 1 : 0, dy = i0.y < last.y ? sy : 0, dz = i0.z < last.z ? sz : 0;
    const glm::vec3* c = data + (i0.z * sz + i0.y * sy + i0.x);
    auto lerp = [](const glm::vec3& a, const glm::vec3& b, float t) { return a + (b - a) * t; };
    const glm::vec3 c00 = lerp(c[0], c[dx], w.x);
    const glm::vec3 c10 = lerp(c[dy], c[dy + dx], w.x);
    const glm::vec3 c01 = lerp(c[dz], c[dz + dx], w.x);
    const glm::vec3 c11 = lerp(c[dz + dy], c[dz + dy + dx], w.x);
    return glm::dvec3(lerp(lerp(c00, c10, w.y), lerp(c01, c11, w.y), w.z));
  }
};

// A lower bound on the time a path from p needs to reach the seed, for the early exit in
// trace_arrival: a path that cannot reach it in the time left ends kNotReached anyway, so
// stopping it changes nothing. Known for a sampled field, whose trilinear samples
// (clamped at the border) are convex combinations of voxel values: no sample is larger
// than the voxels it combines, up to the float rounding of the interpolation (a few ulps
// of the largest component), which `slack` covers many times over.
//
// Sphere: a path moves at most (time) * (largest voxel speed).
// Rectangle: the path must cross the plane, and its signed distance s = (p - c) . n
// changes per step by at most the step times the largest |k . n| of the step's four
// samples, all within 2 h B of any point of the step's segment in s (B the largest
// |v . n| of all voxels). So with Bhat(s) the largest |v . n| of the voxels whose
// samples reach distances within 2 h B of s, a path needs at least the integral of
// ds / Bhat(s) from 0 to its distance: tabulated per bin of s, counting only the bins
// strictly between (the others partly crossed).
struct Reach {
  bool known = false;
  bool sphere = false;
  glm::dvec3 c{0.0}, n{0.0};
  double r = 0.0, speed = 0.0;   // sphere: radius and largest voxel speed
  double s0 = 0.0, inv_w = 0.0;  // rectangle: bin b covers s in [s0 + b w, s0 + (b + 1) w)
  std::vector<double> time;      // lower bound of the time from bin b to the plane
  double slack = 0.0;            // world units: rounding of positions and distances

  [[nodiscard]] double time_to_seed(const glm::dvec3& p) const {
    if (!known) return 0.0;
    // A zero field (speed 0): +inf, an exit, or NaN on the sphere, none.
    if (sphere) return std::max(0.0, glm::length(p - c) - r - slack) / speed;
    const double sd = glm::dot(p - c, n);
    // Nearer the plane by `slack`, which only lowers the bound.
    const double sn = sd > 0.0 ? std::max(0.0, sd - slack) : std::min(0.0, sd + slack);
    const double b = std::floor((sn - s0) * inv_w);
    const double top = double(time.size() - 1);
    return time[static_cast<std::size_t>(b >= 0.0 ? (b <= top ? b : top) : 0.0)];
  }
};

Reach make_reach(const VectorVolume& field, const Placement& fp, const SeedTest& st, const Box& box, double h) {
  struct Max {
    double dn = 0.0, sp = 0.0, comp = 0.0;
    bool bad = false;
  };
  const glm::vec3* d = field.data();
  const Max m = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, field.size(), 1 << 16), Max{},
      [&](const tbb::blocked_range<std::size_t>& rg, Max a) {
        for (std::size_t i = rg.begin(); i != rg.end(); ++i) {
          const glm::dvec3 v(d[i]);
          if (!finite(v))
            a.bad = true;
          else {
            a.dn = std::max(a.dn, std::abs(glm::dot(v, st.n)));
            a.sp = std::max(a.sp, glm::length(v));
            a.comp = std::max({a.comp, std::abs(v.x), std::abs(v.y), std::abs(v.z)});
          }
        }
        return a;
      },
      [](Max a, const Max& b) {
        a.dn = std::max(a.dn, b.dn), a.sp = std::max(a.sp, b.sp), a.comp = std::max(a.comp, b.comp);
        a.bad = a.bad || b.bad;
        return a;
      });
  Reach R;
  if (m.bad) return R;  // a NaN or infinite voxel: no bound
  const double vslack = 1e-5 * m.comp;
  auto inflate = [vslack](double x) { return (x + vslack) * (1.0 + 1e-3); };
  const glm::dvec3 far = glm::max(glm::abs(box.lo), glm::abs(box.hi));
  R.known = true;
  R.c = st.c;
  R.n = st.n;
  R.r = st.r;
  // Rounding of a position: under an ulp of its largest coordinate per step, for at most
  // 1e8 steps; of the distance: a few ulps of |p| + |c|.
  R.slack = 1e-6 * (glm::length(far) + glm::length(st.c) + st.r);
  if (st.kind != SeedShape::Kind::kRectangle) {
    // A box lies inside its circumscribed sphere: the sphere's bound holds for it.
    R.sphere = true;
    R.speed = inflate(m.sp);
    return R;
  }

  // Bins over the box's range of s (widened by the window) and the plane.
  const Dims dims = field.dims();
  const glm::dvec3& sp = fp.spacing;
  const double window = 2.0 * h * inflate(m.dn) + R.slack;
  const double half = std::abs(st.n.x) * sp.x + std::abs(st.n.y) * sp.y + std::abs(st.n.z) * sp.z;
  double lo = 0.0, hi = 0.0;
  for (int corner = 0; corner < 8; ++corner) {
    const glm::dvec3 q((corner & 1) ? box.hi.x : box.lo.x, (corner & 2) ? box.hi.y : box.lo.y,
                       (corner & 4) ? box.hi.z : box.lo.z);
    const double s = glm::dot(q - st.c, st.n);
    lo = std::min(lo, s - window), hi = std::max(hi, s + window);
  }
  const double w = std::max(std::min({sp.x, sp.y, sp.z}), (hi - lo) / 65536.0);
  const int nb = std::max(1, static_cast<int>(std::ceil((hi - lo) / w)));
  R.s0 = lo;
  R.inv_w = 1.0 / w;
  auto bin = [&](double s) {  // as time_to_seed() computes it
    const double b = std::floor((s - R.s0) * R.inv_w);
    return b <= 0.0 ? 0 : b >= nb - 1 ? nb - 1 : static_cast<int>(b);
  };
  // Per voxel, the range of s its samples reach (beyond the grid, clamping carries the
  // edge voxels on to infinity), widened by the window: its |v . n| goes to the bins of
  // that range. Voxels of one bin of centres share the finite part of the range (widened
  // by a bin); the infinite parts accumulate as running maxima.
  std::vector<double> at(static_cast<std::size_t>(nb), 0.0), down(at), up(at);  // down: to -inf, up: to +inf
  const int reach_bins = static_cast<int>(std::ceil((half + window) / w)) + 1;
  auto raise = [](double& x, double y) { x = std::max(x, y); };
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        const glm::ivec3 ijk(i, j, k);
        const glm::dvec3 centre = fp.origin + (glm::dvec3(ijk) + 0.5) * sp;
        const double vn = std::abs(glm::dot(glm::dvec3(d[field.index(i, j, k)]), st.n));
        const int b = bin(glm::dot(centre - st.c, st.n));
        raise(at[b], vn);
        bool to_lo = false, to_hi = false;
        for (int a = 0; a < 3; ++a) {
          if (st.n[a] == 0.0) continue;
          if (ijk[a] == 0) (st.n[a] > 0.0 ? to_lo : to_hi) = true;
          if (ijk[a] == dims.vec()[a] - 1) (st.n[a] > 0.0 ? to_hi : to_lo) = true;
        }
        if (to_lo) raise(down[std::min(nb - 1, b + reach_bins)], vn);
        if (to_hi) raise(up[std::max(0, b - reach_bins)], vn);
      }
  for (int b = nb - 2; b >= 0; --b) down[b] = std::max(down[b], down[b + 1]);
  for (int b = 1; b < nb; ++b) up[b] = std::max(up[b], up[b - 1]);
  std::vector<double> bound(static_cast<std::size_t>(nb));
  for (int b = 0; b < nb; ++b) {
    double x = std::max(down[b], up[b]);
    for (int o = std::max(0, b - reach_bins); o <= std::min(nb - 1, b + reach_bins); ++o) x = std::max(x, at[o]);
    bound[b] = inflate(x);
  }
  // Time from bin b to the plane's bin z, over the bins strictly between.
  const int z = bin(0.0);
  R.time.assign(static_cast<std::size_t>(nb), 0.0);
  for (int b = z + 2; b < nb; ++b) R.time[b] = R.time[b - 1] + w / bound[b - 1];
  for (int b = z - 2; b >= 0; --b) R.time[b] = R.time[b + 1] + w / bound[b + 1];
  return R;
}

// The per-voxel trace, for any sampler.
template <class Sampler>
ScalarVolume trace_arrival(const Sampler& v, const SeedTest& st, const Box& box, Dims dims, const Placement& placement,
                           const ArrivalOptions& opt, const Reach& reach) {
  const double h = opt.dt / opt.substeps;  // backwards: the path uses -h
  // A path stalls where the speed is below 1e-12 box diagonals per unit time: it would
  // take 1e12 time units to cross the box, far beyond any t_max surfaces are built for.
  const double stall = 1e-12 * glm::length(box.hi - box.lo);
  auto out_of_reach = [&](const glm::dvec3& p, double t) {
    return reach.time_to_seed(p) > (opt.t_max - t) * (1.0 + 1e-9);  // false for NaN
  };

  ScalarVolume tau(dims, kNotReached);
  float* out = tau.data();
  const std::size_t nx = static_cast<std::size_t>(dims.x), ny = static_cast<std::size_t>(dims.y);

  // Sampler::kLanes paths are traced side by side, one RK4 stage of all of them after the
  // other: the samples of different paths are independent, so the processor overlaps
  // them (one path is a chain of dependent samples). Each path is the same sequence of
  // operations as alone; a lane that finishes takes the next voxel of the block.
  constexpr int W = Sampler::kLanes;
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, dims.count(), 1 << 12), [&](const tbb::blocked_range<std::size_t>& r) {
        std::size_t next = r.begin();
        std::array<std::size_t, W> idx{};
        std::array<glm::dvec3, W> p{}, k1{}, k2{}, k3{}, k4{};
        std::array<double, W> t{}, hs{};
        std::array<bool, W> alive{};
        // The next voxel that needs a path, in lane l; false when the block has none left.
        auto start = [&](int l) {
          while (next != r.end()) {
            const std::size_t n = next++;
            const std::size_t i = n % nx, j = (n / nx) % ny, k = n / (nx * ny);
            const glm::dvec3 c =
                placement.origin + (glm::dvec3(double(i), double(j), double(k)) + 0.5) * placement.spacing;
            if (st.on_seed(c)) {
              out[n] = 0.0f;
              continue;
            }
            if (!inside_box(c, box)) continue;
            idx[l] = n, p[l] = c, t[l] = 0.0;
            return true;
          }
          return false;
        };
        // Lane l at the start of a step of a live path, or false when the block is done.
        auto ready = [&](int l) {
          for (;;) {
            if (!alive[l] && !(alive[l] = start(l))) return false;
            if (t[l] < opt.t_max && !out_of_reach(p[l], t[l])) return true;
            alive[l] = false;
          }
        };
        for (;;) {
          bool any = false;
          for (int l = 0; l < W; ++l) any = ready(l) || any;
          if (!any) break;
          for (int l = 0; l < W; ++l) {
            if (!alive[l]) continue;
            hs[l] = -std::min(h, opt.t_max - t[l]);  // backwards
            k1[l] = v(p[l]);
            alive[l] = finite(k1[l]) && glm::length(k1[l]) >= stall;
          }
          for (int l = 0; l < W; ++l)
            if (alive[l]) k2[l] = v(p[l] + 0.5 * hs[l] * k1[l]);
          for (int l = 0; l < W; ++l)
            if (alive[l]) k3[l] = v(p[l] + 0.5 * hs[l] * k2[l]);
          for (int l = 0; l < W; ++l)
            if (alive[l]) k4[l] = v(p[l] + hs[l] * k3[l]);
          for (int l = 0; l < W; ++l) {
            if (!alive[l]) continue;
            const glm::dvec3 q = p[l] + (hs[l] / 6.0) * (k1[l] + 2.0 * k2[l] + 2.0 * k3[l] + k4[l]);
            alive[l] = false;
            if (!finite(q)) continue;
            const double f = st.crossing(p[l], q);
            if (f >= 0.0) {
              out[idx[l]] = static_cast<float>(t[l] + f * -hs[l]);
              continue;
            }
            if (!inside_box(q, box)) continue;
            alive[l] = true;
            p[l] = q;
            t[l] -= hs[l];
          }
        }
      });
  return tau;
}

}  // namespace

ScalarVolume arrival_time(const VelocityField& v, const SeedShape& seed, const Box& box, Dims dims,
                          const Placement& placement, const ArrivalOptions& opt) {
  const SeedTest st = check_arrival(static_cast<bool>(v), seed, box, dims, placement, opt);
  return trace_arrival(FunctionSampler{v}, st, box, dims, placement, opt, Reach{});
}

ScalarVolume arrival_time(const VectorVolume& field, const Placement& field_placement, const SeedShape& seed,
                          const Box& box, Dims dims, const Placement& placement, const ArrivalOptions& opt) {
  const SeedTest st = check_arrival(true, seed, box, dims, placement, opt);
  check_placement(field_placement, "arrival_time");
  return trace_arrival(VolumeSampler(field, field_placement), st, box, dims, placement, opt,
                       make_reach(field, field_placement, st, box, opt.dt / opt.substeps));
}

ByteVolume eulerian_subsets(const ScalarVolume& tau, double dt, int steps) {
  if (steps < 1 || steps > 254)
    throw std::invalid_argument("eulerian_subsets: steps " + std::to_string(steps) + " outside [1, 254]");
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("eulerian_subsets: dt must be finite and > 0");
  ByteVolume out(tau.dims());
  const double t_end = steps * dt;
  for_each_index(tau.size(), [&](std::size_t n) {
    const double t = tau.values()[n];
    if (!(t >= 0.0 && t < t_end)) return;  // also NaN and kNotReached
    const int s = std::min(static_cast<int>(std::floor(t / dt)), steps - 1);
    out.values()[n] = static_cast<std::uint8_t>(s + 1);
  });
  return out;
}

SubsetAgreement compare_subsets(const ByteVolume& lagrangian, const ByteVolume& eulerian, const ScalarVolume& tau,
                                const VelocityField& v, double dt, const Placement& placement) {
  if (!(lagrangian.dims() == eulerian.dims()) || !(lagrangian.dims() == tau.dims()))
    throw std::invalid_argument("compare_subsets: volumes differ in size");
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("compare_subsets: dt must be finite and > 0");
  check_placement(placement, "compare_subsets");
  if (!v) throw std::invalid_argument("compare_subsets: no velocity field");
  const Dims d = lagrangian.dims();
  const double reach = std::max({placement.spacing.x, placement.spacing.y, placement.spacing.z});
  const std::uint8_t* L = lagrangian.data();
  const std::uint8_t* E = eulerian.data();
  // A neighbour outside the volume counts as one without subset: the domain's border is
  // the region's border too.
  auto no_subset = [&](int i, int j, int k) {
    if (i < 0 || j < 0 || k < 0 || i >= d.x || j >= d.y || k >= d.z) return true;
    const std::size_t n = lagrangian.index(i, j, k);
    return L[n] == kNoSubset || E[n] == kNoSubset;
  };

  return tbb::parallel_reduce(
      tbb::blocked_range<int>(0, d.z, 1), SubsetAgreement{},
      [&](const tbb::blocked_range<int>& r, SubsetAgreement a) {
        for (int k = r.begin(); k != r.end(); ++k)
          for (int j = 0; j < d.y; ++j)
            for (int i = 0; i < d.x; ++i) {
              const std::size_t n = lagrangian.index(i, j, k);
              const std::uint8_t l = L[n], e = E[n];
              if (l == kNoSubset && e == kNoSubset) continue;
              ++a.voxels;
              if (l == e) continue;
              ++a.disagree;
              if (l == kNoSubset) ++a.only_eulerian;
              if (e == kNoSubset) ++a.only_lagrangian;
              bool near = no_subset(i - 1, j, k) || no_subset(i + 1, j, k) || no_subset(i, j - 1, k) ||
                          no_subset(i, j + 1, k) || no_subset(i, j, k - 1) || no_subset(i, j, k + 1);
              const double t = tau.values()[n];
              if (!near && std::isfinite(t)) {
                const glm::dvec3 p =
                    placement.origin + (glm::dvec3(double(i), double(j), double(k)) + 0.5) * placement.spacing;
                const glm::dvec3 vel = v(p);
                const double off = std::abs(t - std::round(t / dt) * dt);
                near = finite(vel) && off * glm::length(vel) < reach;
              }
              if (near) ++a.near_surface;
            }
        return a;
      },
      [](SubsetAgreement a, const SubsetAgreement& b) {
        a.voxels += b.voxels;
        a.disagree += b.disagree;
        a.near_surface += b.near_surface;
        a.only_lagrangian += b.only_lagrangian;
        a.only_eulerian += b.only_eulerian;
        return a;
      });
}

ByteVolume merge_subsets(const ByteVolume& lic, const ByteVolume& subsets, int bits, std::size_t* no_subset) {
  if (bits < 1 || bits > 7)
    throw std::invalid_argument("merge_subsets: bits " + std::to_string(bits) + " outside [1, 7]");
  if (!(lic.dims() == subsets.dims())) throw std::invalid_argument("merge_subsets: volumes differ in size");
  ByteVolume out(lic.dims());
  const unsigned mask = (1u << bits) - 1u;
  const std::uint8_t* l = lic.data();
  const std::uint8_t* s = subsets.data();
  std::uint8_t* o = out.data();
  for_each_index(out.size(), [&](std::size_t n) {
    const unsigned colour = unsigned(l[n]) >> bits;
    const unsigned sub = s[n];
    o[n] = static_cast<std::uint8_t>(sub == kNoSubset ? colour : (((sub - 1u) & mask) << (8 - bits)) | colour);
  });
  if (no_subset)
    *no_subset = static_cast<std::size_t>(std::count(subsets.values().begin(), subsets.values().end(), kNoSubset));
  return out;
}

}  // namespace vlic::flow
