#include "vlic/flow/subset.h"

#include "vlic/flow/field.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <stdexcept>
#include <tuple>
#include <vector>

using namespace vlic::flow;

namespace {

// Grid placement: the centre of voxel (i, j, k) is the point (i, j, k).
const Placement kGrid{glm::dvec3(-0.5), glm::dvec3(1.0)};

// A mesh builder that shares vertices by position and winds every triangle so that its
// normal points away from `inside` (right for convex shapes).
struct MeshBuilder {
  TriMesh mesh;
  glm::dvec3 inside{0.0};
  std::map<std::tuple<double, double, double>, std::uint32_t> ids;

  std::uint32_t vertex(const glm::dvec3& p) {
    auto [it, fresh] = ids.try_emplace({p.x, p.y, p.z}, static_cast<std::uint32_t>(mesh.positions.size()));
    if (fresh) mesh.positions.push_back(p);
    return it->second;
  }
  void tri(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c) {
    const glm::dvec3 n = glm::cross(b - a, c - a);
    if (glm::dot(n, (a + b + c) / 3.0 - inside) >= 0)
      mesh.triangles.push_back({vertex(a), vertex(b), vertex(c)});
    else
      mesh.triangles.push_back({vertex(a), vertex(c), vertex(b)});
  }
  // The quad spanned by `at(s, t)` for s, t in [0, m], in m x m quads of two triangles
  // each, the diagonals alternating.
  template <class At>
  void grid(At&& at, int m) {
    for (int s = 0; s < m; ++s)
      for (int t = 0; t < m; ++t) {
        if ((s + t) % 2 == 0) {
          tri(at(s, t), at(s + 1, t), at(s + 1, t + 1));
          tri(at(s, t), at(s + 1, t + 1), at(s, t + 1));
        } else {
          tri(at(s, t), at(s + 1, t), at(s, t + 1));
          tri(at(s + 1, t), at(s + 1, t + 1), at(s, t + 1));
        }
      }
  }
};

// An axis-aligned box [lo, hi], outward, each face in m x m quads (m = 1: 12 triangles).
// Split points are computed per axis, so faces meet in exactly the same vertices and the
// faces at lo and hi are exactly planar.
TriMesh box_mesh(const glm::dvec3& lo, const glm::dvec3& hi, int m = 1) {
  MeshBuilder b;
  b.inside = 0.5 * (lo + hi);
  auto coord = [m](double l, double h, int s) { return s == 0 ? l : s == m ? h : l + (h - l) * s / m; };
  auto P = [&](int s0, int s1, int s2) {
    return glm::dvec3(coord(lo.x, hi.x, s0), coord(lo.y, hi.y, s1), coord(lo.z, hi.z, s2));
  };
  for (int side : {0, m}) {
    b.grid([&](int s, int t) { return P(side, s, t); }, m);
    b.grid([&](int s, int t) { return P(s, side, t); }, m);
    b.grid([&](int s, int t) { return P(s, t, side); }, m);
  }
  return b.mesh;
}

TriMesh append(TriMesh a, const TriMesh& b) {
  const auto base = static_cast<std::uint32_t>(a.positions.size());
  a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
  for (auto t : b.triangles) a.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  return a;
}

// An icosahedron subdivided `levels` times, vertices on the sphere (convex).
TriMesh icosphere(const glm::dvec3& c, double r, int levels) {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<glm::dvec3> v = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                               {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  std::vector<std::array<int, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                       {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                       {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                       {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  std::vector<std::array<glm::dvec3, 3>> tris;
  for (auto t : f) tris.push_back({glm::normalize(v[t[0]]), glm::normalize(v[t[1]]), glm::normalize(v[t[2]])});
  for (int l = 0; l < levels; ++l) {
    std::vector<std::array<glm::dvec3, 3>> next;
    for (auto& t : tris) {
      const glm::dvec3 a = glm::normalize(t[0] + t[1]), b = glm::normalize(t[1] + t[2]),
                       cc = glm::normalize(t[2] + t[0]);
      next.push_back({t[0], a, cc});
      next.push_back({a, t[1], b});
      next.push_back({cc, b, t[2]});
      next.push_back({a, b, cc});
    }
    tris = next;
  }
  MeshBuilder b;
  b.inside = c;
  for (auto& t : tris) b.tri(c + r * t[0], c + r * t[1], c + r * t[2]);
  return b.mesh;
}

// Counts of voxel centres of a convex mesh: surely inside (every face plane further than
// `margin` on the inner side), surely outside, and the rest (within `margin` of a plane).
struct ConvexCount {
  long inside = 0, outside = 0, ambiguous = 0;
};
ConvexCount convex_count(const TriMesh& m, Dims d, const Placement& pl, double margin) {
  ConvexCount c;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const glm::dvec3 p = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
        double worst = -1e300;
        for (auto t : m.triangles) {
          const glm::dvec3 a = m.positions[t[0]];
          const glm::dvec3 n = glm::normalize(glm::cross(m.positions[t[1]] - a, m.positions[t[2]] - a));
          worst = std::max(worst, glm::dot(n, p - a));
        }
        if (worst < -margin)
          ++c.inside;
        else if (worst > margin)
          ++c.outside;
        else
          ++c.ambiguous;
      }
  return c;
}

long count(const ByteVolume& v) {
  return static_cast<long>(std::count_if(v.values().begin(), v.values().end(), [](std::uint8_t x) { return x != 0; }));
}

// Voxel centres (in grid coordinates) strictly inside / inside or on a box.
long box_count(const glm::dvec3& lo, const glm::dvec3& hi, Dims d, bool closed) {
  long n = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const glm::dvec3 p(i, j, k);
        const bool in = closed ? glm::all(glm::greaterThanEqual(p, lo)) && glm::all(glm::lessThanEqual(p, hi))
                               : glm::all(glm::greaterThan(p, lo)) && glm::all(glm::lessThan(p, hi));
        n += in;
      }
  return n;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// voxelize_closed

TEST(SubsetVoxelize, BoxCountsEveryCentreInside) {
  // Corners off the voxel-centre lattice: the count is exact, and so is every voxel.
  const Dims d{20, 17, 23};
  const glm::dvec3 lo(2.3, 1.7, 3.45), hi(14.6, 13.2, 19.9);
  const TriMesh m = box_mesh(lo, hi);
  ASSERT_EQ(m.triangles.size(), 12u);
  const ByteVolume v = voxelize_closed(m, d, kGrid);
  // x: 3..14 (12), y: 2..13 (12), z: 4..19 (16).
  EXPECT_EQ(count(v), 12 * 12 * 16);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const bool in = i > lo.x && i < hi.x && j > lo.y && j < hi.y && k > lo.z && k < hi.z;
        ASSERT_EQ(v.at(i, j, k), in ? 1 : 0) << i << " " << j << " " << k;
      }
}

TEST(SubsetVoxelize, WorldPlacementAndMeshBeyondTheVolume) {
  // A placement other than the unit grid, and a box that sticks out of the volume on
  // every side but -x: voxels of the volume inside the box are still found.
  const Placement pl{glm::dvec3(-0.3, 0.1, 0.2), glm::dvec3(0.05, 0.07, 0.04)};
  const Dims d{16, 12, 20};
  const glm::dvec3 lo(-0.13, -5.0, -1.0), hi(2.0, 0.5, 0.52);
  const ByteVolume v = voxelize_closed(box_mesh(lo, hi), d, pl);
  long expect = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const glm::dvec3 p = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
        const bool in = glm::all(glm::greaterThan(p, lo)) && glm::all(glm::lessThan(p, hi));
        expect += in;
        ASSERT_EQ(v.at(i, j, k), in ? 1 : 0) << i << " " << j << " " << k;
      }
  // x centres -0.275 + 0.05 i > -0.13: i >= 3 (13 of 16); y: 0.135 + 0.07 j < 0.5: j <= 5
  // (6); z: 0.22 + 0.04 k < 0.52: k <= 7 (8).
  EXPECT_EQ(expect, 13 * 6 * 8);
  EXPECT_EQ(count(v), 13 * 6 * 8);
}

TEST(SubsetVoxelize, TetrahedronAndIcosphereMatchHalfSpaces) {
  const Dims d{17, 18, 16};
  MeshBuilder b;
  const glm::dvec3 a(1.3, 2.2, 0.7), bb(15.1, 3.4, 2.9), c(4.4, 16.6, 1.8), e(5.5, 6.1, 14.3);
  b.inside = (a + bb + c + e) / 4.0;
  b.tri(a, bb, c);
  b.tri(a, bb, e);
  b.tri(bb, c, e);
  b.tri(c, a, e);
  const ConvexCount tc = convex_count(b.mesh, d, kGrid, 1e-9);
  ASSERT_EQ(tc.ambiguous, 0);  // no centre within 1e-9 of a face plane: the answer is sharp
  EXPECT_GT(tc.inside, 300);
  EXPECT_EQ(count(voxelize_closed(b.mesh, d, kGrid)), tc.inside);

  const TriMesh s = icosphere(glm::dvec3(8.1, 7.9, 7.2), 6.3, 2);
  ASSERT_EQ(s.triangles.size(), 320u);
  const ConvexCount sc = convex_count(s, d, kGrid, 1e-9);
  ASSERT_EQ(sc.ambiguous, 0);
  // An icosphere of 320 faces holds a bit less than the ball: 4/3 pi 6.3^3 = 1047.
  EXPECT_GT(sc.inside, 900);
  EXPECT_LT(sc.inside, 1100);
  EXPECT_EQ(count(voxelize_closed(s, d, kGrid)), sc.inside);
}

TEST(SubsetVoxelize, FacesEdgesAndVerticesOnCentresCountedOnce) {
  // Corners on voxel centres: faces lie on centre planes, and the rays of the border
  // columns run along face edges and through corners. The half-open rule (one side of a
  // shared edge, the start of every crossing along x) gives exactly the box's extent in
  // voxels per axis. Faces split 1, 2 and 3 times over put shared vertices and diagonals
  // on the rays as well; the count does not change.
  const Dims d{16, 16, 16};
  const glm::dvec3 lo(2, 3, 4), hi(10, 9, 14);
  for (int m : {1, 2, 3, 4}) {
    const ByteVolume v = voxelize_closed(box_mesh(lo, hi, m), d, kGrid);
    EXPECT_EQ(count(v), 8 * 6 * 10) << "m = " << m;
    // Every strictly inside centre is in, nothing beyond the closed box is.
    long strict = 0, outside = 0;
    for (int k = 0; k < d.z; ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) {
          const bool in_open = i > lo.x && i < hi.x && j > lo.y && j < hi.y && k > lo.z && k < hi.z;
          const bool in_closed = i >= lo.x && i <= hi.x && j >= lo.y && j <= hi.y && k >= lo.z && k <= hi.z;
          strict += in_open && v.at(i, j, k);
          outside += !in_closed && v.at(i, j, k);
        }
    EXPECT_EQ(strict, box_count(lo, hi, d, false)) << "m = " << m;
    EXPECT_EQ(outside, 0) << "m = " << m;
  }
  // Two boxes sharing a face on a centre plane (x = 6, and y = 5 with off-lattice other
  // corners): the shared centres go to one of them, never both or neither.
  const glm::dvec3 lo2(1.3, 2.6, 0.8), hi2(12.7, 13.1, 11.4);
  const long whole = count(voxelize_closed(box_mesh(lo2, hi2), d, kGrid));
  EXPECT_EQ(whole, box_count(lo2, hi2, d, false));
  const long left = count(voxelize_closed(box_mesh(lo2, {6.0, hi2.y, hi2.z}), d, kGrid));
  const long right = count(voxelize_closed(box_mesh({6.0, lo2.y, lo2.z}, hi2), d, kGrid));
  EXPECT_EQ(left + right, whole);
  const long low = count(voxelize_closed(box_mesh(lo2, {hi2.x, 5.0, hi2.z}), d, kGrid));
  const long high = count(voxelize_closed(box_mesh({lo2.x, 5.0, lo2.z}, hi2), d, kGrid));
  EXPECT_EQ(low + high, whole);
}

TEST(SubsetVoxelize, OctahedronWithVerticesOnCentres) {
  // |x - 8| + |y - 8| + |z - 8| <= 5: every vertex on a centre, every edge on a ray's
  // plane, the apex columns through vertices of four triangles. Centres on the surface
  // may go either way, but every strictly inside one is in and none outside: a ray
  // counted twice, or not at all, would fill a whole row past the surface.
  const Dims d{17, 17, 17};
  MeshBuilder b;
  const glm::dvec3 c(8.0);
  b.inside = c;
  const double r = 5.0;
  for (int sx : {-1, 1})
    for (int sy : {-1, 1})
      for (int sz : {-1, 1})
        b.tri(c + glm::dvec3(sx * r, 0, 0), c + glm::dvec3(0, sy * r, 0), c + glm::dvec3(0, 0, sz * r));
  ASSERT_EQ(b.mesh.positions.size(), 6u);
  const ByteVolume v = voxelize_closed(b.mesh, d, kGrid);
  long strict = 0, strict_in = 0, outside_in = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const int l1 = std::abs(i - 8) + std::abs(j - 8) + std::abs(k - 8);
        strict += l1 < 5;
        strict_in += l1 < 5 && v.at(i, j, k);
        outside_in += l1 > 5 && v.at(i, j, k);
      }
  EXPECT_EQ(strict, 129);  // points with |x| + |y| + |z| <= 4: (2n + 1)(2n^2 + 2n + 3) / 3
  EXPECT_EQ(strict_in, strict);
  EXPECT_EQ(outside_in, 0);
}

TEST(SubsetVoxelize, SelfOverlapCountsByParity) {
  // Two overlapping boxes in one mesh: the overlap has two crossings on each side of it
  // along x, so it is outside.
  const Dims d{24, 24, 24};
  const glm::dvec3 alo(2.2, 3.3, 1.6), ahi(14.7, 15.4, 13.1);
  const glm::dvec3 blo(9.4, 7.8, 6.2), bhi(20.5, 21.6, 19.7);
  const TriMesh m = append(box_mesh(alo, ahi), box_mesh(blo, bhi));
  const long a = box_count(alo, ahi, d, false), bcount = box_count(blo, bhi, d, false);
  const long both = box_count(glm::max(alo, blo), glm::min(ahi, bhi), d, false);
  ASSERT_GT(both, 0);
  const ByteVolume v = voxelize_closed(m, d, kGrid);
  EXPECT_EQ(count(v), a + bcount - 2 * both);
  EXPECT_EQ(v.at(12, 12, 10), 0);  // in both
  EXPECT_EQ(v.at(4, 5, 3), 1);     // in a only
  EXPECT_EQ(v.at(18, 18, 18), 1);  // in b only
}

TEST(SubsetVoxelize, EmptyMeshAndBadInput) {
  const Dims d{4, 5, 6};
  EXPECT_EQ(voxelize_closed(TriMesh{}, d, kGrid), ByteVolume(d));
  TriMesh m = box_mesh(glm::dvec3(0.2), glm::dvec3(3.1));
  TriMesh bad_index = m;
  bad_index.triangles[5][2] = static_cast<std::uint32_t>(m.positions.size());
  EXPECT_THROW((void)voxelize_closed(bad_index, d, kGrid), std::invalid_argument);
  TriMesh nan = m;
  nan.positions[3].y = std::nan("");
  EXPECT_THROW((void)voxelize_closed(nan, d, kGrid), std::invalid_argument);
  TriMesh inf = m;
  inf.positions[0].x = std::numeric_limits<double>::infinity();
  EXPECT_THROW((void)voxelize_closed(inf, d, kGrid), std::invalid_argument);
  EXPECT_THROW((void)voxelize_closed(m, Dims{0, 1, 1}, kGrid), std::invalid_argument);
  EXPECT_THROW((void)voxelize_closed(m, d, Placement{glm::dvec3(0), glm::dvec3(1, 0, 1)}), std::invalid_argument);
  // The same mesh twice gives the same volume (tasks write disjoint slices).
  EXPECT_EQ(voxelize_closed(m, d, kGrid), voxelize_closed(m, d, kGrid));
}

// ---------------------------------------------------------------------------------------
// arrival_time and eulerian_subsets

namespace {
const Box kUnitBox{glm::dvec3(0.0), glm::dvec3(1.0)};
Placement unit_placement(int n) {
  return {glm::dvec3(0.0), glm::dvec3(1.0 / n)};
}
glm::dvec3 centre_of(const Placement& pl, int i, int j, int k) {
  return pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
}
SeedShape rectangle(glm::dvec3 c, glm::dvec3 n, glm::dvec3 u, glm::dvec2 extent) {
  SeedShape s;
  s.kind = SeedShape::Kind::kRectangle;
  s.centre = c;
  s.normal = n;
  s.u_axis = u;
  s.extent = extent;
  return s;
}
const VelocityField kUniformX = [](const glm::dvec3&) { return glm::dvec3(1.0, 0.0, 0.0); };
// tau is stored as float: a value near 1 is rounded by up to 2^-24 ~ 6e-8.
constexpr double kFloatTol = 1e-7;
}  // namespace

TEST(SubsetArrival, UniformFlowRectangleCoveringTheSection) {
  const int n = 32;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  ArrivalOptions opt;
  opt.dt = 0.05;
  opt.substeps = 4;
  opt.t_max = 1.0;
  // x = 0.2 is no centre (0.2 * 32 = 6.4); extent 1 covers every |y - 0.5|, |z - 0.5|.
  const SeedShape seed = rectangle({0.2, 0.5, 0.5}, {1, 0, 0}, {0, 1, 0}, {1.0, 1.0});
  const ScalarVolume tau = arrival_time(kUniformX, seed, kUnitBox, d, pl, opt);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double x = centre_of(pl, i, j, k).x;
        if (x >= 0.2)
          ASSERT_NEAR(tau.at(i, j, k), x - 0.2, kFloatTol) << i;
        else
          ASSERT_EQ(tau.at(i, j, k), kNotReached) << i;  // upstream: leaves the box
      }
  // Shorter t_max: only x - 0.2 <= 0.3 is reached.
  opt.t_max = 0.3;
  const ScalarVolume near = arrival_time(kUniformX, seed, kUnitBox, d, pl, opt);
  long reached = 0;
  for (float t : near.values()) reached += t != kNotReached;
  // x = (i + 0.5) / 32 in [0.2, 0.5]: i = 6..15.
  EXPECT_EQ(reached, 10L * n * n);
  // The same call twice gives the same field.
  EXPECT_EQ(near, arrival_time(kUniformX, seed, kUnitBox, d, pl, opt));
}

TEST(SubsetArrival, SmallAndTiltedRectangles) {
  const int n = 32;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  ArrivalOptions opt;
  opt.t_max = 1.0;
  // Side 0.25 along u = y, 0.5 along v = n x u = z: |j - 15.5| <= 4, |k - 15.5| <= 8 (no
  // centre on a border). The u_axis is given tilted towards the normal: only its part
  // orthogonal to the normal counts.
  const SeedShape small = rectangle({0.2, 0.5, 0.5}, {2, 0, 0}, {0.7, 3.0, 0}, {0.25, 0.5});
  const ScalarVolume tau = arrival_time(kUniformX, small, kUnitBox, d, pl, opt);
  long reached = 0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::dvec3 p = centre_of(pl, i, j, k);
        const bool in = p.x >= 0.2 && std::abs(p.y - 0.5) <= 0.125 && std::abs(p.z - 0.5) <= 0.25;
        if (in)
          ASSERT_NEAR(tau.at(i, j, k), p.x - 0.2, kFloatTol);
        else
          ASSERT_EQ(tau.at(i, j, k), kNotReached) << i << " " << j << " " << k;
        reached += in;
      }
  EXPECT_EQ(reached, 26L * 8 * 16);  // i = 7..31, j = 12..19, k = 8..23

  // A plane tilted in x-y: tau is the x distance to it, x - (0.5 - (y - 0.5) * ny / nx).
  const glm::dvec3 nrm = glm::normalize(glm::dvec3(2.0, 1.0, 0.0));
  const SeedShape tilted = rectangle({0.5, 0.5, 0.5}, nrm, {0, 0, 1}, {4.0, 4.0});
  const ScalarVolume tt = arrival_time(kUniformX, tilted, kUnitBox, d, pl, opt);
  for (int k = 0; k < n; k += 3)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::dvec3 p = centre_of(pl, i, j, k);
        const double expect = p.x - (0.5 - (p.y - 0.5) * 0.5);
        if (expect >= 0)
          ASSERT_NEAR(tt.at(i, j, k), expect, kFloatTol) << i << " " << j;
        else
          ASSERT_EQ(tt.at(i, j, k), kNotReached);
      }
}

TEST(SubsetArrival, OnSeedStallNonFiniteAndBadOptions) {
  const int n = 32;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  ArrivalOptions opt;
  opt.t_max = 1.0;
  // The plane x = 6.5 / 32 holds the centres i = 6 exactly (binary fractions): tau = 0.
  const SeedShape on = rectangle({6.5 / 32, 0.5, 0.5}, {1, 0, 0}, {0, 1, 0}, {1.0, 1.0});
  const ScalarVolume tau = arrival_time(kUniformX, on, kUnitBox, d, pl, opt);
  EXPECT_EQ(tau.at(6, 3, 4), 0.0f);
  EXPECT_EQ(tau.at(5, 3, 4), kNotReached);
  EXPECT_NEAR(tau.at(7, 3, 4), 1.0 / 32, kFloatTol);
  // No flow: the path stalls; a field of NaN: non-finite. Only the seed's own voxels get 0.
  const VelocityField zero = [](const glm::dvec3&) { return glm::dvec3(0.0); };
  const VelocityField nan = [](const glm::dvec3&) { return glm::dvec3(std::nan(""), 0.0, 0.0); };
  for (const VelocityField& f : {zero, nan}) {
    const ScalarVolume t = arrival_time(f, on, kUnitBox, d, pl, opt);
    long zeros = 0, unreached = 0;
    for (float x : t.values()) {
      zeros += x == 0.0f;
      unreached += x == kNotReached;
    }
    EXPECT_EQ(zeros, long(n) * n);
    EXPECT_EQ(unreached, long(n) * n * (n - 1));
  }
  ArrivalOptions bad = opt;
  bad.dt = 0;
  EXPECT_THROW((void)arrival_time(kUniformX, on, kUnitBox, d, pl, bad), std::invalid_argument);
  bad = opt;
  bad.substeps = 0;
  EXPECT_THROW((void)arrival_time(kUniformX, on, kUnitBox, d, pl, bad), std::invalid_argument);
  SeedShape degenerate = on;
  degenerate.normal = glm::dvec3(0.0);
  EXPECT_THROW((void)arrival_time(kUniformX, degenerate, kUnitBox, d, pl, opt), std::invalid_argument);
  degenerate = on;
  degenerate.u_axis = glm::dvec3(3.0, 0.0, 0.0);  // parallel to the normal
  EXPECT_THROW((void)arrival_time(kUniformX, degenerate, kUnitBox, d, pl, opt), std::invalid_argument);
  SeedShape sphere;
  sphere.kind = SeedShape::Kind::kSphere;
  sphere.radius = 0.0;
  EXPECT_THROW((void)arrival_time(kUniformX, sphere, kUnitBox, d, pl, opt), std::invalid_argument);
}

TEST(SubsetArrival, SphereInRadialFlow) {
  // v = p - c: backwards, |p - c| shrinks as e^-t along the ray, so the sphere of radius
  // r0 is met at tau = ln(|p - c| / r0).
  const int n = 32;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  const glm::dvec3 c(0.5);
  const VelocityField radial = [c](const glm::dvec3& p) { return p - c; };
  SeedShape seed;
  seed.kind = SeedShape::Kind::kSphere;
  seed.centre = c;
  seed.radius = 0.1;
  ArrivalOptions opt;
  opt.dt = 0.05;
  opt.substeps = 4;
  opt.t_max = 1.5;
  const ScalarVolume tau = arrival_time(radial, seed, kUnitBox, d, pl, opt);
  // The path runs along a straight ray, so the chord meets the sphere where the path
  // does; the time is interpolated linearly in the step of h = 0.0125, whose distance
  // shrinks by e^-t: that is off by at most h^2 / 8 = 2e-5 (RK4's own error, h^4 / 120
  // per unit time, is far below).
  const double h = opt.dt / opt.substeps;
  const double tol = h * h / 8 + 1e-6;
  long inside = 0, reached = 0, unreached = 0;
  double worst = 0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double r = glm::length(centre_of(pl, i, j, k) - c);
        const float t = tau.at(i, j, k);
        if (r <= seed.radius) {
          ASSERT_EQ(t, 0.0f);
          ++inside;
        } else if (std::log(r / seed.radius) < opt.t_max - 1e-3) {
          ASSERT_NE(t, kNotReached);
          worst = std::max(worst, std::abs(t - std::log(r / seed.radius)));
          ++reached;
        } else if (std::log(r / seed.radius) > opt.t_max + 1e-3) {
          ASSERT_EQ(t, kNotReached);
          ++unreached;
        }
      }
  EXPECT_LT(worst, tol);
  EXPECT_GT(worst, 0.0);
  EXPECT_GT(inside, 100);  // 4/3 pi (3.2 voxels)^3 = 137
  EXPECT_GT(reached, 10000);
  EXPECT_GT(unreached, 1000);
}

namespace {
// Both overloads of arrival_time on one sampled field: the same reached voxels (but for
// paths that cross the seed within 1e-6 of t_max, where rounding may tip the balance)
// and the same times to float rounding. Returns how many voxels were reached.
long expect_overloads_agree(const VectorVolume& field, const Placement& fpl, const SeedShape& seed, const Box& box,
                            Dims dims, const Placement& pl, const ArrivalOptions& opt) {
  const ScalarVolume slow = arrival_time(sampled_velocity(field, fpl), seed, box, dims, pl, opt);
  const ScalarVolume fast = arrival_time(field, fpl, seed, box, dims, pl, opt);
  EXPECT_EQ(slow.dims(), fast.dims());
  long reached = 0, differ = 0;
  double worst = 0.0;
  for (std::size_t n = 0; n < slow.size(); ++n) {
    const float a = slow.values()[n], b = fast.values()[n];
    if (std::isfinite(a) != std::isfinite(b)) {
      const float t = std::isfinite(a) ? a : b;
      if (!(t > opt.t_max - 1e-6)) ++differ;
      continue;
    }
    if (!std::isfinite(a)) continue;
    ++reached;
    worst = std::max(worst, std::abs(double(a) - double(b)) / std::max(1.0, std::abs(double(a))));
  }
  EXPECT_EQ(differ, 0);
  EXPECT_LT(worst, 1e-5);
  return reached;
}
}  // namespace

TEST(SubsetArrival, BoxInUniformFlow) {
  // v = (1, 0, 0): backwards a path runs along -x, so a voxel with |y - cy|, |z - cz| within
  // the box's half sides and x beyond its +x face meets that face at tau = x - (cx + hx);
  // inside, 0; elsewhere never.
  const int n = 32;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  SeedShape box;
  box.kind = SeedShape::Kind::kBox;
  box.centre = {0.3, 0.45, 0.55};
  box.size = {0.2, 0.3, 0.4};
  box.normal = {0, 0, 1};
  box.u_axis = {1, 0, 0};
  ArrivalOptions opt;
  opt.dt = 0.05;
  opt.substeps = 2;
  opt.t_max = 2.0;
  const ScalarVolume tau = arrival_time(kUniformX, box, kUnitBox, d, pl, opt);
  long inside = 0, reached = 0, never = 0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::dvec3 p = centre_of(pl, i, j, k);
        const bool in_yz = std::abs(p.y - 0.45) <= 0.15 && std::abs(p.z - 0.55) <= 0.2;
        const float t = tau.at(i, j, k);
        if (in_yz && std::abs(p.x - 0.3) <= 0.1) {
          ASSERT_EQ(t, 0.0f) << i << " " << j << " " << k;
          ++inside;
        } else if (in_yz && p.x > 0.4) {
          ASSERT_NEAR(t, p.x - 0.4, 1e-6) << i << " " << j << " " << k;
          ++reached;
        } else {
          ASSERT_EQ(t, kNotReached) << i << " " << j << " " << k;
          ++never;
        }
      }
  // Voxel centres (i + 0.5) / 32: i in 6..12 inside in x and 13..31 beyond, j in 10..18,
  // k in 11..23.
  EXPECT_EQ(inside, 7L * 9 * 13);
  EXPECT_EQ(reached, 19L * 9 * 13);
  EXPECT_EQ(never, 32L * 32 * 32 - 26 * 9 * 13);
  // A turned box, through the sampled-field overload too.
  const VectorVolume field = sample_field(cavity_velocity, d, pl);
  SeedShape turned = box;
  turned.centre = {0.5, 0.5, 0.5};
  turned.normal = {1, 1, 0};
  turned.u_axis = {0, 0, 1};
  turned.size = {0.3, 0.2, 0.1};
  ArrivalOptions o2 = opt;
  o2.t_max = 0.6;
  EXPECT_GT(expect_overloads_agree(field, pl, turned, kUnitBox, d, pl, o2), 300);
}

TEST(SubsetArrival, SampledFieldOverloadAgreesWithFunction) {
  // The cavity flow on a coarse grid, traced backwards to seeds that most paths never
  // reach: the early exit of the sampled overload must not lose any that do.
  const int n = 24;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  const VectorVolume field = sample_field(cavity_velocity, d, pl);
  ArrivalOptions opt;
  opt.dt = 0.05;
  opt.substeps = 4;
  opt.t_max = 16 * opt.dt;
  const SeedShape plane = rectangle({0.12, 0.5, 0.5}, {1, 0, 0}, {0, 1, 0}, {0.96, 0.96});
  const long r1 = expect_overloads_agree(field, pl, plane, kUnitBox, d, pl, opt);
  EXPECT_GT(r1, 1000);
  EXPECT_LT(r1, long(d.count()) / 2);

  // A tilted, smaller rectangle facing -x, other steps; a result grid other than the
  // field's, in a box larger than the field (sampled beyond it, clamped to its border).
  const SeedShape tilted = rectangle({0.6, 0.45, 0.5}, {-1.0, 0.4, 0.3}, {0, 0, 1}, {0.5, 0.7});
  ArrivalOptions o2 = opt;
  o2.substeps = 2;
  o2.t_max = 0.63;
  const Box big{glm::dvec3(-0.1), glm::dvec3(1.1)};
  const Dims d2{17, 19, 23};
  const Placement pl2{big.lo, (big.hi - big.lo) / glm::dvec3(d2.vec())};
  EXPECT_GT(expect_overloads_agree(field, pl, tilted, big, d2, pl2, o2), 200);
  EXPECT_GT(expect_overloads_agree(field, pl, tilted, kUnitBox, d, pl, opt), 500);

  // A sphere.
  SeedShape sphere;
  sphere.kind = SeedShape::Kind::kSphere;
  sphere.centre = {0.3, 0.6, 0.4};
  sphere.radius = 0.12;
  EXPECT_GT(expect_overloads_agree(field, pl, sphere, kUnitBox, d, pl, opt), 200);
  EXPECT_GT(expect_overloads_agree(field, pl, sphere, big, d2, pl2, o2), 50);

  // A non-finite voxel: no bound on the field, paths through it stop in both.
  VectorVolume holed = field;
  holed.at(12, 12, 12) = glm::vec3(std::numeric_limits<float>::quiet_NaN());
  EXPECT_GT(expect_overloads_agree(holed, pl, plane, kUnitBox, d, pl, opt), 1000);

  // Argument checks as the other overload, and the field's placement.
  ArrivalOptions bad = opt;
  bad.substeps = 0;
  EXPECT_THROW((void)arrival_time(field, pl, plane, kUnitBox, d, pl, bad), std::invalid_argument);
  EXPECT_THROW((void)arrival_time(field, Placement{glm::dvec3(0.0), glm::dvec3(0.0)}, plane, kUnitBox, d, pl, opt),
               std::invalid_argument);
}

TEST(SubsetEulerian, UniformFlowSlabsOfFourLayers) {
  // 64^3 over the unit box, seed at x = 0, dt = 4 voxels: subset s holds exactly the
  // x layers 4 (s - 1) .. 4 s - 1, 4 x 64 x 64 voxels (tau / dt = (i + 0.5) / 4 is never
  // near a whole number).
  const int n = 64;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  ArrivalOptions opt;
  opt.dt = 4.0 / n;
  opt.substeps = 4;
  opt.t_max = 16 * opt.dt;
  const SeedShape seed = rectangle({0.0, 0.5, 0.5}, {1, 0, 0}, {0, 1, 0}, {1.0, 1.0});
  const ScalarVolume tau = arrival_time(kUniformX, seed, kUnitBox, d, pl, opt);
  const ByteVolume sub = eulerian_subsets(tau, opt.dt, 16);
  std::array<long, 256> hist{};
  for (std::uint8_t s : sub.values()) ++hist[s];
  EXPECT_EQ(hist[kNoSubset], 0);
  for (int s = 1; s <= 16; ++s) EXPECT_EQ(hist[static_cast<std::size_t>(s)], 4L * n * n) << s;
  for (int i = 0; i < n; ++i) ASSERT_EQ(sub.at(i, 17, 40), i / 4 + 1) << i;
  // Fewer steps: the slabs past 8 dt have no subset.
  const ByteVolume eight = eulerian_subsets(tau, opt.dt, 8);
  EXPECT_EQ(std::count(eight.values().begin(), eight.values().end(), kNoSubset), 32L * n * n);
}

TEST(SubsetEulerian, ValuesAtTheEdgesOfEachInterval) {
  const double dt = 0.25;
  const std::vector<float> t = {0.0f, 0.2499f, 0.25f, 0.9f, 1.0f, -0.01f, std::nanf(""), kNotReached, 0.99999f};
  ScalarVolume tau(Dims{static_cast<int>(t.size()), 1, 1});
  std::copy(t.begin(), t.end(), tau.values().begin());
  const ByteVolume s = eulerian_subsets(tau, dt, 4);
  const std::vector<std::uint8_t> expect = {1, 1, 2, 4, kNoSubset, kNoSubset, kNoSubset, kNoSubset, 4};
  EXPECT_EQ(std::vector<std::uint8_t>(s.values().begin(), s.values().end()), expect);
  EXPECT_THROW((void)eulerian_subsets(tau, dt, 255), std::invalid_argument);
  EXPECT_THROW((void)eulerian_subsets(tau, dt, 0), std::invalid_argument);
  EXPECT_THROW((void)eulerian_subsets(tau, 0.0, 4), std::invalid_argument);
  EXPECT_NO_THROW((void)eulerian_subsets(tau, dt, 254));
}

// ---------------------------------------------------------------------------------------
// compare_subsets and merge_subsets

TEST(SubsetCompare, CountsDisagreementsAndWhereTheyAre) {
  const Dims d{5, 5, 5};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0)};  // |v| spacing = 1
  const double dt = 10.0;
  ByteVolume L(d, 1), E(d, 1);
  ScalarVolume tau(d, 5.0f);  // 5 from the nearest multiple of dt: 5 voxels of travel
  EXPECT_EQ(compare_subsets(L, E, tau, kUniformX, dt, pl).voxels, 125);
  EXPECT_EQ(compare_subsets(L, E, tau, kUniformX, dt, pl).disagree, 0);
  E.at(2, 2, 2) = 2;          // interior, far from a time surface
  E.at(0, 1, 2) = 2;          // on the volume's border
  L.at(4, 4, 4) = kNoSubset;  // only Eulerian, at a corner
  E.at(4, 0, 4) = kNoSubset;  // only Lagrangian, at a corner
  SubsetAgreement a = compare_subsets(L, E, tau, kUniformX, dt, pl);
  EXPECT_EQ(a.voxels, 125);
  EXPECT_EQ(a.disagree, 4);
  EXPECT_EQ(a.near_surface, 3);
  EXPECT_EQ(a.only_eulerian, 1);
  EXPECT_EQ(a.only_lagrangian, 1);
  EXPECT_DOUBLE_EQ(a.disagree_fraction(), 4.0 / 125.0);
  // tau 0.5 before a multiple of dt at |v| = 1: within one voxel of a time surface.
  tau.at(2, 2, 2) = 19.5f;
  EXPECT_EQ(compare_subsets(L, E, tau, kUniformX, dt, pl).near_surface, 4);
  // ... but not at |v| = 3.
  const VelocityField fast = [](const glm::dvec3&) { return glm::dvec3(0.0, 3.0, 0.0); };
  EXPECT_EQ(compare_subsets(L, E, tau, fast, dt, pl).near_surface, 3);
  // A neighbour without a subset in one form makes it near the border.
  tau.at(2, 2, 2) = 5.0f;
  L.at(2, 3, 2) = kNoSubset;
  E.at(2, 3, 2) = kNoSubset;
  a = compare_subsets(L, E, tau, kUniformX, dt, pl);
  EXPECT_EQ(a.voxels, 124);
  EXPECT_EQ(a.near_surface, 4);
  EXPECT_EQ(SubsetAgreement{}.disagree_fraction(), 0.0);
  EXPECT_THROW((void)compare_subsets(L, ByteVolume(Dims{5, 5, 4}), tau, kUniformX, dt, pl), std::invalid_argument);
  EXPECT_THROW((void)compare_subsets(L, E, ScalarVolume(Dims{4, 5, 5}), kUniformX, dt, pl), std::invalid_argument);
}

TEST(SubsetMerge, BitLayoutForThreeAndFourBits) {
  const Dims d{6, 1, 1};
  ByteVolume lic(d, 183);  // 0b1011'0111: 22 in the 5 low bits of b = 3, 11 in 4 of b = 4
  ByteVolume sub(d);
  const std::vector<std::uint8_t> s = {1, 2, 8, 9, kNoSubset, 17};
  std::copy(s.begin(), s.end(), sub.values().begin());
  lic.at(5, 0, 0) = 255;
  std::size_t none = 99;
  const ByteVolume m3 = merge_subsets(lic, sub, 3, &none);
  // (s - 1) mod 8 in the top 3 bits: 0, 1, 7, 0 (9 wraps), none, 0 (17 wraps); 255 >> 3 = 31.
  const std::vector<std::uint8_t> e3 = {22, 32 + 22, 224 + 22, 22, 22, 31};
  EXPECT_EQ(std::vector<std::uint8_t>(m3.values().begin(), m3.values().end()), e3);
  EXPECT_EQ(none, 1u);
  const ByteVolume m4 = merge_subsets(lic, sub, 4);
  // (s - 1) mod 16 in the top 4 bits: 0, 1, 7, 8, none, 0; 255 >> 4 = 15.
  const std::vector<std::uint8_t> e4 = {11, 16 + 11, 112 + 11, 128 + 11, 11, 15};
  EXPECT_EQ(std::vector<std::uint8_t>(m4.values().begin(), m4.values().end()), e4);
  sub.at(0, 0, 0) = 16;
  sub.at(1, 0, 0) = 255;
  const ByteVolume w = merge_subsets(lic, sub, 4);
  EXPECT_EQ(w.at(0, 0, 0), 240 + 11);  // 15 << 4
  EXPECT_EQ(w.at(1, 0, 0), 224 + 11);  // (255 - 1) mod 16 = 14
}

TEST(SubsetMerge, RefusesBadBitsAndSizes) {
  const ByteVolume a(Dims{2, 2, 2}), b(Dims{2, 2, 1});
  EXPECT_THROW((void)merge_subsets(a, a, 0), std::invalid_argument);
  EXPECT_THROW((void)merge_subsets(a, a, 8), std::invalid_argument);
  EXPECT_THROW((void)merge_subsets(a, b, 3), std::invalid_argument);
  EXPECT_NO_THROW((void)merge_subsets(a, a, 1));
  EXPECT_NO_THROW((void)merge_subsets(a, a, 7));
  // b = 7: one colour bit left, subset in the top 7.
  ByteVolume lic(Dims{1, 1, 1}, 0x80), sub(Dims{1, 1, 1}, 100);
  EXPECT_EQ(merge_subsets(lic, sub, 7).at(0, 0, 0), (99 << 1) | 1);
  EXPECT_EQ(merge_subsets(lic, sub, 1).at(0, 0, 0), 0x80 | 0x40);
}

// ---------------------------------------------------------------------------------------
// lagrangian_subsets, and the two forms side by side

TEST(SubsetLagrangian, LowestTimeVolumeWinsWhereSurfacesCross) {
  // One quad over y, z in [1.5, 6.5] (grid units) at x = 0.5, 4.5, 2.5, 6.5 for steps 0..3:
  // surface 2 lies behind surface 1. Volume 0-1 holds i = 1..4, volume 1-2 i = 3..4 (taken
  // by volume 0-1 already), volume 2-3 i = 3..6, of which 5..6 are left.
  TimeSurfaces ts;
  ts.dt = 1.0;
  for (double x : {0.5, 4.5, 2.5, 6.5}) {
    ts.positions.push_back({{x, 1.5, 1.5}, {x, 6.5, 1.5}, {x, 6.5, 6.5}, {x, 1.5, 6.5}});
    ts.triangles.push_back({{0, 1, 2}, {0, 2, 3}});
  }
  ts.born.assign(4, 0);
  ts.state.assign(4, VertexState::kMoving);
  const Dims d{8, 8, 8};
  const ByteVolume s = lagrangian_subsets(ts, d, kGrid);
  const std::array<int, 8> row = {0, 1, 1, 1, 1, 3, 3, 0};
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const bool in = j >= 2 && j <= 6 && k >= 2 && k <= 6;
        ASSERT_EQ(s.at(i, j, k), in ? row[static_cast<std::size_t>(i)] : 0) << i << " " << j << " " << k;
      }
  // The other priorities (paper §6: the user sets them). Latest: volume 2-3 first takes
  // i = 3..6, volume 0-1 what is left of its own, i = 1..2.
  SubsetPriority latest;
  latest.rule = SubsetPriority::Rule::kLatest;
  // Volume 1-2 before all others: i = 3..4, then the earliest of the rest.
  SubsetPriority one_first;
  one_first.first = {1};
  for (const auto& [priority, expected] : {std::pair{latest, std::array<int, 8>{0, 1, 1, 3, 3, 3, 3, 0}},
                                           std::pair{one_first, std::array<int, 8>{0, 1, 1, 2, 2, 3, 3, 0}}}) {
    const ByteVolume p = lagrangian_subsets(ts, d, kGrid, priority);
    for (int i = 0; i < d.x; ++i) ASSERT_EQ(p.at(i, 4, 4), expected[static_cast<std::size_t>(i)]) << i;
    ASSERT_EQ(p.at(3, 1, 4), 0);
  }
  EXPECT_EQ(priority_order(one_first, 3), (std::vector<int>{1, 0, 2}));
  SubsetPriority latest_after_zero = latest;
  latest_after_zero.first = {0};
  EXPECT_EQ(priority_order(latest_after_zero, 4), (std::vector<int>{0, 3, 2, 1}));
  auto message = [&](std::vector<int> first) {
    SubsetPriority p;
    p.first = std::move(first);
    try {
      (void)lagrangian_subsets(ts, d, kGrid, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message({3}), "subset priority: volume 3 outside [0, 2]");
  EXPECT_EQ(message({-1}), "subset priority: volume -1 outside [0, 2]");
  EXPECT_EQ(message({2, 0, 2}), "subset priority: volume 2 listed twice");
  // 255 surfaces after the seed do not fit in a byte with kNoSubset beside them.
  TimeSurfaces many;
  many.positions.resize(256);
  many.triangles.resize(256);
  EXPECT_THROW((void)lagrangian_subsets(many, d, kGrid), std::invalid_argument);
}

namespace {
struct BothForms {
  ByteVolume lagrangian, eulerian;
  ScalarVolume tau;
  SubsetAgreement agreement;
};
BothForms both_forms(const VelocityField& v, const SeedShape& seed, int n, double dt, int steps,
                     const SubsetPriority& priority = {}) {
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  TimeSurfaceOptions to;
  to.dt = dt;
  to.steps = steps;
  to.substeps = 4;
  to.max_edge = 0.05;
  const TimeSurfaces ts = advect_time_surfaces(seed_mesh(seed), v, kUnitBox, to);
  ArrivalOptions ao;
  ao.dt = dt;
  ao.substeps = 4;
  ao.t_max = steps * dt;
  BothForms b;
  b.lagrangian = lagrangian_subsets(ts, d, pl, priority);
  b.tau = arrival_time(v, seed, kUnitBox, d, pl, ao);
  b.eulerian = eulerian_subsets(b.tau, dt, steps);
  b.agreement = compare_subsets(b.lagrangian, b.eulerian, b.tau, v, dt, pl);
  return b;
}
}  // namespace

TEST(SubsetLagrangian, AgreesWithEulerianInUniformFlow) {
  // Seed at x = 0.1, 0.9 x 0.9, moving 12 steps of 0.05: slabs 3.2 voxels thick at 64^3.
  // No surface or side lies on a centre (x: 5.9 + 3.2 k in grid units; y, z: 32 +- 28.8),
  // and RK4 moves a constant flow exactly, so both forms should give the same answer.
  const int n = 64;
  SeedShape seed = rectangle({0.1, 0.5, 0.5}, {1, 0, 0}, {0, 1, 0}, {0.9, 0.9});
  seed.resolution = {8, 8};
  const BothForms b = both_forms(kUniformX, seed, n, 0.05, 12);
  const SubsetAgreement& a = b.agreement;
  // y, z: |j + 0.5 - 32| < 28.8: j = 3..60 (58); x: 0.1 < (i + 0.5) / 64 < 0.7: i = 6..44.
  EXPECT_EQ(a.voxels, 39L * 58 * 58);
  EXPECT_EQ(a.disagree, 0);
  std::array<long, 256> hist{};
  for (std::uint8_t s : b.lagrangian.values()) ++hist[s];
  // Subset 1: x in (0.1, 0.15): i = 6..9 (grid 5.9..9.1); then 3 or 4 layers each.
  EXPECT_EQ(hist[1], 4L * 58 * 58);
  EXPECT_EQ(hist[2], 3L * 58 * 58);  // 9.1..12.3: 10..12
  EXPECT_EQ(b.lagrangian, b.eulerian);
}

namespace {
// v = pi z x (p - c), c the box centre: a turn every 2 time units.
VelocityField rigid_rotation() {
  const glm::dvec3 c(0.5, 0.5, 0.5);
  const double omega = std::numbers::pi;
  return [c, omega](const glm::dvec3& p) { return omega * glm::dvec3(-(p.y - c.y), p.x - c.x, 0.0); };
}
// The half plane x in [0.55, 0.95], z in [0.1, 0.9] at y = 0.5, facing the rotation.
SeedShape rotating_seed() {
  SeedShape seed = rectangle({0.75, 0.5, 0.5}, {0, 1, 0}, {1, 0, 0}, {0.4, 0.8});
  seed.resolution = {8, 16};
  return seed;
}
}  // namespace

TEST(SubsetLagrangian, MostlyAgreesWithEulerianInRigidRotation) {
  // v = pi z x (p - c): a half-plane seed x in [0.55, 0.95] at y = 0.5 turns by 0.8 pi
  // in 16 steps of 0.05. The Lagrangian volumes are polyhedral (chords of the arcs, the
  // outer one 0.45 (1 - cos(pi dt / 2)) = 1.4e-3 inside the arc, a tenth of a voxel at
  // 64^3), so the forms can differ only in voxels a fraction of a voxel from a time
  // surface or the swept region's border.
  const int n = 64;
  const VelocityField rot = rigid_rotation();
  const SeedShape seed = rotating_seed();
  const BothForms b = both_forms(rot, seed, n, 0.05, 16);
  const SubsetAgreement& a = b.agreement;
  RecordProperty("disagree", static_cast<int>(a.disagree));
  RecordProperty("voxels", static_cast<int>(a.voxels));
  // The swept volume: 0.8 pi / 2 (0.45^2 - 0.05^2) 0.8 = 0.2011 of the box, 52.7 k voxels.
  EXPECT_NEAR(double(a.voxels), 0.2011 * n * n * n, 0.01 * n * n * n);
  // Measured: 156 of 53560 (0.29 %), every one only Eulerian and near the border; 1 %
  // leaves room for other RK4 rounding and refinement choices, and is still far below
  // what a wrong side, winding or time offset would give (a 1-voxel shift of every time
  // surface alone moves ~16 %).
  EXPECT_LT(a.disagree_fraction(), 0.01);
  EXPECT_EQ(a.near_surface, a.disagree);
}

TEST(SubsetLagrangian, PriorityDecidesWhereTheSurfaceComesRoundAgain) {
  // The rotation above for 1.25 turns (40 steps of 1/16 at omega = pi, 32 to a turn: chords
  // a tenth of a voxel inside the arcs, as above): the volumes 32..39 sweep again where
  // 0..7 did. The Eulerian form cannot be ambiguous there:
  // a voxel has one arrival time, the smallest (tracing back stops at the first crossing of
  // the seed), so it agrees with the Lagrangian default, where the earliest volume wins,
  // and differs from "latest" by exactly one turn over that quarter of the swept ring.
  const int n = 48;
  const VelocityField rot = rigid_rotation();
  const SeedShape seed = rotating_seed();
  const BothForms earliest = both_forms(rot, seed, n, 0.0625, 40);
  // Measured 1.1% (40 surfaces at 48^3 leave more voxels beside one than the test above),
  // every one beside a surface; "latest" differs on a quarter.
  EXPECT_LT(earliest.agreement.disagree_fraction(), 0.02);
  EXPECT_EQ(earliest.agreement.near_surface, earliest.agreement.disagree);
  SubsetPriority latest;
  latest.rule = SubsetPriority::Rule::kLatest;
  const BothForms late = both_forms(rot, seed, n, 0.0625, 40, latest);
  // A quarter of the ring is swept twice (and the disagreement at the surfaces beside it).
  EXPECT_NEAR(late.agreement.disagree_fraction(), 0.25, 0.03);
  long one_turn = 0, changed = 0;
  for (std::size_t i = 0; i < late.lagrangian.size(); ++i) {
    const int a = earliest.lagrangian.values()[i], b = late.lagrangian.values()[i];
    if (a == b) continue;
    ++changed;
    one_turn += a >= 1 && a <= 8 && b == a + 32;
  }
  EXPECT_GT(changed, 0);
  EXPECT_GT(double(one_turn), 0.98 * double(changed));
}

TEST(SubsetLagrangian, SphereInRadialFlowDiffersOnlyInsideTheSeed) {
  // v = p - c from a sphere of radius 0.1: surfaces of radius 0.1 e^(k dt). The seed's
  // inside has tau = 0 (subset 1) in the Eulerian form but lies in no Lagrangian shell.
  const int n = 48;
  const glm::dvec3 c(0.5);
  const VelocityField radial = [c](const glm::dvec3& p) { return p - c; };
  SeedShape seed;
  seed.kind = SeedShape::Kind::kSphere;
  seed.centre = c;
  seed.radius = 0.1;
  seed.subdivisions = 3;
  const Dims d{n, n, n};
  const Placement pl = unit_placement(n);
  TimeSurfaceOptions to;
  to.dt = 0.1;
  to.steps = 12;
  to.max_edge = 0.03;
  const TimeSurfaces ts = advect_time_surfaces(seed_mesh(seed), radial, kUnitBox, to, true);
  ArrivalOptions ao;
  ao.dt = to.dt;
  ao.t_max = to.steps * to.dt;
  const ByteVolume L = lagrangian_subsets(ts, d, pl);
  const ScalarVolume tau = arrival_time(radial, seed, kUnitBox, d, pl, ao);
  const ByteVolume E = eulerian_subsets(tau, to.dt, to.steps);
  long seed_inside = 0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) seed_inside += glm::length(centre_of(pl, i, j, k) - c) <= seed.radius;
  const SubsetAgreement a = compare_subsets(L, E, tau, radial, to.dt, pl);
  RecordProperty("disagree", static_cast<int>(a.disagree));
  RecordProperty("voxels", static_cast<int>(a.voxels));
  // Measured: 968 of 16944 disagree, 480 of them the seed's inside, the rest within a
  // voxel of a surface (the polyhedral surfaces lie up to 2.3e-3 inside the spheres, and
  // the lattice puts whole rings of centres at one radius).
  EXPECT_GE(a.only_eulerian, seed_inside);
  EXPECT_EQ(a.only_lagrangian, 0);
  EXPECT_EQ(a.near_surface, a.disagree);
  EXPECT_LT(double(a.disagree - seed_inside) / double(a.voxels), 0.05);
}
