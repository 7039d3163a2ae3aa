// Volumes of interest (paper §5, §8): masks applied to the vector field before LIC.
// A mask is a ByteVolume: 1 inside the volume of interest, 0 outside.
#pragma once

#include "vlic/flow/volume.h"

#include <optional>

namespace vlic::flow {

/// 1 where the speed |v| lies in [lo, hi], 0 elsewhere (and where v is not finite).
[[nodiscard]] ByteVolume speed_mask(const VectorVolume& field, double lo, double hi);

/// 1 where the scalar lies in [lo, hi], 0 elsewhere (and where it is not finite).
[[nodiscard]] ByteVolume range_mask(const ScalarVolume& scalar, double lo, double hi);

/// 1 where every component of v is finite and, when `undefined_value` is given, none
/// equals it (relative tolerance 1e-6: fill values such as GrADS' -2.56e33 survive
/// float conversion only approximately). Such vectors are set to zero in `field`, so no
/// giant or non-finite value reaches interpolation.
[[nodiscard]] ByteVolume defined_mask(VectorVolume& field, std::optional<double> undefined_value);

/// The planes k0 <= k < k1 of speed_mask and defined_mask (which also zeroes the undefined
/// vectors of those planes) into `out`, of the field's dims: for a bake by slabs.
void speed_mask_planes(const VectorVolume& field, double lo, double hi, int k0, int k1, ByteVolume& out);
void defined_mask_planes(VectorVolume& field, std::optional<double> undefined_value, int k0, int k1, ByteVolume& out);

/// Voxel-wise AND of two masks of equal size (throws std::invalid_argument otherwise).
[[nodiscard]] ByteVolume mask_and(const ByteVolume& a, const ByteVolume& b);

/// Number of voxels inside a mask.
[[nodiscard]] std::size_t mask_count(const ByteVolume& m);

}  // namespace vlic::flow
