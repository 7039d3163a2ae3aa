// Clip solids by texture (paper §7, beside stencil clipping): a closed mesh turned into a
// volume whose trilinear samples tell inside from outside to a fraction of a voxel.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"

#include <cstddef>

namespace vlic::flow {

/// How far the signed distance of solid_volume() reaches on each side, voxels.
inline constexpr double kSolidBandVoxels = 2.0;
/// solid_volume()'s bounds on its work, checked before the distances are computed: the
/// triangles listed per brick of 8^3 voxels in all (4 bytes each), and the distances
/// evaluated (a few seconds on two cores at the limit).
inline constexpr std::size_t kSolidMaxEntries = std::size_t{64} << 20;
inline constexpr double kSolidMaxDistances = 1e9;

/// The solid of a closed mesh on a grid: byte round(255 * clamp(1/2 + s / (2 band), 0, 1)),
/// s the signed distance from the voxel centre to the mesh in voxels of the grid (each
/// axis in its own spacing), positive inside (voxelize_closed's parity decides the side).
/// A trilinear sample is then at least 1/2 (127.5 of 255) inside and below outside, with
/// the surface where the interpolated distance crosses 0: within a few hundredths of a
/// voxel of the mesh where it is smooth on the scale of a voxel. Beyond `band` voxels
/// the bytes are 255 inside and 0 outside. Throws std::invalid_argument as
/// voxelize_closed does, for a band outside [0.5, 16], and for a mesh beyond the work
/// bounds above. Multithreaded (TBB).
[[nodiscard]] ByteVolume solid_volume(const TriMesh& closed, Dims dims, const Placement& placement,
                                      double band = kSolidBandVoxels);

/// The distance from `p` to triangle (a, b, c) (any units; a degenerate triangle is its
/// segments).
[[nodiscard]] double point_triangle_distance(const glm::dvec3& p, const glm::dvec3& a, const glm::dvec3& b,
                                             const glm::dvec3& c);

}  // namespace vlic::flow
