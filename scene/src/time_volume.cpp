#include "vlic/scene/time_volume.h"

#include <meshoptimizer.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace vlic::scene {

namespace {

struct Simplified {
  flow::TriMesh mesh;
  double error = 0.0;  // world units
  bool ok = false;     // simplification ran and kept the mesh watertight
};

// Halvings of the bound tried after a result fails the watertight check. Where two time
// surfaces touch (a vertex stalled at a critical point, or held at the box), the volume
// pinches to zero thickness and a coarse collapse there folds it into a non-manifold
// edge; a finer bound keeps the pinch intact. 4 retries: down to 1/16 of the bound.
constexpr int kRetries = 4;

// One meshopt_simplify() run at `error` world units; `scale` is meshoptimizer's extent.
Simplified simplify_once(const flow::TriMesh& in, double error, const std::vector<float>& xyz,
                         const std::vector<unsigned int>& indices, double scale) {
  Simplified out{in, 0.0, false};
  const std::size_t nv = in.positions.size();
  // Target 0 triangles: the error bound alone decides how far it goes. Collapses move no
  // vertex, so the result indexes the input's (double) positions.
  std::vector<unsigned int> dst(indices.size());
  float rel_error = 0.0f;
  const std::size_t n =
      meshopt_simplify(dst.data(), indices.data(), indices.size(), xyz.data(), nv,
                       3 * sizeof(float), 0, static_cast<float>(error / scale), 0, &rel_error);
  flow::TriMesh m;
  // Compact: keep the used vertices in order of first use.
  std::vector<std::uint32_t> remap(nv, std::numeric_limits<std::uint32_t>::max());
  m.triangles.resize(n / 3);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t& r = remap[dst[i]];
    if (r == std::numeric_limits<std::uint32_t>::max()) {
      r = static_cast<std::uint32_t>(m.positions.size());
      m.positions.push_back(in.positions[dst[i]]);
    }
    m.triangles[i / 3][i % 3] = r;
  }
  if (!flow::check_watertight(m).watertight) return out;
  out.mesh = std::move(m);
  out.error = double(rel_error) * scale;
  out.ok = true;
  return out;
}

Simplified simplify(const flow::TriMesh& in, double error) {
  Simplified out{in, 0.0, false};
  if (!(error > 0.0) || !std::isfinite(error) || in.triangles.empty()) return out;
  const std::size_t nv = in.positions.size();
  std::vector<float> xyz(3 * nv);
  for (std::size_t v = 0; v < nv; ++v) {
    for (int a = 0; a < 3; ++a) xyz[3 * v + a] = static_cast<float>(in.positions[v][a]);
  }
  std::vector<unsigned int> indices;
  indices.reserve(3 * in.triangles.size());
  for (const auto& t : in.triangles) {
    for (const std::uint32_t i : t) {
      if (i >= nv) return out;  // not a mesh meshoptimizer may read
      indices.push_back(i);
    }
  }
  // meshoptimizer's error is relative to the mesh's extent; its scale converts.
  const double scale = meshopt_simplifyScale(xyz.data(), nv, 3 * sizeof(float));
  if (!(scale > 0.0)) return out;
  for (int attempt = 0; attempt <= kRetries; ++attempt) {
    Simplified r = simplify_once(in, std::ldexp(error, -attempt), xyz, indices, scale);
    if (r.ok) return r;
  }
  return out;
}

}  // namespace

flow::TriMesh simplify_closed(const flow::TriMesh& mesh, double error, double* achieved) {
  Simplified s = simplify(mesh, error);
  if (achieved) *achieved = s.error;
  return std::move(s.mesh);
}

ClipVolume clip_volume(const TimeData& t, int first, int width, double diagonal) {
  const int k = t.surfaces.steps();
  if (k < 1) throw SceneError("clip_volume: the time data has no surfaces");
  if (first < 0 || first >= k) {
    throw SceneError("clip_volume: first surface " + std::to_string(first) + " outside [0, " +
                     std::to_string(k - 1) + "]");
  }
  if (width < 1) throw SceneError("clip_volume: width " + std::to_string(width) + " must be >= 1");
  if (!(diagonal > 0.0) || !std::isfinite(diagonal))
    throw SceneError("clip_volume: the diagonal must be finite and > 0");
  const int last = static_cast<int>(std::min<long>(long(first) + width, k));
  ClipVolume c;
  const flow::TriMesh full = flow::closed_time_volume(t.surfaces, first, last);
  c.triangles_before = static_cast<long>(full.triangles.size());
  Simplified s = simplify(full, t.simplify * diagonal);
  c.mesh = std::move(s.mesh);
  c.error = s.error;
  c.simplified = s.ok;
  c.triangles_after = static_cast<long>(c.mesh.triangles.size());
  c.watertight = flow::check_watertight(c.mesh);
  return c;
}

}  // namespace vlic::scene
