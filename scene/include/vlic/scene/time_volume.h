// Closed time volumes ready for clipping (paper §7): closed_time_volume() of the baked
// time surfaces, reduced with meshoptimizer's simplifier to a stated geometric error
// while staying watertight (paper: "it is vital to decrease the number of triangles").
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/scene/bundle.h"

namespace vlic::scene {

struct ClipVolume {
  // Closed, world units; outward (clip_volume: where the seed's normal points downstream,
  // else inside out, as closed_time_volume() makes it).
  flow::TriMesh mesh;
  long triangles_before = 0;  // of closed_time_volume()
  long triangles_after = 0;   // after simplification
  double error = 0.0;         // the simplifier's own error bound, world units
  bool simplified = false;    // false: error bound 0, or no watertight result (see simplify_closed): the full mesh
  flow::WatertightReport watertight;  // of `mesh`
};

/// The closed volume between surfaces `first` and `first + width` of `t` (clamped to the
/// last surface), simplified to `t.simplify` times `diagonal` (the scene box's diagonal,
/// world units). Throws SceneError for first or width out of range.
[[nodiscard]] ClipVolume clip_volume(const TimeData& t, int first, int width, double diagonal);

/// As above, simplified to `bound` times `diagonal` in place of `t.simplify` (0: the full
/// mesh). Throws SceneError also for a negative or non-finite `bound`.
[[nodiscard]] ClipVolume clip_volume(const TimeData& t, int first, int width, double diagonal, double bound);

/// The part of the box behind time surface `surface` of `t` (0: the seed, up to the last),
/// closed by the box's faces (paper §7, Fig. 8: time surfaces joined with the bounding
/// box): every voxel the seed surface has swept by then (arrival time <= surface * dt),
/// and, for a rectangle seed, every voxel it never reaches on the seed's back side (the
/// side its normal points away from: upstream). Meshed from the arrival time itself with
/// OpenVDB (its iso-surface tau = surface * dt is the time surface, Eulerian), the box's
/// faces where the region meets them, then simplified as clip_volume() does. `placement`
/// places `t.tau`'s voxels. Where tau is known on both sides the surface is where the
/// trilinear tau crosses surface * dt; next to the seed (no tau behind it) and at the
/// last surface (tau is traced no further) it lies within a voxel of it. Throws SceneError
/// for a surface out of range. The mesh is empty when the region is.
[[nodiscard]] ClipVolume box_clip_volume(const TimeData& t, int surface, const flow::Placement& placement,
                                         double diagonal);

/// Simplifies a closed mesh to at most `error` world units of deviation (meshoptimizer),
/// dropping unused vertices. Where the result is not watertight it retries with the bound
/// halved, up to four times; returns the input unchanged when none is watertight or for
/// error <= 0. `achieved`: the simplifier's own error of the result, world units (0 then).
[[nodiscard]] flow::TriMesh simplify_closed(const flow::TriMesh& mesh, double error, double* achieved = nullptr);

}  // namespace vlic::scene
