#include "vlic/flow/time_surface.h"

#include "vlic/flow/sampler.h"

#include <glm/geometric.hpp>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <unordered_set>
#include <utility>

namespace vlic::flow {

namespace {

using Tri = std::array<std::uint32_t, 3>;

bool finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
bool finite(double x) {
  return std::isfinite(x);
}

std::uint64_t edge_key(std::uint32_t a, std::uint32_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | b;
}

[[noreturn]] void bad(const std::string& what) {
  throw std::invalid_argument(what);
}

// ---- Seeds -------------------------------------------------------------------------------

TriMesh rectangle_mesh(const SeedShape& s) {
  const glm::dvec3 n = glm::normalize(s.normal);
  const glm::dvec3 u = glm::normalize(s.u_axis - glm::dot(s.u_axis, n) * n);
  const glm::dvec3 v = glm::cross(n, u);  // (u, v, n) right-handed: u -> v is CCW seen from n
  const int ru = s.resolution.x, rv = s.resolution.y;
  TriMesh m;
  m.positions.reserve(static_cast<std::size_t>(ru + 1) * (rv + 1));
  for (int j = 0; j <= rv; ++j) {
    for (int i = 0; i <= ru; ++i) {
      const double fu = static_cast<double>(i) / ru - 0.5, fv = static_cast<double>(j) / rv - 0.5;
      m.positions.push_back(s.centre + fu * s.extent.x * u + fv * s.extent.y * v);
    }
  }
  m.triangles.reserve(static_cast<std::size_t>(2) * ru * rv);
  const auto id = [ru](int i, int j) { return static_cast<std::uint32_t>(j * (ru + 1) + i); };
  for (int j = 0; j < rv; ++j) {
    for (int i = 0; i < ru; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return m;
}

// The box's surface lattice points (i, j, k) in [0, r]^3 with one coordinate 0 or r, each
// once; quads of each face split in two, wound outwards.
TriMesh box_mesh(const SeedShape& s) {
  const glm::dvec3 n = glm::normalize(s.normal);
  const glm::dvec3 u = glm::normalize(s.u_axis - glm::dot(s.u_axis, n) * n);
  const glm::dvec3 w = glm::cross(n, u);
  const int r = s.resolution.x;
  TriMesh m;
  std::map<std::array<int, 3>, std::uint32_t> index;
  const auto vertex = [&](std::array<int, 3> ijk) {
    const auto [it, fresh] = index.try_emplace(ijk, static_cast<std::uint32_t>(m.positions.size()));
    if (fresh) {
      const glm::dvec3 f = glm::dvec3(ijk[0], ijk[1], ijk[2]) / static_cast<double>(r) - 0.5;
      m.positions.push_back(s.centre + f.x * s.size.x * u + f.y * s.size.y * w + f.z * s.size.z * n);
    }
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    for (const int side : {0, r}) {
      for (int i = 0; i < r; ++i) {
        for (int j = 0; j < r; ++j) {
          std::array<int, 3> q[4];
          for (int c = 0; c < 4; ++c) {
            q[c][axis] = side;
            q[c][a1] = i + ((c == 1 || c == 2) ? 1 : 0);
            q[c][a2] = j + ((c >= 2) ? 1 : 0);
          }
          const std::uint32_t v0 = vertex(q[0]), v1 = vertex(q[1]), v2 = vertex(q[2]), v3 = vertex(q[3]);
          // (a1, a2, axis) is a cyclic, right-handed order: CCW seen from +axis.
          if (side == r) {
            m.triangles.push_back({v0, v1, v2});
            m.triangles.push_back({v0, v2, v3});
          } else {
            m.triangles.push_back({v0, v2, v1});
            m.triangles.push_back({v0, v3, v2});
          }
        }
      }
    }
  }
  return m;
}

TriMesh icosphere_mesh(const SeedShape& s) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<glm::dvec3> unit = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                  {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : unit) p = glm::normalize(p);
  std::vector<Tri> tris = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                           {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                           {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int level = 0; level < s.subdivisions; ++level) {
    std::map<std::uint64_t, std::uint32_t> mid;
    const auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
      const auto [it, fresh] = mid.try_emplace(edge_key(a, b), static_cast<std::uint32_t>(unit.size()));
      if (fresh) unit.push_back(glm::normalize(unit[a] + unit[b]));
      return it->second;
    };
    std::vector<Tri> next;
    next.reserve(tris.size() * 4);
    for (const Tri& f : tris) {
      const std::uint32_t ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    tris = std::move(next);
  }
  // Outward winding whatever the table above says: the normal of each face points away
  // from the centre.
  for (Tri& f : tris) {
    const glm::dvec3 nrm = glm::cross(unit[f[1]] - unit[f[0]], unit[f[2]] - unit[f[0]]);
    if (glm::dot(nrm, unit[f[0]] + unit[f[1]] + unit[f[2]]) < 0) std::swap(f[1], f[2]);
  }
  TriMesh m;
  m.positions.reserve(unit.size());
  for (const auto& p : unit) m.positions.push_back(s.centre + s.radius * p);
  m.triangles = std::move(tris);
  return m;
}

// ---- Advection ---------------------------------------------------------------------------

// One particle's integrator: classic RK4 in time, held at the box, a critical point or a
// non-finite sample. Const and therefore safe to share between threads.
struct Stepper {
  const VelocityField* v;
  Box box;
  double tol;        // slack of the inside test, world units (rounding at the faces)
  double threshold;  // stall speed

  [[nodiscard]] bool inside(const glm::dvec3& q) const {
    for (int a = 0; a < 3; ++a) {
      if (!(q[a] >= box.lo[a] - tol && q[a] <= box.hi[a] + tol)) return false;
    }
    return true;
  }
  [[nodiscard]] glm::dvec3 clamp(const glm::dvec3& q) const { return glm::clamp(q, box.lo, box.hi); }

  // The last point of the segment p -> target inside the box: where the particle reaches
  // it, exactly on the face it crosses.
  [[nodiscard]] glm::dvec3 exit_point(const glm::dvec3& p, const glm::dvec3& target) const {
    const glm::dvec3 d = target - p;
    double t = 1.0;
    int axis = -1;
    double face = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double limit = d[a] > 0 ? box.hi[a] : box.lo[a];
      if (d[a] == 0.0) continue;
      const double ta = (limit - p[a]) / d[a];
      if (ta < t) t = ta, axis = a, face = limit;
    }
    if (!(t >= 0.0)) t = 0.0;
    glm::dvec3 q = clamp(p + t * d);
    if (axis >= 0) q[axis] = face;
    return q;
  }

  // One RK4 step of h (negative: backwards) from p; `state` leaves kMoving on any event.
  [[nodiscard]] glm::dvec3 rk4(const glm::dvec3& p, double h, VertexState& state) const {
    const auto stop = [&state](VertexState why, const glm::dvec3& where) {
      state = why;
      return where;
    };
    const glm::dvec3 k1 = (*v)(p);
    if (!finite(k1)) return stop(VertexState::kNonFinite, p);
    if (glm::length(k1) <= threshold) return stop(VertexState::kStalled, p);
    const glm::dvec3 q2 = p + 0.5 * h * k1;
    if (!inside(q2)) return stop(VertexState::kLeftDomain, exit_point(p, p + h * k1));
    const glm::dvec3 k2 = (*v)(q2);
    if (!finite(k2)) return stop(VertexState::kNonFinite, p);
    const glm::dvec3 q3 = p + 0.5 * h * k2;
    if (!inside(q3)) return stop(VertexState::kLeftDomain, exit_point(p, p + h * k2));
    const glm::dvec3 k3 = (*v)(q3);
    if (!finite(k3)) return stop(VertexState::kNonFinite, p);
    const glm::dvec3 q4 = p + h * k3;
    if (!inside(q4)) return stop(VertexState::kLeftDomain, exit_point(p, q4));
    const glm::dvec3 k4 = (*v)(q4);
    if (!finite(k4)) return stop(VertexState::kNonFinite, p);
    const glm::dvec3 out = p + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    if (!finite(out)) return stop(VertexState::kNonFinite, p);
    if (!inside(out)) return stop(VertexState::kLeftDomain, exit_point(p, out));
    return clamp(out);  // within tol of the box: onto it
  }

  // On the box: the flow without its components out through the faces `q` lies on, so
  // that a particle at a wall the flow runs along slides along it (a cavity's walls), and
  // one where the flow leaves is held there (an outflow face).
  [[nodiscard]] glm::dvec3 wall_velocity(const glm::dvec3& q) const {
    glm::dvec3 u = (*v)(q);
    for (int a = 0; a < 3; ++a) {
      if (q[a] <= box.lo[a] + tol && u[a] < 0.0) u[a] = 0.0;
      if (q[a] >= box.hi[a] - tol && u[a] > 0.0) u[a] = 0.0;
    }
    return u;
  }

  // One RK4 step of a particle on the box, every stage clamped onto it. Held (state
  // kNonFinite) at a non-finite sample; a zero wall velocity simply holds it.
  [[nodiscard]] glm::dvec3 rk4_wall(const glm::dvec3& p, double h, VertexState& state) const {
    if (!inside(p)) return p;  // a seed vertex outside the box from the start stays put
    const glm::dvec3 k1 = wall_velocity(p);
    const glm::dvec3 k2 = wall_velocity(clamp(p + 0.5 * h * k1));
    const glm::dvec3 k3 = wall_velocity(clamp(p + 0.5 * h * k2));
    const glm::dvec3 k4 = wall_velocity(clamp(p + h * k3));
    const glm::dvec3 out = clamp(p + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
    if (!finite(k1) || !finite(k2) || !finite(k3) || !finite(k4) || !finite(out)) {
      state = VertexState::kNonFinite;
      return p;
    }
    return out;
  }

  // `substeps` RK4 steps covering dt (negative: backwards). A particle that reaches the
  // box goes on along it (kLeftDomain); one at a critical point or a non-finite sample is
  // held from then on.
  [[nodiscard]] glm::dvec3 advance(glm::dvec3 p, double dt, int substeps, VertexState& state) const {
    const double h = dt / substeps;
    for (int s = 0; s < substeps; ++s) {
      if (state == VertexState::kMoving) {
        p = rk4(p, h, state);
      } else if (state == VertexState::kLeftDomain) {
        p = rk4_wall(p, h, state);
      } else {
        break;
      }
    }
    return p;
  }
};

// A longest-first refinement pass list entry.
struct LongEdge {
  double length;
  std::uint64_t key;
  std::size_t first;  // into the sorted uses
  std::size_t count;
};

struct EdgeUse {
  std::uint64_t key;
  std::uint32_t tri;
  std::uint32_t local;  // edge tri[local] -> tri[(local + 1) % 3]
};

std::vector<EdgeUse> edge_uses(const std::vector<Tri>& tris) {
  std::vector<EdgeUse> uses;
  uses.reserve(tris.size() * 3);
  for (std::size_t t = 0; t < tris.size(); ++t) {
    for (std::uint32_t e = 0; e < 3; ++e) {
      uses.push_back({edge_key(tris[t][e], tris[t][(e + 1) % 3]), static_cast<std::uint32_t>(t), e});
    }
  }
  std::sort(uses.begin(), uses.end(), [](const EdgeUse& x, const EdgeUse& y) {
    return x.key != y.key ? x.key < y.key : (x.tri != y.tri ? x.tri < y.tri : x.local < y.local);
  });
  return uses;
}

// Passes of longest-first swaps and splits per step; each pass handles every long edge
// whose triangles it has not changed yet, so a handful of passes is typical.
constexpr int kMaxRefinePasses = 64;

class Advector {
 public:
  Advector(const TriMesh& seed, const VelocityField& v, const Box& box, const TimeSurfaceOptions& opt, bool closed_seed)
      : opt_(opt) {
    const double size = std::max({box.hi.x - box.lo.x, box.hi.y - box.lo.y, box.hi.z - box.lo.z});
    stepper_ = Stepper{&v, box, 1e-9 * size, 0.0};
    ts_.closed_seed = closed_seed;
    ts_.dt = opt.dt;
    ts_.positions.resize(static_cast<std::size_t>(opt.steps) + 1);
    ts_.positions[0] = seed.positions;
    ts_.born.assign(seed.positions.size(), 0);
    ts_.state.assign(seed.positions.size(), VertexState::kMoving);
    double max_speed = 0.0;
    for (std::size_t i = 0; i < seed.positions.size(); ++i) {
      if (!stepper_.inside(seed.positions[i])) {
        ts_.state[i] = VertexState::kLeftDomain;  // outside from the start: held where it is
        continue;
      }
      const glm::dvec3 s = v(seed.positions[i]);
      if (finite(s)) max_speed = std::max(max_speed, glm::length(s));
    }
    stepper_.threshold = opt.stall_fraction * max_speed;
    tris_ = seed.triangles;
    ts_.triangles.push_back(tris_);
  }

  TimeSurfaces run() {
    for (int k = 1; k <= opt_.steps; ++k) {
      advance_all(k);
      refine(k);
      ts_.triangles.push_back(tris_);
    }
    auto& r = ts_.report;
    for (VertexState s : ts_.state) {
      r.left_domain += s == VertexState::kLeftDomain;
      r.stalled += s == VertexState::kStalled;
      r.non_finite += s == VertexState::kNonFinite;
    }
    r.vertices = static_cast<long>(ts_.born.size());
    r.triangles = static_cast<long>(tris_.size());
    return std::move(ts_);
  }

 private:
  void advance_all(int k) {
    const auto& from = ts_.positions[k - 1];
    auto& to = ts_.positions[k];
    to.resize(from.size());
    // Each vertex is independent: the result does not depend on the thread count.
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, from.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t i = r.begin(); i != r.end(); ++i) {
                          to[i] = stepper_.advance(from[i], opt_.dt, opt_.substeps, ts_.state[i]);
                        }
                      });
  }

  // A vertex at the midpoint of a-b at step k-1, a particle: advected to step k, traced
  // backwards to step 0.
  std::uint32_t new_particle(int k, std::uint32_t a, std::uint32_t b) {
    const auto m = static_cast<std::uint32_t>(ts_.born.size());
    const glm::dvec3 p = 0.5 * (ts_.positions[k - 1][a] + ts_.positions[k - 1][b]);
    ts_.positions[k - 1].push_back(p);
    VertexState state = VertexState::kMoving;
    ts_.positions[k].push_back(stepper_.advance(p, opt_.dt, opt_.substeps, state));
    VertexState back = VertexState::kMoving;
    for (int s = k - 2; s >= 0; --s) {
      ts_.positions[s].push_back(stepper_.advance(ts_.positions[s + 1][m], -opt_.dt, opt_.substeps, back));
    }
    ts_.born.push_back(k);
    ts_.state.push_back(state);
    return m;
  }

  void refine(int k) {
    step_ = k;
    if (!(opt_.max_edge < std::numeric_limits<double>::infinity())) return;
    const auto& pos = ts_.positions[k];  // grows as vertices are added: index anew each time
    const auto len = [&](std::uint32_t a, std::uint32_t b) { return glm::length(pos[a] - pos[b]); };
    for (int pass = 0; pass < kMaxRefinePasses; ++pass) {
      const std::vector<EdgeUse> uses = edge_uses(tris_);
      std::unordered_set<std::uint64_t> live;
      live.reserve(uses.size());
      std::vector<LongEdge> longs;
      for (std::size_t i = 0; i < uses.size();) {
        std::size_t j = i;
        while (j < uses.size() && uses[j].key == uses[i].key) ++j;
        live.insert(uses[i].key);
        const Tri& t = tris_[uses[i].tri];
        const double l = len(t[uses[i].local], t[(uses[i].local + 1) % 3]);
        if (l > opt_.max_edge) longs.push_back({l, uses[i].key, i, j - i});
        i = j;
      }
      if (longs.empty()) return;
      std::sort(longs.begin(), longs.end(), [](const LongEdge& x, const LongEdge& y) {
        return x.length != y.length ? x.length > y.length : x.key < y.key;
      });
      std::vector<char> touched(tris_.size(), 0);
      for (const LongEdge& e : longs) {
        bool skip = false;
        for (std::size_t u = e.first; u < e.first + e.count; ++u) skip = skip || touched[uses[u].tri];
        if (skip) continue;  // changed earlier in this pass: looked at again in the next
        if (e.count == 2 && try_swap(uses[e.first], uses[e.first + 1], live, touched)) continue;
        if (static_cast<long>(ts_.born.size()) >= opt_.max_vertices) {
          ts_.report.vertex_limit_reached = true;
          return;
        }
        split(k, uses, e, live, touched);
      }
    }
  }

  bool try_swap(const EdgeUse& u1, const EdgeUse& u2, std::unordered_set<std::uint64_t>& live,
                std::vector<char>& touched) {
    if (u1.tri == u2.tri) return false;
    const Tri t1 = tris_[u1.tri], t2 = tris_[u2.tri];
    const std::uint32_t a = t1[u1.local], b = t1[(u1.local + 1) % 3], c = t1[(u1.local + 2) % 3];
    // t2 must run b -> a (a consistently oriented pair) for the quad a, d, b, c.
    if (t2[u2.local] != b || t2[(u2.local + 1) % 3] != a) return false;
    const std::uint32_t d = t2[(u2.local + 2) % 3];
    if (c == d || c == a || c == b || d == a || d == b || live.count(edge_key(c, d))) return false;
    const auto& p = ts_.positions[static_cast<std::size_t>(step_)];
    const glm::dvec3 pa = p[a], pb = p[b], pc = p[c], pd = p[d];
    const double lcd = glm::length(pc - pd);
    if (!(lcd < opt_.max_edge)) return false;
    const glm::dvec3 n1 = glm::cross(pb - pa, pc - pa), n2 = glm::cross(pa - pb, pd - pb);
    const glm::dvec3 n3 = glm::cross(pa - pc, pd - pc), n4 = glm::cross(pb - pd, pc - pd);
    const double lab = glm::length(pa - pb);
    const double min_area2 = 1e-9 * lab * lab;  // twice the area of a degenerate triangle
    if (!(glm::length(n3) > min_area2 && glm::length(n4) > min_area2)) return false;
    if (!(glm::dot(n3, n1) > 0 && glm::dot(n3, n2) > 0 && glm::dot(n4, n1) > 0 && glm::dot(n4, n2) > 0)) {
      return false;  // the quad is not convex: the swap would fold it
    }
    tris_[u1.tri] = {c, a, d};
    tris_[u2.tri] = {d, b, c};
    live.erase(edge_key(a, b));
    live.insert(edge_key(c, d));
    touched[u1.tri] = touched[u2.tri] = 1;
    ++ts_.report.swaps;
    return true;
  }

  void split(int k, const std::vector<EdgeUse>& uses, const LongEdge& e, std::unordered_set<std::uint64_t>& live,
             std::vector<char>& touched) {
    const Tri& first = tris_[uses[e.first].tri];
    const std::uint32_t a = first[uses[e.first].local], b = first[(uses[e.first].local + 1) % 3];
    const std::uint32_t m = new_particle(k, a, b);
    live.erase(edge_key(a, b));
    live.insert(edge_key(a, m));
    live.insert(edge_key(m, b));
    for (std::size_t u = e.first; u < e.first + e.count; ++u) {
      const Tri t = tris_[uses[u].tri];
      const std::uint32_t x = t[uses[u].local], y = t[(uses[u].local + 1) % 3], z = t[(uses[u].local + 2) % 3];
      tris_[uses[u].tri] = {x, m, z};
      tris_.push_back({m, y, z});
      touched[uses[u].tri] = 1;
      touched.push_back(1);
      live.insert(edge_key(m, z));
    }
    ++ts_.report.splits;
  }

  TimeSurfaceOptions opt_;
  Stepper stepper_{};
  TimeSurfaces ts_;
  std::vector<Tri> tris_;  // the current topology
  int step_ = 0;           // the step being refined
};

void check_options(const TimeSurfaceOptions& o) {
  if (!(finite(o.dt) && o.dt > 0)) bad("time surfaces: dt must be finite and > 0");
  if (o.steps < 1 || o.steps > 1024) bad("time surfaces: steps must be in [1, 1024]");
  if (o.substeps < 1 || o.substeps > 1024) bad("time surfaces: substeps must be in [1, 1024]");
  if (!(o.max_edge > 0)) bad("time surfaces: max_edge must be > 0");
  if (!(finite(o.stall_fraction) && o.stall_fraction >= 0 && o.stall_fraction < 1)) {
    bad("time surfaces: stall_fraction must be in [0, 1)");
  }
  if (o.max_vertices < 1) bad("time surfaces: max_vertices must be >= 1");
}

// Ascending old indices of the vertices `tris` uses, and old -> new (kNone where unused).
constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
std::vector<std::uint32_t> used_vertices(const std::vector<Tri>& tris, std::size_t n,
                                         std::vector<std::uint32_t>& remap) {
  remap.assign(n, kNone);
  for (const Tri& t : tris) {
    for (std::uint32_t i : t) remap[i] = 0;
  }
  std::vector<std::uint32_t> used;
  for (std::size_t i = 0; i < n; ++i) {
    if (remap[i] != kNone)
      remap[i] = static_cast<std::uint32_t>(used.size()), used.push_back(static_cast<std::uint32_t>(i));
  }
  return used;
}

TriMesh compact(const std::vector<Tri>& tris, const std::vector<glm::dvec3>& pos) {
  std::vector<std::uint32_t> remap;
  TriMesh m;
  for (std::uint32_t i : used_vertices(tris, pos.size(), remap)) m.positions.push_back(pos[i]);
  m.triangles.reserve(tris.size());
  for (const Tri& t : tris) m.triangles.push_back({remap[t[0]], remap[t[1]], remap[t[2]]});
  return m;
}

}  // namespace

// ---- Public functions ----------------------------------------------------------------------

VelocityField sampled_velocity(const VectorVolume& field, const Placement& placement) {
  const glm::dvec3 origin = placement.origin, inv = 1.0 / placement.spacing;
  return [&field, origin, inv](const glm::dvec3& p) -> glm::dvec3 {
    if (!finite(p)) return glm::dvec3(std::numeric_limits<double>::quiet_NaN());
    const glm::dvec3 q = (p - origin) * inv - 0.5;  // voxel coordinates: centres at integers
    // Clamp before narrowing to float: far-away points must not overflow.
    const glm::dvec3 hi = glm::dvec3(field.dims().vec());
    const glm::vec3 qf(glm::clamp(q, glm::dvec3(-1.0), hi));
    return glm::dvec3(sample_trilinear(field, qf));
  };
}

Box domain_box(Dims dims, const Placement& placement) {
  return Box{placement.origin, placement.origin + glm::dvec3(dims.vec()) * placement.spacing};
}

TriMesh seed_mesh(const SeedShape& seed) {
  if (!finite(seed.centre)) bad("seed: centre is not finite");
  if (seed.kind == SeedShape::Kind::kRectangle) {
    if (!finite(seed.normal) || glm::length(seed.normal) == 0.0) bad("seed: normal is zero or not finite");
    if (!finite(seed.u_axis)) bad("seed: u_axis is not finite");
    const glm::dvec3 n = glm::normalize(seed.normal);
    const glm::dvec3 u = seed.u_axis - glm::dot(seed.u_axis, n) * n;
    if (!(glm::length(u) > 1e-9 * glm::length(seed.u_axis))) bad("seed: u_axis is zero or parallel to the normal");
    if (!(finite(seed.extent.x) && finite(seed.extent.y) && seed.extent.x > 0 && seed.extent.y > 0)) {
      bad("seed: extent must be finite and > 0");
    }
    if (seed.resolution.x < 1 || seed.resolution.x > 1024 || seed.resolution.y < 1 || seed.resolution.y > 1024) {
      bad("seed: resolution must be in [1, 1024]");
    }
    return rectangle_mesh(seed);
  }
  if (seed.kind == SeedShape::Kind::kSphere) {
    if (!(finite(seed.radius) && seed.radius > 0)) bad("seed: radius must be finite and > 0");
    if (seed.subdivisions < 0 || seed.subdivisions > 6) bad("seed: subdivisions must be in [0, 6]");
    return icosphere_mesh(seed);
  }
  if (seed.kind == SeedShape::Kind::kBox) {
    if (!(finite(seed.normal) && glm::length(seed.normal) > 0)) bad("seed: normal must be finite and non-zero");
    const glm::dvec3 n = glm::normalize(seed.normal);
    const glm::dvec3 u = seed.u_axis - glm::dot(seed.u_axis, n) * n;
    if (!finite(seed.u_axis) || !(glm::length(u) > 1e-9 * glm::length(seed.u_axis)))
      bad("seed: u_axis is zero or parallel to the normal");
    if (!(finite(seed.size) && seed.size.x > 0 && seed.size.y > 0 && seed.size.z > 0))
      bad("seed: box size must be finite and > 0");
    if (seed.resolution.x < 1 || seed.resolution.x > 256) bad("seed: box resolution must be in [1, 256]");
    return box_mesh(seed);
  }
  bad("seed: unknown kind");
}

SeedShape seed_through(const VelocityField& v, const glm::dvec3& point, const Box& box, int resolution) {
  if (resolution < 1 || resolution > 1024) bad("seed_through: resolution must be in [1, 1024]");
  if (!finite(point)) bad("seed_through: point is not finite");
  for (int a = 0; a < 3; ++a) {
    if (!(point[a] >= box.lo[a] && point[a] <= box.hi[a])) bad("seed_through: point is outside the box");
  }
  const glm::dvec3 vel = v(point);
  if (!finite(vel) || glm::length(vel) == 0.0) bad("seed_through: the flow at point is zero or not finite");
  const glm::dvec3 n = glm::normalize(vel);
  // A first in-plane axis from the coordinate axis least aligned with n.
  int least = 0;
  for (int a = 1; a < 3; ++a) least = std::abs(n[a]) < std::abs(n[least]) ? a : least;
  glm::dvec3 e(0.0);
  e[least] = 1.0;
  const glm::dvec3 u0 = glm::normalize(e - glm::dot(e, n) * n), v0 = glm::cross(n, u0);
  // The half side allowed at angle theta; a square repeats every quarter turn. Sampled at
  // 1/4 degree: the half side found is within 0.5% of the best.
  const auto half_side = [&](double theta) {
    const glm::dvec3 u = std::cos(theta) * u0 + std::sin(theta) * v0, w = glm::cross(n, u);
    double h = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      const double reach = std::abs(u[a]) + std::abs(w[a]);
      if (reach > 1e-12) h = std::min(h, std::min(box.hi[a] - point[a], point[a] - box.lo[a]) / reach);
    }
    return h;
  };
  double best = -1.0, best_theta = 0.0;
  constexpr int kAngles = 360;
  for (int i = 0; i < kAngles; ++i) {
    const double theta = 0.5 * std::numbers::pi * i / kAngles;
    const double h = half_side(theta);
    if (h > best) best = h, best_theta = theta;
  }
  if (!(best > 0) || !finite(best)) bad("seed_through: point lies on the box boundary: no room for a seed");
  SeedShape s;
  s.kind = SeedShape::Kind::kRectangle;
  s.centre = point;
  s.normal = n;
  s.u_axis = std::cos(best_theta) * u0 + std::sin(best_theta) * v0;
  s.extent = glm::dvec2(2.0 * best);
  s.resolution = glm::ivec2(resolution);
  return s;
}

const char* to_string(VertexState s) {
  switch (s) {
    case VertexState::kMoving:
      return "moving";
    case VertexState::kLeftDomain:
      return "left_domain";
    case VertexState::kStalled:
      return "stalled";
    case VertexState::kNonFinite:
      return "non_finite";
  }
  return "unknown";
}

TriMesh TimeSurfaces::surface(int k) const {
  if (k < 0 || k > steps()) throw std::out_of_range("TimeSurfaces::surface: step out of range");
  return compact(triangles[static_cast<std::size_t>(k)], positions[static_cast<std::size_t>(k)]);
}

TimeSurfaces advect_time_surfaces(const TriMesh& seed, const VelocityField& v, const Box& box,
                                  const TimeSurfaceOptions& opt, bool closed_seed) {
  check_options(opt);
  if (!v) bad("time surfaces: no velocity field");
  if (!finite(box.lo) || !finite(box.hi) || !(box.lo.x < box.hi.x && box.lo.y < box.hi.y && box.lo.z < box.hi.z)) {
    bad("time surfaces: box must be finite with lo < hi");
  }
  if (seed.triangles.empty()) bad("time surfaces: seed has no triangles");
  if (static_cast<long>(seed.positions.size()) > static_cast<long>(std::numeric_limits<std::uint32_t>::max() / 2)) {
    bad("time surfaces: seed has too many vertices");
  }
  for (const auto& p : seed.positions) {
    if (!finite(p)) bad("time surfaces: seed position is not finite");
  }
  for (const Tri& t : seed.triangles) {
    for (std::uint32_t i : t) {
      if (i >= seed.positions.size()) bad("time surfaces: seed triangle index out of range");
    }
  }
  return Advector(seed, v, box, opt, closed_seed).run();
}

TriMesh closed_time_volume(const TimeSurfaces& ts, int a, int b) {
  if (a < 0 || b > ts.steps() || a >= b) throw std::out_of_range("closed_time_volume: need 0 <= a < b <= K");
  const auto& tris = ts.triangles[static_cast<std::size_t>(b)];
  const std::size_t nv = ts.positions[static_cast<std::size_t>(b)].size();
  TriMesh m;
  // Top (step b) and bottom (step a) share the compact numbering of the used vertices.
  std::vector<std::uint32_t> top;
  const std::vector<std::uint32_t> used = used_vertices(tris, nv, top);
  const auto n_used = static_cast<std::uint32_t>(used.size());
  for (std::uint32_t i : used) m.positions.push_back(ts.positions[static_cast<std::size_t>(b)][i]);
  for (std::uint32_t i : used) m.positions.push_back(ts.positions[static_cast<std::size_t>(a)][i]);
  for (const Tri& t : tris) m.triangles.push_back({top[t[0]], top[t[1]], top[t[2]]});
  for (const Tri& t : tris) m.triangles.push_back({n_used + top[t[0]], n_used + top[t[2]], n_used + top[t[1]]});

  // Border: directed edges i -> j of step b's triangles whose edge no other triangle uses.
  const std::vector<EdgeUse> uses = edge_uses(tris);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> border;
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i;
    while (j < uses.size() && uses[j].key == uses[i].key) ++j;
    if (j - i == 1) {
      const Tri& t = tris[uses[i].tri];
      border.emplace_back(t[uses[i].local], t[(uses[i].local + 1) % 3]);
    }
    i = j;
  }
  if (border.empty()) return m;  // closed surfaces: a shell between surface a and surface b

  // Rings of the border vertices at the steps strictly between a and b.
  std::vector<std::uint32_t> ring(nv, kNone);
  std::vector<std::uint32_t> ring_vertices;
  for (const auto& [i, j] : border) {
    for (std::uint32_t x : {i, j}) {
      if (ring[x] == kNone) ring[x] = static_cast<std::uint32_t>(ring_vertices.size()), ring_vertices.push_back(x);
    }
  }
  const auto n_ring = static_cast<std::uint32_t>(ring_vertices.size());
  const std::uint32_t ring_base = 2 * n_used;
  for (int s = a + 1; s < b; ++s) {
    for (std::uint32_t x : ring_vertices) m.positions.push_back(ts.positions[static_cast<std::size_t>(s)][x]);
  }
  const auto at = [&](std::uint32_t x, int s) -> std::uint32_t {
    if (s == b) return top[x];
    if (s == a) return n_used + top[x];
    return ring_base + static_cast<std::uint32_t>(s - a - 1) * n_ring + ring[x];
  };
  // The top runs i -> j along the border, the bottom (reversed) j -> i, so the side quad
  // between steps s and s+1 runs i_s -> j_s -> j_{s+1} -> i_{s+1}.
  // Of its two diagonals the shorter one (i_s - j_{s+1} on a tie): a quad and its
  // translate are split alike, whichever way round the border passes them.
  for (const auto& [i, j] : border) {
    for (int s = a; s < b; ++s) {
      const std::uint32_t is = at(i, s), js = at(j, s), jn = at(j, s + 1), in = at(i, s + 1);
      const auto& p = m.positions;
      if (glm::length(p[js] - p[in]) < glm::length(p[is] - p[jn])) {
        m.triangles.push_back({is, js, in});
        m.triangles.push_back({js, jn, in});
      } else {
        m.triangles.push_back({is, js, jn});
        m.triangles.push_back({is, jn, in});
      }
    }
  }
  return m;
}

std::string WatertightReport::describe() const {
  std::ostringstream os;
  os << (watertight ? "watertight" : "not watertight") << ": " << boundary_edges << " boundary, " << non_manifold_edges
     << " non-manifold, " << misoriented_edges << " misoriented edges, " << degenerate_triangles
     << " degenerate triangles; signed volume " << signed_volume;
  return os.str();
}

WatertightReport check_watertight(const TriMesh& mesh) {
  WatertightReport r;
  // Directed uses per undirected edge: forward (low -> high index) and backward.
  std::map<std::uint64_t, std::pair<long, long>> edges;
  glm::dvec3 ref(0.0);  // volumes about a point near the mesh: less cancellation
  if (!mesh.positions.empty()) {
    for (const auto& p : mesh.positions) ref += p;
    ref /= static_cast<double>(mesh.positions.size());
  }
  double vol6 = 0.0;
  for (const Tri& t : mesh.triangles) {
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) {
      ++r.degenerate_triangles;
      continue;
    }
    if (t[0] >= mesh.positions.size() || t[1] >= mesh.positions.size() || t[2] >= mesh.positions.size()) {
      throw std::invalid_argument("check_watertight: triangle index out of range");
    }
    for (int e = 0; e < 3; ++e) {
      const std::uint32_t x = t[e], y = t[(e + 1) % 3];
      auto& c = edges[edge_key(x, y)];
      (x < y ? c.first : c.second) += 1;
    }
    const glm::dvec3 p0 = mesh.positions[t[0]] - ref, p1 = mesh.positions[t[1]] - ref, p2 = mesh.positions[t[2]] - ref;
    vol6 += glm::dot(p0, glm::cross(p1, p2));
  }
  for (const auto& [key, c] : edges) {
    const long n = c.first + c.second;
    if (n == 1)
      ++r.boundary_edges;
    else if (n >= 3)
      ++r.non_manifold_edges;
    else if (c.first != 1)
      ++r.misoriented_edges;
  }
  r.signed_volume = vol6 / 6.0;
  r.watertight = !mesh.triangles.empty() && r.boundary_edges == 0 && r.non_manifold_edges == 0 &&
                 r.misoriented_edges == 0 && r.degenerate_triangles == 0;
  return r;
}

double longest_edge(const TriMesh& mesh) {
  double l = 0.0;
  for (const Tri& t : mesh.triangles) {
    for (int e = 0; e < 3; ++e) {
      l = std::max(l, glm::length(mesh.positions[t[e]] - mesh.positions[t[(e + 1) % 3]]));
    }
  }
  return l;
}

}  // namespace vlic::flow
