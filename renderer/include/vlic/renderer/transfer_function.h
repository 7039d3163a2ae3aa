// Transfer functions (paper §4, Fig. 3): piecewise-linear colour and opacity over the
// 8-bit LIC intensity, turned into the renderer's 256-entry table, and the two presets
// the paper describes, placed from the volume's histogram. Pure CPU.
#pragma once

#include "vlic/renderer/error.h"
#include "vlic/renderer/view_state.h"

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vlic::renderer {

struct ColorPoint {
  double x = 0.0;       // intensity, [0, 255]
  glm::dvec3 rgb{0.0};  // [0, 1] each
  friend bool operator==(const ColorPoint&, const ColorPoint&) = default;
};
struct AlphaPoint {
  double x = 0.0;      // intensity, [0, 255]
  double alpha = 0.0;  // opacity of one voxel length, [0, 1]
  friend bool operator==(const AlphaPoint&, const AlphaPoint&) = default;
};

/// Control points, each list sorted by x (equal x allowed: a step). Between points the
/// value is interpolated linearly; before the first and after the last it is held.
/// Entry 0 (outside the volume of interest) is transparent whatever the points say,
/// unless `show_outside` is set.
struct TransferFunction {
  std::vector<ColorPoint> color;  // 1..256 points
  std::vector<AlphaPoint> alpha;  // 1..256 points
  bool show_outside = false;
  friend bool operator==(const TransferFunction&, const TransferFunction&) = default;
};

/// Throws RendererError naming the offending point ("alpha[2].x: ...") when `tf` is not
/// valid: empty or too many points, unsorted x, a number outside its range or not finite.
void check_transfer_function(const TransferFunction& tf);

/// The table of `tf` (checked first): entry i holds the functions' values at x = i.
[[nodiscard]] Lut make_lut(const TransferFunction& tf);

/// The control points of default_lut(): make_lut of them is that table, entry for entry.
/// A client's transfer-function editor starts from them.
[[nodiscard]] TransferFunction default_transfer_function();

enum class TfPreset : std::uint8_t {
  kOpaque,           ///< Fig. 3 left: high opacity over the whole peak: a solid block with LIC on its faces
  kSemiTransparent,  ///< Fig. 3 right: only the bright side of the peak is visible: streaks in depth
};
/// Parses "opaque" or "semi-transparent"; false for anything else.
[[nodiscard]] bool parse_preset(const std::string& name, TfPreset& out);

/// Where a histogram's main peak lies: the fullest bin of 1..255 (bin 0 counts voxels
/// outside the volume of interest) after a 5-bin box smoothing, and how far the smoothed
/// counts stay above half of it on either side (at least one bin each).
struct HistogramPeak {
  double centre = 128.0;
  double left = 32.0;   // half width at half maximum, below the centre
  double right = 32.0;  // and above it
};
[[nodiscard]] HistogramPeak find_peak(std::span<const std::uint64_t> histogram);

/// Whether `peak` (find_peak's) is a background rather than a central peak: its left half
/// width reaches the lowest occupied bin of 1..255, as the empty space of a LIC of sparse
/// noise does. A LIC of white noise has its peak in the middle; a histogram with nothing in
/// 1..255 has none.
[[nodiscard]] bool is_background_peak(std::span<const std::uint64_t> histogram, const HistogramPeak& peak);

/// A preset with its ramps placed from the histogram's main peak (an empty or all-zero
/// histogram gives the peak of the quantisation's design: 128 +- 32). When the peak is a
/// background (is_background_peak), the ramps are placed on the voxels beyond its half
/// width (bins above centre + right) instead: luminance from the background to their 90%
/// point, and the semi-transparent opacity from their median to their 99% point (the
/// opaque one as over a central peak).
[[nodiscard]] TransferFunction preset_transfer_function(TfPreset preset, std::span<const std::uint64_t> histogram);

}  // namespace vlic::renderer
