#include "vlic/renderer/cpu_reference.h"

#include "vlic/renderer/classify.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <glm/geometric.hpp>
#include <glm/mat4x4.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace vlic::renderer {

namespace {

// Trilinear sample of the bytes at voxel coordinate v (voxel centres at integers),
// clamped to the edge voxels. With `masked`, only voxels > 0 (inside the volume of
// interest) take part: the value is renormalised by their weight, and a sample whose
// inside weight is below 1/2 is outside (returns -1), as the GL renderer does.
double sample(const flow::ByteVolume& vol, const glm::dvec3& v, bool masked) {
  const flow::Dims& d = vol.dims();
  const double fx = std::clamp(v.x, 0.0, d.x - 1.0), fy = std::clamp(v.y, 0.0, d.y - 1.0),
               fz = std::clamp(v.z, 0.0, d.z - 1.0);
  const int i0 = std::min(static_cast<int>(fx), d.x - 1), j0 = std::min(static_cast<int>(fy), d.y - 1),
            k0 = std::min(static_cast<int>(fz), d.z - 1);
  const int i1 = std::min(i0 + 1, d.x - 1), j1 = std::min(j0 + 1, d.y - 1), k1 = std::min(k0 + 1, d.z - 1);
  const double tx = fx - i0, ty = fy - j0, tz = fz - k0;
  double sum = 0.0, inside = 0.0;
  for (int c = 0; c < 8; ++c) {
    const int i = (c & 1) ? i1 : i0, j = (c & 2) ? j1 : j0, k = (c & 4) ? k1 : k0;
    const double w = ((c & 1) ? tx : 1 - tx) * ((c & 2) ? ty : 1 - ty) * ((c & 4) ? tz : 1 - tz);
    const double val = vol.at(i, j, k);
    sum += w * val;
    inside += val > 0 ? w : 0.0;
  }
  if (!masked) return sum;
  return inside < 0.5 ? -1.0 : sum / inside;
}

}  // namespace

ImageF render_reference(const flow::ByteVolume& vol, const flow::Placement& pl, const ViewState& view,
                        const RendererOptions& opt, const ReferenceOptions& ref, std::span<const ReferenceAux> aux) {
  check_view(view, opt);
  check_sample_range(view, pl, vol.dims());
  // The aux volumes of the range and of fusion (slots of `aux`, as GpuVolume::aux).
  auto slot = [&](int k, const char* what) -> const ReferenceAux& {
    if (k < 0 || static_cast<std::size_t>(k) >= aux.size() || !aux[static_cast<std::size_t>(k)].volume) {
      throw RendererError(std::string(what) + " needs aux volume " + std::to_string(k) + ", and none was given");
    }
    const ReferenceAux& a = aux[static_cast<std::size_t>(k)];
    if (!(a.volume->dims() == vol.dims())) throw RendererError("aux volume: its size differs from the volume's");
    return a;
  };
  const ReferenceAux* range_aux = view.aux_range ? &slot(view.aux_range->aux, "aux_range") : nullptr;
  const ReferenceAux* fusion_aux = view.fusion_lut ? &slot(view.fusion_aux, "fusion") : nullptr;
  const bool solid_clip = view.geometry_clip && view.geometry_clip->solid >= 0 &&
                          view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture;
  if (solid_clip && !ref.solid) throw RendererError("clip_geometry: texture clipping by a solid needs ref.solid");
  if (solid_clip && !(ref.solid->dims() == vol.dims())) {
    throw RendererError("clip solid: its size differs from the volume's");
  }
  const bool keep_inside = solid_clip && view.geometry_clip->keep_inside;
  if (!(ref.step_voxels > 0.0 && std::isfinite(ref.step_voxels))) {
    throw RendererError("reference step_voxels must be finite and positive");
  }
  const glm::dvec3 lo = pl.origin;
  const glm::dvec3 hi = lo + glm::dvec3(vol.dims().vec()) * pl.spacing;
  const double aspect = static_cast<double>(view.width) / view.height;
  const FrameMatrices m = frame_matrices(view.camera, aspect, lo, hi);
  const double voxel = std::min({pl.spacing.x, pl.spacing.y, pl.spacing.z});
  const double dt = voxel * ref.step_voxels;
  const ClassifiedLut clut = classified_lut(view.lut, view.lut_shift, ref.step_voxels);
  // Double copies of the table for the interpolation.
  std::array<glm::dvec4, 257> lut{};
  for (int i = 0; i < 256; ++i) lut[i] = glm::dvec4(clut[i]);
  lut[256] = lut[255];
  std::array<glm::dvec4, 257> flut{};
  if (view.fusion_lut) {
    const ClassifiedLut f = classified_lut(*view.fusion_lut, 0, ref.step_voxels);
    for (int i = 0; i < 256; ++i) flut[i] = glm::dvec4(f[i]);
    flut[256] = flut[255];
  }
  auto lookup = [](const std::array<glm::dvec4, 257>& t, double s) {
    const int e = std::clamp(static_cast<int>(s), 0, 255);
    return t[e] + (t[e + 1] - t[e]) * (s - e);
  };
  const glm::dvec3 forward = glm::normalize(view.camera.target - view.camera.eye);
  const glm::dvec3 bg(view.background);
  const bool masked = std::find(vol.values().begin(), vol.values().end(), std::uint8_t{0}) != vol.values().end();

  ImageF out;
  out.width = view.width;
  out.height = view.height;
  out.rgb.assign(static_cast<std::size_t>(view.width) * view.height, bg);
  tbb::parallel_for(tbb::blocked_range<int>(0, view.height), [&](const tbb::blocked_range<int>& rows) {
    for (int y = rows.begin(); y != rows.end(); ++y) {
      for (int x = 0; x < view.width; ++x) {
        // Pixel centre in normalised device coordinates; image rows run top to bottom.
        const double nx = (x + 0.5) / view.width * 2.0 - 1.0;
        const double ny = 1.0 - (y + 0.5) / view.height * 2.0;
        const CameraRay ray = camera_ray(view.camera, aspect, nx, ny);
        const glm::dvec3& dir = ray.dir;
        const RayInterval r = ray_interval(ray.origin, dir, lo, hi, forward, m.near_dist, view.clip_planes);
        if (r.empty()) continue;
        glm::dvec4 acc(0.0);
        for (double k = std::ceil(r.t0 / dt); k * dt < r.t1; k += 1.0) {
          const glm::dvec3 p = ray.origin + (k * dt) * dir;
          const glm::dvec3 v = (p - lo) / pl.spacing - 0.5;
          if (solid_clip && (sample(*ref.solid, v, false) >= 127.5) != keep_inside) continue;
          if (range_aux) {
            const double a = sample(*range_aux->volume, v, range_aux->zero_undefined);  // < 0: undefined
            if (a < 0.0 || a / 255.0 < view.aux_range->lo || a / 255.0 > view.aux_range->hi) continue;
          }
          const double s = sample(vol, v, masked);
          glm::dvec4 c(0.0);
          if (s >= 0.0) c = lookup(lut, s);  // s < 0: outside the volume of interest
          if (fusion_aux) {
            const double f = sample(*fusion_aux->volume, v, fusion_aux->zero_undefined);
            if (f >= 0.0) c += (1.0 - c.a) * lookup(flut, f);
          }
          acc += (1.0 - acc.a) * c;
        }
        out.rgb[static_cast<std::size_t>(y) * view.width + x] = glm::dvec3(acc) + (1.0 - acc.a) * bg;
      }
    }
  });
  return out;
}

Image to_image(const ImageF& f) {
  Image img;
  img.width = f.width;
  img.height = f.height;
  img.rgba.resize(f.rgb.size() * 4);
  for (std::size_t i = 0; i < f.rgb.size(); ++i) {
    for (int c = 0; c < 3; ++c) {
      img.rgba[4 * i + c] = static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(f.rgb[i][c], 0.0, 1.0)));
    }
    img.rgba[4 * i + 3] = 255;
  }
  return img;
}

ImageError compare(const Image& img, const ImageF& ref, double threshold) {
  if (img.width != ref.width || img.height != ref.height) {
    throw RendererError("compare: images differ in size");
  }
  ImageError e;
  double sum2 = 0.0;
  std::size_t over = 0;
  for (std::size_t i = 0; i < ref.rgb.size(); ++i) {
    double worst = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double d = std::abs(img.rgba[4 * i + c] / 255.0 - ref.rgb[i][c]);
      sum2 += d * d;
      worst = std::max(worst, d);
    }
    e.max_abs = std::max(e.max_abs, worst);
    over += worst > threshold;
  }
  const double n = std::max<double>(1.0, 3.0 * ref.rgb.size());
  e.rmse = std::sqrt(sum2 / n);
  e.psnr_db = e.rmse > 0.0 ? 20.0 * std::log10(1.0 / e.rmse) : std::numeric_limits<double>::infinity();
  e.frac_over = static_cast<double>(over) / std::max<std::size_t>(1, ref.rgb.size());
  return e;
}

}  // namespace vlic::renderer
