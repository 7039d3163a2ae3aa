// Test main of the `gl` label: exits 77 (skipped) where no EGL display exists at all.
#include "vlic/renderer/egl_context.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <memory>

namespace vlic::test {
renderer::EglContext* g_context = nullptr;  // made by main(), used by the tests
}

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  // Listing the cases (ctest's discovery) needs no display.
  if (GTEST_FLAG_GET(list_tests)) return RUN_ALL_TESTS();
  std::unique_ptr<vlic::renderer::EglContext> ctx;
  try {
    ctx = std::make_unique<vlic::renderer::EglContext>();
  } catch (const vlic::renderer::RendererError& e) {
    std::fprintf(stderr, "skipping gl tests: %s\n", e.what());
    return 77;
  }
  const auto& info = ctx->info();
  std::fprintf(stderr, "GL: %s | %s | %s (EGL %s)\n", info.vendor.c_str(), info.renderer.c_str(), info.version.c_str(),
               info.platform.c_str());
  vlic::test::g_context = ctx.get();
  const int rc = RUN_ALL_TESTS();
  vlic::test::g_context = nullptr;
  return rc;
}
