// A bundle's manifest is parsed and checked from its text alone, before read_bundle opens
// any other file of the bundle (tests/fuzz/fuzz_manifest.cpp fuzzes the same function).
#include "vlic/scene/internal/manifest.h"

#include <gtest/gtest.h>

#include <string>

using namespace vlic;

namespace {

const std::string kManifest = R"({"format":"vlic-bundle","version":2,"scene":"tiny","bake_hash":"ab12",
  "dims":[4,3,2],"origin":[0,0,1],"spacing":[0.5,0.5,0.25],"quantize":{"lo":0.25,"hi":0.75},
  "grids":{"lic":{"file":"lic.vdb"},"voi":{"file":"lic.vdb"}},"timings":[{"stage":"lic","seconds":1.5}],
  "files":{"lic.vdb":{"bytes":123,"fnv1a64":"00ff"}}})";

// SceneError's message for `text`, or "" when it parses.
std::string manifest_error_of(const std::string& text) {
  try {
    (void)scene::internal::parse_manifest(text, "/b");
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

std::string with(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

}  // namespace

TEST(Manifest, ParsesFromText) {
  const auto m = scene::internal::parse_manifest(kManifest, "/b");
  EXPECT_EQ(m.scene_name, "tiny");
  EXPECT_EQ(m.hash, "ab12");
  EXPECT_EQ(m.dims, (flow::Dims{4, 3, 2}));
  EXPECT_DOUBLE_EQ(m.placement.spacing.z, 0.25);
  EXPECT_FLOAT_EQ(m.window.hi, 0.75f);
  ASSERT_EQ(m.timings.size(), 1u);
  EXPECT_EQ(m.timings[0].stage, "lic");
  EXPECT_TRUE(m.has_mask);
  EXPECT_EQ(m.lic_bytes, 123u);
  EXPECT_EQ(m.lic_digest, "00ff");
  EXPECT_FALSE(m.time);
}

TEST(Manifest, ErrorsAreThoseOfReadBundle) {
  EXPECT_EQ(manifest_error_of("{ broken").rfind("/b/manifest.json: not valid JSON: ", 0), 0u);
  EXPECT_EQ(manifest_error_of(with(kManifest, "[4,3,2]", "[100000,2,2]")), "/b: manifest.dims: out of range");
  EXPECT_EQ(manifest_error_of(with(kManifest, "\"hi\":0.75", "\"hi\":0.25")),
            "/b: manifest.quantize: need finite lo < hi");
  EXPECT_EQ(manifest_error_of(with(kManifest, "\"bytes\":123", "\"bytes\":\"123\""))
                .rfind("/b/manifest.json: malformed manifest: ", 0),
            0u);
  EXPECT_EQ(manifest_error_of("[]"),
            "/b/manifest.json: malformed manifest: "
            "[json.exception.type_error.306] cannot use value() with array");
}
