// The figures of `vlic bench` (client-cli/src/bench_stats.h): nearest-rank percentiles and
// the summary over clients, against values worked out by hand.
#include "bench_stats.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

using vlic::cli::ClientRun;
using vlic::cli::FrameSample;
using vlic::cli::percentile;
using vlic::cli::summarize;

TEST(BenchStats, PercentileIsNearestRank) {
  // The textbook nearest-rank example: ranks ceil(p/100 * 5).
  const std::vector<double> v{35, 20, 50, 15, 40};  // unsorted on purpose
  EXPECT_EQ(percentile(v, 0), 15);
  EXPECT_EQ(percentile(v, 5), 15);
  EXPECT_EQ(percentile(v, 30), 20);
  EXPECT_EQ(percentile(v, 40), 20);
  EXPECT_EQ(percentile(v, 50), 35);
  EXPECT_EQ(percentile(v, 100), 50);
}

TEST(BenchStats, PercentileAtExactRanksDoesNotRoundUp) {
  std::vector<double> v(20);
  std::iota(v.begin(), v.end(), 1.0);  // 1..20
  EXPECT_EQ(percentile(v, 95), 19);    // 0.95 * 20 = 19 exactly: rank 19
  EXPECT_EQ(percentile(v, 99), 20);    // 19.8: rank 20
  EXPECT_EQ(percentile(v, 50), 10);
  std::vector<double> h(100);
  std::iota(h.begin(), h.end(), 1.0);
  EXPECT_EQ(percentile(h, 99), 99);
  EXPECT_EQ(percentile({7.5}, 99), 7.5);
}

TEST(BenchStats, PercentileRefusesWhatHasNoAnswer) {
  EXPECT_THROW((void)percentile({}, 50), std::invalid_argument);
  EXPECT_THROW((void)percentile({1.0}, -1), std::invalid_argument);
  EXPECT_THROW((void)percentile({1.0}, 100.5), std::invalid_argument);
  EXPECT_THROW((void)percentile({1.0}, std::nan("")), std::invalid_argument);
}

TEST(BenchStats, SummaryOverClients) {
  ClientRun a;
  a.frames = {{10, 6, 1, 1000}, {12, 6, 1, 1000}, {30, 8, 9, 3000}};
  a.seconds = 0.5;  // 6 frames/s
  a.superseded = 1;
  ClientRun b;
  b.frames = {{20, 7, 2, 2000}};
  b.seconds = 0.5;  // 2 frames/s
  const auto f = summarize({a, b}, 1.0);
  EXPECT_EQ(f.frames, 4u);
  EXPECT_EQ(f.clients, 2);
  EXPECT_DOUBLE_EQ(f.fps, 4.0);
  EXPECT_DOUBLE_EQ(f.fps_per_client_mean, 4.0);
  EXPECT_DOUBLE_EQ(f.fps_per_client_min, 2.0);
  EXPECT_EQ(f.latency_p50_ms, 12);  // of 10, 12, 20, 30: rank 2
  EXPECT_EQ(f.latency_p95_ms, 30);
  EXPECT_EQ(f.render_p50_ms, 6);         // of 6, 6, 7, 8
  EXPECT_EQ(f.encode_p50_ms, 1);         // of 1, 1, 2, 9
  EXPECT_EQ(f.overhead_p50_ms, 5);       // per frame: 3, 5, 11, 13
  EXPECT_EQ(f.beyond_render_p50_ms, 6);  // per frame: 4, 6, 13, 22
  EXPECT_DOUBLE_EQ(f.bytes_mean, 1750.0);
  EXPECT_EQ(f.encode_over_render, 1u);  // the 30 ms frame: encode 9 > render 8
  EXPECT_EQ(f.worst_encode_ms, 9);      // and the largest encode / render (9 / 8, then b's 2 / 7)
  EXPECT_EQ(f.worst_encode_render_ms, 8);
  EXPECT_EQ(f.worst_latency_ms, 30);  // the slowest frame, with its render and encode
  EXPECT_EQ(f.worst_latency_render_ms, 8);
  EXPECT_EQ(f.worst_latency_encode_ms, 9);
  EXPECT_EQ(f.superseded, 1);
}

TEST(BenchStats, SummaryOfNoFramesIsRefused) {
  ClientRun empty;
  empty.superseded = 3;
  EXPECT_THROW((void)summarize({empty}, 1.0), std::invalid_argument);
  EXPECT_THROW((void)summarize({}, 1.0), std::invalid_argument);
}
