// A headless OpenGL 4.5 core context through EGL: the device platform
// (EGL_EXT_platform_device) first, Mesa's surfaceless platform as the fallback.
#pragma once

#include "vlic/renderer/error.h"

#include <memory>
#include <string>

namespace vlic::renderer {

struct EglOptions {
  int device = -1;                // EGL device index to use (of the first 16); -1 tries each in turn
  bool allow_surfaceless = true;  // fall back to EGL_PLATFORM_SURFACELESS_MESA (only when device < 0)
};

/// EGL devices the device platform lists (0 without EGL_EXT_device_enumeration). Not every
/// one need make a context: on a machine without a GPU, Mesa lists its software device.
[[nodiscard]] int egl_device_count();

struct GlInfo {
  std::string platform;  // "device N" or "surfaceless"
  std::string vendor;
  std::string renderer;
  std::string version;
};

/// The EGL display and context; pinned (neither copyable nor movable), current on the
/// thread that created it. Destroying it makes EGL_NO_CONTEXT current first.
class EglContext {
 public:
  /// Throws RendererError with what each platform said when no context can be made.
  explicit EglContext(const EglOptions& opt = {});
  ~EglContext();
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  [[nodiscard]] const GlInfo& info() const { return info_; }
  /// Makes the context current on the calling thread (no surface).
  void make_current() const;

 private:
  void* display_ = nullptr;
  void* context_ = nullptr;
  GlInfo info_;
};

}  // namespace vlic::renderer
