// Colour-table animation through subset volumes (paper §6) and clipping by closed time
// volumes (paper §7): no colour bleeds across a subset boundary, frames shift by one
// subset, skipping stays exact, and stencil and texture clipping give the same picture.
#include "vlic/flow/volume.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace vlic::test {
extern renderer::EglContext* g_context;
}

using namespace vlic;
using renderer::RenderMethod;
using renderer::ViewState;

namespace {

// An orthographic view down -z onto the unit square, one pixel per 1/w of x.
ViewState top_view(int w, int h) {
  ViewState v;
  v.width = w;
  v.height = h;
  v.camera.eye = {0.5, 0.5, 3.0};
  v.camera.target = {0.5, 0.5, 0.5};
  v.camera.up = {0.0, 1.0, 0.0};
  v.camera.projection = renderer::Projection::kOrthographic;
  v.camera.ortho_height = 1.0 * h / w;  // the unit width fills the image
  v.background = {0.0f, 0.0f, 0.0f};
  return v;
}

glm::u8vec3 pixel(const renderer::Image& img, int x, int y) {
  const std::size_t o = (static_cast<std::size_t>(y) * img.width + x) * 4;
  return {img.rgba[o], img.rgba[o + 1], img.rgba[o + 2]};
}

int channel_diff(glm::u8vec3 a, glm::vec3 b) {
  return static_cast<int>(std::lround(
      std::max({std::abs(a.r - b.r * 255.0f), std::abs(a.g - b.g * 255.0f), std::abs(a.b - b.b * 255.0f)})));
}

class Animation : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NE(test::g_context, nullptr);
    r_ = std::make_unique<renderer::VolumeRenderer>(*test::g_context);
  }
  std::unique_ptr<renderer::VolumeRenderer> r_;
};

// 64 x 8 x 8 voxels on [0,1] x [0,1/8]^2 ... stretched to the unit cube: eight slabs of
// 8 voxels along x, subset s = 1 + x / 8, constant LIC value 200.
struct Slabs {
  flow::ByteVolume lic{flow::Dims{64, 8, 8}, 200};
  flow::ByteVolume subsets{flow::Dims{64, 8, 8}};
  flow::Placement placement{{0.0, 0.0, 0.0}, {1.0 / 64, 1.0 / 8, 1.0 / 8}};
  Slabs() {
    for (int k = 0; k < 8; ++k)
      for (int j = 0; j < 8; ++j)
        for (int i = 0; i < 64; ++i) subsets.at(i, j, k) = static_cast<std::uint8_t>(1 + i / 8);
  }
};

// The colour an opaque table gives LIC value 200 in segment `seg` (bits 3: 32 entries),
// interpolated inside the segment as the shader does.
glm::vec3 segment_colour(const renderer::Lut& t, int seg) {
  const double x = 200.0 / 255.0 * 31.0;
  const int i0 = static_cast<int>(x);
  const double f = x - i0;
  glm::vec3 c;
  for (int ch = 0; ch < 3; ++ch) {
    c[ch] = static_cast<float>(((1 - f) * t[seg * 32 + i0][ch] + f * t[seg * 32 + i0 + 1][ch]) / 255.0);
  }
  return c;
}

renderer::Lut opaque_colour_table() {
  renderer::Lut base = renderer::default_lut();
  for (auto& e : base) e.a = 255;
  return renderer::make_animation_table(base, 3, renderer::AnimationStyle::kColour);
}

}  // namespace

TEST_F(Animation, NoColourBleedsAcrossASubsetBoundaryAndFramesShiftBySubsets) {
  const Slabs s;
  renderer::GpuVolume vol = r_->upload(s.lic, s.placement);
  r_->upload_subsets(vol, s.subsets);
  const renderer::Lut table = opaque_colour_table();
  for (const RenderMethod method : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
    SCOPED_TRACE(renderer::to_string(method));
    ViewState v = top_view(256, 64);
    v.method = method;
    v.slice_spacing_voxels = 0.5f;
    std::vector<renderer::Image> frames;
    for (int frame : {0, 1, 9}) {
      v.subset_animation = ViewState::SubsetAnimation{renderer::animation_table(table, 3, frame), 3};
      frames.push_back(r_->render(vol, v));
    }
    for (int f = 0; f < 3; ++f) {
      const int shift = f == 0 ? 0 : 1;  // frame 9 is frame 1 (8 segments)
      int checked = 0;
      for (int x = 0; x < v.width; ++x) {
        // Pixel centre -> voxel along x; its subset picks the segment.
        const double wx = (x + 0.5) / v.width;
        const int voxel = std::min(63, static_cast<int>(wx * 64));
        const bool on_boundary = std::abs(wx * 8 - std::round(wx * 8)) < 1.0 / v.width * 8;
        const int seg = (voxel / 8 - shift + 8) % 8;  // colours move one subset downstream
        const glm::u8vec3 p = pixel(frames[f], x, v.height / 2);
        int best = 255;
        for (int c = 0; c < 8; ++c) best = std::min(best, channel_diff(p, segment_colour(table, c)));
        // Every pixel shows exactly one segment's colour: nothing in between.
        EXPECT_LE(best, 2) << "frame " << f << " x " << x;
        if (!on_boundary) {
          EXPECT_LE(channel_diff(p, segment_colour(table, seg)), 2) << "frame " << f << " x " << x;
          ++checked;
        }
      }
      EXPECT_GT(checked, 200);
    }
    EXPECT_EQ(frames[1], frames[2]);
    EXPECT_NE(frames[0], frames[1]);
  }
}

TEST_F(Animation, OpacityFramesMoveAPulseWithAFadingTrailAndDifferOnlyWhereItMoved) {
  const Slabs s;
  renderer::GpuVolume vol = r_->upload(s.lic, s.placement);
  r_->upload_subsets(vol, s.subsets);
  // A faint base opacity (8/255 per unit length), so that the slab, 64 lengths of the
  // smallest spacing deep, is not opaque at 1/2 or 1/4 of it: the trail must show dimmer.
  renderer::Lut base = renderer::default_lut();
  for (auto& e : base) e.a = 8;
  const renderer::Lut table = renderer::make_animation_table(base, 3, renderer::AnimationStyle::kOpacity);
  // The table itself: segment 0 at the base opacity, 7 and 6 at 1/2 and 1/4, 1..5 hidden.
  for (int i = 0; i < 32; ++i) {
    EXPECT_EQ(table[i].a, 8);
    EXPECT_EQ(table[7 * 32 + i].a, 4);
    EXPECT_EQ(table[6 * 32 + i].a, 2);
    for (int j = 1; j <= 5; ++j) EXPECT_EQ(table[j * 32 + i].a, 0);
  }
  ViewState v = top_view(256, 16);
  v.method = RenderMethod::kRayCasting;
  std::vector<renderer::Image> frames;
  for (int k = 0; k < 3; ++k) {
    v.subset_animation = ViewState::SubsetAnimation{renderer::animation_table(table, 3, k), 3};
    frames.push_back(r_->render(vol, v));
  }
  // Slab j (subset j + 1, 32 pixels wide) at frame k: the front for j == k; the trail, the
  // slabs it has just left (k - 1 and k - 2, cyclically), dimmer and dimmer; nothing
  // elsewhere (the pulse's old place ahead of it included: the old 0.35 lead-in is gone).
  for (int k = 0; k < 3; ++k) {
    int sums[8];
    for (int j = 0; j < 8; ++j) {
      const glm::u8vec3 p = pixel(frames[k], j * 32 + 16, 8);
      sums[j] = p.r + p.g + p.b;
    }
    const int front = sums[k], one = sums[(k + 7) % 8], two = sums[(k + 6) % 8];
    EXPECT_GT(front, 300) << "frame " << k;
    EXPECT_LT(one, front - 60) << "frame " << k;
    EXPECT_LT(two, one - 60) << "frame " << k;
    EXPECT_GT(two, 30) << "frame " << k;
    for (int j = 0; j < 8; ++j) {
      if (j != k && j != (k + 7) % 8 && j != (k + 6) % 8) {
        EXPECT_EQ(sums[j], 0) << "frame " << k << " slab " << j;
      }
    }
  }
  // Frames 0 and 1 differ in slabs 6, 7, 0 and 1 only (the pulse moved by one subset).
  for (int x = 0; x < 256; ++x) {
    const bool differs = pixel(frames[0], x, 8) != pixel(frames[1], x, 8);
    const int slab = x / 32;
    if (slab >= 2 && slab <= 5) {
      EXPECT_FALSE(differs) << x;
    } else if (x % 32 > 2 && x % 32 < 29) {
      EXPECT_TRUE(differs) << x;
    }
  }
}

TEST_F(Animation, VoxelsWithoutASubsetUseTheBaseTableAndSkippingStaysExact) {
  Slabs s;
  // The first slab has no subset; values below 100 are transparent everywhere.
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) s.subsets.at(i, j, k) = 0;
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 40; i < 64; ++i) s.lic.at(i, j, k) = 50;
  renderer::GpuVolume vol = r_->upload(s.lic, s.placement);
  r_->upload_subsets(vol, s.subsets);
  renderer::Lut table = opaque_colour_table();
  for (int i = 0; i < 256; ++i) {
    if ((i % 32) * 255 / 31 < 100) table[i].a = 0;
  }
  for (const RenderMethod method : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
    SCOPED_TRACE(renderer::to_string(method));
    ViewState v = top_view(128, 32);
    v.method = method;
    v.lut = renderer::default_lut();
    for (auto& e : v.lut) e.a = e.a ? 255 : 0;
    for (int i = 0; i < 100; ++i) v.lut[i].a = 0;
    v.subset_animation = ViewState::SubsetAnimation{table, 3};
    v.empty_space_skipping = true;
    const renderer::Image on = r_->render(vol, v);
    EXPECT_TRUE(r_->last_stats().skipped);
    EXPECT_LT(r_->last_stats().occupied_fraction, 0.9);
    v.empty_space_skipping = false;
    const renderer::Image off = r_->render(vol, v);
    EXPECT_EQ(on, off);
    // The first slab (no subset) shows the base table's grey, not a segment colour.
    const glm::u8vec3 p = pixel(on, 4, 16);
    const glm::u8vec4 b = v.lut[200];
    EXPECT_LE(channel_diff(p, glm::vec3(b.r, b.g, b.b) / 255.0f), 2);
    // Past x = 40 / 64 everything is transparent: background.
    EXPECT_EQ(pixel(on, 120, 16), glm::u8vec3(0, 0, 0));
  }
}

TEST_F(Animation, NeedsSubsetsAndValidBits) {
  const Slabs s;
  renderer::GpuVolume vol = r_->upload(s.lic, s.placement);
  ViewState v = top_view(32, 32);
  v.subset_animation = ViewState::SubsetAnimation{opaque_colour_table(), 3};
  EXPECT_THROW((void)r_->render(vol, v), renderer::RendererError);
  r_->upload_subsets(vol, s.subsets);
  v.subset_animation->bits = 8;
  EXPECT_THROW((void)r_->render(vol, v), renderer::RendererError);
  EXPECT_THROW(r_->upload_subsets(vol, flow::ByteVolume(flow::Dims{8, 8, 8})), renderer::RendererError);
}

namespace {

// A noise-like LIC on 48^3 and the arrival time of a rectangle seed at x = 0.25 covering
// [0.25, 0.75]^2 in a uniform flow along x: tau = x - 0.25 there, not reached elsewhere.
struct TimeVolumeScene {
  flow::Dims dims{48, 48, 48};
  flow::Placement placement{{0.0, 0.0, 0.0}, glm::dvec3(1.0 / 48)};
  flow::ByteVolume lic{dims};
  flow::ScalarVolume tau{dims};
  TimeVolumeScene() {
    for (int k = 0; k < 48; ++k)
      for (int j = 0; j < 48; ++j)
        for (int i = 0; i < 48; ++i) {
          const glm::dvec3 p = (glm::dvec3(i, j, k) + 0.5) / 48.0;
          lic.at(i, j, k) = static_cast<std::uint8_t>(60 + ((i * 7 + j * 13 + k * 29) % 17) * 10);
          const bool in = p.x >= 0.25 && p.y >= 0.25 && p.y <= 0.75 && p.z >= 0.25 && p.z <= 0.75;
          tau.at(i, j, k) = in ? static_cast<float>(p.x - 0.25) : INFINITY;
        }
  }
};

// The 12 outward triangles of a box whose corner i is (i & 1 ? hi.x : lo.x, i & 2 ..., i & 4 ...).
const std::vector<std::uint32_t> kBoxIndices = {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
                                                2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5};

// The closed box [lo, hi], outward.
renderer::GpuMesh box_mesh(renderer::VolumeRenderer& r, glm::vec3 lo, glm::vec3 hi) {
  std::vector<renderer::MeshVertex> v;
  for (int i = 0; i < 8; ++i) {
    v.push_back({{(i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z}, {0, 0, 1}, {1, 1, 1}});
  }
  return r.upload_mesh(v, kBoxIndices, false, false);
}

struct Diff {
  double rmse = 0;
  double frac_over = 0;  // pixels differing by more than 8/255 in some channel
};
Diff diff(const renderer::Image& a, const renderer::Image& b) {
  Diff d;
  double sum = 0;
  long over = 0;
  const std::size_t n = a.rgba.size() / 4;
  for (std::size_t i = 0; i < n; ++i) {
    int worst = 0;
    for (int c = 0; c < 3; ++c) {
      const int e = std::abs(a.rgba[4 * i + c] - b.rgba[4 * i + c]);
      sum += (e / 255.0) * (e / 255.0);
      worst = std::max(worst, e);
    }
    over += worst > 8;
  }
  d.rmse = std::sqrt(sum / (3.0 * n));
  d.frac_over = static_cast<double>(over) / n;
  return d;
}

}  // namespace

TEST_F(Animation, StencilAndTextureClippingByATimeVolumeAgree) {
  const TimeVolumeScene s;
  renderer::GpuVolume vol = r_->upload(s.lic, s.placement);
  r_->upload_arrival(vol, s.tau, 1.0);
  // The time volume between tau = 0.1 and 0.3: the box x in [0.35, 0.55], y, z in [0.25, 0.75].
  const renderer::GpuMesh mesh = box_mesh(*r_, {0.35f, 0.25f, 0.25f}, {0.55f, 0.75f, 0.75f});
  // The same box with a CPU copy (upload_clip_mesh): its triangles are sorted into slabs.
  std::vector<glm::vec3> corners;
  for (int i = 0; i < 8; ++i) {
    corners.push_back({(i & 1) ? 0.55f : 0.35f, (i & 2) ? 0.75f : 0.25f, (i & 4) ? 0.75f : 0.25f});
  }
  const renderer::GpuMesh binned = r_->upload_clip_mesh(corners, kBoxIndices);
  ViewState v;
  v.width = 160;
  v.height = 120;
  v.camera.eye = {2.0, 1.4, 2.3};
  v.background = {0.0f, 0.0f, 0.0f};
  v.lut = renderer::default_lut();
  for (int i = 1; i < 256; ++i) v.lut[i].a = 10;  // fairly transparent: the inside shows
  v.slice_spacing_voxels = 0.5f;
  const renderer::Image unclipped = [&] {
    v.method = RenderMethod::kSlicing;
    return r_->render(vol, v);
  }();
  for (const bool inside : {true, false}) {
    SCOPED_TRACE(inside ? "keep inside" : "keep outside");
    ViewState::GeometryClip g;
    g.keep_inside = inside;
    g.tau_lo = 0.1;
    g.tau_hi = 0.3;
    g.method = ViewState::GeometryClipMethod::kStencil;
    v.geometry_clip = g;
    v.method = RenderMethod::kSlicing;
    const renderer::Image stencil = r_->render(vol, v, {}, &mesh);
    EXPECT_GT(r_->last_stats().stencil_slices, 10);
    EXPECT_EQ(r_->last_stats().stencil_triangles, 12);
    // Sorting the triangles into the slabs between slices changes nothing.
    EXPECT_EQ(r_->render(vol, v, {}, &binned), stencil);
    g.method = ViewState::GeometryClipMethod::kTexture;
    v.geometry_clip = g;
    const renderer::Image texture_slices = r_->render(vol, v);
    v.method = RenderMethod::kRayCasting;
    const renderer::Image texture_rays = r_->render(vol, v);
    // What the window clips away is skipped like empty space, exactly.
    if (inside) {
      EXPECT_TRUE(r_->last_stats().skipped);
      EXPECT_LT(r_->last_stats().occupied_fraction, 0.35);
    }
    for (const RenderMethod m : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
      ViewState w = v;
      w.method = m;
      const renderer::Image skipped = r_->render(vol, w);
      w.empty_space_skipping = false;
      EXPECT_EQ(skipped, r_->render(vol, w)) << renderer::to_string(m);
    }
    const Diff st = diff(stencil, texture_slices), sr = diff(stencil, texture_rays), cu = diff(stencil, unclipped);
    EXPECT_LT(st.rmse, 0.02);
    EXPECT_LT(st.frac_over, 0.03);
    EXPECT_LT(sr.rmse, 0.03);
    EXPECT_LT(sr.frac_over, 0.05);
    // The clip changes the picture a lot.
    EXPECT_GT(cu.frac_over, inside ? 0.2 : 0.01) << "rmse " << cu.rmse << " st " << st.rmse << " sr " << sr.rmse;
    if (inside) {
      // Kept inside: pixels far from the box's projection show the background.
      EXPECT_EQ(pixel(stencil, 2, 2), glm::u8vec3(0, 0, 0));
      EXPECT_EQ(pixel(texture_rays, 2, 2), glm::u8vec3(0, 0, 0));
    }
  }
  v.method = RenderMethod::kRayCasting;
  v.geometry_clip->method = ViewState::GeometryClipMethod::kStencil;
  EXPECT_THROW((void)r_->render(vol, v, {}, &mesh), renderer::RendererError);  // stencil needs slicing
  v.method = RenderMethod::kSlicing;
  EXPECT_THROW((void)r_->render(vol, v), renderer::RendererError);  // and a mesh
  v.geometry_clip->tau_lo = NAN;
  EXPECT_THROW((void)r_->render(vol, v, {}, &mesh), renderer::RendererError);
}

// The colour-table animation of `lut` with 3 subset bits, frame 0.
ViewState::SubsetAnimation colour_animation(const renderer::Lut& lut) {
  return {renderer::make_animation_table(lut, 3, renderer::AnimationStyle::kColour), 3};
}

// A small view of TimeVolumeScene: faint everywhere but at LIC value 0.
ViewState time_volume_view() {
  ViewState v;
  v.width = 160;
  v.height = 120;
  v.camera.eye = {2.0, 1.4, 2.3};
  v.background = {0.0f, 0.0f, 0.0f};
  for (int i = 1; i < 256; ++i) v.lut[i].a = 40;
  return v;
}

TEST_F(Animation, PackedArrivalTimesMatchTheSeparateTextures) {
  // The RGBA8 packing of LIC and tau against the separate subset and arrival textures:
  // the same clip, and the same colour animation up to the subsets' borders (the packed
  // ones follow the interpolated tau, the separate ones the nearest voxel).
  const TimeVolumeScene s;
  const double dt = 0.05, tau_max = 0.8;
  renderer::GpuVolume sep = r_->upload(s.lic, s.placement);
  r_->upload_arrival(sep, s.tau, tau_max);
  flow::ByteVolume subsets(s.dims);
  for (std::size_t i = 0; i < subsets.values().size(); ++i) {
    const float t = s.tau.values()[i];
    subsets.values()[i] = t >= 0 && t < tau_max ? static_cast<std::uint8_t>(t / dt) + 1 : 0;
  }
  r_->upload_subsets(sep, subsets);
  const renderer::GpuVolume packed = r_->upload_packed(s.lic, s.placement, s.tau, tau_max, dt);
  EXPECT_TRUE(packed.packed);
  ViewState v = time_volume_view();
  for (const RenderMethod m : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
    SCOPED_TRACE(renderer::to_string(m));
    v.method = m;
    v.subset_animation.reset();
    v.geometry_clip = ViewState::GeometryClip{ViewState::GeometryClipMethod::kTexture, true, 0.1, 0.3};
    const Diff clip = diff(r_->render(sep, v), r_->render(packed, v));
    EXPECT_LT(clip.rmse, 0.01);       // measured 0.004 (tau in 8 bits packed, 16 bits apart)
    EXPECT_LT(clip.frac_over, 0.01);  // measured 0.003
    v.geometry_clip.reset();
    v.subset_animation = colour_animation(v.lut);
    const renderer::Image a = r_->render(sep, v), b = r_->render(packed, v);
    const Diff anim = diff(a, b);
    EXPECT_LT(anim.rmse, 0.01);       // measured 0.002
    EXPECT_LT(anim.frac_over, 0.01);  // measured 0.0002
    EXPECT_NE(a, r_->render(sep, [&] {
      ViewState w = v;
      w.subset_animation.reset();
      return w;
    }()));
  }
}

TEST_F(Animation, PackedVolumeReadsTheLicAloneWhereNoFrameNeedsTime) {
  // A scene with Eulerian subsets goes up packed; its frames without colour animation or
  // time window read the copy of the LIC alone, and draw what the plain volume draws.
  const TimeVolumeScene s;
  const double dt = 0.05, tau_max = 0.8;
  flow::ByteVolume holes = s.lic;  // a volume of interest: the masked (RG8) copy
  for (int k = 0; k < 48; ++k)
    for (int j = 0; j < 10; ++j)
      for (int i = 0; i < 48; ++i) holes.at(i, j, k) = 0;
  for (const flow::ByteVolume* lic : {&s.lic, static_cast<const flow::ByteVolume*>(&holes)}) {
    SCOPED_TRACE(lic == &holes ? "masked" : "plain");
    renderer::GpuVolume plain = r_->upload(*lic, s.placement);
    renderer::GpuVolume packed = r_->upload_packed(*lic, s.placement, s.tau, tau_max, dt);
    EXPECT_EQ(packed.masked, lic == &holes);
    EXPECT_TRUE(packed.unpacked);
    EXPECT_EQ(static_cast<bool>(packed.ray_pairs), lic != &holes);  // as upload() makes them
    ViewState v = time_volume_view();
    const renderer::GpuMesh mesh = box_mesh(*r_, {0.3f, 0.3f, 0.3f}, {0.7f, 0.7f, 0.7f});
    for (const RenderMethod m : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
      SCOPED_TRACE(renderer::to_string(m));
      v.method = m;
      v.subset_animation.reset();
      v.geometry_clip.reset();
      const renderer::Image a = r_->render(packed, v);
      EXPECT_FALSE(r_->last_stats().read_packed);
      EXPECT_EQ(a, r_->render(plain, v));
      EXPECT_FALSE(r_->last_stats().read_packed);
      if (m == RenderMethod::kSlicing) {
        // Stencil clipping needs no arrival times either.
        v.geometry_clip = ViewState::GeometryClip{ViewState::GeometryClipMethod::kStencil, true, 0.1, 0.3};
        EXPECT_EQ(r_->render(packed, v, {}, &mesh), r_->render(plain, v, {}, &mesh));
        EXPECT_FALSE(r_->last_stats().read_packed);
      }
      v.geometry_clip = ViewState::GeometryClip{ViewState::GeometryClipMethod::kTexture, true, 0.1, 0.3};
      const renderer::Image clipped = r_->render(packed, v);
      EXPECT_TRUE(r_->last_stats().read_packed);
      EXPECT_NE(clipped, a);
      v.geometry_clip.reset();
      v.subset_animation = colour_animation(v.lut);
      const renderer::Image animated = r_->render(packed, v);
      EXPECT_TRUE(r_->last_stats().read_packed);
      EXPECT_NE(animated, a);
      v.subset_animation.reset();
    }
    // With an aux volume (VOI and fusion, as the server uploads one beside a packed
    // volume): the unanimated frame is still the plain volume's; the animated one fuses too.
    flow::ByteVolume ramp(s.dims);
    for (int k = 0; k < 48; ++k)
      for (int j = 0; j < 48; ++j)
        for (int i = 0; i < 48; ++i) ramp.at(i, j, k) = static_cast<std::uint8_t>(1 + (i + 2 * j + 3 * k) * 254 / 282);
    r_->upload_aux(plain, ramp);
    r_->upload_aux(packed, ramp);
    renderer::Lut red{};
    for (int i = 0; i < 256; ++i) red[i] = {255, 40, 40, static_cast<std::uint8_t>(i > 128 ? 40 : 0)};
    for (const RenderMethod m : {RenderMethod::kSlicing, RenderMethod::kRayCasting}) {
      SCOPED_TRACE(std::string(renderer::to_string(m)) + ", aux volume");
      v.method = m;
      v.subset_animation.reset();
      v.fusion_lut = red;
      v.aux_range = renderer::ViewState::AuxRange{0.1f, 0.9f};
      const renderer::Image fused = r_->render(packed, v);
      EXPECT_FALSE(r_->last_stats().read_packed);
      EXPECT_EQ(fused, r_->render(plain, v));
      v.subset_animation = colour_animation(v.lut);
      const renderer::Image animated = r_->render(packed, v);
      EXPECT_TRUE(r_->last_stats().read_packed);
      EXPECT_NE(animated, fused);
      v.fusion_lut.reset();
      EXPECT_NE(animated, r_->render(packed, v));  // the fusion shows in the animated frame
      v.aux_range.reset();
      v.subset_animation.reset();
    }
    // The packed texture gone, a frame without animation still draws from the copy alone.
    packed.texture.reset();
    v.method = RenderMethod::kRayCasting;
    EXPECT_EQ(r_->render(packed, v), r_->render(plain, v));
    v.method = RenderMethod::kSlicing;
    EXPECT_EQ(r_->render(packed, v), r_->render(plain, v));
  }
}
