// The arrow plot of paper §5, Fig. 14: arrows at the integer grid positions found by 3D
// scan conversion of a plane, each showing its voxel's own vector (no interpolation),
// coloured by speed, their length animated by a phase. Pure CPU; no GL: this builds the
// triangle mesh the GL renderer draws.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/renderer/error.h"
#include "vlic/renderer/mesh.h"

#include <glm/vec3.hpp>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace vlic::renderer {

/// Where the arrows go and how they look. Lengths are in voxels: multiples of the
/// smallest voxel side. `phase` is what the client animates, linearly, over [0, 1].
struct ArrowPlane {
  glm::dvec3 point{0.5};             // a world point on the plane, world units, finite
  glm::dvec3 normal{0.0, 0.0, 1.0};  // world, finite, not zero; need not be unit length
  int stride = 4;                    // an arrow every stride-th index per in-plane axis, [1, 64]
  double min_length = 1.0;           // arrow length at phase 0, voxels, (0, 64]
  double max_length = 4.0;           // arrow length at phase 1, voxels, [min_length, 64]
  double phase = 1.0;                // length = min + (max - min) * phase, [0, 1]
  double speed_max = 0.0;            // speed drawn red, field units, >= 0; 0: the plane's fastest
  friend bool operator==(const ArrowPlane&, const ArrowPlane&) = default;
};

/// The arrows' length at `p`'s phase, voxels: min_length + (max_length - min_length) * phase.
[[nodiscard]] double arrow_length(const ArrowPlane& p);

/// `p` at phase 1, its arrows max_length long: the plane of the one mesh that draws `p` at
/// any phase, scaled by arrow_length(p) / max_length (ViewState::arrow_length_scale), so
/// that a phase change builds nothing.
[[nodiscard]] ArrowPlane at_full_length(ArrowPlane p);

/// Throws RendererError naming the offending field ("arrow plane: stride ...") when `p` is
/// not valid: a number not finite or outside its range, a zero normal.
void check_arrow_plane(const ArrowPlane& p);

/// One vertex of the arrow mesh: 36 bytes, no padding (the GL side may upload it as is).
using ArrowVertex = MeshVertex;  // see mesh.h

/// Indexed triangles (three indices each, counter-clockwise seen from outside), vertices
/// deduplicated and both buffers ordered for the GPU's vertex cache and fetch.
struct ArrowMesh {
  std::vector<ArrowVertex> vertices;
  std::vector<std::uint32_t> indices;
  /// Per vertex, the start of its arrow. Every arrow's geometry is proportional to its
  /// length and anchored at its start, so anchor + s (position - anchor) is the arrow of s
  /// times the length: the length animation (ViewState::arrow_length_scale) scales the
  /// arrows in the vertex shader without building the mesh again.
  std::vector<glm::vec3> anchors;
  int arrows = 0;  // how many arrows the mesh holds
  friend bool operator==(const ArrowMesh&, const ArrowMesh&) = default;
};

/// The plane's grid positions by 3D scan conversion, as voxel indices. The dominant axis
/// `a` is the one where |normal * spacing| is largest (the plane's normal in voxel
/// coordinates, so the plane is at most 45 degrees from the other two axes there; with
/// cubic voxels it is the largest |normal| component; ties go to x, then y). For every
/// stride-th index u, v of the other two axes (u the lower-numbered one; 0, stride,
/// 2 stride, ...: the pattern is anchored at index 0), the plane equation is solved for
/// the voxel coordinate along `a` (voxel k's centre is at coordinate k) and rounded to
/// the nearest index, halves upwards; the position is kept when inside the volume. One
/// position per (u, v) column at most, each within half a voxel of the plane along `a`;
/// ordered with v outer and u inner. A plane that misses the volume gives none. Throws
/// RendererError for an invalid plane (check_arrow_plane), non-positive or non-finite
/// spacing, a non-finite origin or dims outside [1, flow::kMaxAxisVoxels].
[[nodiscard]] std::vector<glm::ivec3> scan_convert_plane(const flow::Dims& dims, const flow::Placement& placement,
                                                         const ArrowPlane& plane);

/// Default for build_arrows' `max_arrows`.
inline constexpr std::size_t kDefaultMaxArrows = 1'000'000;

/// Geometry of one arrow, as fractions of its length.
inline constexpr int kArrowSides = 6;              // shaft and head are 6-sided
inline constexpr double kArrowShaftRadius = 0.08;  // prism from the start to the head
inline constexpr double kArrowHeadLength = 0.3;    // cone ending at the tip
inline constexpr double kArrowHeadRadius = 0.2;
/// Vertices and triangles of one arrow after deduplication: shaft cap 6 + shaft side 12
/// + head base 6 + head side 12 (6 base, 6 apex: one per face); 4 + 12 + 4 + 6 triangles.
inline constexpr int kArrowVertices = 36;
inline constexpr int kArrowTriangles = 26;

/// The colour map of the arrows: blue-white-red, piecewise linear in linear RGB over
/// t = speed / speed_max clamped to [0, 1]: t = 0 blue (0, 0, 1), t = 0.5 white (1, 1, 1),
/// t = 1 red (1, 0, 0). A non-finite t gives blue.
[[nodiscard]] glm::vec3 arrow_color(double t);

/// One arrow for each scan-converted position (scan_convert_plane) whose voxel vector is
/// finite and non-zero and, when `mask` is given, whose mask value is not 0 (outside the
/// volume of interest). An arrow starts at the voxel centre and points along the voxel's
/// own world vector, without interpolation; its length is
/// (min_length + (max_length - min_length) * phase) times the smallest voxel side, for
/// every arrow alike (speed is shown by colour only: arrow_color of speed / speed_max,
/// speed being the vector's length). Shaft: a 6-sided prism of radius 0.08 length up to
/// the head; head: a 6-sided cone, 0.3 length long, radius 0.2 length, its apex the tip
/// start + length * unit(vector); both closed at the back. Smooth normals on the sides,
/// flat ones on the caps. Deduplicated and ordered with meshoptimizer; never holds a NaN.
/// Counts the arrows first and throws RendererError, before allocating anything, when
/// more than `max_arrows` would be made (or more vertices than 32-bit indices reach);
/// also for an invalid plane or placement (as scan_convert_plane, and a box too large for
/// floats), an empty field, or a mask whose dims differ from the field's.
[[nodiscard]] ArrowMesh build_arrows(const flow::VectorVolume& field, const flow::Placement& placement,
                                     const ArrowPlane& plane, const flow::ByteVolume* mask = nullptr,
                                     std::size_t max_arrows = kDefaultMaxArrows);

}  // namespace vlic::renderer
