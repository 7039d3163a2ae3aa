// The arrow plot's CPU half: scan conversion of the plane and the arrow mesh (paper §5, Fig. 14).
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/error.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <set>
#include <string>
#include <tuple>
#include <vector>

using namespace vlic;
using namespace vlic::renderer;

// Counts what operator new hands out on the thread that armed it, so that a test can see
// that a refusal comes before any allocation. Passes everything straight to malloc
// otherwise (the other tests in this binary see no difference).
namespace {
thread_local bool g_counting = false;
std::atomic<std::size_t> g_counted_bytes{0};
}  // namespace

// GCC inlines these into callers and then sees free() of what operator new returned; the
// pair is consistent (both malloc), so the warning does not apply.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  if (g_counting) g_counted_bytes += n;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
#pragma GCC diagnostic pop

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const RendererError& e) {
    return e.what();
  }
  return "(no RendererError)";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

std::tuple<int, int, int> key(const glm::ivec3& p) {
  return {p.x, p.y, p.z};
}

glm::dvec3 centre(const flow::Placement& pl, const glm::ivec3& p) {
  return pl.origin + (glm::dvec3(p) + 0.5) * pl.spacing;
}

// The voxel coordinate of the plane along axis a at the column (p[u], p[v]), computed
// from the world plane equation independently of the implementation.
double plane_coord(const flow::Placement& pl, const ArrowPlane& plane, int a, glm::ivec3 p) {
  // dot(n, origin + (c + 0.5) * spacing - point) = 0, solved for c[a].
  double rest = 0.0;
  for (int m = 0; m < 3; ++m) {
    if (m == a) continue;
    rest += plane.normal[m] * (pl.origin[m] + (p[m] + 0.5) * pl.spacing[m] - plane.point[m]);
  }
  return (-rest - plane.normal[a] * (pl.origin[a] - plane.point[a])) / (plane.normal[a] * pl.spacing[a]) - 0.5;
}

void expect_finite_mesh(const ArrowMesh& mesh) {
  for (const auto& v : mesh.vertices) {
    for (int m = 0; m < 3; ++m) {
      ASSERT_TRUE(std::isfinite(v.position[m]));
      ASSERT_TRUE(std::isfinite(v.normal[m]));
      ASSERT_TRUE(std::isfinite(v.color[m]));
      ASSERT_GE(v.color[m], 0.0f);
      ASSERT_LE(v.color[m], 1.0f);
    }
    ASSERT_NEAR(glm::length(v.normal), 1.0f, 1e-5f);  // float normalisation of a double unit vector
  }
  ASSERT_EQ(mesh.indices.size() % 3, 0u);
  for (const auto i : mesh.indices) ASSERT_LT(i, mesh.vertices.size());
}

// The single arrow's tip: the vertex farthest along `dir` from `start`.
glm::dvec3 tip_of(const ArrowMesh& mesh, const glm::dvec3& start, const glm::dvec3& dir) {
  glm::dvec3 best = start;
  double far = -1.0;
  for (const auto& v : mesh.vertices) {
    const double t = glm::dot(glm::dvec3(v.position) - start, dir);
    if (t > far) {
      far = t;
      best = glm::dvec3(v.position);
    }
  }
  return best;
}

}  // namespace

TEST(ArrowPlot, AxisAlignedPlaneGivesTheGridLayerStride1) {
  const flow::Dims dims{5, 4, 3};
  const flow::Placement pl{};  // origin 0, spacing 1: voxel k's centre at z = k + 0.5
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 1.5};  // exactly through the centres of layer k = 1
  const auto got = scan_convert_plane(dims, pl, plane);
  std::vector<glm::ivec3> want;
  for (int j = 0; j < 4; ++j) {
    for (int i = 0; i < 5; ++i) want.push_back({i, j, 1});
  }
  ASSERT_EQ(got.size(), 20u);
  EXPECT_EQ(got, want);
  // The opposite normal is the same plane.
  plane.normal = {0.0, 0.0, -3.0};
  EXPECT_EQ(scan_convert_plane(dims, pl, plane), want);
  // Between layers the nearest one wins: z = 1.9 is voxel coordinate 1.4, layer 1;
  // z = 2.1 is 1.6, layer 2; and a plane on a boundary (coordinate 1.5) rounds upwards.
  plane.point.z = 1.9;
  EXPECT_EQ(scan_convert_plane(dims, pl, plane), want);
  plane.point.z = 2.1;
  for (auto& p : want) p.z = 2;
  EXPECT_EQ(scan_convert_plane(dims, pl, plane), want);
  plane.point.z = 2.0;
  EXPECT_EQ(scan_convert_plane(dims, pl, plane), want);
}

TEST(ArrowPlot, AxisAlignedPlaneStride3IsAnchoredAtIndexZero) {
  ArrowPlane plane;
  plane.stride = 3;
  // z plane in a 7 x 5 x 3 grid: i in {0, 3, 6}, j in {0, 3}.
  plane.point = {0.0, 0.0, 0.5};
  auto got = scan_convert_plane({7, 5, 3}, {}, plane);
  std::vector<glm::ivec3> want = {{0, 0, 0}, {3, 0, 0}, {6, 0, 0}, {0, 3, 0}, {3, 3, 0}, {6, 3, 0}};
  ASSERT_EQ(got.size(), 6u);
  EXPECT_EQ(got, want);
  // x plane in a 4 x 7 x 5 grid with an offset, anisotropic placement: x = -1 + (2 + 0.5) * 0.5
  // is the centre of i = 2; in-plane axes y (u, inner) and z (v, outer).
  const flow::Placement pl{{-1.0, 2.0, 0.5}, {0.5, 0.25, 2.0}};
  plane.normal = {1.0, 0.0, 0.0};
  plane.point = {-1.0 + 2.5 * 0.5, 100.0, -7.0};  // the in-plane coordinates do not matter
  got = scan_convert_plane({4, 7, 5}, pl, plane);
  want = {{2, 0, 0}, {2, 3, 0}, {2, 6, 0}, {2, 0, 3}, {2, 3, 3}, {2, 6, 3}};
  ASSERT_EQ(got.size(), 6u);
  EXPECT_EQ(got, want);
  // y plane, stride 3 in a 3 x 3 x 3 grid: only index 0 on each in-plane axis.
  plane.normal = {0.0, 1.0, 0.0};
  plane.point = {0.0, 2.5, 0.0};
  got = scan_convert_plane({3, 3, 3}, {}, plane);
  want = {{0, 2, 0}};
  EXPECT_EQ(got, want);
}

TEST(ArrowPlot, ObliquePlaneGivesOnePositionPerColumnWithinHalfAVoxel) {
  struct Case {
    flow::Dims dims;
    flow::Placement pl;
    glm::dvec3 normal;
    int axis;  // the dominant axis the header promises: largest |normal * spacing|
  };
  const Case cases[] = {
      {{16, 12, 10}, {}, {0.3, -0.5, 1.0}, 2},
      {{9, 14, 11}, {{0.2, -1.0, 3.0}, {1.0, 1.0, 1.0}}, {2.0, 0.5, -0.7}, 0},
      {{13, 10, 15}, {{0.0, 0.0, 0.0}, {0.5, 0.5, 0.5}}, {0.4, -1.1, 0.9}, 1},
      // Anisotropic: the world normal is largest along x, but in voxel coordinates
      // (normal * spacing = (1, 0, 2)) z dominates; choosing z leaves no holes.
      {{20, 6, 8}, {{0.0, 0.0, 0.0}, {1.0, 1.0, 4.0}}, {1.0, 0.0, 0.5}, 2},
  };
  for (const auto& c : cases) {
    ArrowPlane plane;
    plane.stride = 1;
    plane.normal = c.normal;
    plane.point = c.pl.origin + 0.5 * glm::dvec3(c.dims.vec()) * c.pl.spacing + glm::dvec3(0.13, -0.07, 0.21);
    const auto got = scan_convert_plane(c.dims, c.pl, plane);
    const int u = c.axis == 0 ? 1 : 0, v = c.axis == 2 ? 1 : 2;
    // Independently: every column whose nearest index lies inside gets exactly one position.
    std::set<std::tuple<int, int, int>> want;
    const glm::ivec3 d = c.dims.vec();
    for (int b = 0; b < d[v]; ++b) {
      for (int a = 0; a < d[u]; ++a) {
        glm::ivec3 p(0);
        p[u] = a;
        p[v] = b;
        const double coord = plane_coord(c.pl, plane, c.axis, p);
        const double r = std::floor(coord + 0.5);
        if (r >= 0 && r < d[c.axis]) {
          p[c.axis] = static_cast<int>(r);
          want.insert(key(p));
        }
      }
    }
    ASSERT_FALSE(want.empty());
    EXPECT_EQ(got.size(), want.size());
    std::set<std::pair<int, int>> columns;
    std::set<std::tuple<int, int, int>> seen;
    for (const auto& p : got) {
      EXPECT_TRUE(columns.insert({p[u], p[v]}).second) << "two positions in one column";
      seen.insert(key(p));
      EXPECT_LE(std::abs(plane_coord(c.pl, plane, c.axis, p) - p[c.axis]), 0.5 + 1e-9);
      for (int m = 0; m < 3; ++m) {
        EXPECT_GE(p[m], 0);
        EXPECT_LT(p[m], d[m]);
      }
    }
    EXPECT_EQ(seen, want);
    // No holes: neighbouring columns differ by at most one index along the dominant axis.
    for (std::size_t i = 1; i < got.size(); ++i) {
      if (got[i][v] == got[i - 1][v] && got[i][u] == got[i - 1][u] + 1) {
        EXPECT_LE(std::abs(got[i][c.axis] - got[i - 1][c.axis]), 1);
      }
    }
  }
}

TEST(ArrowPlot, ObliquePlaneExactlyThroughVoxelCentres) {
  // x - y = -1 in voxel coordinates through centres (i, i + 1, k); the x/y tie goes to x.
  ArrowPlane plane;
  plane.stride = 1;
  plane.normal = {1.0, -1.0, 0.0};
  plane.point = {2.5, 3.5, 0.0};
  const auto got = scan_convert_plane({5, 5, 2}, {}, plane);
  std::vector<glm::ivec3> want;
  for (int k = 0; k < 2; ++k) {
    for (int j = 1; j < 5; ++j) want.push_back({j - 1, j, k});
  }
  EXPECT_EQ(got, want);
}

TEST(ArrowPlot, PlaneMissingTheVolumeGivesNothing) {
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 10.0};
  EXPECT_TRUE(scan_convert_plane({4, 4, 4}, {}, plane).empty());
  plane.point = {0.0, 0.0, -0.01};  // just below the box: voxel coordinate -0.51
  EXPECT_TRUE(scan_convert_plane({4, 4, 4}, {}, plane).empty());
  plane.point = {0.0, 0.0, 1e300};  // far away: no overflow, nothing
  plane.normal = {1e300, 1e300, 1e300};
  EXPECT_TRUE(scan_convert_plane({4, 4, 4}, {}, plane).empty());
  const flow::VectorVolume field({4, 4, 4}, glm::vec3(1.0f, 0.0f, 0.0f));
  const ArrowMesh mesh = build_arrows(field, {}, plane);
  EXPECT_EQ(mesh.arrows, 0);
  EXPECT_TRUE(mesh.vertices.empty());
  EXPECT_TRUE(mesh.indices.empty());
}

TEST(ArrowPlot, OneVoxelThickVolume) {
  const flow::Dims dims{6, 5, 1};
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 0.5};
  EXPECT_EQ(scan_convert_plane(dims, {}, plane).size(), 30u);
  // A plane across the slab: one row of 5.
  plane.normal = {1.0, 0.0, 0.0};
  plane.point = {2.5, 0.0, 0.0};
  const auto row = scan_convert_plane(dims, {}, plane);
  ASSERT_EQ(row.size(), 5u);
  for (int j = 0; j < 5; ++j) EXPECT_EQ(row[j], glm::ivec3(2, j, 0));
  // A slightly tilted plane keeps only the columns that round into the one layer.
  plane.normal = {0.05, 0.1, 1.0};
  plane.point = {0.0, 0.0, 0.5};
  const auto tilted = scan_convert_plane(dims, {}, plane);
  std::size_t want = 0;
  for (int j = 0; j < 5; ++j) {
    for (int i = 0; i < 6; ++i) {
      if (std::floor(plane_coord({}, plane, 2, {i, j, 0}) + 0.5) == 0.0) ++want;
    }
  }
  EXPECT_GT(want, 0u);
  EXPECT_LT(want, 30u);
  EXPECT_EQ(tilted.size(), want);
  const flow::VectorVolume field(dims, glm::vec3(0.0f, 1.0f, 0.0f));
  EXPECT_EQ(build_arrows(field, {}, plane).arrows, static_cast<int>(want));
}

TEST(ArrowPlot, ArrowPointsAlongTheRawVoxelVector) {
  const glm::vec3 vectors[] = {{1.0f, 2.0f, -0.5f},   {0.0f, 0.0f, 1.0f},    {-3.0f, 0.0f, 0.0f},
                               {0.0f, -1e-30f, 0.0f}, {1e30f, 1e30f, 1e30f}, {0.3f, -0.4f, 0.0f}};
  const flow::Placement placements[] = {{}, {{-2.0, 1.0, 0.5}, {0.5, 1.0, 2.0}}};
  for (const auto& pl : placements) {
    for (const auto& vec : vectors) {
      flow::VectorVolume field({4, 4, 4}, glm::vec3(0.0f));
      field.at(1, 2, 1) = vec;
      // Neighbours on the plane with other vectors: the arrow must not take theirs.
      field.at(2, 2, 1) = {0.0f, 5.0f, 5.0f};
      field.at(1, 3, 1) = {-7.0f, 1.0f, 0.0f};
      flow::VectorVolume only(field.dims(), glm::vec3(0.0f));
      only.at(1, 2, 1) = vec;
      ArrowPlane plane;
      plane.stride = 1;
      plane.point = centre(pl, {0, 0, 1});
      plane.min_length = 1.5;
      plane.max_length = 3.5;
      plane.phase = 0.25;
      const ArrowMesh mesh = build_arrows(only, pl, plane);
      ASSERT_EQ(mesh.arrows, 1);
      expect_finite_mesh(mesh);
      const double side = std::min({pl.spacing.x, pl.spacing.y, pl.spacing.z});
      const double length = (1.5 + 2.0 * 0.25) * side;  // voxels times the smallest side
      const glm::dvec3 start = centre(pl, {1, 2, 1});
      const glm::dvec3 dir = glm::normalize(glm::dvec3(vec));
      const glm::dvec3 tip = tip_of(mesh, start, dir);
      EXPECT_NEAR(tip.x, start.x + length * dir.x, 1e-5);
      EXPECT_NEAR(tip.y, start.y + length * dir.y, 1e-5);
      EXPECT_NEAR(tip.z, start.z + length * dir.z, 1e-5);
      // Every vertex lies between the start and the tip, within the head's radius.
      for (const auto& v : mesh.vertices) {
        const glm::dvec3 r = glm::dvec3(v.position) - start;
        const double along = glm::dot(r, dir);
        EXPECT_GE(along, -1e-5);
        EXPECT_LE(along, length + 1e-5);
        EXPECT_LE(glm::length(r - along * dir), kArrowHeadRadius * length + 1e-5);
      }
      // The same arrow among neighbours: three arrows, the first one unchanged.
      const ArrowMesh all = build_arrows(field, pl, plane);
      EXPECT_EQ(all.arrows, 3);
      EXPECT_EQ(all.vertices.size(), 3u * kArrowVertices);
    }
  }
}

TEST(ArrowPlot, LengthFollowsThePhaseLinearly) {
  flow::VectorVolume field({3, 3, 3}, glm::vec3(0.0f));
  const glm::vec3 vec{0.6f, -0.8f, 0.0f};
  field.at(1, 1, 1) = vec;
  const flow::Placement pl{{0.0, 0.0, 0.0}, {0.25, 0.5, 0.75}};
  const glm::dvec3 start = centre(pl, {1, 1, 1});
  const glm::dvec3 dir = glm::normalize(glm::dvec3(vec));
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = start;
  plane.min_length = 0.5;
  plane.max_length = 6.0;
  std::vector<double> lengths;
  for (const double phase : {0.0, 0.25, 0.5, 0.75, 1.0}) {
    plane.phase = phase;
    const ArrowMesh mesh = build_arrows(field, pl, plane);
    ASSERT_EQ(mesh.arrows, 1);
    const double len = glm::length(tip_of(mesh, start, dir) - start);
    EXPECT_NEAR(len, (0.5 + 5.5 * phase) * 0.25, 1e-5);
    lengths.push_back(len);
  }
  // Equal steps in phase, equal steps in length.
  for (std::size_t i = 1; i < lengths.size(); ++i) {
    EXPECT_NEAR(lengths[i] - lengths[i - 1], 5.5 * 0.25 * 0.25, 1e-5);
  }
  // min == max: the phase changes nothing.
  plane.min_length = plane.max_length = 2.0;
  plane.phase = 0.0;
  const ArrowMesh a = build_arrows(field, pl, plane);
  plane.phase = 1.0;
  EXPECT_EQ(build_arrows(field, pl, plane), a);
}

// The length animation scales the full-length mesh about each vertex's anchor in the
// vertex shader: that must give the mesh build_arrows makes at the shorter length, vertex
// for vertex, for arrows of every direction and voxels that are not cubes.
TEST(ArrowPlot, ScalingAboutTheAnchorsGivesTheMeshOfThatPhase) {
  flow::VectorVolume field({6, 5, 4}, glm::vec3(0.0f));
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 6; ++i)
        field.at(i, j, k) = glm::vec3(std::cos(i + 0.3 * j), std::sin(j - 0.7 * k), 0.4f * (i - 2));
  const flow::Placement pl{{-1.0, 2.0, 0.5}, {0.25, 0.5, 0.75}};
  ArrowPlane plane;
  plane.point = {-0.3, 3.1, 1.4};
  plane.normal = {0.3, 0.2, 1.0};
  plane.stride = 1;
  plane.min_length = 0.5;
  plane.max_length = 5.0;
  const ArrowMesh full = build_arrows(field, pl, at_full_length(plane));
  ASSERT_GT(full.arrows, 10);
  ASSERT_EQ(full.anchors.size(), full.vertices.size());
  // Every anchor is the voxel centre its arrow starts from.
  for (const glm::vec3& a : full.anchors) {
    const glm::dvec3 v = (glm::dvec3(a) - pl.origin) / pl.spacing - 0.5;
    EXPECT_NEAR(v.x, std::round(v.x), 1e-4);
    EXPECT_NEAR(v.y, std::round(v.y), 1e-4);
    EXPECT_NEAR(v.z, std::round(v.z), 1e-4);
  }
  for (const double phase : {0.0, 0.3, 0.999}) {
    plane.phase = phase;
    const double s = arrow_length(plane) / arrow_length(at_full_length(plane));
    EXPECT_NEAR(s, (0.5 + 4.5 * phase) / 5.0, 1e-12);
    const ArrowMesh m = build_arrows(field, pl, plane);
    ASSERT_EQ(m.vertices.size(), full.vertices.size()) << phase;
    EXPECT_EQ(m.indices, full.indices) << phase;
    double worst = 0.0;
    for (std::size_t i = 0; i < m.vertices.size(); ++i) {
      const glm::vec3 a = full.anchors[i];
      const glm::vec3 scaled = a + static_cast<float>(s) * (full.vertices[i].position - a);
      worst = std::max(worst, static_cast<double>(glm::length(scaled - m.vertices[i].position)));
      EXPECT_EQ(m.vertices[i].normal, full.vertices[i].normal);
      EXPECT_EQ(m.vertices[i].color, full.vertices[i].color);
      EXPECT_EQ(m.anchors[i], a);
    }
    // Float rounding only (coordinates up to 4.5, float's step there 4.8e-7); a wrong scale
    // would be off by a tenth of an arrow.
    EXPECT_LT(worst, 4e-6) << phase;
  }
}

TEST(ArrowPlot, ColourMapIsBlueWhiteRed) {
  EXPECT_EQ(arrow_color(0.0), glm::vec3(0.0f, 0.0f, 1.0f));
  EXPECT_EQ(arrow_color(0.25), glm::vec3(0.5f, 0.5f, 1.0f));
  EXPECT_EQ(arrow_color(0.5), glm::vec3(1.0f, 1.0f, 1.0f));
  EXPECT_EQ(arrow_color(0.75), glm::vec3(1.0f, 0.5f, 0.5f));
  EXPECT_EQ(arrow_color(1.0), glm::vec3(1.0f, 0.0f, 0.0f));
  EXPECT_EQ(arrow_color(-1.0), arrow_color(0.0));  // clamped
  EXPECT_EQ(arrow_color(7.0), arrow_color(1.0));
  EXPECT_EQ(arrow_color(std::numeric_limits<double>::quiet_NaN()), arrow_color(0.0));
}

TEST(ArrowPlot, FastestArrowIsRedSlowestBlue) {
  flow::VectorVolume field({7, 3, 3}, glm::vec3(0.0f));
  // Speeds 4 (fastest), 2 and 4e-6 (slowest) two voxels apart; arrows 0.5 voxels long so
  // each arrow's vertices are the ones within 0.5 of its start.
  const glm::ivec3 at[] = {{0, 1, 1}, {3, 1, 1}, {6, 1, 1}};
  field.at(0, 1, 1) = {0.0f, 4.0f, 0.0f};
  field.at(3, 1, 1) = {0.0f, 0.0f, -2.0f};
  field.at(6, 1, 1) = {-4e-6f, 0.0f, 0.0f};
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 1.5};
  plane.min_length = plane.max_length = 0.5;
  auto colours = [&](const ArrowMesh& mesh) {
    std::vector<glm::vec3> out;
    for (const auto& p : at) {
      std::set<std::tuple<float, float, float>> seen;
      std::size_t n = 0;
      for (const auto& v : mesh.vertices) {
        if (glm::length(glm::dvec3(v.position) - centre({}, p)) <= 0.5 + 1e-5) {
          seen.insert({v.color.r, v.color.g, v.color.b});
          ++n;
        }
      }
      EXPECT_EQ(n, static_cast<std::size_t>(kArrowVertices));
      EXPECT_EQ(seen.size(), 1u);  // one colour per arrow
      out.push_back(
          seen.empty() ? glm::vec3(-1.0f)
                       : glm::vec3(std::get<0>(*seen.begin()), std::get<1>(*seen.begin()), std::get<2>(*seen.begin())));
    }
    return out;
  };
  // speed_max 0: the fastest on the plane (4) is red.
  auto c = colours(build_arrows(field, {}, plane));
  EXPECT_EQ(c[0], glm::vec3(1.0f, 0.0f, 0.0f));
  EXPECT_EQ(c[1], glm::vec3(1.0f, 1.0f, 1.0f));  // half the fastest: white
  // 1e-6 of the scale: blue to 2e-6 (the map's slope is 2).
  EXPECT_NEAR(c[2].r, 0.0f, 2e-6f);
  EXPECT_NEAR(c[2].g, 0.0f, 2e-6f);
  EXPECT_EQ(c[2].b, 1.0f);
  // A fixed scale: speed 4 of 8 is white, speed 2 a quarter; of 1 all but the slowest are red.
  plane.speed_max = 8.0;
  c = colours(build_arrows(field, {}, plane));
  EXPECT_EQ(c[0], glm::vec3(1.0f, 1.0f, 1.0f));
  EXPECT_EQ(c[1], glm::vec3(0.5f, 0.5f, 1.0f));
  plane.speed_max = 1.0;
  c = colours(build_arrows(field, {}, plane));
  EXPECT_EQ(c[0], glm::vec3(1.0f, 0.0f, 0.0f));
  EXPECT_EQ(c[1], glm::vec3(1.0f, 0.0f, 0.0f));
}

TEST(ArrowPlot, NonFiniteZeroAndMaskedVoxelsGiveNoArrow) {
  flow::VectorVolume field({8, 2, 2}, glm::vec3(0.0f));  // zero everywhere: no arrows
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 0.5};
  EXPECT_EQ(build_arrows(field, {}, plane).arrows, 0);
  field.at(0, 0, 0) = {kNaN, 1.0f, 0.0f};
  field.at(1, 0, 0) = {1.0f, kInf, 0.0f};
  field.at(2, 0, 0) = {0.0f, 0.0f, -kInf};
  field.at(3, 0, 0) = {-0.0f, 0.0f, -0.0f};
  field.at(4, 0, 0) = {kNaN, kNaN, kNaN};
  field.at(5, 0, 0) = {1.0f, 1.0f, 0.0f};  // masked out below
  field.at(6, 0, 0) = {0.0f, 1.0f, 1.0f};  // the one arrow
  field.at(6, 0, 1) = {1.0f, 0.0f, 0.0f};  // off the plane
  flow::ByteVolume mask(field.dims(), 1);
  mask.at(5, 0, 0) = 0;
  const ArrowMesh mesh = build_arrows(field, {}, plane, &mask);
  EXPECT_EQ(mesh.arrows, 1);
  EXPECT_EQ(mesh.vertices.size(), static_cast<std::size_t>(kArrowVertices));
  EXPECT_EQ(mesh.indices.size(), 3u * kArrowTriangles);
  expect_finite_mesh(mesh);
  for (const auto& v : mesh.vertices) {
    EXPECT_LT(glm::length(glm::dvec3(v.position) - glm::dvec3(6.5, 0.5, 0.5)), 4.0 + 1e-5);
  }
  // Without the mask the masked voxel gets its arrow; a mask of another size is refused.
  EXPECT_EQ(build_arrows(field, {}, plane).arrows, 2);
  const flow::ByteVolume other({8, 2, 3}, 1);
  EXPECT_TRUE(contains(message_of([&] { (void)build_arrows(field, {}, plane, &other); }), "mask"));
}

TEST(ArrowPlot, TooManyArrowsAreRefusedBeforeAllocating) {
  const flow::VectorVolume field({64, 64, 1}, glm::vec3(1.0f, 0.0f, 0.0f));
  ArrowPlane plane;
  plane.stride = 1;
  plane.point = {0.0, 0.0, 0.5};
  std::string msg;
  g_counted_bytes = 0;
  g_counting = true;
  try {
    (void)build_arrows(field, {}, plane, nullptr, 1000);
  } catch (const RendererError& e) {
    g_counting = false;
    msg = e.what();
  }
  g_counting = false;
  EXPECT_TRUE(contains(msg, "4096")) << msg;
  EXPECT_TRUE(contains(msg, "1000")) << msg;
  // What was allocated is the message alone (a few hundred bytes at most), not the
  // 4096 * 36 vertices * 36 bytes (5.3 MB) of the mesh or even the position list.
  EXPECT_LT(g_counted_bytes.load(), 1024u);
  // At the cap it is built.
  EXPECT_EQ(build_arrows(field, {}, plane, nullptr, 4096).arrows, 4096);
  // The default cap: 1,000,000 arrows.
  EXPECT_EQ(kDefaultMaxArrows, 1000000u);
  const flow::VectorVolume big({1001, 1000, 1}, glm::vec3(0.0f, 1.0f, 0.0f));
  msg = message_of([&] { (void)build_arrows(big, {}, plane); });
  EXPECT_TRUE(contains(msg, "1001000")) << msg;
  EXPECT_TRUE(contains(msg, "1000000")) << msg;
}

TEST(ArrowPlot, CheckArrowPlaneNamesTheBadField) {
  EXPECT_NO_THROW(check_arrow_plane(ArrowPlane{}));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Bad {
    const char* field;
    ArrowPlane plane;
  };
  std::vector<Bad> bad;
  auto add = [&](const char* field, auto edit) {
    ArrowPlane p;
    edit(p);
    bad.push_back({field, p});
  };
  add("point", [&](ArrowPlane& p) { p.point.y = nan; });
  add("point", [&](ArrowPlane& p) { p.point.z = -inf; });
  add("normal", [&](ArrowPlane& p) { p.normal = {0.0, 0.0, 0.0}; });
  add("normal", [&](ArrowPlane& p) { p.normal.x = nan; });
  add("normal", [&](ArrowPlane& p) { p.normal.y = inf; });
  add("stride", [&](ArrowPlane& p) { p.stride = 0; });
  add("stride", [&](ArrowPlane& p) { p.stride = 65; });
  add("stride", [&](ArrowPlane& p) { p.stride = -4; });
  add("min_length", [&](ArrowPlane& p) { p.min_length = 0.0; });
  add("min_length", [&](ArrowPlane& p) { p.min_length = -1.0; });
  add("min_length", [&](ArrowPlane& p) { p.min_length = nan; });
  add("min_length", [&](ArrowPlane& p) { p.min_length = p.max_length = 65.0; });
  add("max_length", [&](ArrowPlane& p) { p.max_length = 0.5; });  // below min_length (1)
  add("max_length", [&](ArrowPlane& p) { p.max_length = 64.5; });
  add("max_length", [&](ArrowPlane& p) { p.max_length = nan; });
  add("max_length", [&](ArrowPlane& p) { p.max_length = inf; });
  add("phase", [&](ArrowPlane& p) { p.phase = -0.01; });
  add("phase", [&](ArrowPlane& p) { p.phase = 1.01; });
  add("phase", [&](ArrowPlane& p) { p.phase = nan; });
  add("speed_max", [&](ArrowPlane& p) { p.speed_max = -1.0; });
  add("speed_max", [&](ArrowPlane& p) { p.speed_max = inf; });
  add("speed_max", [&](ArrowPlane& p) { p.speed_max = nan; });
  for (const auto& b : bad) {
    const std::string msg = message_of([&] { check_arrow_plane(b.plane); });
    EXPECT_TRUE(contains(msg, std::string("arrow plane: ") + b.field)) << b.field << ": " << msg;
    // The mesh builder and the scan conversion check the plane as well.
    const flow::VectorVolume field({2, 2, 2}, glm::vec3(1.0f));
    EXPECT_EQ(message_of([&] { (void)build_arrows(field, {}, b.plane); }), msg);
    EXPECT_EQ(message_of([&] { (void)scan_convert_plane({2, 2, 2}, {}, b.plane); }), msg);
  }
  // Edges of the ranges are fine.
  ArrowPlane ok;
  ok.stride = 64;
  ok.min_length = ok.max_length = 64.0;
  ok.phase = 0.0;
  EXPECT_NO_THROW(check_arrow_plane(ok));
  ok.stride = 1;
  ok.min_length = 1e-9;
  ok.phase = 1.0;
  EXPECT_NO_THROW(check_arrow_plane(ok));
  // And the placement is checked too.
  const flow::Placement flat{{0.0, 0.0, 0.0}, {1.0, 0.0, 1.0}};
  EXPECT_TRUE(contains(message_of([&] {
                         (void)scan_convert_plane({2, 2, 2}, flat, ArrowPlane{});
                       }),
                       "placement.spacing"));
  const flow::Placement lost{{nan, 0.0, 0.0}, {1.0, 1.0, 1.0}};
  EXPECT_TRUE(contains(message_of([&] {
                         (void)scan_convert_plane({2, 2, 2}, lost, ArrowPlane{});
                       }),
                       "placement.origin"));
  // Grids, fields and boxes the mesh cannot hold.
  EXPECT_TRUE(contains(message_of([&] { (void)scan_convert_plane({0, 2, 2}, {}, ArrowPlane{}); }), "dims"));
  EXPECT_TRUE(contains(message_of([&] { (void)build_arrows(flow::VectorVolume{}, {}, ArrowPlane{}); }), "no voxels"));
  const flow::Placement huge{{1e38, 0.0, 0.0}, {1.0, 1.0, 1.0}};
  const flow::VectorVolume one({2, 2, 2}, glm::vec3(1.0f));
  EXPECT_TRUE(contains(message_of([&] { (void)build_arrows(one, huge, ArrowPlane{}); }), "single precision"));
}

TEST(ArrowPlot, MeshIsFiniteIndexedDeduplicatedAndFacesOutwards) {
  // A rotation about the z axis with a swirl, some holes of NaN, on an oblique plane with
  // anisotropic voxels.
  const flow::Dims dims{20, 16, 12};
  const flow::Placement pl{{-1.0, -0.5, 0.25}, {0.1, 0.1, 0.15}};
  flow::VectorVolume field(dims, glm::vec3(0.0f));
  for (int k = 0; k < dims.z; ++k) {
    for (int j = 0; j < dims.y; ++j) {
      for (int i = 0; i < dims.x; ++i) {
        const float x = static_cast<float>(i) - 9.5f, y = static_cast<float>(j) - 7.5f;
        field.at(i, j, k) = {-y, x, 0.3f * static_cast<float>(k - 6)};
        if ((i * 7 + j * 3 + k) % 11 == 0) field.at(i, j, k).y = kNaN;
      }
    }
  }
  ArrowPlane plane;
  plane.stride = 2;
  plane.normal = {0.2, 0.3, 1.0};
  plane.point = pl.origin + 0.5 * glm::dvec3(dims.vec()) * pl.spacing;
  plane.phase = 0.6;
  const ArrowMesh mesh = build_arrows(field, pl, plane);
  ASSERT_GT(mesh.arrows, 20);
  expect_finite_mesh(mesh);
  const std::size_t triangles = mesh.indices.size() / 3;
  EXPECT_EQ(triangles, static_cast<std::size_t>(mesh.arrows) * kArrowTriangles);
  // Deduplicated: 36 vertices per arrow for 26 triangles (78 corners) of an unindexed soup.
  EXPECT_EQ(mesh.vertices.size(), static_cast<std::size_t>(mesh.arrows) * kArrowVertices);
  EXPECT_LT(mesh.vertices.size(), 3 * triangles);
  // Every vertex is used.
  std::vector<bool> used(mesh.vertices.size(), false);
  for (const auto i : mesh.indices) used[i] = true;
  for (const bool u : used) EXPECT_TRUE(u);
  // Counter-clockwise from outside: each face's winding agrees with its vertex normals.
  for (std::size_t t = 0; t < triangles; ++t) {
    const auto& a = mesh.vertices[mesh.indices[3 * t]];
    const auto& b = mesh.vertices[mesh.indices[3 * t + 1]];
    const auto& c = mesh.vertices[mesh.indices[3 * t + 2]];
    const glm::dvec3 face = glm::cross(glm::dvec3(b.position - a.position), glm::dvec3(c.position - a.position));
    ASSERT_GT(glm::length(face), 0.0) << "degenerate triangle " << t;
    EXPECT_GT(glm::dot(face, glm::dvec3(a.normal + b.normal + c.normal)), 0.0) << "triangle " << t;
  }
  // The same plane scan-converted: one arrow per position with a finite non-zero vector.
  int want = 0;
  for (const auto& p : scan_convert_plane(dims, pl, plane)) {
    const glm::vec3 v = field.at(p.x, p.y, p.z);
    if (std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z) && glm::length(v) > 0.0f) ++want;
  }
  EXPECT_EQ(mesh.arrows, want);
  // Deterministic: a value, equal when built again.
  EXPECT_EQ(build_arrows(field, pl, plane), mesh);
}
