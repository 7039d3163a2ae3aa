#include "bench.h"

#include "bench_stats.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <atomic>
#include <barrier>
#include <cmath>
#include <cstdio>
#include <exception>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <thread>

namespace vlic::cli {

namespace {

using Clock = std::chrono::steady_clock;

constexpr double kOrbitFovDeg = 30.0;
constexpr double kOrbitElevationDeg = 20.0;  // eye above the box centre, seen from the side

// A circle about the vertical (+y) axis through the box centre, far enough that the box's
// bounding sphere fills the view's height.
struct Orbit {
  protocol::Vec3 centre{};
  double radius = 1.0;  // world units
};

Orbit orbit_of(const protocol::SceneInfo& si) {
  Orbit o;
  double diag2 = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double size = si.dims[i] * si.spacing[i];
    o.centre[i] = si.origin[i] + 0.5 * size;
    diag2 += size * size;
  }
  const double half_fov = 0.5 * kOrbitFovDeg * std::numbers::pi / 180.0;
  o.radius = 0.5 * std::sqrt(diag2) / std::sin(half_fov);
  if (!(o.radius > 0.0) || !std::isfinite(o.radius)) {
    throw ProtocolViolation("scene_info describes an empty or non-finite box");
  }
  return o;
}

protocol::CameraCmd orbit_camera(const Orbit& o, double angle_rad) {
  const double el = kOrbitElevationDeg * std::numbers::pi / 180.0;
  protocol::CameraCmd c;
  c.eye =
      protocol::Vec3{o.centre[0] + o.radius * std::cos(el) * std::sin(angle_rad), o.centre[1] + o.radius * std::sin(el),
                     o.centre[2] + o.radius * std::cos(el) * std::cos(angle_rad)};
  c.target = o.centre;
  c.up = protocol::Vec3{0.0, 1.0, 0.0};
  c.fov_deg = kOrbitFovDeg;
  return c;
}

// One connection's part: its session, what it measured, and how it ended.
struct Client {
  Session session;
  std::optional<Orbit> orbit;  // orbit sequence only
  ClientRun run;
  Clock::time_point begin, end;
  std::exception_ptr error;
};

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// Warm-up frames, then (once every client has warmed up) the measured frames. Frame k of
// the orbit sits at angle 2 pi (k - warmup) / frames: the warm-up frames lead into the
// measured circle.
void run_client(Client& c, const BenchOptions& o, std::barrier<>& warmed_up, std::atomic<int>& progress) {
  bool arrived = false;
  try {
    Session& s = c.session;
    const int total = o.warmup + o.frames;
    for (int k = 0; k < total; ++k) {
      const bool measured = k >= o.warmup;
      if (k == o.warmup) {
        arrived = true;
        warmed_up.arrive_and_wait();
        c.begin = Clock::now();
      }
      if (c.orbit) {
        const double angle = 2.0 * std::numbers::pi * (k - o.warmup) / o.frames;
        s.client->call({s.next_id++, orbit_camera(*c.orbit, angle)});
      }
      protocol::FrameHeader h;
      const auto t0 = Clock::now();
      try {
        (void)s.client->render({s.next_id++, s.rc}, h);
      } catch (const ServerError& e) {
        // With --reduction > 1 the server's own still frame can supersede a queued
        // interactive one when a frame takes longer than its still delay.
        if (e.code() != protocol::code::kSuperseded) throw;
        if (measured) ++c.run.superseded;
        ++progress;
        continue;
      }
      const auto t1 = Clock::now();
      if (measured) {
        c.run.frames.push_back({ms_between(t0, t1), h.render_ms, h.encode_ms, s.client->last_frame_bytes()});
      }
      ++progress;
    }
    c.end = Clock::now();
    c.run.seconds = std::chrono::duration<double>(c.end - c.begin).count();
    s.client->close();
  } catch (...) {
    c.error = std::current_exception();
    // The other clients must not wait at the barrier for this one.
    if (!arrived) warmed_up.arrive_and_drop();
  }
}

// x to `digits` decimals; dividing (not multiplying by 0.001) gives the double nearest to
// the decimal, which JSON then prints without a tail of binary noise.
double rounded(double x, int digits) {
  const double scale = std::pow(10.0, digits);
  return std::round(x * scale) / scale;
}

void print_json(const BenchOptions& o, const protocol::RenderCmd& rc, const BenchFigures& f) {
  nlohmann::ordered_json j;
  j["sequence"] = o.sequence;
  j["format"] = protocol::to_string(rc.format);
  j["quality"] = rc.quality;
  j["width"] = rc.width;
  j["height"] = rc.height;
  j["reduction"] = rc.reduction;
  j["method"] = rc.method ? nlohmann::ordered_json(protocol::to_string(*rc.method)) : nlohmann::ordered_json();
  j["clients"] = f.clients;
  j["warmup"] = o.warmup;
  j["frames"] = f.frames;
  j["seconds"] = rounded(f.seconds, 4);
  j["fps"] = rounded(f.fps, 2);
  j["fps_per_client_mean"] = rounded(f.fps_per_client_mean, 2);
  j["fps_per_client_min"] = rounded(f.fps_per_client_min, 2);
  j["percentiles"] = "nearest-rank";
  j["latency_p50_ms"] = rounded(f.latency_p50_ms, 3);
  j["latency_p95_ms"] = rounded(f.latency_p95_ms, 3);
  j["latency_p99_ms"] = rounded(f.latency_p99_ms, 3);
  j["render_p50_ms"] = rounded(f.render_p50_ms, 3);
  j["encode_p50_ms"] = rounded(f.encode_p50_ms, 3);
  j["overhead_p50_ms"] = rounded(f.overhead_p50_ms, 3);
  j["beyond_render_p50_ms"] = rounded(f.beyond_render_p50_ms, 3);
  j["bytes_mean"] = rounded(f.bytes_mean, 0);
  j["frames_encode_over_render"] = f.encode_over_render;
  j["worst_encode_ms"] = f.worst_encode_ms;
  j["worst_encode_render_ms"] = f.worst_encode_render_ms;
  j["worst_latency_ms"] = f.worst_latency_ms;
  j["worst_latency_render_ms"] = f.worst_latency_render_ms;
  j["worst_latency_encode_ms"] = f.worst_latency_encode_ms;
  j["superseded"] = f.superseded;
  std::printf("%s\n", j.dump().c_str());
}

void print_summary(const BenchOptions& o, const protocol::RenderCmd& rc, const BenchFigures& f) {
  std::printf("vlic bench: %s, %dx%d %s", o.sequence.c_str(), rc.width, rc.height, protocol::to_string(rc.format));
  if (rc.format == protocol::ImageFormat::kJpeg) std::printf(" quality %d", rc.quality);
  if (rc.reduction > 1) std::printf(", reduction %d", rc.reduction);
  if (rc.method) std::printf(", %s", protocol::to_string(*rc.method));
  std::printf(", %d client%s x %d frames (+%d warm-up) in %.2f s\n", f.clients, f.clients == 1 ? "" : "s", o.frames,
              o.warmup, f.seconds);
  std::printf("  frames/s     %.1f all clients; per client %.1f mean, %.1f slowest\n", f.fps, f.fps_per_client_mean,
              f.fps_per_client_min);
  std::printf("  latency      p50 %.1f ms, p95 %.1f ms, p99 %.1f ms (render sent -> frame decoded)\n", f.latency_p50_ms,
              f.latency_p95_ms, f.latency_p99_ms);
  std::printf("  server       render p50 %.1f ms, encode p50 %.1f ms\n", f.render_p50_ms, f.encode_p50_ms);
  std::printf(
      "  overhead     p50 %.1f ms (latency - render - encode, per frame: queueing, transfer, "
      "decoding)\n",
      f.overhead_p50_ms);
  std::printf("  bytes/frame  %.0f mean\n", f.bytes_mean);
  if (f.encode_over_render > 0) {
    std::printf(
        "  %zu of %zu frames took longer to encode than to render (the worst: encode %.1f ms, render %.1f ms)\n",
        f.encode_over_render, f.frames, f.worst_encode_ms, f.worst_encode_render_ms);
  }
  if (f.superseded > 0) std::printf("  %d render requests superseded by the server's still frames\n", f.superseded);
  std::printf("  percentiles: nearest rank over all frames of all clients\n");
}

}  // namespace

void add_bench_options(CLI::App& bench, BenchOptions& o) {
  // Ranges are checked by run_bench, so that a bad value exits with the CLI's usage code.
  bench
      .add_option("--sequence", o.sequence,
                  "orbit (the camera circles the box, one camera + render a frame) "
                  "or still (the session's view, rendered again and again)")
      ->capture_default_str();
  bench.add_option("--frames", o.frames, "measured frames per client, [1, 100000]")->capture_default_str();
  bench.add_option("--warmup", o.warmup, "frames per client first sent and not counted, [0, 10000]")
      ->capture_default_str();
  bench.add_option("--clients", o.clients, "connections at once, one thread each, [1, 64]")->capture_default_str();
  bench.add_flag("--json", o.json, "print one JSON object with the figures instead of the summary");
}

int run_bench(const BenchOptions& o, const SessionFactory& open) {
  if (o.sequence != "orbit" && o.sequence != "still") {
    throw std::invalid_argument("--sequence must be orbit or still");
  }
  if (o.frames < 1 || o.frames > 100000) throw std::invalid_argument("--frames must be in [1, 100000]");
  if (o.warmup < 0 || o.warmup > 10000) throw std::invalid_argument("--warmup must be in [0, 10000]");
  if (o.clients < 1 || o.clients > 64) throw std::invalid_argument("--clients must be in [1, 64]");
  std::vector<Client> clients(static_cast<std::size_t>(o.clients));
  for (Client& c : clients) {
    c.session = open();
    if (o.sequence == "orbit") {
      Session& s = c.session;
      const protocol::Reply r = s.client->call({s.next_id++, protocol::SceneInfoCmd{}});
      const auto* si = std::get_if<protocol::SceneInfo>(&r.body);
      if (!si) throw ProtocolViolation("unexpected reply to scene_info");
      c.orbit = orbit_of(*si);
    }
  }
  const protocol::RenderCmd rc = clients.front().session.rc;

  std::barrier<> warmed_up(o.clients);
  std::atomic<int> progress{0};
  std::atomic<int> finished{0};
  std::vector<std::thread> threads;
  for (Client& c : clients) {
    threads.emplace_back([&] {
      run_client(c, o, warmed_up, progress);
      ++finished;
    });
  }
  const bool tty = isatty(fileno(stderr)) != 0;
  const int total = o.clients * (o.warmup + o.frames);
  while (finished.load() < o.clients) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (tty) {
      constexpr int kWidth = 30;
      const int done = progress.load();
      const int bar = kWidth * done / total;
      std::fprintf(stderr, "\rvlic bench: [%s%s] %d/%d frames", std::string(bar, '#').c_str(),
                   std::string(kWidth - bar, '.').c_str(), done, total);
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  for (auto& t : threads) t.join();
  for (const Client& c : clients) {
    if (c.error) std::rethrow_exception(c.error);
  }

  std::vector<ClientRun> runs;
  auto begin = clients.front().begin;
  auto end = clients.front().end;
  for (Client& c : clients) {
    begin = std::min(begin, c.begin);
    end = std::max(end, c.end);
    runs.push_back(std::move(c.run));
  }
  const BenchFigures f = summarize(runs, std::chrono::duration<double>(end - begin).count());
  if (o.json)
    print_json(o, rc, f);
  else
    print_summary(o, rc, f);
  return 0;
}

}  // namespace vlic::cli
