// The figures of `vlic bench`: per-frame samples in, percentiles and rates out. Pure
// functions on plain values (no sockets, no clock), so that the unit tests check them.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <vector>

namespace vlic::cli {

/// One measured frame.
struct FrameSample {
  double latency_ms = 0.0;  // render request sent -> its frame message decoded, client's clock
  double render_ms = 0.0;   // the frame header's render_ms (server: render and read-back)
  double encode_ms = 0.0;   // the frame header's encode_ms (server: PNG/JPEG encoding)
  std::size_t bytes = 0;    // the binary frame message: length prefix, header, image
  friend bool operator==(const FrameSample&, const FrameSample&) = default;
};

/// The measured part of one client's run.
struct ClientRun {
  std::vector<FrameSample> frames;
  double seconds = 0.0;  // wall time of the measured frames, > 0 when frames is not empty
  int superseded = 0;    // render requests the server answered "superseded" (not in frames)
};

/// Nearest-rank percentile, no interpolation: the smallest sample x such that at least
/// p percent of the samples are <= x, i.e. sorted[ceil(p / 100 * n) - 1], and the minimum
/// for p = 0. Every figure it gives is a measured value. `p` in [0, 100]; throws
/// std::invalid_argument for an empty sample or p outside that range. O(n) (nth_element).
[[nodiscard]] inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) throw std::invalid_argument("percentile of no samples");
  if (!(p >= 0.0 && p <= 100.0)) throw std::invalid_argument("percentile: p must be in [0, 100]");
  const auto n = static_cast<double>(v.size());
  // The small epsilon keeps p/100*n that is an integer in exact arithmetic (p = 95, n = 20)
  // from rounding up to the next rank.
  const double rank = std::ceil(p / 100.0 * n - 1e-9);
  const auto k = static_cast<std::size_t>(std::clamp(rank, 1.0, n)) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

/// What `vlic bench` reports, over every measured frame of every client.
struct BenchFigures {
  std::size_t frames = 0;  // measured frames, all clients
  int clients = 0;
  double seconds = 0.0;              // wall time of the measured window, all clients
  double fps = 0.0;                  // frames / seconds
  double fps_per_client_mean = 0.0;  // each client's frames / its own seconds, mean
  double fps_per_client_min = 0.0;   // ... the slowest client
  double latency_p50_ms = 0.0, latency_p95_ms = 0.0, latency_p99_ms = 0.0;
  double render_p50_ms = 0.0;
  double encode_p50_ms = 0.0;
  double overhead_p50_ms = 0.0;       // p50 of latency - render - encode per frame
  double beyond_render_p50_ms = 0.0;  // p50 of latency - render per frame
  double bytes_mean = 0.0;
  std::size_t encode_over_render = 0;  // frames whose encode_ms exceeds their render_ms
  // The frame with the largest encode_ms / render_ms: its two times.
  double worst_encode_ms = 0.0, worst_encode_render_ms = 0.0;
  // The slowest frame end to end: its latency, render and encode times.
  double worst_latency_ms = 0.0, worst_latency_render_ms = 0.0, worst_latency_encode_ms = 0.0;
  int superseded = 0;
};

/// The figures of `runs`, measured in a window of `wall_seconds`; throws
/// std::invalid_argument when no client has a measured frame.
[[nodiscard]] inline BenchFigures summarize(const std::vector<ClientRun>& runs, double wall_seconds) {
  BenchFigures f;
  f.clients = static_cast<int>(runs.size());
  f.seconds = wall_seconds;
  std::vector<double> latency, render, encode, overhead, beyond;
  double bytes = 0.0, rate_sum = 0.0;
  f.fps_per_client_min = runs.empty() ? 0.0 : std::numeric_limits<double>::infinity();
  for (const ClientRun& r : runs) {
    f.superseded += r.superseded;
    const double rate = r.seconds > 0.0 ? static_cast<double>(r.frames.size()) / r.seconds : 0.0;
    rate_sum += rate;
    f.fps_per_client_min = std::min(f.fps_per_client_min, rate);
    for (const FrameSample& s : r.frames) {
      latency.push_back(s.latency_ms);
      render.push_back(s.render_ms);
      encode.push_back(s.encode_ms);
      overhead.push_back(s.latency_ms - s.render_ms - s.encode_ms);
      beyond.push_back(s.latency_ms - s.render_ms);
      bytes += static_cast<double>(s.bytes);
      if (s.encode_ms > s.render_ms) ++f.encode_over_render;
      if (s.latency_ms >= f.worst_latency_ms) {
        f.worst_latency_ms = s.latency_ms;
        f.worst_latency_render_ms = s.render_ms;
        f.worst_latency_encode_ms = s.encode_ms;
      }
      if (s.encode_ms * f.worst_encode_render_ms >= f.worst_encode_ms * s.render_ms) {
        f.worst_encode_ms = s.encode_ms;  // ratio at least the worst so far (cross-multiplied: render 0 is fine)
        f.worst_encode_render_ms = s.render_ms;
      }
    }
  }
  if (latency.empty()) throw std::invalid_argument("no measured frames");
  f.frames = latency.size();
  f.fps = wall_seconds > 0.0 ? static_cast<double>(f.frames) / wall_seconds : 0.0;
  f.fps_per_client_mean = rate_sum / static_cast<double>(runs.size());
  f.latency_p50_ms = percentile(latency, 50);
  f.latency_p95_ms = percentile(latency, 95);
  f.latency_p99_ms = percentile(latency, 99);
  f.render_p50_ms = percentile(render, 50);
  f.encode_p50_ms = percentile(encode, 50);
  f.overhead_p50_ms = percentile(overhead, 50);
  f.beyond_render_p50_ms = percentile(beyond, 50);
  f.bytes_mean = bytes / static_cast<double>(f.frames);
  return f;
}

}  // namespace vlic::cli
