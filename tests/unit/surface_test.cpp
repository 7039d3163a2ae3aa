#include "vlic/scene/surface.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <cmath>
#include <map>
#include <utility>

using namespace vlic;

namespace {
flow::ByteVolume ball(int n, double r) {
  flow::ByteVolume v(flow::Dims{n, n, n});
  const double c = (n - 1) / 2.0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) v.at(i, j, k) = (i - c) * (i - c) + (j - c) * (j - c) + (k - c) * (k - c) <= r * r;
  return v;
}
}  // namespace

TEST(Surface, BallBoundaryIsClosedAndAtTheRadius) {
  const flow::ByteVolume v = ball(24, 7.0);
  flow::Placement pl;
  pl.origin = {1.0, 2.0, 3.0};
  pl.spacing = {0.5, 0.5, 2.0};  // anisotropic: an ellipsoid in world units
  const scene::TriangleMesh m = scene::region_surface(v, pl);
  ASSERT_GT(m.indices.size(), 300u);
  ASSERT_EQ(m.indices.size() % 3, 0u);
  ASSERT_EQ(m.normals.size(), m.positions.size());
  const glm::dvec3 centre = pl.origin + (glm::dvec3(11.5) + 0.5) * pl.spacing;
  for (const auto& p : m.positions) {
    // Back to voxel units: the 1/2 level of a binary ball lies within a voxel of radius 7.
    const glm::dvec3 q = (glm::dvec3(p) - centre) / pl.spacing;
    EXPECT_NEAR(glm::length(q), 7.0, 1.0);
  }
  // Closed: every edge is shared by exactly two triangles.
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  for (std::size_t t = 0; t < m.indices.size(); t += 3)
    for (int e = 0; e < 3; ++e) {
      std::uint32_t a = m.indices[t + e], b = m.indices[t + (e + 1) % 3];
      if (a > b) std::swap(a, b);
      ++edges[{a, b}];
    }
  for (const auto& [e, n] : edges) ASSERT_EQ(n, 2) << e.first << "-" << e.second;
  for (const auto& n : m.normals) EXPECT_NEAR(glm::length(n), 1.0f, 1e-4f);
}

TEST(Surface, EmptyRegionGivesNoTriangles) {
  const flow::ByteVolume v(flow::Dims{8, 8, 8});
  EXPECT_TRUE(scene::region_surface(v, {}).indices.empty());
  EXPECT_THROW((void)scene::region_surface(v, {}, 2.0), std::invalid_argument);
}

TEST(Surface, ARegionReachingTheBoxFacesHasNoCapsOnThem) {
  // The bottom five layers of a 12^3 box: the only surface is their top, at z = 5 voxels
  // (voxel centres 4 and 5 straddle it); the box's faces carry no caps.
  flow::ByteVolume v(flow::Dims{12, 12, 12});
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 12; ++j)
      for (int i = 0; i < 12; ++i) v.at(i, j, k) = 1;
  flow::Placement pl;
  pl.spacing = glm::dvec3(0.25);
  const scene::TriangleMesh m = scene::region_surface(v, pl);
  ASSERT_FALSE(m.indices.empty());
  for (const std::uint32_t i : m.indices) EXPECT_NEAR(m.positions[i].z, 5 * 0.25, 1e-4);
}
