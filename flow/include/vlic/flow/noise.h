// Input textures for LIC.
#pragma once

#include "vlic/flow/volume.h"

#include <cstdint>

namespace vlic::flow {

/// Uniform white noise in [0, 1), one independent value per voxel. Counter-based
/// (a hash of seed and voxel index), so the result depends only on `dims` and `seed`,
/// never on the thread count or evaluation order.
[[nodiscard]] ScalarVolume white_noise(Dims dims, std::uint64_t seed);

/// Sparse noise after Interrante (paper ref. [15]): spots of radius `spot_radius` voxels
/// (a smooth bump, 1 at the centre falling to 0 at the radius) at random voxel centres, on
/// a background of 0. `density` is the expected number of spot centres per voxel, in
/// (0, 1]; `spot_radius` in [0.5, 16] (std::invalid_argument outside either range).
/// Counter-based like white_noise(), so independent of the thread count. Cost: (2 r + 1)^3
/// neighbours visited per voxel (r = ceil(spot_radius)), a hash for each within the radius.
[[nodiscard]] ScalarVolume sparse_noise(Dims dims, std::uint64_t seed, double density, double spot_radius);

/// Reduces `noise` in [0, 1] to `levels` equally spaced gray levels {0, 1/(levels-1), ..., 1}
/// (levels in [2, 256]): the input the colour-table animation of paper §6 needs, so that
/// the LIC survives its reduction to 8 - b bits (paper §8).
[[nodiscard]] ScalarVolume reduce_levels(const ScalarVolume& noise, int levels);

/// The planes k0 <= k < k1 of white_noise(out.dims(), seed), sparse_noise(out.dims(), ...)
/// and reduce_levels(noise, levels) (in place) into `out`: the same bits as the whole
/// volume's, for a bake by slabs. Throw std::invalid_argument as those do, and for planes
/// outside the volume.
void white_noise_planes(std::uint64_t seed, int k0, int k1, ScalarVolume& out);
void sparse_noise_planes(std::uint64_t seed, double density, double spot_radius, int k0, int k1, ScalarVolume& out);
void reduce_levels_planes(int levels, int k0, int k1, ScalarVolume& noise);

/// The hash behind white_noise(): a value in [0, 1) for (seed, index).
[[nodiscard]] float noise_value(std::uint64_t seed, std::uint64_t index);

}  // namespace vlic::flow
