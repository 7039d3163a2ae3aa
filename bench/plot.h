// A minimal log-log line plot written as PNG (no fonts: decade grid lines, coloured
// series with markers; the caption in the Markdown names the colours).
#pragma once

#include "vlic/frame/image_encode.h"
#include "vlic/renderer/view_state.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

namespace vlic::bench {

struct Series {
  std::vector<double> x, y;
  std::array<std::uint8_t, 3> rgb{0, 0, 0};
};

inline constexpr std::array<std::array<std::uint8_t, 3>, 6> kPalette = {
    {{{31, 119, 180}}, {{214, 39, 40}}, {{44, 160, 44}}, {{255, 127, 14}}, {{148, 103, 189}}, {{23, 190, 207}}}};

inline const char* palette_name(std::size_t i) {
  static const char* n[] = {"blue", "red", "green", "orange", "purple", "cyan"};
  return n[i % 6];
}

/// Writes a log-log plot of `series` to `path` (PNG, w x h).
inline void write_loglog_png(const std::string& path, const std::vector<Series>& series, int w = 640, int h = 420) {
  renderer::Image img;
  img.width = w;
  img.height = h;
  img.rgba.assign(static_cast<std::size_t>(w) * h * 4, 255);
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!(s.x[i] > 0 && s.y[i] > 0)) continue;
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
    }
  if (!(x1 > 0)) return;
  const double lx0 = std::floor(std::log10(x0)), lx1 = std::ceil(std::log10(x1));
  const double ly0 = std::floor(std::log10(y0)), ly1 = std::ceil(std::log10(y1));
  const int m = 40;
  auto px = [&](double x) { return m + (std::log10(x) - lx0) / std::max(1e-9, lx1 - lx0) * (w - 2 * m); };
  auto py = [&](double y) { return h - m - (std::log10(y) - ly0) / std::max(1e-9, ly1 - ly0) * (h - 2 * m); };
  auto put = [&](int x, int y, std::array<std::uint8_t, 3> c) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    std::uint8_t* p = &img.rgba[(static_cast<std::size_t>(y) * w + x) * 4];
    p[0] = c[0], p[1] = c[1], p[2] = c[2];
  };
  auto line = [&](double ax, double ay, double bx, double by, std::array<std::uint8_t, 3> c) {
    const int n = static_cast<int>(std::max(std::abs(bx - ax), std::abs(by - ay))) + 1;
    for (int i = 0; i <= n; ++i) {
      const double t = double(i) / n;
      put(static_cast<int>(std::lround(ax + t * (bx - ax))), static_cast<int>(std::lround(ay + t * (by - ay))), c);
    }
  };
  const std::array<std::uint8_t, 3> grid{225, 225, 225}, axis{60, 60, 60};
  for (double e = lx0; e <= lx1; ++e) line(px(std::pow(10, e)), m, px(std::pow(10, e)), h - m, grid);
  for (double e = ly0; e <= ly1; ++e) line(m, py(std::pow(10, e)), w - m, py(std::pow(10, e)), grid);
  line(m, h - m, w - m, h - m, axis);
  line(m, m, m, h - m, axis);
  for (const auto& s : series) {
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!(s.x[i] > 0 && s.y[i] > 0)) continue;
      const double ax = px(s.x[i]), ay = py(s.y[i]);
      for (int dy = -3; dy <= 3; ++dy)
        for (int dx = -3; dx <= 3; ++dx) put(int(ax) + dx, int(ay) + dy, s.rgb);
      if (i + 1 < s.x.size() && s.x[i + 1] > 0 && s.y[i + 1] > 0) {
        for (int t = -1; t <= 1; ++t) line(ax, ay + t, px(s.x[i + 1]), py(s.y[i + 1]) + t, s.rgb);
      }
    }
  }
  frame::write_image_file(img, path);
}

/// The plot's axis ranges in decades, for the caption.
inline std::string decades(const std::vector<double>& v) {
  double lo = 1e300, hi = -1e300;
  for (double x : v)
    if (x > 0) lo = std::min(lo, x), hi = std::max(hi, x);
  char buf[64];
  std::snprintf(buf, sizeof buf, "1e%d .. 1e%d", int(std::floor(std::log10(lo))), int(std::ceil(std::log10(hi))));
  return buf;
}

}  // namespace vlic::bench
