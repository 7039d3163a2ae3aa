// vlic-server: `serve` (the render server), `bake` (a scene into its bundle) and `render`
// (one frame to a file, through the same frame path as `serve`). Parses, wires and runs.
#include "vlic/frame/aux_volume.h"
#include "vlic/frame/image_encode.h"
#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/render_pool.h"
#include "vlic/frame/render_service.h"
#include "vlic/frame/view_doc.h"
#include "vlic/protocol/codec.h"
#include "vlic/renderer/malloc_pages.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/scene/time_volume.h"
#include "vlic/server/server.h"
#include "vlic/server/token.h"

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

namespace fs = std::filesystem;
using namespace vlic;

namespace {

fs::path default_cache_dir() {
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return fs::path(x) / "vlic";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".cache" / "vlic";
  return fs::path("/tmp") / ("vlic-cache-" + std::to_string(::getuid()));
}

// A progress bar on a terminal, plain progress lines otherwise.
// The time a stage has left, from its pace so far ("" before 2% of it).
std::string time_left(std::chrono::steady_clock::time_point start, double f) {
  if (f < 0.02 || f >= 1.0) return "";
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return fmt::format(", about {:.0f} s left", elapsed * (1.0 - f) / f);
}

scene::BakeProgress progress_printer() {
  const bool tty = ::isatty(STDERR_FILENO);
  auto last = std::make_shared<int>(-1);
  auto stage_seen = std::make_shared<std::string>();
  auto start = std::make_shared<std::chrono::steady_clock::time_point>();
  return [tty, last, stage_seen, start](std::string_view stage, double f) {
    const int pct = static_cast<int>(f * 100.0);
    if (stage != *stage_seen) {
      *stage_seen = stage;
      *last = -1;
      *start = std::chrono::steady_clock::now();
    }
    if (tty) {
      const int width = 30, filled = static_cast<int>(f * width);
      std::fprintf(stderr, "\r  %-9s [%s%s] %3d%%%-24s", std::string(stage).c_str(), std::string(filled, '#').c_str(),
                   std::string(width - filled, '.').c_str(), pct, time_left(*start, f).c_str());
      if (f >= 1.0) std::fputc('\n', stderr);
    } else if (pct / 10 != *last / 10 || f >= 1.0) {
      if (pct == *last) return;
      std::fprintf(stderr, "  bake %s: %d%%%s\n", std::string(stage).c_str(), pct, time_left(*start, f).c_str());
    }
    *last = pct;
    std::fflush(stderr);
  };
}

// "%*" of a log pattern: the message as the inside of a JSON string.
class JsonEscapedMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    static constexpr char kHex[] = "0123456789abcdef";
    for (const char ch : std::string_view(msg.payload.data(), msg.payload.size())) {
      const auto c = static_cast<unsigned char>(ch);
      if (c == '"' || c == '\\') {
        dest.push_back('\\');
        dest.push_back(ch);
      } else if (c < 0x20) {
        for (const char e : {'\\', 'u', '0', '0', kHex[c >> 4], kHex[c & 15]}) dest.push_back(e);
      } else {
        dest.push_back(ch);
      }
    }
  }
  [[nodiscard]] std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<JsonEscapedMessage>();
  }
};

// Structured logs: one JSON object a line, {"time": ..., "level": ..., "msg": ...}.
void use_json_log() {
  auto f = std::make_unique<spdlog::pattern_formatter>();
  f->add_flag<JsonEscapedMessage>('*').set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%e","level":"%l","msg":"%*"})");
  spdlog::set_formatter(std::move(f));
}

void print_timings(const scene::Bundle& b) {
  if (b.slab_planes > 0) spdlog::info("baked by slabs of {} planes", b.slab_planes);
  for (const auto& t : b.timings) spdlog::info("bake stage {}: {:.3f} s", t.stage, t.seconds);
}

// "2G", "512M", "300K" or plain bytes; 0 on anything else.
std::uint64_t parse_bytes(const std::string& text) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return 0;
  }
  const std::string unit = text.substr(used);
  const double scale = unit.empty()  ? 1.0
                       : unit == "K" ? 1024.0
                       : unit == "M" ? 1048576.0
                       : unit == "G" ? 1073741824.0
                                     : 0.0;
  return v > 0 && std::isfinite(v * scale) ? static_cast<std::uint64_t>(v * scale) : 0;
}

int cmd_bake(const std::string& scene_file, const std::string& out_dir, const std::string& cache,
             const scene::BakeOptions& opt) {
  const scene::SceneDesc s = scene::load_scene_file(scene_file);
  const fs::path dir = out_dir.empty() ? scene::bundle_dir(cache, s) : fs::path(out_dir);
  if (out_dir.empty()) {
    bool baked = false;
    const scene::Bundle b = scene::load_or_bake(s, cache, progress_printer(), &baked, nullptr, nullptr, opt);
    if (baked) print_timings(b);
    spdlog::info("{} bundle {}", baked ? "baked" : "cached", dir.string());
  } else {
    const scene::Bundle b = scene::bake(s, progress_printer(), nullptr, opt);
    scene::write_bundle(b, dir);
    print_timings(b);
    spdlog::info("baked bundle {}", dir.string());
  }
  std::cout << dir.string() << std::endl;
  return 0;
}

// --table-fetch: how the renderer reads its tables (renderer::TableFetch).
const std::map<std::string, renderer::TableFetch> kTableFetch = {{"auto", renderer::TableFetch::kAuto},
                                                                 {"filtered", renderer::TableFetch::kFiltered},
                                                                 {"texel", renderer::TableFetch::kTexel}};
// --ray-volume-layout: how the ray caster reads a plain LIC (renderer::RayVolumeLayout).
const std::map<std::string, renderer::RayVolumeLayout> kRayVolumeLayout = {
    {"pairs", renderer::RayVolumeLayout::kZPairs}, {"3d", renderer::RayVolumeLayout::k3D}};
constexpr const char* kRayVolumeLayoutHelp =
    "how ray casting reads a scene's LIC: pairs (a second copy as z-pairs, twice the LIC's bytes on the GPU: "
    "4 texel reads a sample instead of 8, the same image) or 3d (the 3D texture slicing reads, no second copy)";
constexpr const char* kTableFetchHelp =
    "how classification reads its tables: auto (texel where this GL's filtered 8-bit samples are on the 8-bit "
    "grid, as llvmpipe's are; else filtered), filtered, texel";

// One frame with no socket (the scripts' and golden tests' path): the scene loaded as
// `serve` loads it, the view document translated as a session translates its messages,
// and the frame drawn and encoded by the render service that serves sessions.
int cmd_render(const std::string& scene_file, const std::string& view_file, const std::string& out,
               const std::string& cache, int egl_device, renderer::TableFetch table_fetch) {
  const scene::SceneDesc desc = scene::load_scene_file(scene_file);
  protocol::ViewDoc doc;
  if (!view_file.empty()) {
    std::ifstream in(view_file);
    if (!in) throw std::runtime_error(view_file + ": cannot read");
    std::stringstream ss;
    ss << in.rdbuf();
    auto d = protocol::decode_view(ss.str());
    if (auto* e = std::get_if<protocol::DecodeError>(&d)) {
      throw std::runtime_error(view_file + ": " + e->code + ": " + e->message);
    }
    doc = std::get<protocol::ViewDoc>(d);
  }
  const protocol::ImageFormat format = frame::image_format_of(out);  // before any bake
  frame::PrepareOptions prep;
  prep.field = frame::view_doc_needs_field(doc);  // only arrows, voi, fusion and the surface need it
  const auto scene = frame::prepare_scene(desc, cache, progress_printer(), nullptr, prep);
  frame::RenderServiceOptions so;
  so.egl = renderer::EglOptions{egl_device};
  so.table_fetch = table_fetch;
  // A bad view fails here, before a GL context is made.
  frame::RenderJob job = frame::view_doc_job(scene, doc, so.max_image_size);
  job.format = format;  // the output file's extension names the format, whatever the view's render.format
  frame::RenderService service(so);
  spdlog::info("GL: {} | {} (EGL {})", service.gl_info().renderer, service.gl_info().version,
               service.gl_info().platform);
  if (job.clip_volume) {
    // Built here rather than on the service's builder thread, to log its figures.
    scene::ClipVolume cv = frame::clip_volume_of(*scene->bundle, *job.clip_volume);
    const frame::ClipVolumeKey& k = *job.clip_volume;
    const std::string what = k.box ? "the box behind surface " + std::to_string(k.first)
                                   : "surfaces " + std::to_string(k.first) + ".." + std::to_string(k.first + k.width);
    spdlog::info("clip volume: {}, {} triangles ({} before simplification; {})", what, cv.triangles_after,
                 cv.triangles_before, cv.watertight.describe());
    job.clip_mesh = std::make_shared<const flow::TriMesh>(std::move(cv.mesh));
  }
  const bool arrows = job.arrows.has_value(), surface = job.surface_color.has_value();
  frame::EncodedFrame f;
  try {
    f = service.render_now(std::move(job));
  } catch (const frame::RenderFailed& e) {
    throw std::runtime_error(e.failure.message);  // as the renderer said it, without the protocol's code
  }
  if (arrows) spdlog::info("arrow plot: {} arrows", f.arrows);
  if (surface) spdlog::info("surface: {} triangles", scene->surface_triangles);
  frame::write_encoded_file(f.bytes, out);
  spdlog::info("wrote {} ({}x{})", out, f.width, f.height);
  return 0;
}

struct ServeArgs {
  std::string scene = "cavity";
  std::string scenes = "scenes";
  std::string listen = "127.0.0.1:8765";
  std::string token_file;
  std::string cache;
  int egl_device = -1;
  std::string egl_devices;  // "all" or "0,2": one render thread each
  int max_sessions = 64;
  int max_connections = 0;  // 0: from RLIMIT_NOFILE
  int idle_timeout_s = 300;
  int still_delay_ms = 300;
  double max_requests_per_second = 500;
  std::size_t max_message_bytes = 64 * 1024;
  int max_image_size = 4096;
  renderer::TableFetch table_fetch = renderer::TableFetch::kAuto;
  renderer::RayVolumeLayout ray_volume_layout = renderer::RayVolumeLayout::kZPairs;
  int write_timeout_s = 30;
  int keep_scenes = 4;
  std::vector<std::string> allow_origins;
};

// The address a browser opens: a wildcard listen address is reached through loopback.
std::string viewer_url(const std::string& host, std::uint16_t port, const std::string& token) {
  std::string h = host == "0.0.0.0" ? "127.0.0.1" : host == "::" ? "::1" : host;
  if (h.find(':') != std::string::npos) h = "[" + h + "]";
  // Percent-encoded: a token file may hold characters that a fragment's & or % would split.
  std::string t;
  for (const unsigned char ch : token) {
    if (std::isalnum(ch) || ch == '-' || ch == '_' || ch == '.' || ch == '~') {
      t += static_cast<char>(ch);
    } else {
      static const char* const kHex = "0123456789ABCDEF";
      t += '%';
      t += kHex[ch >> 4];
      t += kHex[ch & 15];
    }
  }
  return "http://" + h + ":" + std::to_string(port) + "/#token=" + t;
}

// --listen HOST:PORT and the limits of `a`, as the server takes them.
server::ServerOptions server_options(const ServeArgs& a) {
  const auto colon = a.listen.rfind(':');
  if (colon == std::string::npos) throw std::runtime_error("--listen must be HOST:PORT");
  server::ServerOptions so;
  so.host = a.listen.substr(0, colon);
  int port = -1;
  try {
    std::size_t used = 0;
    port = std::stoi(a.listen.substr(colon + 1), &used);
    if (used != a.listen.size() - colon - 1) port = -1;
  } catch (const std::exception&) {
    port = -1;
  }
  if (port < 0 || port > 65535) {
    throw std::runtime_error("--listen " + a.listen + ": the port must be a number in [0, 65535]");
  }
  so.port = static_cast<std::uint16_t>(port);
  so.max_sessions = static_cast<std::size_t>(a.max_sessions);
  so.max_connections = static_cast<std::size_t>(a.max_connections);
  so.idle_timeout = std::chrono::seconds(a.idle_timeout_s);
  so.session.still_delay = std::chrono::milliseconds(a.still_delay_ms);
  so.session.max_requests_per_second = a.max_requests_per_second;
  so.session.limits.max_message_bytes = a.max_message_bytes;
  so.session.limits.max_image_size = a.max_image_size;
  so.write_timeout = std::chrono::seconds(a.write_timeout_s);
  so.allowed_origins = a.allow_origins;
  if (so.host != "127.0.0.1" && so.host != "::1" && so.host != "localhost") {
    spdlog::warn(
        "listening on {}: reachable from other machines; anyone with the token can "
        "render",
        so.host);
  }
  return so;
}

// --egl-devices: "all" or a list such as 0,2.
std::vector<int> egl_device_ids(const std::string& list) {
  std::vector<int> ids;
  if (list == "all") {
    for (int i = 0; i < renderer::egl_device_count(); ++i) ids.push_back(i);
    return ids;
  }
  std::stringstream ss(list);
  for (std::string part; std::getline(ss, part, ',');) {
    std::size_t used = 0;
    int id = -1;
    try {
      id = std::stoi(part, &used);
    } catch (const std::exception&) {
    }
    if (id < 0 || used != part.size())
      throw std::runtime_error("--egl-devices: \"" + part + "\" is not a device index");
    ids.push_back(id);
  }
  return ids;
}

// One render thread per EGL device: --egl-devices all (or a list), else the one device.
std::vector<std::unique_ptr<frame::RenderService>> make_render_services(const ServeArgs& a, int max_image_size) {
  frame::RenderServiceOptions ro;
  ro.max_image_size = max_image_size;
  ro.table_fetch = a.table_fetch;
  ro.ray_volume_layout = a.ray_volume_layout;
  std::vector<std::unique_ptr<frame::RenderService>> services;
  if (a.egl_devices.empty()) {
    ro.egl.device = a.egl_device;
    services.push_back(std::make_unique<frame::RenderService>(ro));
    return services;
  }
  for (const int id : egl_device_ids(a.egl_devices)) {
    ro.egl.device = id;
    ro.egl.allow_surfaceless = false;
    try {
      services.push_back(std::make_unique<frame::RenderService>(ro));
    } catch (const std::exception& e) {
      spdlog::warn("EGL device {}: left out: {}", id, e.what());
    }
  }
  // Software rasterisers only where there is no GPU: a session on llvmpipe beside a GPU
  // would be served many times slower than the others.
  const auto software = [](const frame::RenderService& r) {
    const std::string& n = r.gl_info().renderer;
    return n.find("llvmpipe") != std::string::npos || n.find("softpipe") != std::string::npos;
  };
  if (std::any_of(services.begin(), services.end(), [&](const auto& r) { return !software(*r); })) {
    std::erase_if(services, [&](const auto& r) { return software(*r); });
  }
  if (services.empty()) throw std::runtime_error("--egl-devices " + a.egl_devices + ": no device made a context");
  return services;
}

// The render pool's backends: each render thread logged, with the first scene preloaded.
std::vector<frame::RenderBackend*> preload_scene(const std::vector<std::unique_ptr<frame::RenderService>>& services,
                                                 const std::shared_ptr<const frame::LoadedScene>& scene) {
  std::vector<frame::RenderBackend*> backends;
  for (const auto& r : services) {
    const auto& gl = r->gl_info();
    spdlog::info("render thread {}: GL vendor \"{}\", renderer \"{}\", version \"{}\" (EGL {}); tables {}",
                 backends.size(), gl.vendor, gl.renderer, gl.version, gl.platform,
                 r->texel_table_fetch() ? "by texelFetch" : "filtered");
    r->preload(scene);
    backends.push_back(r.get());
  }
  return backends;
}

// The access token into `so`: read from --token-file (or the port's default file), or
// written there new. Returns the file.
fs::path load_token(const ServeArgs& a, server::ServerOptions& so) {
  const fs::path token_file =
      !a.token_file.empty() ? fs::path(a.token_file)
      : so.port != 0        ? server::default_token_file(so.port)
                            : server::default_token_file(0).replace_filename("token-pid" + std::to_string(::getpid()));
  bool created = false;
  so.session.token = server::load_or_create_token(token_file, &created);
  // The token is never logged: only where it is.
  spdlog::info("access token {} {}", created ? "written to" : "read from", token_file.string());
  return token_file;
}

// The addresses to open, at the port bound (--listen's may be 0).
void print_urls(const server::ServerOptions& so, std::uint16_t port, const fs::path& token_file) {
  const std::string base = so.host + ":" + std::to_string(port);
  std::cout << "vlic-server: listening on http://" << base << " (WebSocket ws://" << base << "/ws), token file "
            << token_file.string() << std::endl;
  std::cout << "vlic-server: fetch a frame with: build/bin/vlic frame --url ws://" << base << "/ws --token-file "
            << token_file.string() << " -o frame.png" << std::endl;
  // The viewer's address carries the token in its fragment, which a browser never sends
  // in a request: it reaches no log, and the page drops it from the address bar at once.
  // Printed, never logged (the log may be collected; this line is for the user).
  std::cout << "vlic-server: open " << viewer_url(so.host, port, so.session.token) << std::endl;
}

// Serves until a signal stops the server, then stops the scene loads and render threads.
int run_server(const server::ServerOptions& so, frame::RenderPool& render, server::SceneRegistry& scenes,
               std::vector<std::unique_ptr<frame::RenderService>>& services, const fs::path& token_file) {
  // Whatever ends serving (a signal, or an exception), the scene loads' and the render and
  // encoder threads' callbacks post into the server's io_context: those threads stop
  // before it is destroyed.
  struct StopFirst {
    server::SceneRegistry& scenes;
    std::vector<std::unique_ptr<frame::RenderService>>& services;
    void operator()() const {  // idempotent: every stop() is
      scenes.stop();
      for (const auto& r : services) r->stop();
    }
    ~StopFirst() { (*this)(); }
  };
  server::Server srv(so, render);
  const StopFirst stop_first{scenes, services};
  print_urls(so, srv.port(), token_file);
  srv.run();
  stop_first();
  std::uint64_t frames = 0;
  for (const auto& r : services) frames += r->frames_rendered();
  spdlog::info("stopped after {} frames", frames);
  return 0;
}

// The scene registry, render threads and pool outlive the server that run_server makes.
int cmd_serve(const ServeArgs& a) {
  server::ServerOptions so = server_options(a);
  server::SceneRegistry scenes(a.scenes, a.cache, static_cast<std::size_t>(a.keep_scenes));
  so.scene = scenes.load_now(a.scene, progress_printer());
  so.scenes = &scenes;
  std::vector<std::unique_ptr<frame::RenderService>> services =
      make_render_services(a, so.session.limits.max_image_size);
  frame::RenderPool render(preload_scene(services, so.scene));
  const fs::path token_file = load_token(a, so);
  return run_server(so, render, scenes, services, token_file);
}

}  // namespace

int main(int argc, char** argv) {
  renderer::restart_with_huge_page_malloc(argv);
  auto logger = spdlog::stderr_color_mt("vlic-server");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");

  CLI::App app{"vlic-server: volume LIC render server (serve, bake, render)"};
  app.require_subcommand(1);
  std::string cache = default_cache_dir().string();
  app.add_option("--cache", cache, "bundle cache directory")->capture_default_str();
  bool log_json = false;
  app.add_flag("--log-json", log_json, "log lines as JSON objects {\"time\", \"level\", \"msg\"}");

  ServeArgs sa;
  auto* serve = app.add_subcommand("serve", "serve a scene over WebSocket");
  serve->add_option("--scene", sa.scene, "scene name (file SCENES/NAME.json)")->capture_default_str();
  serve->add_option("--scenes", sa.scenes, "scenes directory")->capture_default_str();
  serve->add_option("--listen", sa.listen, "HOST:PORT to listen on (port 0: any free port)")->capture_default_str();
  serve->add_option("--token-file", sa.token_file, "read the access token from FILE, or write a new one there");
  serve->add_option("--egl-device", sa.egl_device, "EGL device index (-1: first that works)")->capture_default_str();
  serve->add_option("--egl-devices", sa.egl_devices,
                    "render on several EGL devices, one thread each: \"all\" (GPUs only, when there are any) or "
                    "a list such as 0,1; each session stays on one");
  serve->add_option("--max-sessions", sa.max_sessions, "authenticated WebSocket sessions at once")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  serve
      ->add_option("--max-connections", sa.max_connections,
                   "TCP connections at once (0: the file-descriptor limit, raised to its hard limit, less a "
                   "reserve); at the cap the oldest idle or unauthenticated connection gives way")
      ->check(CLI::Range(0, 1 << 24))
      ->capture_default_str();
  serve
      ->add_option("--still-delay-ms", sa.still_delay_ms,
                   "after interactive (reduced) frames, send the full-size still frame after this pause")
      ->capture_default_str()
      ->check(CLI::Range(10, 60000));
  serve
      ->add_option("--max-requests-per-second", sa.max_requests_per_second,
                   "requests a session may send per second (bursts of one second's worth); more are refused")
      ->check(CLI::Range(1.0, 1e6))
      ->capture_default_str();
  serve
      ->add_option("--max-message-bytes", sa.max_message_bytes,
                   "largest text message a client may send (larger: too_large; 16x larger: the connection closes)")
      ->check(CLI::Range(std::size_t{1024}, std::size_t{16} << 20))
      ->capture_default_str();
  serve->add_option("--table-fetch", sa.table_fetch, kTableFetchHelp)
      ->transform(CLI::CheckedTransformer(kTableFetch, CLI::ignore_case));
  serve->add_option("--ray-volume-layout", sa.ray_volume_layout, kRayVolumeLayoutHelp)
      ->transform(CLI::CheckedTransformer(kRayVolumeLayout, CLI::ignore_case));
  serve->add_option("--max-image-size", sa.max_image_size, "largest frame width and height, pixels")
      ->check(CLI::Range(16, 16384))
      ->capture_default_str();
  serve
      ->add_option("--write-timeout", sa.write_timeout_s,
                   "close a session whose one outgoing message has not been written after SECONDS")
      ->check(CLI::Range(1, 3600))
      ->capture_default_str();
  serve->add_option("--keep-scenes", sa.keep_scenes, "scenes kept in memory when no session views them")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  serve->add_option("--allow-origin", sa.allow_origins,
                    "a browser Origin also allowed to open a WebSocket, e.g. https://viewer.example.org (repeatable; "
                    "the server's own pages, http://127.0.0.1:PORT, http://localhost:PORT and http://HOST:PORT of "
                    "--listen, always are)");
  serve->add_option("--idle-timeout", sa.idle_timeout_s, "close a silent session after SECONDS")
      ->check(CLI::Range(1, 86400))
      ->capture_default_str();
  // Accept --cache after the subcommand too.
  serve->add_option("--cache", cache, "bundle cache directory");

  std::string bake_scene, bake_out;
  auto* bake = app.add_subcommand("bake", "bake a scene into a bundle (cached by its hash)");
  bake->add_option("scene", bake_scene, "scene file (JSON)")->required();
  bake->add_option("--out", bake_out, "write the bundle to DIR instead of the cache");
  bake->add_option("--cache", cache, "bundle cache directory");
  std::string bake_memory_limit;
  bake->add_option("--memory-limit", bake_memory_limit,
                   "the most memory the bake may hold (bytes, or with K, M or G): above it an analytic field without "
                   "time surfaces bakes by slabs of planes, with the same bytes; default the available memory")
      ->check([](const std::string& t) { return parse_bytes(t) > 0 ? "" : "a size such as 2G, 512M or 100000"; });
  int bake_slab_planes = 0;
  bake->add_option("--slab-planes", bake_slab_planes, "bake by slabs of this many planes whatever the memory")
      ->check(CLI::Range(1, 4096));

  std::string render_scene, render_view, render_out = "frame.png";
  int render_device = -1;
  auto* render = app.add_subcommand("render", "render one frame to a file, no socket");
  render->add_option("scene", render_scene, "scene file (JSON)")->required();
  render->add_option("--view", render_view, "view file: {\"camera\": {...}, \"render\": {...}}");
  render->add_option("-o,--out", render_out, "output image (.png, .jpg)")->capture_default_str();
  render->add_option("--egl-device", render_device, "EGL device index (-1: first that works)");
  renderer::TableFetch render_table_fetch = renderer::TableFetch::kAuto;
  render->add_option("--table-fetch", render_table_fetch, kTableFetchHelp)
      ->transform(CLI::CheckedTransformer(kTableFetch, CLI::ignore_case));
  render->add_option("--cache", cache, "bundle cache directory");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 1;  // usage errors exit 1, as every other local error
  }
  if (log_json) use_json_log();
  sa.cache = cache;
  try {
    if (*serve) return cmd_serve(sa);
    if (*bake) {
      scene::BakeOptions opt;
      opt.memory_limit = bake_memory_limit.empty() ? 0 : parse_bytes(bake_memory_limit);
      opt.slab_planes = bake_slab_planes;
      return cmd_bake(bake_scene, bake_out, cache, opt);
    }
    if (*render) return cmd_render(render_scene, render_view, render_out, cache, render_device, render_table_fetch);
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}
