#include "vlic/renderer/internal/slab_bins.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

using namespace vlic::renderer;

namespace {
// A mesh whose triangles are flat or tilted along z, each from depth `far_z` to `near_z`;
// vertices are stored in reverse so that the bins must follow the indices, not the order.
struct Mesh {
  std::vector<glm::vec3> positions;
  std::vector<std::uint32_t> indices;
  void add(float far_z, float near_z) {
    const auto n = static_cast<float>(indices.size());
    positions.insert(positions.begin(), {{n, 0.0f, far_z}, {n + 1.0f, 0.0f, near_z}, {n, 1.0f, near_z}});
    for (std::uint32_t& i : indices) i += 3;
    indices.insert(indices.end(), {2, 1, 0});
  }
  // Triangle t's indices, as they must appear in a slab.
  std::vector<std::uint32_t> tri(std::size_t t) const {
    return {indices[3 * t], indices[3 * t + 1], indices[3 * t + 2]};
  }
};

std::vector<std::uint32_t> concat(std::initializer_list<std::vector<std::uint32_t>> parts) {
  std::vector<std::uint32_t> all;
  for (const auto& p : parts) all.insert(all.end(), p.begin(), p.end());
  return all;
}

const glm::vec3 kForward(0.0f, 0.0f, 1.0f);
// Slab 0 = [3, inf), slab 1 = [2, 3), slab 2 = [1, 2); below 1 none.
const std::vector<float> kPlanes = {3.0f, 2.0f, 1.0f};
}  // namespace

TEST(SlabBins, TrianglesLandInTheSlabsTheirDepthRangeReaches) {
  Mesh m;
  m.add(3.5f, 3.5f);   // 0: slab 0
  m.add(2.5f, 1.5f);   // 1: slabs 1 and 2
  m.add(2.5f, 2.5f);   // 2: slab 1
  m.add(10.0f, 0.0f);  // 3: every slab
  m.add(0.5f, 0.2f);   // 4: below the last plane, none
  const SlabBins b = bin_into_slabs(m.positions, m.indices, kForward, kPlanes, 0.01f);
  EXPECT_EQ(b.first, (std::vector<std::uint32_t>{0, 2, 5, 7}));
  EXPECT_EQ(b.indices, concat({m.tri(0), m.tri(3), m.tri(1), m.tri(2), m.tri(3), m.tri(1), m.tri(3)}));
}

TEST(SlabBins, BoundaryTrianglesGoIntoBothSlabsWithinThePad) {
  Mesh m;
  m.add(2.0f, 2.0f);      // 0: on plane 2 exactly: slabs 1 and 2
  m.add(1.995f, 1.995f);  // 1: below plane 2 by less than the pad: slabs 1 and 2
  m.add(1.95f, 1.95f);    // 2: below it by more: slab 2 alone
  m.add(3.008f, 3.008f);  // 3: above plane 3 by less than the pad: slabs 0 and 1
  const SlabBins b = bin_into_slabs(m.positions, m.indices, kForward, kPlanes, 0.01f);
  EXPECT_EQ(b.first, (std::vector<std::uint32_t>{0, 1, 4, 7}));
  EXPECT_EQ(b.indices, concat({m.tri(3), m.tri(0), m.tri(1), m.tri(3), m.tri(0), m.tri(1), m.tri(2)}));
}

TEST(SlabBins, DepthIsAlongForward) {
  Mesh m;
  m.add(2.5f, 2.5f);  // z 2.5, but x from 0 to 1: along -x, depths 0 and -1
  m.add(2.5f, 2.5f);  // x from 3 to 4: depths -3 and -4
  const SlabBins b =
      bin_into_slabs(m.positions, m.indices, {-1.0f, 0.0f, 0.0f}, std::vector<float>{-0.5f, -2.0f}, 0.01f);
  // Slab 0 = [-0.5, inf), slab 1 = [-2, -0.5): triangle 0 reaches both, triangle 1 neither.
  EXPECT_EQ(b.first, (std::vector<std::uint32_t>{0, 1, 2}));
  EXPECT_EQ(b.indices, concat({m.tri(0), m.tri(0)}));
}

TEST(SlabBins, EmptyInputGivesEmptySlabs) {
  const SlabBins none = bin_into_slabs({}, {}, kForward, kPlanes, 0.01f);
  EXPECT_EQ(none.first, (std::vector<std::uint32_t>{0, 0, 0, 0}));
  EXPECT_TRUE(none.indices.empty());
  Mesh m;
  m.add(2.5f, 1.5f);
  const SlabBins no_planes = bin_into_slabs(m.positions, m.indices, kForward, {}, 0.01f);
  EXPECT_EQ(no_planes.first, (std::vector<std::uint32_t>{0}));
  EXPECT_TRUE(no_planes.indices.empty());
}
