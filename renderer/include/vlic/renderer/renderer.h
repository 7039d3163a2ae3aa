// Direct volume rendering of an 8-bit volume by view-aligned 3D-texture slicing, blended
// back to front through a 256-entry RGBA lookup table (paper §3, §4), into an FBO.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/renderer/egl_context.h"
#include "vlic/renderer/gl_object.h"
#include "vlic/renderer/view_state.h"

#include <glm/mat4x4.hpp>

namespace vlic::renderer {

struct RendererOptions {
  int max_image_size = 4096;  // largest width or height, pixels, [1, 16384]
};

/// A volume uploaded as a 3D texture, with its placement.
struct GpuVolume {
  GlTexture texture{NoCreate};
  flow::Dims dims;
  flow::Placement placement;
};

/// The projection and view matrices of a frame; exposed so that tests can project the
/// bounding box the same way the renderer does.
struct FrameMatrices {
  glm::dmat4 view{1.0};
  glm::dmat4 projection{1.0};
  double near_dist = 0.0;
  double far_dist = 0.0;
};

/// Matrices for `cam` looking at the box [lo, hi] with the given aspect ratio: near and
/// far planes bracket the box (near clamped to a small fraction of far when the eye is
/// inside it). Throws RendererError for a degenerate camera.
[[nodiscard]] FrameMatrices frame_matrices(const Camera& cam, double aspect, const glm::dvec3& lo,
                                           const glm::dvec3& hi);

/// Owns the GL objects of rendering; every method runs on the thread where `ctx` is
/// current. Pinned: the context outlives it.
class SliceRenderer {
 public:
  explicit SliceRenderer(const EglContext& ctx, const RendererOptions& opt = {});
  ~SliceRenderer();
  SliceRenderer(const SliceRenderer&) = delete;
  SliceRenderer& operator=(const SliceRenderer&) = delete;

  /// Uploads `vol` as an R8 3D texture with trilinear filtering.
  [[nodiscard]] GpuVolume upload(const flow::ByteVolume& vol, const flow::Placement& placement);

  /// Renders one frame. Throws RendererError for an invalid view (size out of range,
  /// degenerate camera) before touching GL.
  [[nodiscard]] Image render(const GpuVolume& vol, const ViewState& view);

  [[nodiscard]] const RendererOptions& options() const { return opt_; }

 private:
  void ensure_target(int width, int height);

  RendererOptions opt_;
  GlProgram program_{NoCreate};
  GlVertexArray vao_{NoCreate};
  GlBuffer vbo_{NoCreate};
  GlTexture lut_{NoCreate};
  GlFramebuffer fbo_{NoCreate};
  GlRenderbuffer color_{NoCreate};
  int target_w_ = 0;
  int target_h_ = 0;
  std::size_t vbo_capacity_ = 0;
};

/// Throws RendererError naming the field when `view` cannot be rendered.
void check_view(const ViewState& view, const RendererOptions& opt);

}  // namespace vlic::renderer
