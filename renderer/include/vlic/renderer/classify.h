// Classification shared by the GL renderer and the CPU reference: the opacity-corrected,
// premultiplied table a sample is looked up in, the ray interval of a pixel, and the
// min/max bricks of empty-space skipping. Pure CPU.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/renderer/view_state.h"

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <array>
#include <cstdint>
#include <vector>

namespace vlic::renderer {

/// The table a sample is classified with: entries of `lut` after the shift, alpha
/// corrected from one voxel length to `spacing_voxels` (alpha' = 1 - (1 - alpha)^spacing)
/// and colour premultiplied by alpha'. Float, because at fine spacings alpha' is small
/// and 8 bits would leave a handful of levels. A sample of intensity s in [0, 255] takes
/// the linear interpolation of entries floor(s) and floor(s) + 1 (premultiplied colours
/// blend correctly); with TableFetch::kTexel the GL renderer takes entry round(s) instead.
using ClassifiedLut = std::array<glm::vec4, 256>;
[[nodiscard]] ClassifiedLut classified_lut(const Lut& lut, int shift, double spacing_voxels);

/// For empty-space skipping under a colour-table animation (ViewState::SubsetAnimation):
/// entry v is visible when the base table or any segment of the animation table can give
/// a sample of LIC value v (or between v and v + 1) some opacity. Conservative, so that
/// skipping stays exact.
[[nodiscard]] ClassifiedLut animation_occupancy_lut(const ClassifiedLut& base, const ClassifiedLut& anim, int bits);

/// The part of the ray eye + t * dir (dir unit length) inside the box [lo, hi], in front
/// of the near plane (depth along `forward` at least `near_dist`) and on the kept side of
/// every clip plane: [t0, t1]; empty when t1 <= t0.
struct RayInterval {
  double t0 = 0.0;
  double t1 = -1.0;
  [[nodiscard]] bool empty() const { return !(t1 > t0); }
};
[[nodiscard]] RayInterval ray_interval(const glm::dvec3& eye, const glm::dvec3& dir, const glm::dvec3& lo,
                                       const glm::dvec3& hi, const glm::dvec3& forward, double near_dist,
                                       const std::vector<ClipPlane>& planes);

/// Min and max of the 8-bit volume over bricks of `brick` voxels, each widened by one
/// voxel on every side (trilinear samples inside a brick read its neighbours' voxels).
struct BrickGrid {
  int brick = 8;
  flow::Dims dims;                     // bricks per axis
  std::vector<std::uint8_t> min, max;  // per brick, x fastest
};
[[nodiscard]] BrickGrid make_brick_grid(const flow::ByteVolume& vol, int brick = 8);

/// Arrival times quantised for bricks: 254 * tau / tau_max rounded down for tau in
/// [0, tau_max], 255 where tau is outside it (not reached, NaN).
[[nodiscard]] flow::ByteVolume arrival_bytes(const flow::ScalarVolume& tau, double tau_max);

/// Bricks that clipping by the arrival-time window [lo, hi] (fractions of tau_max) leaves
/// something in: for keep_inside, a brick whose arrival times can fall in the window; for
/// keep outside, every brick but those whose voxels all lie well inside it. Conservative
/// (the one-voxel apron and the quantisation widen every range), so skipping stays exact.
[[nodiscard]] std::vector<std::uint8_t> arrival_occupancy(const BrickGrid& arrival, double lo, double hi,
                                                          bool keep_inside);

/// Which bricks clipping by a solid (flow::solid_volume's bytes, inside from 127.5) leaves
/// anything in: a brick whose bytes (with its apron) all lie on the clipped side, with one
/// byte of margin for the GPU's filtering, holds nothing.
[[nodiscard]] std::vector<std::uint8_t> solid_occupancy(const BrickGrid& solid, bool keep_inside);

/// 1 for each brick that some value in its [min, max] range makes visible under `lut`
/// (classified alpha above zero), 0 for bricks that contribute nothing and may be skipped.
[[nodiscard]] std::vector<std::uint8_t> brick_occupancy(const BrickGrid& grid, const ClassifiedLut& lut);

/// The same with the aux volumes' bricks (same grid): a brick is occupied when the LIC or
/// the fusion table over `fusion_aux` (when both are given) leaves something visible, and
/// the aux range over `range_aux` (when both are given, normalised to [0, 1]) overlaps the
/// brick's [min, max] there. The two aux volumes may be one.
[[nodiscard]] std::vector<std::uint8_t> brick_occupancy(const BrickGrid& grid, const ClassifiedLut& lut,
                                                        const BrickGrid* range_aux, const ViewState::AuxRange* range,
                                                        const BrickGrid* fusion_aux, const ClassifiedLut* fusion);

/// The voxel-index box [lo, hi) (in voxels, clamped to the volume) covering every
/// occupied brick; lo == hi on every axis when none is occupied.
struct VoxelBox {
  glm::ivec3 lo{0};
  glm::ivec3 hi{0};
  [[nodiscard]] bool empty() const { return !(hi.x > lo.x && hi.y > lo.y && hi.z > lo.z); }
};
[[nodiscard]] VoxelBox occupied_box(const BrickGrid& grid, const std::vector<std::uint8_t>& occupancy,
                                    const flow::Dims& volume_dims);

}  // namespace vlic::renderer
