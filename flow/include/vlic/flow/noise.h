// Input textures for LIC.
#pragma once

#include "vlic/flow/volume.h"

#include <cstdint>

namespace vlic::flow {

/// Uniform white noise in [0, 1), one independent value per voxel. Counter-based
/// (a hash of seed and voxel index), so the result depends only on `dims` and `seed`,
/// never on the thread count or evaluation order.
[[nodiscard]] ScalarVolume white_noise(Dims dims, std::uint64_t seed);

/// The hash behind white_noise(): a value in [0, 1) for (seed, index).
[[nodiscard]] float noise_value(std::uint64_t seed, std::uint64_t index);

}  // namespace vlic::flow
