// Golden images: frames of a fixed synthetic volume under fixed views, compared with the
// PNGs in tests/golden/ by a per-pixel threshold, an allowed failing fraction and a hard
// maximum. On failure the actual, reference and difference images are written to
// <build>/golden-out/. VLIC_UPDATE_GOLDEN=1 rewrites the references instead (review them!).
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>

namespace vlic::test {
extern renderer::EglContext* g_context;
}

using namespace vlic;
namespace fs = std::filesystem;

namespace {

// A volume with structure on several scales, a region of value 0 (outside a VOI) and a
// non-cubic shape: independent of the LIC, so the goldens test the renderer alone.
flow::ByteVolume synthetic() {
  flow::ByteVolume v(flow::Dims{48, 40, 44});
  const flow::Dims d = v.dims();
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = (i + 0.5) / d.x, y = (j + 0.5) / d.y, z = (k + 0.5) / d.z;
        const double r2 = (x - 0.5) * (x - 0.5) + (y - 0.5) * (y - 0.5) + (z - 0.5) * (z - 0.5);
        if (r2 > 0.26) continue;  // corners stay 0
        const double s = 0.5 + 0.3 * std::sin(9.0 * x + 4.0 * y) * std::cos(7.0 * z) + 0.2 * std::sin(23.0 * y * z);
        v.at(i, j, k) = static_cast<std::uint8_t>(1 + std::lround(254.0 * std::clamp(s, 0.0, 1.0)));
      }
  return v;
}

struct Tolerance {
  int pixel = 6;           // a pixel fails when a channel differs by more than this (of 255)
  double fraction = 0.01;  // allowed fraction of failing pixels
  int hard_max = 64;       // no channel may differ by more than this
};

bool read_png(const fs::path& p, renderer::Image& img) {
  auto in = OIIO::ImageInput::open(p.string());
  if (!in) return false;
  img.width = in->spec().width;
  img.height = in->spec().height;
  img.rgba.assign(std::size_t(img.width) * img.height * 4, 255);
  std::vector<std::uint8_t> buf(std::size_t(img.width) * img.height * in->spec().nchannels);
  if (!in->read_image(0, 0, 0, -1, OIIO::TypeDesc::UINT8, buf.data())) return false;
  const int nc = in->spec().nchannels;
  for (std::size_t i = 0; i < std::size_t(img.width) * img.height; ++i)
    for (int c = 0; c < std::min(nc, 4); ++c) img.rgba[4 * i + c] = buf[nc * i + c];
  return true;
}

void write_png(const fs::path& p, const renderer::Image& img) {
  fs::create_directories(p.parent_path());
  auto out = OIIO::ImageOutput::create(p.string());
  ASSERT_TRUE(out) << p;
  const OIIO::ImageSpec spec(img.width, img.height, 4, OIIO::TypeDesc::UINT8);
  ASSERT_TRUE(out->open(p.string(), spec)) << p;
  ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, img.rgba.data()));
  out->close();
}

void expect_golden(const std::string& name, const renderer::Image& actual, const Tolerance& tol = {}) {
  const fs::path ref_path = fs::path(VLIC_GOLDEN_DIR) / (name + ".png");
  const char* update = std::getenv("VLIC_UPDATE_GOLDEN");
  if (update && std::string(update) == "1") {
    write_png(ref_path, actual);
    return;
  }
  const fs::path out_dir = fs::path(VLIC_GOLDEN_OUT);
  renderer::Image ref;
  if (!read_png(ref_path, ref)) {
    write_png(out_dir / (name + ".actual.png"), actual);
    FAIL() << "no golden image " << ref_path << " (run with VLIC_UPDATE_GOLDEN=1 to create it); actual written to "
           << out_dir;
  }
  ASSERT_EQ(ref.width, actual.width);
  ASSERT_EQ(ref.height, actual.height);
  renderer::Image diff = actual;
  long failing = 0;
  int worst = 0;
  for (std::size_t i = 0; i < actual.rgba.size(); i += 4) {
    int m = 0;
    for (int c = 0; c < 3; ++c) m = std::max(m, std::abs(int(actual.rgba[i + c]) - int(ref.rgba[i + c])));
    worst = std::max(worst, m);
    failing += m > tol.pixel;
    // Difference image: black where equal, red ramp by the largest channel difference.
    diff.rgba[i] = static_cast<std::uint8_t>(std::min(255, m * 8));
    diff.rgba[i + 1] = diff.rgba[i + 2] = 0;
    diff.rgba[i + 3] = 255;
  }
  const double frac = double(failing) / (actual.rgba.size() / 4);
  const bool ok = frac <= tol.fraction && worst <= tol.hard_max;
  if (!ok) {
    write_png(out_dir / (name + ".actual.png"), actual);
    write_png(out_dir / (name + ".reference.png"), ref);
    write_png(out_dir / (name + ".diff.png"), diff);
  }
  EXPECT_TRUE(ok) << name << ": " << failing << " pixels (" << 100 * frac << "%) off by more than " << tol.pixel
                  << ", largest difference " << worst << "; images in " << out_dir;
}

class Golden : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NE(test::g_context, nullptr);
    r_ = std::make_unique<renderer::VolumeRenderer>(*test::g_context);
    vol_ = r_->upload(volume_, placement_);
    view_.width = 160;
    view_.height = 120;
    view_.camera.eye = {2.0, 1.4, 2.4};
  }
  std::vector<std::uint64_t> histogram() const {
    std::vector<std::uint64_t> h(256, 0);
    for (auto b : volume_.values()) ++h[b];
    return h;
  }
  flow::ByteVolume volume_ = synthetic();
  flow::Placement placement_{glm::dvec3(0.0), glm::dvec3(1.0 / 48)};
  std::unique_ptr<renderer::VolumeRenderer> r_;
  renderer::GpuVolume vol_;
  renderer::ViewState view_;
};

}  // namespace

TEST_F(Golden, SlicingDefaultTable) {
  view_.method = renderer::RenderMethod::kSlicing;
  expect_golden("slicing-default", r_->render(vol_, view_));
}

TEST_F(Golden, RayCastingSemiTransparentPreset) {
  view_.method = renderer::RenderMethod::kRayCasting;
  view_.lut = renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, histogram()));
  expect_golden("raycast-semi-transparent", r_->render(vol_, view_));
}

TEST_F(Golden, SlicingOpaquePresetWithClipPlanes) {
  view_.method = renderer::RenderMethod::kSlicing;
  view_.lut = renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kOpaque, histogram()));
  view_.clip_planes = {{{-1, 0, 0}, -0.55}, {{0, 1, 1}, 0.7}};
  view_.slice_spacing_voxels = 0.5f;
  expect_golden("slicing-opaque-clipped", r_->render(vol_, view_));
}

TEST_F(Golden, RayCastingOrthographicShiftedTable) {
  view_.method = renderer::RenderMethod::kRayCasting;
  view_.camera.projection = renderer::Projection::kOrthographic;
  view_.camera.ortho_height = 1.5;
  view_.lut_shift = 85;
  view_.background = {0.3f, 0.3f, 0.35f};
  expect_golden("raycast-ortho-shifted", r_->render(vol_, view_));
}
