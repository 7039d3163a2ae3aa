#include "vlic/flow/time_surface.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <set>
#include <stdexcept>
#include <string>

using namespace vlic::flow;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool finite(const glm::dvec3& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// A rectangle seed normal to +x at x = x0, centred on (x0, 0.5, 0.5).
SeedShape x_rectangle(double x0, glm::dvec2 extent, int res) {
  SeedShape s;
  s.kind = SeedShape::Kind::kRectangle;
  s.centre = {x0, 0.5, 0.5};
  s.normal = {1, 0, 0};
  s.u_axis = {0, 1, 0};
  s.extent = extent;
  s.resolution = {res, res};
  return s;
}

// An axis-aligned box seed of `res` quads along every edge.
SeedShape box_seed(const glm::dvec3& centre, const glm::dvec3& size, int res) {
  SeedShape s;
  s.kind = SeedShape::Kind::kBox;
  s.centre = centre;
  s.size = size;
  s.resolution = {res, res};
  return s;
}

// The message of the std::invalid_argument that f throws ("" when it throws none).
std::string invalid_argument_message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// Every triangle of `m` faces `n` (positive normal component).
int triangles_facing(const TriMesh& m, const glm::dvec3& n) {
  int count = 0;
  for (const auto& t : m.triangles) {
    const glm::dvec3 c = glm::cross(m.positions[t[1]] - m.positions[t[0]], m.positions[t[2]] - m.positions[t[0]]);
    count += glm::dot(c, n) > 0;
  }
  return count;
}

}  // namespace

// ---- Seeds and sampling ---------------------------------------------------------------

TEST(TimeSurfaceSeed, RectangleGridFacesItsNormal) {
  SeedShape s;
  s.centre = {0.5, 0.4, 0.3};
  s.normal = {0, 0, 2};  // not unit: normalised
  s.u_axis = {1, 0, 1};  // not orthogonal: made so -> +x
  s.extent = {0.4, 0.2};
  s.resolution = {4, 2};
  const TriMesh m = seed_mesh(s);
  ASSERT_EQ(m.positions.size(), 5u * 3u);
  ASSERT_EQ(m.triangles.size(), 2u * 4u * 2u);
  EXPECT_EQ(triangles_facing(m, {0, 0, 1}), 16);
  // u = +x, v = n x u = +y: vertex 0 is the (-u, -v) corner, the last the (+u, +v) one.
  EXPECT_NEAR(glm::length(m.positions.front() - glm::dvec3(0.3, 0.3, 0.3)), 0.0, 1e-15);
  EXPECT_NEAR(glm::length(m.positions.back() - glm::dvec3(0.7, 0.5, 0.3)), 0.0, 1e-15);
  EXPECT_NEAR(glm::length(m.positions[4] - glm::dvec3(0.7, 0.3, 0.3)), 0.0,
              1e-15);                                         // along u first
  EXPECT_NEAR(longest_edge(m), std::hypot(0.1, 0.1), 1e-15);  // the cell diagonals
  const WatertightReport w = check_watertight(m);
  EXPECT_FALSE(w.watertight);
  EXPECT_EQ(w.boundary_edges, 2 * (4 + 2));
  EXPECT_EQ(w.misoriented_edges, 0);
}

TEST(TimeSurfaceSeed, IcosphereIsClosedOutwardAndOnTheSphere) {
  double previous = 0.0;
  for (int sub = 0; sub <= 3; ++sub) {
    SeedShape s;
    s.kind = SeedShape::Kind::kSphere;
    s.centre = {0.5, 0.5, 0.5};
    s.radius = 0.2;
    s.subdivisions = sub;
    const TriMesh m = seed_mesh(s);
    const std::size_t faces = 20u << (2 * sub);
    ASSERT_EQ(m.triangles.size(), faces);
    ASSERT_EQ(m.positions.size(), faces / 2 + 2);  // Euler: V = F/2 + 2
    for (const auto& p : m.positions) ASSERT_NEAR(glm::length(p - s.centre), 0.2, 1e-15);
    const WatertightReport w = check_watertight(m);
    EXPECT_TRUE(w.watertight) << w.describe();
    // Outward: positive volume, below the sphere's and growing with the subdivisions; the
    // regular icosahedron's exactly: (5/12)(3 + sqrt5) a^3, a = 4 r / sqrt(10 + 2 sqrt5).
    const double sphere = 4.0 / 3.0 * std::numbers::pi * 0.008;
    EXPECT_LT(w.signed_volume, sphere);
    EXPECT_GT(w.signed_volume, previous);
    previous = w.signed_volume;
    if (sub == 0) {
      const double a = 4 * 0.2 / std::sqrt(10 + 2 * std::sqrt(5.0));
      EXPECT_NEAR(w.signed_volume, 5.0 / 12.0 * (3 + std::sqrt(5.0)) * a * a * a, 1e-15);
    }
    if (sub == 3) {
      EXPECT_NEAR(w.signed_volume / sphere, 1.0, 0.01);  // 642 vertices: 0.86% short
    }
  }
}

// Splitting every triangle in four keeps the surface: a closed box stays watertight with
// its volume, an open rectangle keeps its border (twice the edges); edges halve.
TEST(TimeSurfaceMesh, MidpointSubdivisionKeepsTheSurfaceWithFourTimesTheTriangles) {
  const TriMesh box = seed_mesh(box_seed({0.5, 0.4, 0.3}, {0.2, 0.3, 0.5}, 3));
  const WatertightReport w0 = check_watertight(box);
  ASSERT_TRUE(w0.watertight) << w0.describe();
  const TriMesh fine = subdivide_midpoint(box);
  ASSERT_EQ(fine.triangles.size(), 4 * box.triangles.size());
  // A closed mesh has 3F/2 edges, each giving one vertex.
  EXPECT_EQ(fine.positions.size(), box.positions.size() + 3 * box.triangles.size() / 2);
  const WatertightReport w1 = check_watertight(fine);
  EXPECT_TRUE(w1.watertight) << w1.describe();
  EXPECT_NEAR(w1.signed_volume, 0.2 * 0.3 * 0.5, 1e-15);
  EXPECT_NEAR(w1.signed_volume, w0.signed_volume, 1e-15);
  EXPECT_NEAR(longest_edge(fine), 0.5 * longest_edge(box), 1e-15);
  // The first vertices are the mesh's own; triangle 0's four children share its corners.
  for (std::size_t i = 0; i < box.positions.size(); ++i) ASSERT_EQ(fine.positions[i], box.positions[i]);
  EXPECT_EQ(fine.triangles[0][0], box.triangles[0][0]);
  EXPECT_EQ(fine.triangles[1][0], box.triangles[0][1]);
  EXPECT_EQ(fine.triangles[2][0], box.triangles[0][2]);
  EXPECT_EQ(triangles_facing(fine, glm::dvec3(0, 0, 1)), 4 * triangles_facing(box, glm::dvec3(0, 0, 1)));

  const TriMesh rect = seed_mesh(x_rectangle(0.5, {0.4, 0.2}, 4));
  const WatertightReport r0 = check_watertight(rect), r1 = check_watertight(subdivide_midpoint(rect));
  EXPECT_EQ(r1.boundary_edges, 2 * r0.boundary_edges);
  EXPECT_EQ(r1.misoriented_edges, 0);
  EXPECT_EQ(r1.non_manifold_edges, 0);

  TriMesh bad = box;
  bad.triangles.push_back({0, 1, static_cast<std::uint32_t>(box.positions.size())});
  EXPECT_NE(invalid_argument_message([&] { (void)subdivide_midpoint(bad); }).find("out of range"), std::string::npos);
  EXPECT_TRUE(subdivide_midpoint(TriMesh{}).triangles.empty());
}

TEST(TimeSurfaceSeed, SeedThroughIsPerpendicularAndLargestInTheBox) {
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(2, 0, 0); };
  const Box box{{0, 0, 0}, {1, 1, 1}};
  const SeedShape s = seed_through(v, {0.5, 0.4, 0.5}, box, 8);
  EXPECT_EQ(s.kind, SeedShape::Kind::kRectangle);
  EXPECT_NEAR(glm::length(s.normal - glm::dvec3(1, 0, 0)), 0.0, 1e-15);
  // Axis-aligned square of half side 0.4 (limited by y = 0): the best of all rotations.
  EXPECT_NEAR(s.extent.x, 0.8, 1e-12);
  EXPECT_NEAR(s.extent.y, 0.8, 1e-12);
  EXPECT_EQ(s.resolution, glm::ivec2(8, 8));
  const TriMesh m = seed_mesh(s);
  for (const auto& p : m.positions) {
    EXPECT_NEAR(p.x, 0.5, 1e-15);
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE(p[a], -1e-12);
      EXPECT_LE(p[a], 1.0 + 1e-12);
    }
  }
  EXPECT_EQ(triangles_facing(m, {1, 0, 0}), 128);

  // A diagonal flow: the plane normal to (1, 1, 0), square centred in the box.
  const VelocityField d = [](const glm::dvec3&) { return glm::dvec3(1, 1, 0); };
  const SeedShape s2 = seed_through(d, {0.5, 0.5, 0.5}, box, 4);
  EXPECT_NEAR(glm::dot(s2.normal, glm::normalize(glm::dvec3(1, 1, 0))), 1.0, 1e-12);
  // Square with sides along z and (1,-1,0)/sqrt2: half side limited by z (0.5) and by
  // x, y (0.5 sqrt2): 0.5. Rotated squares reach the x/y faces sooner.
  EXPECT_NEAR(s2.extent.x, 1.0, 1e-9);
}

TEST(TimeSurfaceSeed, SampledVelocityIsTrilinearInWorldUnits) {
  const Dims d{4, 3, 5};
  const Placement pl{{1.0, -2.0, 0.5}, {0.5, 0.25, 2.0}};
  VectorVolume f(d);
  // A linear field of the voxel-centre positions: trilinear reproduces it exactly inside.
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const glm::dvec3 c = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
        f.at(i, j, k) = glm::vec3(c.x + 2 * c.y, c.z, -c.x);
      }
  const VelocityField v = sampled_velocity(f, pl);
  const glm::dvec3 p{1.9, -1.6, 4.2};  // inside the centres' hull
  const glm::dvec3 got = v(p);
  EXPECT_NEAR(got.x, p.x + 2 * p.y, 1e-5);
  EXPECT_NEAR(got.y, p.z, 1e-5);
  EXPECT_NEAR(got.z, -p.x, 1e-5);
  // Beyond the last centre: the edge voxel's value (clamped), also far outside.
  const glm::dvec3 far = v({100.0, -1.6, 4.2});
  const double last_x = pl.origin.x + 3.5 * pl.spacing.x;
  EXPECT_NEAR(far.x, last_x + 2 * -1.6, 1e-5);
  EXPECT_NEAR(far.z, -last_x, 1e-5);
  EXPECT_TRUE(std::isnan(v({kNaN, 0, 0}).x));

  const Box b = domain_box(d, pl);
  EXPECT_EQ(b.lo, pl.origin);
  EXPECT_EQ(b.hi, glm::dvec3(3.0, -1.25, 10.5));
}

// ---- Advection -------------------------------------------------------------------------

TEST(TimeSurfaceAdvect, UniformFlowTranslatesTheSeed) {
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1, 0, 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.4, 0.3}, 6));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;
  opt.max_edge = 0.1;  // > the seed's diagonals (0.083)
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  ASSERT_EQ(ts.steps(), 8);
  EXPECT_EQ(ts.report.splits, 0);
  EXPECT_EQ(ts.report.swaps, 0);
  EXPECT_EQ(ts.report.vertices, 49);
  EXPECT_EQ(ts.report.triangles, 72);
  for (int k = 0; k <= 8; ++k) {
    const TriMesh m = ts.surface(k);
    ASSERT_EQ(m.positions.size(), seed.positions.size());
    ASSERT_EQ(m.triangles, seed.triangles);
    for (std::size_t i = 0; i < seed.positions.size(); ++i) {
      ASSERT_NEAR(glm::length(m.positions[i] - (seed.positions[i] + glm::dvec3(k * 0.05, 0, 0))), 0.0, 1e-9);
    }
  }
  for (VertexState s : ts.state) EXPECT_EQ(s, VertexState::kMoving);
}

TEST(TimeSurfaceAdvect, RigidRotationTurnsTheSeed) {
  // Rotation about the z axis through (0.5, 0.5), unit angular speed.
  const VelocityField v = [](const glm::dvec3& p) { return glm::dvec3(-(p.y - 0.5), p.x - 0.5, 0); };
  SeedShape s;
  s.centre = {0.75, 0.5, 0.5};  // in the half plane y = 0.5, x > 0.5: radii 0.1 .. 0.4
  s.normal = {0, 1, 0};         // the flow's direction there
  s.u_axis = {1, 0, 0};
  s.extent = {0.3, 0.3};
  s.resolution = {6, 6};
  const TriMesh seed = seed_mesh(s);
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;
  opt.substeps = 4;
  opt.max_edge = 0.08;  // > the diagonals (0.0707): a rigid motion must not refine
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.report.splits, 0);
  EXPECT_EQ(ts.report.swaps, 0);
  const double seed_longest = longest_edge(seed);
  for (int k = 0; k <= 8; ++k) {
    const double angle = k * 0.05, c = std::cos(angle), sn = std::sin(angle);
    const TriMesh m = ts.surface(k);
    ASSERT_EQ(m.positions.size(), seed.positions.size());
    for (std::size_t i = 0; i < seed.positions.size(); ++i) {
      const glm::dvec3 r = seed.positions[i] - glm::dvec3(0.5, 0.5, 0);
      const glm::dvec3 want = glm::dvec3(0.5 + c * r.x - sn * r.y, 0.5 + sn * r.x + c * r.y, r.z);
      // RK4 with h = 0.0125: global error ~ h^4 t r / 120 ~ 1e-11; 1e-9 leaves room.
      ASSERT_NEAR(glm::length(m.positions[i] - want), 0.0, 1e-9) << "step " << k << " vertex " << i;
    }
    EXPECT_NEAR(longest_edge(m), seed_longest, 1e-9);
  }
}

// v = (0.5, 2 (y - 0.5), 0): x(t) = x0 + t/2, y(t) = 0.5 + (y0 - 0.5) e^{2t}, z(t) = z0.
glm::dvec3 stretch_velocity(const glm::dvec3& p) {
  return {0.5, 2.0 * (p.y - 0.5), 0.0};
}
glm::dvec3 stretch_path(const glm::dvec3& p0, double t) {
  return {p0.x + 0.5 * t, 0.5 + (p0.y - 0.5) * std::exp(2.0 * t), p0.z};
}

TEST(TimeSurfaceAdvect, StretchingFlowIsRefinedWithRealParticles) {
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 8));  // edges 0.025
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 12;  // e^{1.2} = 3.3 times longer along y
  opt.max_edge = 0.04;
  const TimeSurfaces ts = advect_time_surfaces(seed, stretch_velocity, Box{}, opt);
  EXPECT_GT(ts.report.splits, 50);
  EXPECT_FALSE(ts.report.vertex_limit_reached);
  const long n = static_cast<long>(ts.born.size());
  EXPECT_EQ(ts.report.vertices, n);
  EXPECT_EQ(n, 81 + ts.report.splits);
  for (int k = 0; k <= 12; ++k) {
    const TriMesh m = ts.surface(k);
    ASSERT_LE(longest_edge(m), opt.max_edge) << "step " << k;
    ASSERT_EQ(triangles_facing(m, {1, 0, 0}), static_cast<int>(m.triangles.size())) << "step " << k;
  }
  // Every vertex, split ones included (born > 0, traced back to step 0 and forwards from
  // their birth), follows the analytic path through its step-0 position. RK4 global
  // error here ~ 1e-10; 1e-8 leaves room.
  long born_late = 0;
  for (long i = 0; i < n; ++i) {
    born_late += ts.born[i] > 0;
    EXPECT_LE(ts.born[i], 12);
    const glm::dvec3 p0 = ts.positions[0][i];
    for (int k = 0; k <= 12; ++k) {
      ASSERT_NEAR(glm::length(ts.positions[k][i] - stretch_path(p0, k * 0.05)), 0.0, 1e-8)
          << "vertex " << i << " born " << ts.born[i] << " step " << k;
    }
  }
  EXPECT_EQ(born_late, ts.report.splits);
  // A vertex born at step j is seeded at step j-1 on an edge of surface j-1: in its plane.
  for (long i = 81; i < n; ++i) {
    const int j = ts.born[i];
    ASSERT_GE(j, 1);
    ASSERT_NEAR(ts.positions[j - 1][i].x, 0.2 + 0.5 * 0.05 * (j - 1), 1e-12);
  }
}

// v = (0.5, r(z) (y - 0.5), 0), r(z) = 2 (1 + 4 (z - 0.5)): the stretch rate varies across
// the surface, so the flow map is not affine and an edge's midpoint does not stay one.
// x(t) = x0 + t/2, y(t) = 0.5 + (y0 - 0.5) e^{r(z0) t}, z(t) = z0.
double rate(double z) {
  return 2.0 * (1.0 + 4.0 * (z - 0.5));
}
glm::dvec3 uneven_velocity(const glm::dvec3& p) {
  return {0.5, rate(p.z) * (p.y - 0.5), 0.0};
}
glm::dvec3 uneven_path(const glm::dvec3& p0, double t) {
  return {p0.x + 0.5 * t, 0.5 + (p0.y - 0.5) * std::exp(rate(p0.z) * t), p0.z};
}

TEST(TimeSurfaceAdvect, SplitVerticesAreParticlesSeededAtTheEdgeMidpointAStepBefore) {
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 8));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 10;  // the fastest rows stretch e^{1.4} = 4 times
  opt.max_edge = 0.04;
  const TimeSurfaces ts = advect_time_surfaces(seed, uneven_velocity, Box{}, opt);
  ASSERT_GT(ts.report.splits, 50);
  const long n = ts.report.vertices;
  for (int k = 0; k <= 10; ++k) ASSERT_LE(longest_edge(ts.surface(k)), opt.max_edge);
  // Every vertex follows the analytic path through its step-0 position (split vertices
  // are traced back there). RK4 global error here up to ~1e-8.
  for (long i = 0; i < n; ++i) {
    for (int k = 0; k <= 10; ++k) {
      ASSERT_NEAR(glm::length(ts.positions[k][i] - uneven_path(ts.positions[0][i], k * 0.05)), 0.0, 1e-7)
          << "vertex " << i << " born " << ts.born[i] << " step " << k;
    }
  }
  // A vertex born at step j lies at step j-1 on the midpoint of two older vertices (the
  // edge it split); at step j it has moved off their midpoint, as a particle does.
  double largest_drift = 0;
  for (long m = 81; m < n; ++m) {
    const int j = ts.born[m];
    ASSERT_GE(j, 1);
    const auto& before = ts.positions[j - 1];
    long pa = -1, pb = -1;
    for (long a = 0; a < m && pa < 0; ++a) {
      for (long b = a + 1; b < m; ++b) {
        if (glm::length(0.5 * (before[a] + before[b]) - before[m]) < 1e-12) {
          pa = a, pb = b;
          break;
        }
      }
    }
    ASSERT_GE(pa, 0) << "vertex " << m << " is no edge midpoint at step " << j - 1;
    const auto& at = ts.positions[j];
    largest_drift = std::max(largest_drift, glm::length(0.5 * (at[pa] + at[pb]) - at[m]));
  }
  EXPECT_GT(largest_drift, 1e-5);
}

// Shear inside the surface's plane while it moves up: v = (s (y - 0.5), 0, 1). The cells'
// (i,j)-(i+1,j+1) diagonals lengthen and the other diagonals shorten: swaps, not splits.
TEST(TimeSurfaceAdvect, ShearIsHandledBySwappingDiagonals) {
  const double shear = 2.5;
  const VelocityField v = [shear](const glm::dvec3& p) { return glm::dvec3(shear * (p.y - 0.5), 0, 1); };
  SeedShape s;
  s.centre = {0.5, 0.5, 0.2};
  s.normal = {0, 0, 1};
  s.u_axis = {1, 0, 0};
  s.extent = {0.4, 0.4};
  s.resolution = {8, 8};  // h = 0.05
  const TriMesh seed = seed_mesh(s);
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;        // shear * t = 1 at the end
  opt.max_edge = 0.08;  // 1.6 h: the long diagonal passes it at shear t = 0.25
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.report.swaps, 64);  // one per cell
  EXPECT_EQ(ts.report.splits, 0);  // sides reach sqrt2 h = 0.0707 < 0.08
  EXPECT_EQ(ts.report.triangles, 128);
  for (int k = 0; k <= 8; ++k) {
    const TriMesh m = ts.surface(k);
    ASSERT_LE(longest_edge(m), opt.max_edge);
    ASSERT_EQ(triangles_facing(m, {0, 0, 1}), 128) << "step " << k;
  }
  EXPECT_NE(ts.triangles[8], ts.triangles[0]);
  const TriMesh vol = closed_time_volume(ts, 0, 8);
  const WatertightReport w = check_watertight(vol);
  EXPECT_TRUE(w.watertight) << w.describe();
  // Shear keeps the area; the swept volume is 0.16 * 0.4, and the bilinear side patches
  // of the x = const borders are triangulated identically on both sides: they cancel.
  EXPECT_NEAR(w.signed_volume, 0.16 * 0.4, 1e-9);
}

TEST(TimeSurfaceAdvect, VerticesLeavingTheBoxAreHeldOnIt) {
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1, 0, 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.9, {0.4, 0.4}, 4));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 10;
  opt.max_edge = 0.2;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.report.left_domain, 25);
  EXPECT_EQ(ts.report.vertices, 25);
  EXPECT_EQ(ts.report.splits, 0);
  for (std::size_t i = 0; i < 25; ++i) {
    EXPECT_EQ(ts.state[i], VertexState::kLeftDomain);
    EXPECT_NEAR(ts.positions[2][i].x, 1.0, 1e-12);  // arrives at step 2 (up to rounding)
    for (int k = 3; k <= 10; ++k) {                 // exactly on the face once it has left
      const glm::dvec3 p = ts.positions[k][i];
      ASSERT_TRUE(finite(p));
      ASSERT_EQ(p.x, 1.0) << "step " << k;
      ASSERT_EQ(p.y, seed.positions[i].y);
      ASSERT_EQ(p.z, seed.positions[i].z);
    }
    EXPECT_NEAR(ts.positions[1][i].x, 0.95, 1e-12);
  }
  EXPECT_STREQ(to_string(VertexState::kLeftDomain), "left_domain");
}

TEST(TimeSurfaceAdvect, ExitPointFollowsTheFlowToTheFace) {
  // A diagonal flow reaches x = 1 first; the vertex stops where its path meets the face
  // (the rest of that step is lost), then slides along the face with the flow's y part.
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1, 0.5, 0); };
  TriMesh seed;
  seed.positions = {{0.96, 0.2, 0.5}, {0.96, 0.3, 0.5}, {0.96, 0.2, 0.6}};
  seed.triangles = {{{0, 1, 2}}};
  TimeSurfaceOptions opt;
  opt.dt = 0.1;
  opt.steps = 3;
  opt.substeps = 1;
  opt.max_edge = 1.0;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(ts.state[i], VertexState::kLeftDomain);
    EXPECT_NEAR(ts.positions[1][i].x, 1.0, 1e-15);
    EXPECT_NEAR(ts.positions[1][i].y, seed.positions[i].y + 0.5 * 0.04, 1e-12);
    EXPECT_NEAR(ts.positions[3][i].x, 1.0, 1e-15);
    EXPECT_NEAR(ts.positions[3][i].y, seed.positions[i].y + 0.5 * 0.04 + 2 * 0.5 * 0.1, 1e-12);
  }
}

TEST(TimeSurfaceAdvect, VerticesSlideAlongAWallTheFlowRunsAlong) {
  // A rigid rotation about the z axis plus w = 1 into the wall z = 0.6 of the box
  // [0, 1] x [0, 1] x [0.4, 0.6]: the vertices reach the wall and go on rotating along it
  // (the rotation is tangential to the wall) instead of being held where they hit it.
  const VelocityField v = [](const glm::dvec3& p) { return glm::dvec3(-(p.y - 0.5), p.x - 0.5, 1.0); };
  TriMesh seed;
  seed.positions = {{0.7, 0.5, 0.55}, {0.5, 0.7, 0.55}, {0.6, 0.6, 0.58}};
  seed.triangles = {{{0, 1, 2}}};
  TimeSurfaceOptions opt;
  opt.dt = 0.1;
  opt.steps = 10;
  opt.substeps = 4;
  opt.max_edge = 10.0;
  const Box box{{0.0, 0.0, 0.4}, {1.0, 1.0, 0.6}};
  const TimeSurfaces ts = advect_time_surfaces(seed, v, box, opt);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(ts.state[i], VertexState::kLeftDomain);
    const glm::dvec3 p = ts.positions[10][i];
    EXPECT_DOUBLE_EQ(p.z, 0.6);
    // Still on its circle about the axis: the wall keeps the rotation, only w stops (up
    // to the chord the step that reaches the wall takes, h^2 / 8 of the curvature).
    const double r0 = glm::length(glm::dvec2(seed.positions[i]) - glm::dvec2(0.5));
    EXPECT_NEAR(glm::length(glm::dvec2(p) - glm::dvec2(0.5)), r0, 1e-4);
    // And it went round: one unit of time at angular speed 1 minus the time to the wall.
    const double a0 = std::atan2(seed.positions[i].y - 0.5, seed.positions[i].x - 0.5);
    const double a1 = std::atan2(p.y - 0.5, p.x - 0.5);
    EXPECT_GT(std::remainder(a1 - a0, 2 * M_PI), 0.8);
  }
}

TEST(TimeSurfaceAdvect, CriticalPointStalls) {
  // Saddle in the plane z = 0.5, critical point at the centre: a seed vertex sits on it.
  const VelocityField v = [](const glm::dvec3& p) { return glm::dvec3(p.x - 0.5, -(p.y - 0.5), 0); };
  SeedShape s;
  s.centre = {0.5, 0.5, 0.5};
  s.normal = {0, 0, 1};
  s.u_axis = {1, 0, 0};
  s.extent = {0.2, 0.2};
  s.resolution = {4, 4};
  const TriMesh seed = seed_mesh(s);
  const std::size_t centre = 2 * 5 + 2;
  ASSERT_EQ(seed.positions[centre], glm::dvec3(0.5));
  TimeSurfaceOptions opt;
  opt.dt = 0.1;
  opt.steps = 6;
  opt.max_edge = 0.2;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.state[centre], VertexState::kStalled);
  EXPECT_EQ(ts.report.stalled, 1);
  for (int k = 0; k <= 6; ++k) EXPECT_EQ(ts.positions[k][centre], glm::dvec3(0.5));
  // Its neighbour along x moves out as e^t.
  EXPECT_EQ(ts.state[centre + 1], VertexState::kMoving);
  EXPECT_NEAR(ts.positions[6][centre + 1].x, 0.5 + 0.05 * std::exp(0.6), 1e-9);
}

TEST(TimeSurfaceAdvect, NonFiniteFieldHoldsVerticesAtTheirLastFinitePosition) {
  const VelocityField v = [](const glm::dvec3& p) { return p.x < 0.49 ? glm::dvec3(1, 0, 0) : glm::dvec3(kNaN, 0, 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 4));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 10;
  opt.substeps = 4;
  opt.max_edge = 0.1;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.report.non_finite, 25);
  EXPECT_EQ(ts.report.splits, 0);
  for (std::size_t i = 0; i < 25; ++i) {
    EXPECT_EQ(ts.state[i], VertexState::kNonFinite);
    for (int k = 0; k <= 10; ++k) ASSERT_TRUE(finite(ts.positions[k][i]));
    // Substeps of 0.0125 from 0.2: from 0.475 every stage sees x < 0.49 (last at 0.4875),
    // from 0.4875 the midpoint stage (0.49375) does not.
    EXPECT_NEAR(ts.positions[10][i].x, 0.4875, 1e-12);
  }
}

TEST(TimeSurfaceAdvect, VertexLimitStopsRefinement) {
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 8));
  TimeSurfaceOptions opt;
  opt.steps = 12;
  opt.max_edge = 0.04;
  opt.max_vertices = 100;
  const TimeSurfaces ts = advect_time_surfaces(seed, stretch_velocity, Box{}, opt);
  EXPECT_TRUE(ts.report.vertex_limit_reached);
  EXPECT_EQ(ts.report.vertices, 100);
  EXPECT_EQ(ts.report.splits, 19);
  EXPECT_TRUE(check_watertight(closed_time_volume(ts, 0, 12)).watertight);
}

// ---- Closed volumes --------------------------------------------------------------------

TEST(TimeSurfaceVolume, UniformFlowGivesABoxOfKnownVolume) {
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1, 0, 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.4, 0.3}, 5));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;
  opt.max_edge = 0.2;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  for (auto [a, b] : {std::pair{0, 8}, std::pair{2, 6}, std::pair{3, 4}}) {
    const TriMesh m = closed_time_volume(ts, a, b);
    const WatertightReport w = check_watertight(m);
    EXPECT_TRUE(w.watertight) << w.describe();
    EXPECT_NEAR(w.signed_volume, 0.4 * 0.3 * (b - a) * 0.05, 1e-12) << a << ".." << b;
    // 36 vertices top and bottom, 20 border vertices per step between, 50 triangles top
    // and bottom, 2 per border edge and step.
    EXPECT_EQ(m.positions.size(), 72u + 20u * (b - a - 1));
    EXPECT_EQ(m.triangles.size(), 100u + 40u * (b - a));
    // The top faces +x, the bottom -x: outwards.
    EXPECT_EQ(triangles_facing(m, {1, 0, 0}), 25 * 2);
    EXPECT_EQ(triangles_facing(m, {-1, 0, 0}), 25 * 2);
  }
  EXPECT_THROW((void)closed_time_volume(ts, -1, 3), std::out_of_range);
  EXPECT_THROW((void)closed_time_volume(ts, 3, 3), std::out_of_range);
  EXPECT_THROW((void)closed_time_volume(ts, 4, 2), std::out_of_range);
  EXPECT_THROW((void)closed_time_volume(ts, 0, 9), std::out_of_range);
  EXPECT_THROW((void)ts.surface(9), std::out_of_range);
}

TEST(TimeSurfaceVolume, UpstreamNormalTurnsTheVolumeInsideOut) {
  // The documented convention: outward only when the normal points downstream.
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(-1, 0, 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.8, {0.4, 0.3}, 3));
  TimeSurfaceOptions opt;
  opt.steps = 4;
  opt.max_edge = 0.5;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  const WatertightReport w = check_watertight(closed_time_volume(ts, 0, 4));
  EXPECT_TRUE(w.watertight);
  EXPECT_NEAR(w.signed_volume, -0.4 * 0.3 * 4 * 0.05, 1e-12);
}

TEST(TimeSurfaceVolume, RotationSweepsAPolyhedralWedge) {
  const VelocityField v = [](const glm::dvec3& p) { return glm::dvec3(-(p.y - 0.5), p.x - 0.5, 0); };
  SeedShape s;
  s.centre = {0.75, 0.5, 0.5};
  s.normal = {0, 1, 0};
  s.u_axis = {1, 0, 0};
  s.extent = {0.3, 0.3};
  s.resolution = {6, 6};
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;
  opt.max_edge = 0.08;
  const TimeSurfaces ts = advect_time_surfaces(seed_mesh(s), v, Box{}, opt);
  const WatertightReport w = check_watertight(closed_time_volume(ts, 0, 8));
  EXPECT_TRUE(w.watertight) << w.describe();
  // Every side quad is planar; a cross-section at fixed z is the polygon of radii 0.1 and
  // 0.4 at angles 0, dt, .., 8 dt: 8 * sin(dt) (0.4^2 - 0.1^2) / 2, times the height 0.3.
  const double want = 8 * std::sin(0.05) * (0.16 - 0.01) / 2 * 0.3;
  EXPECT_NEAR(w.signed_volume, want, 1e-9);
  // The smooth wedge is 8 dt (0.15)/2 0.3 = 0.009, only 0.04% more.
  EXPECT_LT(w.signed_volume, 8 * 0.05 * 0.15 / 2 * 0.3);
}

TEST(TimeSurfaceVolume, StretchingFlowVolumeMatchesItsCrossSection) {
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 8));
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 12;
  opt.max_edge = 0.04;
  const TimeSurfaces ts = advect_time_surfaces(seed, stretch_velocity, Box{}, opt);
  ASSERT_GT(ts.report.splits, 0);
  for (auto [a, b] : {std::pair{0, 12}, std::pair{5, 9}}) {
    const WatertightReport w = check_watertight(closed_time_volume(ts, a, b));
    EXPECT_TRUE(w.watertight) << w.describe();
    // Side quads are planar (z const, or y const along a border), so the volume is the
    // height 0.2 times the shoelace area of the (x, y) polygon through the border corners
    // y = 0.5 +- 0.1 e^{2t} at x = 0.2 + t/2, t = s dt.
    std::vector<glm::dvec2> poly;
    for (int k = a; k <= b; ++k) {
      const glm::dvec3 p = stretch_path({0.2, 0.4, 0.5}, k * 0.05);
      poly.emplace_back(p.x, p.y);
    }
    for (int k = b; k >= a; --k) {
      const glm::dvec3 p = stretch_path({0.2, 0.6, 0.5}, k * 0.05);
      poly.emplace_back(p.x, p.y);
    }
    double area2 = 0;
    for (std::size_t i = 0; i < poly.size(); ++i) {
      const glm::dvec2 p = poly[i], q = poly[(i + 1) % poly.size()];
      area2 += p.x * q.y - q.x * p.y;
    }
    const double want = std::abs(area2) / 2 * 0.2;
    EXPECT_NEAR(w.signed_volume, want, 1e-8) << a << ".." << b;
    // Against the smooth answer, 0.2 * 0.5 * 0.2 (e^{2 tb} - e^{2 ta}) / 2, within 0.2%.
    const double smooth = 0.2 * 0.5 * 0.2 * (std::exp(0.1 * b) - std::exp(0.1 * a)) / 2;
    EXPECT_NEAR(w.signed_volume / smooth, 1.0, 2e-3);
  }
}

TEST(TimeSurfaceSeed, BoxIsClosedOutwardWithItsVolume) {
  for (int r : {1, 3}) {
    for (const glm::dvec3 normal : {glm::dvec3(0, 0, 1), glm::dvec3(1, 1, 0.5)}) {
      SeedShape s;
      s.kind = SeedShape::Kind::kBox;
      s.centre = {0.4, 0.5, 0.6};
      s.size = {0.2, 0.3, 0.1};
      s.normal = normal;
      s.u_axis = {1, -1, 0.3};
      s.resolution = {r, r};
      ASSERT_TRUE(s.closed());
      const TriMesh m = seed_mesh(s);
      ASSERT_EQ(m.triangles.size(), std::size_t(12 * r * r));
      ASSERT_EQ(m.positions.size(), std::size_t(6 * r * r + 2));  // Euler: V = E - F + 2
      const WatertightReport w = check_watertight(m);
      EXPECT_TRUE(w.watertight) << w.describe();
      EXPECT_NEAR(w.signed_volume, 0.2 * 0.3 * 0.1, 1e-15);  // outward, and a box whatever its turn
      // Every vertex on the box's surface: one local coordinate at +-half.
      const glm::dvec3 n = glm::normalize(normal);
      const glm::dvec3 u = glm::normalize(s.u_axis - glm::dot(s.u_axis, n) * n), v = glm::cross(n, u);
      for (const auto& p : m.positions) {
        const glm::dvec3 l(glm::dot(p - s.centre, u) / 0.1, glm::dot(p - s.centre, v) / 0.15,
                           glm::dot(p - s.centre, n) / 0.05);
        const double top = std::max({std::abs(l.x), std::abs(l.y), std::abs(l.z)});
        ASSERT_NEAR(top, 1.0, 1e-12);
      }
    }
  }
  SeedShape bad;
  bad.kind = SeedShape::Kind::kBox;
  bad.size = {0.1, 0.0, 0.1};
  EXPECT_THROW((void)seed_mesh(bad), std::invalid_argument);
  bad.size = glm::dvec3(0.1);
  bad.resolution = {257, 257};
  EXPECT_THROW((void)seed_mesh(bad), std::invalid_argument);
}

TEST(TimeSurfaceAdvect, BoxInUniformFlowIsTranslatedAndStaysClosed) {
  const SeedShape s = box_seed({0.25, 0.5, 0.5}, {0.1, 0.2, 0.3}, 2);
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(0.8, 0.1, 0.0); };
  TimeSurfaceOptions opt;
  opt.dt = 0.1;
  opt.steps = 6;
  opt.max_edge = 1.0;
  const TriMesh seed = seed_mesh(s);
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt, s.closed());
  for (int k = 0; k <= opt.steps; ++k) {
    const TriMesh m = ts.surface(k);
    ASSERT_EQ(m.positions.size(), seed.positions.size());
    for (std::size_t i = 0; i < m.positions.size(); ++i) {
      const glm::dvec3 want = seed.positions[i] + opt.dt * k * glm::dvec3(0.8, 0.1, 0.0);
      ASSERT_NEAR(glm::length(m.positions[i] - want), 0.0, 1e-12) << "step " << k;
    }
    EXPECT_TRUE(check_watertight(m).watertight);
  }
  // The volume swept between two surfaces: the box, moved, closed at both ends.
  const WatertightReport w = check_watertight(closed_time_volume(ts, 0, 6));
  EXPECT_TRUE(w.watertight) << w.describe();
}

TEST(TimeSurfaceVolume, ExpandingSphereGivesAShell) {
  SeedShape s;
  s.kind = SeedShape::Kind::kSphere;
  s.centre = {0.5, 0.5, 0.5};
  s.radius = 0.1;
  s.subdivisions = 2;  // edges about 0.03
  const TriMesh seed = seed_mesh(s);
  const double v0 = check_watertight(seed).signed_volume;
  const VelocityField v = [](const glm::dvec3& p) { return p - glm::dvec3(0.5); };
  TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 10;  // r = 0.1 e^{0.5} = 0.165
  opt.max_edge = 0.035;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt, true);
  EXPECT_TRUE(ts.closed_seed);
  EXPECT_GT(ts.report.splits, 100);
  EXPECT_GT(ts.report.swaps, 0);
  EXPECT_EQ(ts.report.vertices, 162 + ts.report.splits);
  EXPECT_EQ(ts.report.triangles, 320 + 2 * ts.report.splits);  // a split on a closed mesh: 2 more
  // A linear field scales every vertex by the same factor (RK4's e^t, relative error
  // ~ 1e-10), split ones included: each topology's polyhedron at step k is its polyhedron
  // at step 0 positions, scaled by e^{t_k}.
  const auto volume_at = [&](int topology, int step) {
    TriMesh m;
    m.positions = ts.positions[step];
    m.triangles = ts.triangles[topology];
    return check_watertight(m).signed_volume;
  };
  for (int k = 0; k <= 10; ++k) {
    const TriMesh mk = ts.surface(k);
    const WatertightReport wk = check_watertight(mk);
    ASSERT_TRUE(wk.watertight) << "step " << k << ": " << wk.describe();
    ASSERT_LE(longest_edge(mk), opt.max_edge);
    ASSERT_NEAR(wk.signed_volume / (volume_at(k, 0) * std::exp(3 * 0.05 * k)), 1.0, 1e-8);
    // Splits alone keep the polyhedron; a swap changes it by little.
    ASSERT_NEAR(volume_at(k, 0) / v0, 1.0, ts.report.swaps == 0 ? 1e-12 : 1e-2);
  }
  for (auto [a, b] : {std::pair{0, 10}, std::pair{4, 7}}) {
    const TriMesh shell = closed_time_volume(ts, a, b);
    const WatertightReport w = check_watertight(shell);
    EXPECT_TRUE(w.watertight) << w.describe();
    // No side strips: both surfaces with step b's topology.
    EXPECT_EQ(shell.triangles.size(), 2 * ts.triangles[b].size());
    const double want = volume_at(b, 0) * (std::exp(0.15 * b) - std::exp(0.15 * a));
    EXPECT_NEAR(w.signed_volume / want, 1.0, 1e-8);
    // And the round shell, 4/3 pi (r_b^3 - r_a^3): the 162-vertex seed polyhedron is 3.4%
    // short, and swaps, which fold a convex polyhedron inwards, take up to 0.8% more.
    const double round = 4.0 / 3.0 * std::numbers::pi * 1e-3 * (std::exp(0.15 * b) - std::exp(0.15 * a));
    EXPECT_NEAR(w.signed_volume / round, 1.0 - 0.034 - 0.004, 0.006);
  }
}

TEST(TimeSurfaceVolume, LeftDomainVerticesStillCloseTheVolume) {
  const VelocityField v = [](const glm::dvec3& p) { return glm::dvec3(1, 0.3 * (p.z - 0.5), 0); };
  const TriMesh seed = seed_mesh(x_rectangle(0.8, {0.4, 0.4}, 4));
  TimeSurfaceOptions opt;
  opt.steps = 10;
  opt.max_edge = 0.2;
  const TimeSurfaces ts = advect_time_surfaces(seed, v, Box{}, opt);
  EXPECT_EQ(ts.report.left_domain, ts.report.vertices);
  const WatertightReport w = check_watertight(closed_time_volume(ts, 0, 10));
  EXPECT_TRUE(w.watertight) << w.describe();
  EXPECT_NEAR(w.signed_volume, 0.4 * 0.4 * 0.2, 1e-6);  // swept from x = 0.8 to the face x = 1
}

// ---- Validation and checks ---------------------------------------------------------------

TEST(TimeSurfaceErrors, BadShapesAreRefusedByName) {
  const auto shape_error = [](auto edit) {
    SeedShape s;
    edit(s);
    return invalid_argument_message([&] { (void)seed_mesh(s); });
  };
  EXPECT_NE(shape_error([](SeedShape& s) { s.normal = glm::dvec3(0); }).find("normal"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.normal.y = kNaN; }).find("normal"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.centre.z = kNaN; }).find("centre"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.u_axis = s.normal * 3.0; }).find("u_axis"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.extent.x = 0; }).find("extent"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.extent.y = -1; }).find("extent"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.resolution.x = 0; }).find("resolution"), std::string::npos);
  EXPECT_NE(shape_error([](SeedShape& s) { s.resolution.y = 1025; }).find("resolution"), std::string::npos);
  const auto sphere = [](SeedShape& s) { s.kind = SeedShape::Kind::kSphere; };
  EXPECT_NE(shape_error([&](SeedShape& s) { sphere(s), s.radius = 0; }).find("radius"), std::string::npos);
  EXPECT_NE(shape_error([&](SeedShape& s) { sphere(s), s.radius = kNaN; }).find("radius"), std::string::npos);
  EXPECT_NE(shape_error([&](SeedShape& s) { sphere(s), s.subdivisions = 7; }).find("subdivisions"), std::string::npos);
  EXPECT_NE(shape_error([&](SeedShape& s) { sphere(s), s.subdivisions = -1; }).find("subdivisions"), std::string::npos);
  EXPECT_EQ(shape_error([](SeedShape&) {}), "");  // the defaults are valid

  const Box box{};
  const VelocityField zero = [](const glm::dvec3&) { return glm::dvec3(0); };
  const VelocityField one = [](const glm::dvec3&) { return glm::dvec3(0, 0, 1); };
  EXPECT_THROW((void)seed_through(zero, {0.5, 0.5, 0.5}, box, 4), std::invalid_argument);
  EXPECT_THROW((void)seed_through(one, {1.5, 0.5, 0.5}, box, 4), std::invalid_argument);
  EXPECT_THROW((void)seed_through(one, {0.5, 0.5, 0.5}, box, 0), std::invalid_argument);
}

TEST(TimeSurfaceErrors, BadOptionsAreRefusedByName) {
  const TriMesh seed = seed_mesh(x_rectangle(0.2, {0.2, 0.2}, 2));
  const VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1, 0, 0); };
  const auto option_error = [&](auto edit) {
    TimeSurfaceOptions o;
    edit(o);
    return invalid_argument_message([&] { (void)advect_time_surfaces(seed, v, Box{}, o); });
  };
  const auto names = [](const std::string& msg, const char* field) { return msg.find(field) != std::string::npos; };
  EXPECT_TRUE(names(option_error([](auto& o) { o.dt = 0; }), "dt"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.dt = kNaN; }), "dt"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.steps = 0; }), "steps"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.steps = 1025; }), "steps"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.substeps = 0; }), "substeps"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.max_edge = 0; }), "max_edge"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.max_edge = kNaN; }), "max_edge"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.stall_fraction = -0.1; }), "stall_fraction"));
  EXPECT_TRUE(names(option_error([](auto& o) { o.max_vertices = 0; }), "max_vertices"));
  EXPECT_EQ(option_error([](auto&) {}), "");

  TimeSurfaceOptions o;
  o.steps = 1;
  TriMesh broken = seed;
  broken.triangles[0][1] = 99;
  EXPECT_THROW((void)advect_time_surfaces(broken, v, Box{}, o), std::invalid_argument);
  TriMesh nan_seed = seed;
  nan_seed.positions[0].x = kNaN;
  EXPECT_THROW((void)advect_time_surfaces(nan_seed, v, Box{}, o), std::invalid_argument);
  EXPECT_THROW((void)advect_time_surfaces(TriMesh{}, v, Box{}, o), std::invalid_argument);
  EXPECT_THROW((void)advect_time_surfaces(seed, v, Box{{0, 0, 0}, {1, 0, 1}}, o), std::invalid_argument);
  EXPECT_THROW((void)advect_time_surfaces(seed, VelocityField{}, Box{}, o), std::invalid_argument);
}

TEST(TimeSurfaceWatertight, DetectsHolesFlipsAndDuplicates) {
  SeedShape s;
  s.kind = SeedShape::Kind::kSphere;
  s.subdivisions = 1;
  const TriMesh closed = seed_mesh(s);
  const WatertightReport ok = check_watertight(closed);
  ASSERT_TRUE(ok.watertight) << ok.describe();
  EXPECT_GT(ok.signed_volume, 0);
  EXPECT_NE(ok.describe().find("watertight"), std::string::npos);

  TriMesh hole = closed;
  hole.triangles.pop_back();
  const WatertightReport h = check_watertight(hole);
  EXPECT_FALSE(h.watertight);
  EXPECT_EQ(h.boundary_edges, 3);
  EXPECT_EQ(h.misoriented_edges, 0);
  EXPECT_NE(h.describe().find("not watertight"), std::string::npos);

  TriMesh flip = closed;
  std::swap(flip.triangles[5][1], flip.triangles[5][2]);
  const WatertightReport f = check_watertight(flip);
  EXPECT_FALSE(f.watertight);
  EXPECT_EQ(f.misoriented_edges, 3);
  EXPECT_EQ(f.boundary_edges, 0);

  TriMesh dup = closed;
  dup.triangles.push_back(dup.triangles[0]);
  EXPECT_EQ(check_watertight(dup).non_manifold_edges, 3);

  TriMesh degenerate = closed;
  degenerate.triangles.push_back({0, 0, 1});
  const WatertightReport d = check_watertight(degenerate);
  EXPECT_EQ(d.degenerate_triangles, 1);
  EXPECT_FALSE(d.watertight);

  // Reversed everywhere: still watertight, volume negated.
  TriMesh inside_out = closed;
  for (auto& t : inside_out.triangles) std::swap(t[1], t[2]);
  const WatertightReport r = check_watertight(inside_out);
  EXPECT_TRUE(r.watertight);
  EXPECT_NEAR(r.signed_volume, -ok.signed_volume, 1e-15);
  EXPECT_EQ(longest_edge(TriMesh{}), 0.0);
}
