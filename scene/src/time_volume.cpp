#include "vlic/scene/time_volume.h"

#include <meshoptimizer.h>
#include "vlic/scene/internal/vdb_transform.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace vlic::scene {

namespace {

struct Simplified {
  flow::TriMesh mesh;
  double error = 0.0;  // world units
  bool ok = false;     // simplification ran and kept the mesh watertight
};

// Halvings of a piece's bound tried after a result fails the watertight check. Where two time
// surfaces touch (a vertex stalled at a critical point, or held at the box), the volume
// pinches to zero thickness and a coarse collapse there folds it into a non-manifold
// edge; a finer bound keeps the pinch intact. 4 retries: down to 1/16 of the bound.
constexpr int kRetries = 4;

// meshoptimizer's run on one piece (triangles `indices`, a range of the mesh's) at `error`
// world units; `scale` is meshoptimizer's extent. Several pieces are each simplified with
// their border locked, so that they still meet along the same vertices: a closed time
// volume splits into its top, bottom and sides, whose shared rings stay put.
std::vector<unsigned int> simplify_piece(const unsigned int* indices, std::size_t count, const std::vector<float>& xyz,
                                         double error, double scale, bool lock_border, double& achieved) {
  std::vector<unsigned int> out(count);
  float rel_error = 0.0f;
  // Target 0 triangles: the error bound alone decides how far it goes. Collapses move no
  // vertex, so the result indexes the input's (double) positions.
  const std::size_t n = meshopt_simplify(
      out.data(), indices, count, xyz.data(), xyz.size() / 3, 3 * sizeof(float), 0, static_cast<float>(error / scale),
      lock_border ? static_cast<unsigned>(meshopt_SimplifyLockBorder) : 0u, &rel_error);
  out.resize(n);
  achieved = double(rel_error) * scale;
  return out;
}

// The pieces' triangles as one compact mesh (the used vertices in order of first use).
flow::TriMesh assemble(const flow::TriMesh& in, const std::vector<std::vector<unsigned int>>& pieces) {
  flow::TriMesh m;
  std::vector<std::uint32_t> remap(in.positions.size(), std::numeric_limits<std::uint32_t>::max());
  for (const auto& piece : pieces) {
    for (std::size_t i = 0; i + 2 < piece.size(); i += 3) {
      std::array<std::uint32_t, 3> t{};
      for (int c = 0; c < 3; ++c) {
        std::uint32_t& r = remap[piece[i + c]];
        if (r == std::numeric_limits<std::uint32_t>::max()) {
          r = static_cast<std::uint32_t>(m.positions.size());
          m.positions.push_back(in.positions[piece[i + c]]);
        }
        t[c] = r;
      }
      m.triangles.push_back(t);
    }
  }
  return m;
}

// Edges (as vertex pairs of the input) used by more than two triangles of all pieces.
std::vector<bool> pieces_with_crowded_edges(const std::vector<std::vector<unsigned int>>& pieces) {
  std::map<std::uint64_t, std::vector<std::size_t>> uses;  // edge -> pieces of its triangles
  for (std::size_t p = 0; p < pieces.size(); ++p) {
    const auto& piece = pieces[p];
    for (std::size_t i = 0; i + 2 < piece.size(); i += 3) {
      for (int c = 0; c < 3; ++c) {
        const std::uint64_t a = piece[i + c], b = piece[i + (c + 1) % 3];
        uses[std::min(a, b) << 32 | std::max(a, b)].push_back(p);
      }
    }
  }
  std::vector<bool> bad(pieces.size(), false);
  for (const auto& [edge, ps] : uses) {
    if (ps.size() > 2) {
      for (const std::size_t p : ps) bad[p] = true;
    }
  }
  return bad;
}

// Simplifies `in` to `error` world units, kept watertight: first as one piece (the
// coarsest result); where that folds the volume through itself, piece by piece
// (triangles [ends[i-1], ends[i])) with the borders between pieces locked, redoing with
// half its bound only a piece whose triangles crowd an edge, up to kRetries times; last,
// as one piece at bounds halved up to kRetries times.
Simplified simplify(const flow::TriMesh& in, double error, std::vector<std::size_t> ends = {}, int retries = kRetries) {
  Simplified out{in, 0.0, false};
  if (!(error > 0.0) || !std::isfinite(error) || in.triangles.empty()) return out;
  if (ends.empty() || ends.back() != in.triangles.size()) ends.push_back(in.triangles.size());
  if (ends.size() > 1) {
    Simplified whole = simplify(in, error, {}, 1);
    if (whole.ok) return whole;
  }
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
  const std::size_t n = ends.size();
  std::vector<std::vector<unsigned int>> pieces(n);
  std::vector<double> bound(n, error), achieved(n, 0.0);
  std::vector<bool> redo(n, true);
  for (int attempt = 0; attempt <= retries; ++attempt) {
    for (std::size_t p = 0; p < n; ++p) {
      if (!redo[p]) continue;
      const std::size_t begin = p ? ends[p - 1] : 0;
      pieces[p] =
          simplify_piece(indices.data() + 3 * begin, 3 * (ends[p] - begin), xyz, bound[p], scale, n > 1, achieved[p]);
    }
    flow::TriMesh m = assemble(in, pieces);
    if (flow::check_watertight(m).watertight) {
      out.mesh = std::move(m);
      out.error = *std::max_element(achieved.begin(), achieved.end());
      out.ok = true;
      return out;
    }
    // Only the pieces whose triangles crowd an edge are redone, with half their bound.
    redo = pieces_with_crowded_edges(pieces);
    if (std::none_of(redo.begin(), redo.end(), [](bool b) { return b; })) redo.assign(n, true);
    for (std::size_t p = 0; p < n; ++p) {
      if (redo[p]) bound[p] *= 0.5;
    }
  }
  // Last: the whole mesh again at finer bounds, before giving up on simplifying.
  if (n > 1) {
    for (int k = 1; k <= retries; ++k) {
      Simplified whole = simplify(in, std::ldexp(error, -k), {}, 0);
      if (whole.ok) return whole;
    }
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
  return clip_volume(t, first, width, diagonal, t.simplify);
}

ClipVolume clip_volume(const TimeData& t, int first, int width, double diagonal, double bound) {
  const int k = t.surfaces.steps();
  if (k < 1) throw SceneError("clip_volume: the time data has no surfaces");
  if (first < 0 || first >= k) {
    throw SceneError("clip_volume: first surface " + std::to_string(first) + " outside [0, " + std::to_string(k - 1) +
                     "]");
  }
  if (width < 1) throw SceneError("clip_volume: width " + std::to_string(width) + " must be >= 1");
  if (!(diagonal > 0.0) || !std::isfinite(diagonal))
    throw SceneError("clip_volume: the diagonal must be finite and > 0");
  if (!(bound >= 0.0) || !std::isfinite(bound))
    throw SceneError("clip_volume: the simplification bound must be finite and >= 0");
  const int last = static_cast<int>(std::min<long>(long(first) + width, k));
  ClipVolume c;
  const flow::TriMesh full = flow::closed_time_volume(t.surfaces, first, last);
  c.triangles_before = static_cast<long>(full.triangles.size());
  // closed_time_volume() lists the top's triangles, then the bottom's, then the sides'.
  const std::size_t n_top = t.surfaces.triangles[static_cast<std::size_t>(last)].size();
  Simplified s = simplify(full, bound * diagonal, {n_top, 2 * n_top, full.triangles.size()});
  c.mesh = std::move(s.mesh);
  c.error = s.error;
  c.simplified = s.ok;
  c.triangles_after = static_cast<long>(c.mesh.triangles.size());
  c.watertight = flow::check_watertight(c.mesh);
  return c;
}

ClipVolume box_clip_volume(const TimeData& t, int surface, const flow::Placement& placement, double diagonal) {
  const int k = t.surfaces.steps();
  if (k < 1) throw SceneError("box_clip_volume: the time data has no surfaces");
  if (surface < 0 || surface > k) {
    throw SceneError("box_clip_volume: surface " + std::to_string(surface) + " outside [0, " + std::to_string(k) + "]");
  }
  if (!(diagonal > 0.0) || !std::isfinite(diagonal))
    throw SceneError("box_clip_volume: the diagonal must be finite and > 0");
  const flow::Dims d = t.tau.dims();
  const double tk = surface * t.surfaces.dt, dt = t.surfaces.dt;
  // The seed's plane (a rectangle seed): its centroid and area-weighted normal.
  const bool plane = !t.surfaces.closed_seed && !t.surfaces.positions.empty() && !t.surfaces.triangles.empty();
  glm::dvec3 c(0.0), n(0.0);
  if (plane) {
    const auto& p0 = t.surfaces.positions[0];
    for (const auto& p : p0) c += p;
    c /= static_cast<double>(std::max<std::size_t>(1, p0.size()));
    for (const auto& tri : t.surfaces.triangles[0]) n += glm::cross(p0[tri[1]] - p0[tri[0]], p0[tri[2]] - p0[tri[0]]);
  }
  // A signed field, negative inside (OpenVDB's level-set convention): the arrival time's
  // distance from tk in steps, clamped to [-1, 1], so that the iso-surface at 0 lies where
  // tau = tk, interpolated; voxels never reached are -1 behind the seed, +1 elsewhere, and
  // the background beyond the box +1, which closes the region half a voxel beyond the last
  // voxel centres: on the box's faces.
  openvdb::initialize();
  auto grid = openvdb::FloatGrid::create(1.0f);
  grid->setTransform(internal::voxel_centre_transform(placement));
  auto acc = grid->getAccessor();
  bool any = false;
  for (int z = 0; z < d.z; ++z)
    for (int y = 0; y < d.y; ++y)
      for (int x = 0; x < d.x; ++x) {
        const float tau = t.tau.at(x, y, z);
        double g = 1.0;
        if (std::isfinite(tau)) {
          g = std::clamp((double(tau) - tk) / dt, -1.0, 1.0);
        } else if (plane) {
          const glm::dvec3 p = placement.origin + (glm::dvec3(x, y, z) + 0.5) * placement.spacing;
          g = glm::dot(p - c, n) < 0.0 ? -1.0 : 1.0;
        }
        // Exactly 0 would put the surface on the voxel centre, where two cells could meet
        // in a point: nudge it inside.
        if (g == 0.0) g = -1e-3;
        if (g < 0.0) any = true;
        if (g != 1.0) acc.setValue(openvdb::Coord(x, y, z), static_cast<float>(g));
      }
  ClipVolume cv;
  if (!any) {
    cv.watertight = flow::check_watertight(cv.mesh);
    return cv;
  }
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, tris, quads, 0.0, 0.0);
  flow::TriMesh full;
  full.positions.reserve(points.size());
  for (const auto& p : points) full.positions.emplace_back(p.x(), p.y(), p.z());
  full.triangles.reserve(tris.size() + 2 * quads.size());
  for (const auto& q : tris) full.triangles.push_back({q[0], q[1], q[2]});
  for (const auto& q : quads) {
    full.triangles.push_back({q[0], q[1], q[2]});
    full.triangles.push_back({q[0], q[2], q[3]});
  }
  // Outward, whatever OpenVDB's winding: a positive signed volume.
  if (flow::check_watertight(full).signed_volume < 0.0) {
    for (auto& tri : full.triangles) std::swap(tri[1], tri[2]);
  }
  cv.triangles_before = static_cast<long>(full.triangles.size());
  double achieved = 0.0;
  cv.mesh = simplify_closed(full, t.simplify * diagonal, &achieved);
  cv.error = achieved;
  cv.simplified = achieved > 0.0;
  cv.triangles_after = static_cast<long>(cv.mesh.triangles.size());
  cv.watertight = flow::check_watertight(cv.mesh);
  return cv;
}

}  // namespace vlic::scene
