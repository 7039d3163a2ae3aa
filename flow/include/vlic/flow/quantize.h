// Quantisation of float volumes to 8 bits, and intensity histograms.
#pragma once

#include "vlic/flow/volume.h"

#include <array>
#include <cstdint>

namespace vlic::flow {

/// The contrast window mapped onto [1, 255]: values <= lo become 1, >= hi become 255,
/// linear in between (rounded to nearest). hi > lo. The 8-bit value 0 is reserved for
/// "outside the volume of interest".
struct QuantizeWindow {
  float lo = 0.0f;
  float hi = 1.0f;
  friend bool operator==(const QuantizeWindow&, const QuantizeWindow&) = default;
};

/// The documented default window of a LIC volume: mean +- k_sigma standard deviations
/// of its finite values (k_sigma = 2.5 keeps about 99% of a Gaussian unclipped while
/// stretching the narrow distribution that box filtering of white noise leaves). A
/// constant volume gets a window of width 1 centred on its value. Non-finite values are
/// ignored, and so are voxels outside `mask` when one is given.
[[nodiscard]] QuantizeWindow contrast_window(const ScalarVolume& v, float k_sigma = 2.5f,
                                             const ByteVolume* mask = nullptr);

/// The window of a LIC of sparse noise: a background at the smallest value (the LIC of
/// the empty space between spots) and a long bright tail (the streaks), which mean +- k
/// sigma serves badly: its lower end falls below every value, wasting a third of the 254
/// levels, and its upper end cuts the brightest streaks flat. This window runs from the
/// smallest finite value to the `quantile` of the values above it (0.999: one streak
/// voxel in a thousand saturates, however much of the volume is background), found within
/// 1/4096 of the value range above. A constant volume gets a window centred on its value,
/// of width 1 (or 2^-19 of the value where that is wider, so that the ends differ from it);
/// a volume with no finite voxel inside `mask` gets [0, 1]. Non-finite values, and voxels
/// outside `mask`, are ignored. quantile in (0, 1].
[[nodiscard]] QuantizeWindow tail_window(const ScalarVolume& v, double quantile = 0.999,
                                         const ByteVolume* mask = nullptr);

/// Quantises `v` through `w` onto [1, 255]. NaN, and with a mask (volume of interest) every
/// voxel outside it, become 0: the value transfer functions keep transparent.
[[nodiscard]] ByteVolume quantize(const ScalarVolume& v, const QuantizeWindow& w, const ByteVolume* mask = nullptr);

/// 256-bin histogram of an 8-bit volume.
[[nodiscard]] std::array<std::uint64_t, 256> histogram(const ByteVolume& v);

}  // namespace vlic::flow
