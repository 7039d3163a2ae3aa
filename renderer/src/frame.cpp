#include "vlic/renderer/internal/frame.h"

#include "vlic/renderer/error.h"

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/matrix.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

namespace vlic::renderer {

bool finite3(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

namespace {
// |v| without overflow for components up to the largest double.
double safe_length(const glm::dvec3& v) {
  const double m = std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)});
  return m > 0.0 ? m * glm::length(v / m) : 0.0;
}

// v / |v|, or zero for a zero v, without overflow.
glm::dvec3 scaled_unit(const glm::dvec3& v) {
  const double m = std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)});
  return m > 0.0 ? glm::normalize(v / m) : glm::dvec3(0.0);
}
}  // namespace

void check_sample_range(const ViewState& view, const flow::Placement& pl, const flow::Dims& dims) {
  // Samples sit at k * step from the eye with k counted in float on the GPU: beyond 2^24
  // steps k + 1 == k. Refuse a camera that far (in steps) from the volume.
  const double voxel = std::min({pl.spacing.x, pl.spacing.y, pl.spacing.z});
  const glm::dvec3 centre = pl.origin + 0.5 * glm::dvec3(dims.vec()) * pl.spacing;
  const double steps = glm::length(view.camera.eye - centre) / (voxel * view.slice_spacing_voxels);
  if (!(steps < 1e7)) {
    throw RendererError("camera: the eye is " + std::to_string(steps) +
                        " sample steps from the volume, more than 1e7; move it closer or raise the spacing");
  }
}

void check_camera_for_volume(const ViewState& view, const flow::Placement& pl, const flow::Dims& dims) {
  const Camera& c = view.camera;
  const glm::dvec3 lo = pl.origin, hi = pl.origin + glm::dvec3(dims.vec()) * pl.spacing;
  const double diagonal = glm::length(hi - lo);
  auto fmt = [](double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  };
  // Ratios to the box, so that the limits hold in any world units. 1e6 keeps every
  // projected coordinate and depth well inside float's 24 bits of the GPU.
  const double distance = safe_length(c.eye - c.target);
  if (!(distance <= 1e6 * diagonal)) {
    throw RendererError("camera.eye: " + fmt(distance) + " from the target, more than 1e6 box diagonals (" +
                        fmt(1e6 * diagonal) + ")");
  }
  if (c.projection == Projection::kPerspective && !(c.fov_deg >= 1e-3)) {
    throw RendererError("camera.fov_deg: " + fmt(c.fov_deg) + " is below 0.001 degrees");
  }
  if (c.projection == Projection::kOrthographic &&
      !(c.ortho_height >= 1e-6 * diagonal && c.ortho_height <= 1e6 * diagonal)) {
    throw RendererError("camera.ortho_height: " + fmt(c.ortho_height) + " is outside [1e-6, 1e6] box diagonals [" +
                        fmt(1e-6 * diagonal) + ", " + fmt(1e6 * diagonal) + "]");
  }
  check_sample_range(view, pl, dims);
  const FrameMatrices m = frame_matrices(c, static_cast<double>(view.width) / view.height, lo, hi);
  const glm::dmat4 mvp = m.projection * m.view;
  const double det = glm::determinant(mvp);
  bool finite = std::isfinite(det) && det != 0.0;
  for (int i = 0; i < 4; ++i) finite = finite && std::isfinite(glm::length(mvp[i]));
  if (!finite) throw RendererError("camera: its projection of the volume is not finite and invertible");
}

void check_view(const ViewState& view, const RendererOptions& opt) {
  auto size = [&](int v, const char* name) {
    if (v < 1 || v > opt.max_image_size) {
      throw RendererError(std::string(name) + " is " + std::to_string(v) + ", must be in [1, " +
                          std::to_string(opt.max_image_size) + "]");
    }
  };
  size(view.width, "width");
  size(view.height, "height");
  const Camera& c = view.camera;
  if (!finite3(c.eye) || !finite3(c.target) || !finite3(c.up)) {
    throw RendererError("camera: eye, target and up must be finite");
  }
  if (!(c.fov_deg > 0.0 && c.fov_deg < 180.0)) throw RendererError("camera.fov_deg must be in (0, 180)");
  if (c.projection != Projection::kPerspective && c.projection != Projection::kOrthographic) {
    throw RendererError("camera.projection is unknown");
  }
  if (!(std::isfinite(c.ortho_height) && c.ortho_height > 0.0)) {
    throw RendererError("camera.ortho_height must be finite and positive");
  }
  // Scaled by the largest component first: far cameras (1e300) must not overflow the
  // length into infinity and pass for "up parallel".
  const glm::dvec3 f = scaled_unit(c.target - c.eye);
  if (!(glm::length(f) > 0.0)) throw RendererError("camera: eye and target coincide");
  if (!(glm::length(glm::cross(f, scaled_unit(c.up))) > 1e-9)) {
    throw RendererError("camera: up is parallel to the view direction or zero");
  }
  if (!(view.arrow_length_scale > 0.0 && view.arrow_length_scale <= 1.0)) {
    throw RendererError("arrow_length_scale is " + std::to_string(view.arrow_length_scale) + ", must be in (0, 1]");
  }
  if (!(view.slice_spacing_voxels >= 0.05f && view.slice_spacing_voxels <= 8.0f)) {
    throw RendererError("slice_spacing_voxels must be in [0.05, 8]");
  }
  if (view.method != RenderMethod::kSlicing && view.method != RenderMethod::kRayCasting) {
    throw RendererError("unknown render method");
  }
  if (view.clip_planes.size() > static_cast<std::size_t>(kMaxClipPlanes)) {
    throw RendererError("clip_planes: " + std::to_string(view.clip_planes.size()) + " planes, at most " +
                        std::to_string(kMaxClipPlanes));
  }
  for (std::size_t i = 0; i < view.clip_planes.size(); ++i) {
    const ClipPlane& p = view.clip_planes[i];
    const std::string at = "clip_planes[" + std::to_string(i) + "]";
    if (!finite3(p.normal) || !std::isfinite(p.offset)) throw RendererError(at + ": normal and offset must be finite");
    if (!(glm::length(p.normal) > 1e-12)) throw RendererError(at + ": normal is zero");
    // |normal| must stay finite (components beyond about 1e154 overflow it), or the
    // normalised plane would keep everything on the GPU.
    if (!std::isfinite(glm::length(p.normal)) || !std::isfinite(glm::dot(p.normal, p.normal))) {
      throw RendererError(at + ": normal is too large (its length overflows)");
    }
  }
  if (view.aux_range) {
    const auto& r = *view.aux_range;
    if (!(r.lo >= 0.0f && r.lo <= 1.0f && r.hi >= 0.0f && r.hi <= 1.0f)) {
      throw RendererError("aux_range: need lo and hi in [0, 1]");
    }
    if (r.aux < 0 || r.aux >= kMaxAuxVolumes) {
      throw RendererError("aux_range: aux slot " + std::to_string(r.aux) + " is outside [0, " +
                          std::to_string(kMaxAuxVolumes) + ")");
    }
  }
  if (view.fusion_lut && (view.fusion_aux < 0 || view.fusion_aux >= kMaxAuxVolumes)) {
    throw RendererError("fusion: aux slot " + std::to_string(view.fusion_aux) + " is outside [0, " +
                        std::to_string(kMaxAuxVolumes) + ")");
  }
  if (view.subset_animation) {
    const int bits = view.subset_animation->bits;
    if (bits < 1 || bits > 5) throw RendererError("animation: bits is " + std::to_string(bits) + ", must be in [1, 5]");
  }
  if (view.geometry_clip) {
    const auto& g = *view.geometry_clip;
    if (g.method != ViewState::GeometryClipMethod::kStencil && g.method != ViewState::GeometryClipMethod::kTexture) {
      throw RendererError("clip_geometry: unknown method");
    }
    if (g.solid < -1 || g.solid >= kMaxSolids) {
      throw RendererError("clip_geometry: solid " + std::to_string(g.solid) + " is outside [0, " +
                          std::to_string(kMaxSolids) + ")");
    }
    if (!std::isfinite(g.tau_lo) || !std::isfinite(g.tau_hi) || g.tau_lo > g.tau_hi) {
      throw RendererError("clip_geometry: the time window needs finite tau_lo <= tau_hi");
    }
  }
  const glm::vec3 b = view.background;
  if (!(b.r >= 0 && b.r <= 1 && b.g >= 0 && b.g <= 1 && b.b >= 0 && b.b <= 1)) {
    throw RendererError("background must be RGB in [0, 1]");
  }
}

FrameMatrices frame_matrices(const Camera& cam, double aspect, const glm::dvec3& lo, const glm::dvec3& hi) {
  const glm::dvec3 f = glm::normalize(cam.target - cam.eye);
  double dmin = INFINITY, dmax = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const glm::dvec3 c((i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z);
    const double t = glm::dot(f, c - cam.eye);
    dmin = std::min(dmin, t);
    dmax = std::max(dmax, t);
  }
  FrameMatrices m;
  m.far_dist = std::max(dmax * 1.01, 1e-6);
  // Near plane just in front of the box, or a small fraction of far when the eye is in
  // (or beside) it: a ratio of 1e-4 keeps depth precision ample for 24-bit depth.
  m.near_dist = std::max(dmin * 0.99, m.far_dist * 1e-4);
  m.view = glm::lookAt(cam.eye, cam.target, cam.up);
  if (cam.projection == Projection::kOrthographic) {
    const double hh = 0.5 * cam.ortho_height, hw = hh * aspect;
    m.projection = glm::ortho(-hw, hw, -hh, hh, m.near_dist, m.far_dist);
  } else {
    m.projection = glm::perspective(glm::radians(cam.fov_deg), aspect, m.near_dist, m.far_dist);
  }
  return m;
}

glm::ivec4 screen_rect(const FrameMatrices& m, const glm::dvec3& lo, const glm::dvec3& hi, int w, int h) {
  glm::dvec2 a(INFINITY), b(-INFINITY);
  for (int i = 0; i < 8; ++i) {
    const glm::dvec4 c =
        m.projection * m.view * glm::dvec4((i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z, 1.0);
    if (!(c.w > 1e-9)) return {0, 0, w, h};
    const glm::dvec2 ndc(c.x / c.w, c.y / c.w);
    a = glm::min(a, ndc);
    b = glm::max(b, ndc);
  }
  // Clamped in double before the conversion: a corner far off screen must not overflow int.
  auto px = [](double pixel, int n) { return static_cast<int>(std::clamp(pixel, 0.0, static_cast<double>(n))); };
  const int x0 = px(std::floor((a.x * 0.5 + 0.5) * w) - 1, w), y0 = px(std::floor((a.y * 0.5 + 0.5) * h) - 1, h);
  const int x1 = std::max(x0, px(std::ceil((b.x * 0.5 + 0.5) * w) + 1, w));
  const int y1 = std::max(y0, px(std::ceil((b.y * 0.5 + 0.5) * h) + 1, h));
  return {x0, y0, x1, y1};
}

bool reads_packed(const GpuVolume& vol, const ViewState& view) {
  const bool tau = view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture &&
                   view.geometry_clip->solid < 0;
  return vol.packed && (view.subset_animation || tau || !vol.unpacked);
}

}  // namespace vlic::renderer
