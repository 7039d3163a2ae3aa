#include "vlic/renderer/transfer_function.h"

#include "vlic/renderer/error.h"

#include <algorithm>
#include <cmath>

namespace vlic::renderer {

namespace {

template <class P>
void check_points(const std::vector<P>& pts, const char* list) {
  const std::string name(list);
  if (pts.empty() || pts.size() > 256) {
    throw RendererError("transfer function: " + name + " needs 1 to 256 points, has " + std::to_string(pts.size()));
  }
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const std::string at = name + "[" + std::to_string(i) + "]";
    const double x = pts[i].x;
    if (!(std::isfinite(x) && x >= 0.0 && x <= 255.0)) {
      throw RendererError("transfer function: " + at + ".x must be a number in [0, 255]");
    }
    if (i > 0 && x < pts[i - 1].x) {
      throw RendererError("transfer function: " + at + ".x is below the point before it (points must be sorted)");
    }
  }
}

bool unit(double v) {
  return std::isfinite(v) && v >= 0.0 && v <= 1.0;
}

// Piecewise-linear value of `pts` at x; `get` reads the value of a point.
template <class P, class Get>
auto eval(const std::vector<P>& pts, double x, Get get) {
  if (x < pts.front().x) return get(pts.front());
  if (x >= pts.back().x) return get(pts.back());
  // First point with p.x > x; the one before has p.x <= x (upper_bound makes a step at
  // equal x take the later point).
  const auto hi = std::upper_bound(pts.begin(), pts.end(), x, [](double v, const P& p) { return v < p.x; });
  const auto lo = hi - 1;
  const double w = (x - lo->x) / (hi->x - lo->x);
  return get(*lo) + (get(*hi) - get(*lo)) * w;
}

std::uint8_t to_u8(double v) {
  return static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(v, 0.0, 1.0)));
}

}  // namespace

void check_transfer_function(const TransferFunction& tf) {
  check_points(tf.color, "color");
  check_points(tf.alpha, "alpha");
  for (std::size_t i = 0; i < tf.color.size(); ++i) {
    const glm::dvec3& c = tf.color[i].rgb;
    if (!(unit(c.r) && unit(c.g) && unit(c.b))) {
      throw RendererError("transfer function: color[" + std::to_string(i) + "].rgb must be numbers in [0, 1]");
    }
  }
  for (std::size_t i = 0; i < tf.alpha.size(); ++i) {
    if (!unit(tf.alpha[i].alpha)) {
      throw RendererError("transfer function: alpha[" + std::to_string(i) + "].alpha must be a number in [0, 1]");
    }
  }
}

Lut make_lut(const TransferFunction& tf) {
  check_transfer_function(tf);
  Lut lut{};
  for (int i = 0; i < 256; ++i) {
    const glm::dvec3 c = eval(tf.color, i, [](const ColorPoint& p) { return p.rgb; });
    const double a = eval(tf.alpha, i, [](const AlphaPoint& p) { return p.alpha; });
    lut[i] = {to_u8(c.r), to_u8(c.g), to_u8(c.b), to_u8(a)};
  }
  if (!tf.show_outside) lut[0].a = 0;
  return lut;
}

TransferFunction default_transfer_function() {
  // default_lut's ramps: luminance 0 -> (1, 0.97, 0.9) and opacity 0.2 -> 0.35 over 48..208.
  TransferFunction tf;
  tf.color = {{48.0, glm::dvec3(0.0)}, {208.0, glm::dvec3(1.0, 0.97, 0.90)}};
  tf.alpha = {{48.0, 0.20}, {208.0, 0.35}};
  return tf;
}

bool parse_preset(const std::string& name, TfPreset& out) {
  if (name == "opaque") {
    out = TfPreset::kOpaque;
  } else if (name == "semi-transparent") {
    out = TfPreset::kSemiTransparent;
  } else {
    return false;
  }
  return true;
}

HistogramPeak find_peak(std::span<const std::uint64_t> histogram) {
  HistogramPeak peak;
  if (histogram.size() < 256) return peak;
  double smooth[256] = {};
  for (int i = 1; i < 256; ++i) {
    double s = 0;
    int n = 0;
    for (int j = std::max(1, i - 2); j <= std::min(255, i + 2); ++j, ++n) s += static_cast<double>(histogram[j]);
    smooth[i] = s / n;
  }
  int best = 1;
  for (int i = 2; i < 256; ++i) {
    if (smooth[i] > smooth[best]) best = i;
  }
  if (!(smooth[best] > 0)) return peak;
  const double half = 0.5 * smooth[best];
  int l = best, r = best;
  while (l > 1 && smooth[l - 1] >= half) --l;
  while (r < 255 && smooth[r + 1] >= half) ++r;
  peak.centre = best;
  peak.left = std::max(1, best - l);
  peak.right = std::max(1, r - best);
  return peak;
}

namespace {

// The smallest bin b in [from, 255] whose running count over [from, b] reaches q of the
// count over [from, 255]; 255 when that count is 0.
int histogram_quantile(std::span<const std::uint64_t> histogram, int from, double q) {
  double total = 0;
  for (int i = from; i < 256; ++i) total += static_cast<double>(histogram[i]);
  double seen = 0;
  for (int i = from; i < 256; ++i) {
    seen += static_cast<double>(histogram[i]);
    if (total > 0 && seen >= q * total) return i;
  }
  return 255;
}

}  // namespace

bool is_background_peak(std::span<const std::uint64_t> histogram, const HistogramPeak& peak) {
  if (histogram.size() < 256) return false;
  int first = 1;
  while (first < 256 && histogram[first] == 0) ++first;
  if (first == 256) return false;  // nothing in 1..255: the design peak, 128 +- 32, stands
  return peak.centre - peak.left <= first;
}

TransferFunction preset_transfer_function(TfPreset preset, std::span<const std::uint64_t> histogram) {
  const HistogramPeak p = find_peak(histogram);
  auto at = [](double x) { return std::clamp(x, 1.0, 255.0); };
  TransferFunction tf;
  if (is_background_peak(histogram, p)) {
    // A background and a tail (sparse noise): the peak is empty space, the streaks are
    // the voxels beyond its half width. The ramps are placed by the quantiles of those, as the
    // peak rule below places them on a Gaussian peak: the luminance from the background
    // to the 90% point of the streaks, and (semi-transparent) opacity rising from the
    // streaks' median to their 99% point, so that faint halos stay clear.
    const int tail = static_cast<int>(std::min(255.0, p.centre + p.right + 1));
    const double t50 = histogram_quantile(histogram, tail, 0.5);
    const double t90 = std::max(t50 + 1, static_cast<double>(histogram_quantile(histogram, tail, 0.9)));
    const double t99 = std::max(t90 + 1, static_cast<double>(histogram_quantile(histogram, tail, 0.99)));
    const double c0 = at(p.centre), c1 = at(std::max(c0 + 1, t90));
    tf.color = {{c0, glm::dvec3(0.0)}, {c1, glm::dvec3(1.0, 0.97, 0.90)}};
    if (preset == TfPreset::kOpaque) {
      tf.alpha = {{c0, 0.25}, {c1, 0.60}};
    } else {
      tf.alpha = {{at(t50), 0.0}, {at(t99), 0.35}};
    }
    return tf;
  }
  // Gray ramp over the peak, +-2 half widths (about +-1.7 sigma of a Gaussian peak): the
  // LIC's streaks keep their contrast, the tails saturate.
  const double c0 = at(p.centre - 2.0 * p.left), c1 = at(p.centre + 2.0 * p.right);
  tf.color = {{c0, glm::dvec3(0.0)}, {c1, glm::dvec3(1.0, 0.97, 0.90)}};
  if (preset == TfPreset::kOpaque) {
    // Every voxel of the peak is dense: the viewer sees the LIC on the outer faces and
    // through clip planes (paper Fig. 3 left).
    tf.alpha = {{c0, 0.25}, {c1, 0.60}};
  } else {
    // Transparent up to the peak, then a ramp: only bright streaks remain, seen in depth
    // (paper Fig. 3 right).
    tf.alpha = {{at(p.centre), 0.0}, {at(p.centre + 2.5 * p.right), 0.35}};
  }
  return tf;
}

}  // namespace vlic::renderer
