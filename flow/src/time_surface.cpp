#include "vlic/flow/time_surface.h"

#include "vlic/flow/sampler.h"

#include "time_surface_util.h"

#include <glm/geometric.hpp>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <unordered_set>
#include <utility>

namespace vlic::flow {

namespace {

using internal::bad;
using internal::edge_key;
using internal::finite;
using internal::Tri;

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
