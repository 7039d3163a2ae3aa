// Quantisation of float volumes to 8 bits, and intensity histograms.
#pragma once

#include "vlic/flow/volume.h"

#include <array>
#include <cstdint>

namespace vlic::flow {

/// The contrast window mapped onto [0, 255]: values <= lo become 0, >= hi become 255,
/// linear in between (rounded to nearest). hi > lo.
struct QuantizeWindow {
  float lo = 0.0f;
  float hi = 1.0f;
  friend bool operator==(const QuantizeWindow&, const QuantizeWindow&) = default;
};

/// The documented default window of a LIC volume: mean +- k_sigma standard deviations
/// of its finite values (k_sigma = 2.5 keeps about 99% of a Gaussian unclipped while
/// stretching the narrow distribution that box filtering of white noise leaves). A
/// constant volume gets a window of width 1 centred on its value. Non-finite values are
/// ignored.
[[nodiscard]] QuantizeWindow contrast_window(const ScalarVolume& v, float k_sigma = 2.5f);

/// Quantises `v` through `w`. NaN becomes 0.
[[nodiscard]] ByteVolume quantize(const ScalarVolume& v, const QuantizeWindow& w);

/// 256-bin histogram of an 8-bit volume.
[[nodiscard]] std::array<std::uint64_t, 256> histogram(const ByteVolume& v);

}  // namespace vlic::flow
