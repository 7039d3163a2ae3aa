// time_geometry's translation (view_translate.h) and its mesh's normals (time_geometry.h).
#include "vlic/frame/time_geometry.h"
#include "vlic/frame/view_translate.h"

#include <gtest/gtest.h>

using namespace vlic;
namespace pr = vlic::protocol;

namespace {
const frame::TimeInfo kFour{4, 0.1, 3};  // surfaces 0..4
long hundred(int) {
  return 100;
}
}  // namespace

TEST(TimeHue, RunsFromBlueAtTheSeedThroughGreenToRedAtTheLast) {
  EXPECT_EQ(frame::time_hue(0, 4), (std::array<float, 3>{0, 0, 1}));
  EXPECT_EQ(frame::time_hue(1, 4), (std::array<float, 3>{0, 1, 1}));
  EXPECT_EQ(frame::time_hue(2, 4), (std::array<float, 3>{0, 1, 0}));
  EXPECT_EQ(frame::time_hue(3, 4), (std::array<float, 3>{1, 1, 0}));
  EXPECT_EQ(frame::time_hue(4, 4), (std::array<float, 3>{1, 0, 0}));
  const auto mid = frame::time_hue(1, 8);  // halfway from blue to cyan
  EXPECT_FLOAT_EQ(mid[0], 0.0f);
  EXPECT_FLOAT_EQ(mid[1], 0.5f);
  EXPECT_FLOAT_EQ(mid[2], 1.0f);
}

TEST(TimeGeometry, ResolvesSurfacesVolumesAndTheSurfacesAnimation) {
  EXPECT_FALSE(frame::apply_time_geometry(std::nullopt, std::nullopt, kFour, hundred));
  EXPECT_FALSE(frame::apply_time_geometry(std::nullopt, pr::TimeGeometryCmd{false}, kFour, hundred));
  // Enabled with no list: every surface, seed first, in its hue, opaque.
  auto k = frame::apply_time_geometry(std::nullopt, pr::TimeGeometryCmd{}, kFour, hundred);
  ASSERT_TRUE(k);
  EXPECT_EQ(k->surfaces, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_FALSE(k->volume);
  EXPECT_FALSE(k->color);
  EXPECT_EQ(k->opacity, 1.0f);
  pr::TimeGeometryCmd g;
  g.surfaces = {3, 1};
  g.color = std::array<double, 3>{0.25, 0.5, 1.0};
  g.opacity = 0.4;
  k = frame::apply_time_geometry(std::nullopt, g, kFour, hundred);
  EXPECT_EQ(k->surfaces, (std::vector<int>{3, 1}));
  EXPECT_EQ(*k->color, (std::array<float, 3>{0.25f, 0.5f, 1.0f}));
  EXPECT_FLOAT_EQ(k->opacity, 0.4f);
  // The animation shows surface frame mod 5 with g's settings, or with none in its hue.
  const pr::AnimationCmd anim{pr::AnimationMode::kSurfaces, 12, false};
  k = frame::apply_time_geometry(anim, g, kFour, hundred);
  EXPECT_EQ(k->surfaces, (std::vector<int>{2}));
  EXPECT_FLOAT_EQ(k->opacity, 0.4f);
  k = frame::apply_time_geometry(anim, std::nullopt, kFour, hundred);
  EXPECT_EQ(k->surfaces, (std::vector<int>{2}));
  EXPECT_FALSE(k->color);
  // Other animations leave it alone.
  EXPECT_FALSE(
      frame::apply_time_geometry(pr::AnimationCmd{pr::AnimationMode::kLut, 3, false}, std::nullopt, kFour, hundred));
  // Volumes: between two surfaces, or one joined with the box; the animation moves them.
  pr::TimeGeometryCmd v;
  v.show_volume = true;
  v.volume = 1;
  v.width = 3;
  k = frame::apply_time_geometry(std::nullopt, v, kFour, hundred);
  ASSERT_TRUE(k->volume);
  EXPECT_EQ(*k->volume, (frame::ClipVolumeKey{1, 3, false}));
  EXPECT_TRUE(k->surfaces.empty());
  k = frame::apply_time_geometry(pr::AnimationCmd{pr::AnimationMode::kSurfaces, 5, false}, v, kFour, hundred);
  EXPECT_EQ(k->volume->first, 5 % 2);  // width 3 of 4 takes places 0 and 1
  v.join_box = true;
  v.width = 1;
  v.volume = 4;
  k = frame::apply_time_geometry(std::nullopt, v, kFour, hundred);
  EXPECT_EQ(*k->volume, (frame::ClipVolumeKey{4, 1, true}));
}

TEST(TimeGeometry, RefusesWhatTheSceneLacksOrCannotDraw) {
  auto refusal = [](const std::optional<pr::AnimationCmd>& a, const pr::TimeGeometryCmd& g, const frame::TimeInfo& t,
                    long tris = 100) {
    try {
      (void)frame::apply_time_geometry(a, g, t, [tris](int) { return tris; });
    } catch (const frame::ViewError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(refusal(std::nullopt, {}, frame::TimeInfo{}),
            "time_geometry: this scene has no time surfaces (its scene file has no time_surfaces section)");
  EXPECT_EQ(
      refusal(pr::AnimationCmd{pr::AnimationMode::kSurfaces, 0, false}, pr::TimeGeometryCmd{false}, frame::TimeInfo{}),
      "animation: this scene has no time surfaces (its scene file has no time_surfaces section)");
  pr::TimeGeometryCmd g;
  g.surfaces = {4, 5};
  EXPECT_EQ(refusal(std::nullopt, g, kFour), "time_geometry.surfaces[1]: surface 5 passes the last (4)");
  pr::TimeGeometryCmd v;
  v.show_volume = true;
  v.volume = 2;
  v.width = 3;
  EXPECT_EQ(refusal(std::nullopt, v, kFour), "time_geometry.volume: 2 + width 3 passes the last surface (4)");
  v.width = 5;
  EXPECT_EQ(refusal(std::nullopt, v, kFour), "time_geometry.width: 5 surfaces, the scene has 4");
  v.width = 1;
  v.join_box = true;
  v.volume = 5;
  EXPECT_EQ(refusal(std::nullopt, v, kFour), "time_geometry.volume: surface 5 passes the last (4)");
  // Five surfaces of 2M triangles each pass the 8M a frame may draw.
  EXPECT_EQ(refusal(std::nullopt, {}, kFour, 2L << 20),
            "time_geometry: the surfaces have 10485760 triangles, more than 8388608 to draw at once; show fewer");
  EXPECT_EQ(refusal(std::nullopt, {}, kFour, 1L << 20), "accepted");
}

TEST(TimeGeometry, VertexNormalsAreAreaWeightedAndUnit) {
  // Two triangles meeting at a right angle along the x axis: one in the xy plane (area
  // 1/2, normal +z), one in the xz plane (area 2, normal +y). The shared vertices get
  // the weighted sum, (0, 2, 1/2) / |.|; the others their own face's.
  flow::TriMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 4}};
  m.triangles = {{0, 1, 2}, {0, 3, 1}};
  const std::vector<glm::vec3> n = frame::vertex_normals(m);
  ASSERT_EQ(n.size(), 4u);
  const glm::vec3 shared = glm::normalize(glm::vec3(0.0f, 4.0f, 1.0f));
  for (int i : {0, 1}) {
    EXPECT_NEAR(n[i].x, shared.x, 1e-6);
    EXPECT_NEAR(n[i].y, shared.y, 1e-6);
    EXPECT_NEAR(n[i].z, shared.z, 1e-6);
  }
  EXPECT_EQ(n[2], glm::vec3(0, 0, 1));
  EXPECT_EQ(n[3], glm::vec3(0, 1, 0));
  // A vertex no triangle uses, or one whose faces cancel, gets +z.
  m.positions.push_back({5, 5, 5});
  EXPECT_EQ(frame::vertex_normals(m)[4], glm::vec3(0, 0, 1));
}

TEST(TimeVolumes, ClipAndGeometryCheckTheirPlaceAlikeEvenWhileAnimated) {
  // One rule for both messages: a volume past the scene's places is refused, also while an
  // animation moves it (it shows again once the animation ends); the animation's frame k
  // takes place k cyclically.
  renderer::ViewState v;
  v.method = renderer::RenderMethod::kSlicing;
  pr::ClipGeometryCmd clip;
  clip.method = pr::ClipMethod::kStencil;
  clip.volume = 3;
  clip.width = 2;  // 3 + 2 passes surface 4
  const pr::AnimationCmd moving{pr::AnimationMode::kClip, 7, false};
  for (const auto& anim : {std::optional<pr::AnimationCmd>{}, std::optional<pr::AnimationCmd>{moving}}) {
    try {
      (void)frame::apply_time(v, anim, clip, kFour);
      ADD_FAILURE() << "clip volume 3 + 2 of 4 accepted";
    } catch (const frame::ViewError& e) {
      EXPECT_STREQ(e.what(), "clip_geometry.volume: 3 + width 2 passes the last surface (4)");
    }
  }
  clip.volume = 1;
  EXPECT_EQ(*frame::apply_time(v, moving, clip, kFour), (frame::ClipVolumeKey{7 % 3, 2, false}));
  pr::TimeGeometryCmd shown;
  shown.show_volume = true;
  shown.volume = 1;
  shown.width = 2;
  const pr::AnimationCmd surfaces{pr::AnimationMode::kSurfaces, 7, false};
  EXPECT_EQ(*frame::apply_time_geometry(surfaces, shown, kFour, hundred)->volume,
            (frame::ClipVolumeKey{7 % 3, 2, false}));
}
