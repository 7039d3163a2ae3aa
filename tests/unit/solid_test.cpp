// Clip solids by texture (flow::solid_volume): the signed-distance bytes against a brute
// force over every triangle, and the surface their trilinear interpolation puts against an
// analytic sphere.
#include "vlic/flow/solid.h"

#include "vlic/flow/subset.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

using namespace vlic::flow;

namespace {

// Grid placement: the centre of voxel (i, j, k) is the point (i, j, k).
const Placement kGrid{glm::dvec3(-0.5), glm::dvec3(1.0)};

TriMesh sphere(glm::dvec3 centre, double radius, int subdivisions) {
  SeedShape s;
  s.kind = SeedShape::Kind::kSphere;
  s.centre = centre;
  s.radius = radius;
  s.subdivisions = subdivisions;
  return seed_mesh(s);
}

// Trilinear sample of the bytes at grid point p (voxel centres at integers).
double trilinear(const ByteVolume& v, glm::dvec3 p) {
  const glm::ivec3 i0(glm::floor(p));
  const glm::dvec3 t = p - glm::dvec3(i0);
  double sum = 0.0;
  for (int c = 0; c < 8; ++c) {
    const glm::ivec3 i = i0 + glm::ivec3(c & 1, (c >> 1) & 1, (c >> 2) & 1);
    const double w = ((c & 1) ? t.x : 1 - t.x) * ((c & 2) ? t.y : 1 - t.y) * ((c & 4) ? t.z : 1 - t.z);
    sum += w * v.at(i.x, i.y, i.z);
  }
  return sum;
}

}  // namespace

TEST(Solid, PointTriangleDistanceInEveryRegion) {
  const glm::dvec3 a(0, 0, 0), b(2, 0, 0), c(0, 2, 0);
  EXPECT_DOUBLE_EQ(point_triangle_distance({0.5, 0.5, 3.0}, a, b, c), 3.0);               // the face
  EXPECT_DOUBLE_EQ(point_triangle_distance({-1.0, -1.0, 0.0}, a, b, c), std::sqrt(2.0));  // vertex a
  EXPECT_DOUBLE_EQ(point_triangle_distance({3.0, 0.0, 4.0}, a, b, c), std::sqrt(17.0));   // vertex b
  EXPECT_DOUBLE_EQ(point_triangle_distance({1.0, -2.0, 0.0}, a, b, c), 2.0);              // edge ab
  EXPECT_NEAR(point_triangle_distance({2.0, 2.0, 0.0}, a, b, c), std::sqrt(2.0), 1e-12);  // edge bc
  EXPECT_DOUBLE_EQ(point_triangle_distance({-3.0, 1.0, 0.0}, a, b, c), 3.0);              // edge ca
  // A degenerate triangle is its segments.
  EXPECT_DOUBLE_EQ(point_triangle_distance({1.0, 1.0, 0.0}, a, b, b), 1.0);
}

TEST(Solid, BytesAreTheBandedSignedDistanceOfEveryVoxel) {
  // A sphere that crosses brick borders (8^3) and comes within the band of the grid's faces.
  const Dims dims{21, 19, 23};
  const TriMesh m = sphere({10.3, 9.1, 11.7}, 7.6, 2);
  const double band = kSolidBandVoxels;
  const ByteVolume solid = solid_volume(m, dims, kGrid, band);
  const ByteVolume inside = voxelize_closed(m, dims, kGrid);
  long near = 0, exact = 0;
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        double d = INFINITY;
        for (const auto& t : m.triangles) {
          d = std::min(
              d, point_triangle_distance(glm::dvec3(i, j, k), m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]));
        }
        const double s = inside.at(i, j, k) ? d : -d;
        const double want = 255.0 * std::clamp(0.5 + s / (2.0 * band), 0.0, 1.0);
        // The distance is kept in float: one byte of rounding at most.
        ASSERT_NEAR(solid.at(i, j, k), want, 0.5 + 1e-3) << i << " " << j << " " << k << " d " << s;
        near += d < band ? 1 : 0;
        exact += std::lround(want) == solid.at(i, j, k) ? 1 : 0;
      }
  EXPECT_GT(near, 1000);  // the band holds many voxels: the comparison is not all 0 and 255
  EXPECT_GT(exact, static_cast<long>(0.99 * static_cast<double>(dims.count())));
}

TEST(Solid, InterpolatedSurfaceLiesWithinAFewHundredthsOfAVoxelOfASphere) {
  // A fine icosphere (5 subdivisions: within 0.005 voxel of the true sphere at radius 9).
  const Dims dims{32, 32, 32};
  const glm::dvec3 c(15.4, 16.2, 15.7);
  const double r = 9.0;
  const TriMesh m = sphere(c, r, 5);
  // The largest distance from r of the crossing of `level` along 200 directions (a spiral),
  // found by bisection.
  auto worst_crossing = [&](const ByteVolume& v, double level) {
    double worst = 0.0;
    for (int n = 0; n < 200; ++n) {
      const double z = 1.0 - 2.0 * (n + 0.5) / 200.0, phi = 2.399963 * n;
      const glm::dvec3 dir(std::sqrt(1 - z * z) * std::cos(phi), std::sqrt(1 - z * z) * std::sin(phi), z);
      double lo = r - 1.5, hi = r + 1.5;
      EXPECT_GE(trilinear(v, c + lo * dir), level);
      EXPECT_LT(trilinear(v, c + hi * dir), level);
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        (trilinear(v, c + mid * dir) >= level ? lo : hi) = mid;
      }
      worst = std::max(worst, std::abs(lo - r));
    }
    return worst;
  };
  // Trilinear interpolation of a distance sampled at voxel centres: its error grows with
  // the curvature, (1/8) / r for a sphere of radius r voxels (0.014 at 9), plus the
  // bytes' rounding (1/64 voxel with a band of 2).
  EXPECT_LT(worst_crossing(solid_volume(m, dims, kGrid), 127.5), 0.04);
  // The parity volume alone (no distance), as a texture, puts the surface up to half a
  // voxel off.
  EXPECT_GT(worst_crossing(voxelize_closed(m, dims, kGrid), 0.5), 0.2);
}

TEST(Solid, RefusesABadBandAndWhatVoxelizeClosedRefuses) {
  const TriMesh m = sphere({4, 4, 4}, 2, 1);
  EXPECT_THROW((void)solid_volume(m, {8, 8, 8}, kGrid, 0.1), std::invalid_argument);
  EXPECT_THROW((void)solid_volume(m, {8, 8, 8}, kGrid, 17.0), std::invalid_argument);
  TriMesh bad = m;
  bad.positions[0].x = NAN;
  EXPECT_THROW((void)solid_volume(bad, {8, 8, 8}, kGrid), std::invalid_argument);
  EXPECT_THROW((void)solid_volume(m, {0, 8, 8}, kGrid), std::invalid_argument);
}

TEST(Solid, AMeshBeyondTheWorkBoundsIsRefusedBeforeTheDistances) {
  // 5000 copies of one triangle across the whole grid: each reaches hundreds of bricks,
  // every voxel of each (about 4e5 distances a copy).
  TriMesh m;
  m.positions = {{-1, -1, 130}, {130, -1, -1}, {-1, 130, -1}};
  for (int i = 0; i < 5000; ++i) m.triangles.push_back({0, 1, 2});
  try {
    (void)solid_volume(m, {128, 128, 128}, kGrid);
    ADD_FAILURE() << "the work bound did not hold";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("voxel distances on this grid"), std::string::npos) << e.what();
  }
  // Vertices far beyond the grid (1e30 voxels): no overflow, nothing within the band.
  TriMesh far = sphere({4, 4, 4}, 2, 1);
  for (auto& p : far.positions) p += glm::dvec3(1e30);
  const ByteVolume v = solid_volume(far, {8, 8, 8}, kGrid);
  EXPECT_EQ(std::count(v.values().begin(), v.values().end(), std::uint8_t{0}), 512);
}
