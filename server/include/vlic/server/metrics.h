// Server metrics in the Prometheus text exposition format (GET /metrics). A value type:
// the I/O thread owns one and updates it; formatting is a pure function.
#pragma once

#include "vlic/protocol/messages.h"

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace vlic::server {

/// A cumulative histogram with fixed bucket bounds in milliseconds.
class Histogram {
 public:
  static constexpr std::array<double, 12> kBoundsMs = {1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000};

  void observe(double ms) {
    for (std::size_t i = 0; i < kBoundsMs.size(); ++i) {
      if (ms <= kBoundsMs[i]) ++counts_[i];
    }
    ++count_;
    sum_ += ms;
  }
  [[nodiscard]] std::uint64_t count() const { return count_; }
  [[nodiscard]] double sum() const { return sum_; }
  /// Observations <= kBoundsMs[i] (cumulative, as Prometheus wants).
  [[nodiscard]] std::uint64_t cumulative(std::size_t i) const { return counts_[i]; }

 private:
  std::array<std::uint64_t, kBoundsMs.size()> counts_{};
  std::uint64_t count_ = 0;
  double sum_ = 0.0;
};

struct Metrics {
  std::uint64_t frames_sent = 0;
  std::uint64_t frame_bytes_sent = 0;
  std::uint64_t sessions_opened = 0;
  std::uint64_t sessions_open = 0;
  std::uint64_t connections_open = 0;     // TCP connections held now (HTTP and WebSocket)
  std::uint64_t connections_evicted = 0;  // idle or unauthenticated ones closed to make room
  std::uint64_t connections_refused = 0;  // closed at accept: the cap was reached and nothing could give way
  std::uint64_t wrong_token_pauses = 0;   // upgrades answered 429: their address sent too many wrong tokens
  std::map<std::string, std::uint64_t> errors_by_code;
  Histogram render_ms;
  Histogram encode_ms;
};

using protocol::SceneMemory;

/// The Prometheus text format of `m` (names prefixed `vlic_`), with the host memory of
/// each scene in `host` (vlic_scene_host_bytes{scene, part}) and the GPU memory of each
/// one on the GPU in `gpu` (vlic_scene_gpu_bytes{scene, part}).
[[nodiscard]] std::string to_prometheus(const Metrics& m, const std::vector<SceneMemory>& host = {},
                                        const std::vector<SceneMemory>& gpu = {});

}  // namespace vlic::server
