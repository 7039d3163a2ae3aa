// The CPU reference renderer: the same view state as the GL methods, ray cast in double
// precision with many samples per voxel. The test oracle of the GL renderer and the
// reference of docs/error-vs-runtime.md. No GL.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/view_state.h"

#include <span>
#include <vector>

namespace vlic::renderer {

struct ReferenceOptions {
  double step_voxels = 0.05;  // sample distance along each ray, smallest voxel sides, > 0
  // The clip solid of a view's texture clipping by a solid (GeometryClip::solid >= 0;
  // VolumeRenderer::upload_solid's bytes): samples whose trilinear value is on the
  // clipped side of 127.5 are left out, as the GL methods leave them. Not owned.
  const flow::ByteVolume* solid = nullptr;
};

/// An aux volume of the reference (VolumeRenderer::upload_aux's arguments): with
/// `zero_undefined` its byte 0 is undefined, interpolated like a masked volume.
struct ReferenceAux {
  const flow::ByteVolume* volume = nullptr;
  bool zero_undefined = false;
};

/// A float image, linear RGB in [0, 1], rows top to bottom.
struct ImageF {
  int width = 0;
  int height = 0;
  std::vector<glm::dvec3> rgb;
};

/// Renders `vol` (placed by `placement`) for `view` by front-to-back ray casting of every
/// pixel centre: trilinear sampling (clamped at the faces, like GL_CLAMP_TO_EDGE), then
/// classification by the view's table (shift, opacity correction to `step_voxels`,
/// premultiplied interpolation), clip planes and the near plane as in the GL methods,
/// and the background behind. Samples lie `step_voxels` smallest-voxel sides apart along
/// each ray's unit direction (at k * step from its origin), on and off the view axis, so
/// the table's opacity correction holds for every ray: the oracle for perspective slicing,
/// whose planar slices lie spacing / cos(theta) apart along a ray at angle theta from the
/// view axis (the GL slicer corrects for that per pixel). No early ray termination. The
/// method, slice spacing, colour-table animation and geometry clipping of `view` are
/// ignored (only checked, by check_view), but for texture clipping by a solid, which
/// needs `ref.solid`. `aux` holds the aux volumes by slot, as
/// GpuVolume::aux does: the view's aux range reads its slot, the fusion table its own.
/// Throws RendererError for an invalid view or a slot the view reads and `aux` lacks.
/// Multithreaded (TBB).
[[nodiscard]] ImageF render_reference(const flow::ByteVolume& vol, const flow::Placement& placement,
                                      const ViewState& view, const RendererOptions& opt = {},
                                      const ReferenceOptions& ref = {}, std::span<const ReferenceAux> aux = {});

/// Rounds to 8 bits per channel, alpha 255.
[[nodiscard]] Image to_image(const ImageF& img);

/// Differences of an 8-bit image against a float one of the same size, over RGB, in
/// units of full scale (255 = 1).
struct ImageError {
  double rmse = 0.0;
  double max_abs = 0.0;
  double psnr_db = 0.0;    // 20 log10(1 / rmse); infinity when equal
  double frac_over = 0.0;  // fraction of pixels whose largest channel error exceeds `threshold`
};
[[nodiscard]] ImageError compare(const Image& img, const ImageF& ref, double threshold = 8.0 / 255.0);

}  // namespace vlic::renderer
