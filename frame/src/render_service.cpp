#include "vlic/frame/render_service.h"

#include "gpu_scenes.h"

#include "vlic/frame/aux_volume.h"
#include "vlic/frame/image_encode.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/time_volume.h"

#include <glm/geometric.hpp>
#include <map>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <future>
#include <string>
#include <vector>

#ifdef __linux__
#include <sys/resource.h>
#include <unistd.h>
#endif

namespace vlic::frame {

namespace {
double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// The threads an llvmpipe GL context starts (its rasterizers) run two nice levels below the
// rest of the server. On a CPU the encoder otherwise shares the cores with rasterizers that
// always have the next frame to draw, and a finished frame waited behind them: with 8
// clients the PNG encode took twice its own time. With them lowered, the encoder, the
// network threads and the render thread itself take the cores when they have work, and the
// rasterizers have the rest. The threads are found as those of /proc/self/task that the
// context's creation added (on Linux a nice value is per thread); raising a nice value
// needs no privilege, and threads already lower (Mesa's disk-cache thread runs at 19) are
// left alone. Elsewhere, or on any failure, the scheduling stays as it was.
std::vector<long> thread_ids() {
  std::vector<long> ids;
#ifdef __linux__
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    char* end = nullptr;
    const std::string name = e.path().filename().string();
    const long id = std::strtol(name.c_str(), &end, 10);
    if (end != name.c_str() && *end == '\0') ids.push_back(id);
  }
  std::sort(ids.begin(), ids.end());
#endif
  return ids;
}

void lower_threads_started_since(const std::vector<long>& before) {
#ifdef __linux__
  errno = 0;
  const int base = getpriority(PRIO_PROCESS, static_cast<id_t>(gettid()));
  if (errno != 0) return;
  const int target = std::min(base + 2, 19);
  for (const long id : thread_ids()) {
    if (std::binary_search(before.begin(), before.end(), id)) continue;
    errno = 0;
    const int now = getpriority(PRIO_PROCESS, static_cast<id_t>(id));
    if (errno == 0 && now < target) (void)setpriority(PRIO_PROCESS, static_cast<id_t>(id), target);
  }
#else
  (void)before;
#endif
}
}  // namespace

RenderService::RenderService(const RenderServiceOptions& opt) : opt_(opt) {
  encoder_ = std::thread([this] { encode_loop(); });
  builder_ = std::thread([this] { build_loop(); });
  std::promise<void> started;
  auto ready = started.get_future();
  thread_ = std::thread([this, &started] { run(&started); });
  try {
    ready.get();  // rethrows a failure to create the context
  } catch (...) {
    thread_.join();
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
      encode_stop_ = true;
    }
    build_cv_.notify_all();
    builder_.join();
    encode_cv_.notify_all();
    encoder_.join();
    throw;
  }
}

void RenderService::preload(std::shared_ptr<const LoadedScene> scene) {
  RenderJob job;
  job.scene = std::move(scene);
  job.upload_only = true;
  (void)render_now(std::move(job));
}

EncodedFrame RenderService::render_now(RenderJob job) {
  auto done = std::make_shared<std::promise<RenderResult>>();
  auto result = done->get_future();
  job.done = [done](RenderResult r) { done->set_value(std::move(r)); };
  submit(kPreloadSession, std::move(job));
  RenderResult r = result.get();
  if (auto* f = std::get_if<RenderFailure>(&r)) throw RenderFailed(std::move(*f));
  return std::get<EncodedFrame>(std::move(r));
}

RenderService::~RenderService() {
  stop();
}

void RenderService::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  // The builder answers the jobs still waiting for a clip volume and queues no more.
  build_cv_.notify_all();
  if (builder_.joinable()) builder_.join();
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  // The render thread has handed over its last frame: the encoder finishes them and ends.
  {
    std::lock_guard lock(mutex_);
    encode_stop_ = true;
  }
  encode_cv_.notify_all();
  if (encoder_.joinable()) encoder_.join();
}

// Encoding runs beside the next frame's rendering: on a GPU the render thread then only
// renders. On a CPU rasterizer a PNG frame is encoded alone (run()).
void RenderService::encode_loop() {
  for (;;) {
    ToEncode item;
    {
      std::unique_lock lock(mutex_);
      encode_cv_.wait(lock, [&] { return encode_stop_ || !to_encode_.empty(); });
      if (to_encode_.empty()) return;  // encode_stop_, and every frame handed over is sent
      item = std::move(to_encode_.front());
      to_encode_.pop_front();
    }
    encode_cv_.notify_all();  // room for the render thread
    RenderResult result;
    try {
      const auto t0 = std::chrono::steady_clock::now();
      item.frame.bytes = encode_image(item.image, item.frame.format, EncodeOptions{item.quality});
      item.frame.encode_ms = ms_since(t0);
      result = std::move(item.frame);
      std::lock_guard lock(mutex_);
      ++frames_;
    } catch (const std::exception& e) {
      result = RenderFailure{protocol::code::kRenderFailed, e.what()};
    }
    if (item.frame.format == protocol::ImageFormat::kPng) {
      std::lock_guard lock(mutex_);
      --png_to_encode_;
    }
    encode_cv_.notify_all();  // the encoder is done with it
    if (item.done) item.done(std::move(result));
  }
}

std::vector<protocol::SceneMemory> sum_by_scene(const std::vector<protocol::SceneMemory>& parts) {
  std::map<std::string, std::map<std::string, std::uint64_t>> by_name;
  for (const protocol::SceneMemory& sm : parts) {
    for (const protocol::MemoryPart& p : sm.parts) by_name[sm.scene][p.part] += p.bytes;
  }
  std::vector<protocol::SceneMemory> out;
  for (const auto& [name, bytes] : by_name) {
    protocol::SceneMemory sm{name, {}};
    for (const auto& [part, n] : bytes) sm.parts.push_back({part, n});
    out.push_back(std::move(sm));
  }
  return out;
}

RenderFailure superseded_failure() {
  return RenderFailure{protocol::code::kSuperseded, "a newer render request of this session replaced it"};
}

namespace {
RenderFailure shutting_down() {
  return RenderFailure{protocol::code::kBusy, "server is shutting down"};
}
}  // namespace

namespace {
// The closed time volumes `job` needs, each with the member its mesh goes in.
std::vector<std::pair<ClipVolumeKey, std::shared_ptr<const flow::TriMesh>*>> volume_slots(RenderJob& job) {
  std::vector<std::pair<ClipVolumeKey, std::shared_ptr<const flow::TriMesh>*>> out;
  if (!job.scene) return out;
  if (job.clip_volume) out.emplace_back(*job.clip_volume, &job.clip_mesh);
  if (job.time_geometry && job.time_geometry->volume) {
    out.emplace_back(*job.time_geometry->volume, &job.time_geometry_volume);
  }
  return out;
}

// Whether `job` draws what its scene's extras hold (arrows, the surface, a scalar) and they
// are not built yet.
bool needs_extras(const RenderJob& job) {
  if (!job.arrows && !job.surface_color && !job.view.aux_range && !job.view.fusion_lut) return false;
  return job.scene && job.scene->extras.available() && !job.scene->extras.ready();
}

// Whether `job` waits for a build: its scene's extras, or the mesh of a closed time volume.
bool needs_build(RenderJob& job) {
  if (needs_extras(job)) return true;
  for (const auto& [key, slot] : volume_slots(job)) {
    if (!*slot) return true;
  }
  return false;
}
}  // namespace

void RenderService::fill_cached(RenderJob& job) {
  for (const auto& [key, slot] : volume_slots(job)) {
    if (!*slot) *slot = cached_clip(job, key);
  }
}

std::shared_ptr<const flow::TriMesh> RenderService::cached_clip(const RenderJob& job, const ClipVolumeKey& key) {
  const auto it = clip_cache_.find({job.scene.get(), key});
  // A new scene at a dead one's address is not that scene.
  if (it == clip_cache_.end() || it->second.owner.lock() != job.scene) return nullptr;
  it->second.used = ++clip_clock_;
  return it->second.mesh;
}

void RenderService::submit(SessionId session, RenderJob job) {
  std::optional<RenderJob> old;
  bool stopping = false, build = false;
  {
    std::lock_guard lock(mutex_);
    stopping = stop_;
    if (stopping) {
      old = std::move(job);
    } else {
      // The newest job of a session wins: one still waiting for its clip volume is stale now.
      const std::uint64_t seq = ++seq_;
      fill_cached(job);
      build = needs_build(job);
      Newest& n = newest_[session];
      if (build) {
        // Its clip volume is built first, off the render thread; a job of the session still
        // in the queue is older, and superseded now (taken only once this one is in line).
        builds_.push_back({session, seq, std::move(job)});
        old = queue_.drop(session);
      } else {
        old = queue_.push(session, std::move(job));
        n.queued = seq;
      }
      n.seq = seq;
      n.building = build;
    }
  }
  if (build) build_cv_.notify_one();
  cv_.notify_one();
  if (old && old->done) old->done(stopping ? shutting_down() : superseded_failure());
}

void RenderService::build_loop() {
  for (;;) {
    ClipBuild b;
    bool stale = false, stopping = false;
    {
      std::unique_lock lock(mutex_);
      build_cv_.wait(lock, [&] { return stop_ || !builds_.empty(); });
      if (builds_.empty()) return;  // stop_
      b = std::move(builds_.front());
      builds_.pop_front();
      stopping = stop_;
      const auto n = newest_.find(b.session);
      if (n == newest_.end()) b.job.done = nullptr;  // the session went away (drop): no answer
      // A job that a newer one replaced before its build began is not built.
      stale = n == newest_.end() || n->second.seq != b.seq;
      if (!stale && !stopping) fill_cached(b.job);
    }
    std::optional<RenderResult> answer;  // the job's, when it is not queued
    if (stopping) {
      answer = shutting_down();
    } else if (stale) {
      answer = superseded_failure();
    } else if (needs_build(b.job)) {
      try {
        // The scene's extras (a VDB field's resample: seconds at 256^3), built here once
        // for every session of the scene; the render thread goes on meanwhile.
        if (needs_extras(b.job)) (void)b.job.scene->extras.get();
        for (const auto& [key, slot] : volume_slots(b.job)) {
          {
            // The other slot of this job may have just built the same volume.
            std::lock_guard lock(mutex_);
            if (!*slot) *slot = cached_clip(b.job, key);
          }
          if (*slot) continue;
          if (opt_.before_clip_build) opt_.before_clip_build();
          auto mesh = build_clip_mesh(*b.job.scene->bundle, key);
          std::lock_guard lock(mutex_);
          ++clip_builds_;
          // Bounded: the entries of scenes gone, then the least recently used.
          std::erase_if(clip_cache_, [](const auto& e) { return e.second.owner.expired(); });
          if (clip_cache_.size() >= 256) {
            clip_cache_.erase(
                std::min_element(clip_cache_.begin(), clip_cache_.end(),
                                 [](const auto& x, const auto& y) { return x.second.used < y.second.used; }));
          }
          clip_cache_[{b.job.scene.get(), key}] = {b.job.scene, mesh, ++clip_clock_};
          *slot = std::move(mesh);
        }
      } catch (const std::exception& e) {
        answer = RenderFailure{protocol::code::kRenderFailed, e.what()};
      }
    }
    std::optional<RenderJob> old;
    if (!answer) {
      std::lock_guard lock(mutex_);
      const auto n = newest_.find(b.session);
      if (n == newest_.end()) {
        b.job.done = nullptr;  // dropped while its volume was built: no answer
        answer = superseded_failure();
      } else if (stop_) {
        answer = shutting_down();
      } else if (n->second.seq == b.seq) {
        n->second.building = false;
        n->second.queued = b.seq;
        old = queue_.push(b.session, std::move(b.job));
      } else if (n->second.building && n->second.queued < b.seq) {
        // A newer job came and waits for its own volume, and none newer than this one went
        // to the queue: this frame is drawn meanwhile (a clip animation streamed faster than
        // its volumes build still shows frames), and the newer one supersedes it if it is
        // still queued when that one is ready.
        n->second.queued = b.seq;
        old = queue_.push(b.session, std::move(b.job));
      } else {
        answer = superseded_failure();  // a newer job is queued or drawn already
      }
    }
    cv_.notify_one();
    if (old && old->done) old->done(superseded_failure());
    if (answer && b.job.done) b.job.done(std::move(*answer));
  }
}

void RenderService::drop(SessionId session) {
  std::lock_guard lock(mutex_);
  queue_.drop(session);
  newest_.erase(session);  // a job waiting for its clip volume is forgotten too
}

std::uint64_t RenderService::clip_volumes_built() const {
  std::lock_guard lock(mutex_);
  return clip_builds_;
}

long RenderService::clip_triangles() const {
  std::lock_guard lock(mutex_);
  return clip_triangles_;
}

std::vector<protocol::SceneMemory> RenderService::gpu_memory() const {
  std::lock_guard lock(mutex_);
  return gpu_memory_;
}

std::uint64_t RenderService::frames_rendered() const {
  std::lock_guard lock(mutex_);
  return frames_;
}

void RenderService::run(std::promise<void>* started) {
  std::unique_ptr<renderer::EglContext> ctx;
  std::unique_ptr<renderer::VolumeRenderer> r;
  std::unique_ptr<GpuScenes> scenes;
  try {
    const std::vector<long> before = thread_ids();
    ctx = std::make_unique<renderer::EglContext>(opt_.egl);
    // Only a CPU rasterizer shares the cores with the encoder (a GPU driver's threads
    // submit work and are best left as they are).
    cpu_rasterizer_ = ctx->info().renderer.find("llvmpipe") != std::string::npos;
    if (cpu_rasterizer_) lower_threads_started_since(before);
    renderer::RendererOptions ropt;
    ropt.max_image_size = opt_.max_image_size;
    ropt.table_fetch = opt_.table_fetch;
    ropt.ray_volume_layout = opt_.ray_volume_layout;
    r = std::make_unique<renderer::VolumeRenderer>(*ctx, ropt);
    gl_info_ = ctx->info();
    texel_tables_ = r->texel_table_fetch();
    scenes = std::make_unique<GpuScenes>(*r);
    started->set_value();
  } catch (...) {
    started->set_exception(std::current_exception());
    return;
  }

  for (;;) {
    std::pair<SessionId, RenderJob> item;
    // What the last job left on the GPU, for /metrics (a few scenes of a few parts each).
    std::vector<protocol::SceneMemory> on_gpu = scenes->memory();
    {
      std::unique_lock lock(mutex_);
      gpu_memory_ = std::move(on_gpu);
      cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (stop_) break;
      item = std::move(*queue_.pop());
    }
    RenderJob& job = item.second;
    RenderResult result;
    if (cpu_rasterizer_) {
      // On a CPU the rasterizers and the encoder share the cores: a frame rendered while a
      // PNG frame is encoded slowed the encode to twice its own time (with 8 clients,
      // longer than the render in 3-5% of the frames). So no frame is rendered while a PNG
      // frame waits or is being encoded: each then has every core. JPEG frames (about 1 ms)
      // keep encoding beside the next render (docs/design.md).
      std::unique_lock lock(mutex_);
      encode_cv_.wait(lock, [&] { return png_to_encode_ == 0; });
    }
    try {
      const auto t0 = std::chrono::steady_clock::now();
      if (!job.scene) throw std::logic_error("a render job without a scene");
      const LoadedScene& sc = *job.scene;
      GpuScenes::Scene& g = scenes->acquire(job.scene);
      if (job.upload_only) {
        result = EncodedFrame{};
        if (job.done) job.done(std::move(result));
        continue;
      }
      std::vector<const renderer::GpuMesh*> meshes;
      if (job.arrows) {
        // One mesh at full length whatever the phase, scaled to it in the vertex shader.
        const renderer::ArrowPlane full = renderer::at_full_length(*job.arrows);
        meshes.push_back(&scenes->arrows(g, sc, full));
        job.view.arrow_length_scale = renderer::arrow_length(*job.arrows) / renderer::arrow_length(full);
        arrow_builds_.store(scenes->arrow_builds(), std::memory_order_relaxed);
      }
      if (job.surface_color) meshes.push_back(&scenes->surface(g, sc, *job.surface_color));
      for (const MeshDraw& d : job.meshes) meshes.push_back(&scenes->scene_mesh(g, sc, d));
      if (job.time_geometry) {
        meshes.push_back(&scenes->time_geometry(g, sc, *job.time_geometry, job.time_geometry_volume));
        time_uploads_.store(scenes->time_geometry_uploads(), std::memory_order_relaxed);
      }
      const renderer::GpuMesh* clip_mesh = nullptr;
      if (job.clip_volume) {
        clip_mesh = &scenes->clip_volume(g, sc, *job.clip_volume, job.clip_mesh);
        std::lock_guard lock(mutex_);
        clip_triangles_ = clip_mesh->index_count / 3;
      }
      if (job.clip_scene_mesh) {
        clip_mesh = &scenes->scene_clip_mesh(g, sc, *job.clip_scene_mesh);
        std::lock_guard lock(mutex_);
        clip_triangles_ = clip_mesh->index_count / 3;
      }
      scenes->view_scalars(g, sc, job.view);
      scenes->view_solids(g, sc, job.view);
      aux_uploads_.store(scenes->aux_uploads(), std::memory_order_relaxed);
      ToEncode enc;
      enc.image = r->render(g.volume, job.view, meshes, clip_mesh);
      enc.frame.render_ms = ms_since(t0);
      enc.frame.stats = r->last_stats();
      enc.frame.gpu_memory = GpuScenes::gpu_memory(g);
      enc.frame.arrows = job.arrows ? g.arrows : 0;
      enc.frame.still = job.still;
      enc.frame.format = job.format;
      enc.frame.width = enc.image.width;
      enc.frame.height = enc.image.height;
      enc.quality = job.quality;
      enc.done = std::move(job.done);
      std::unique_lock lock(mutex_);
      encode_cv_.wait(lock, [&] { return to_encode_.size() < kMaxToEncode; });
      if (enc.frame.format == protocol::ImageFormat::kPng) ++png_to_encode_;
      to_encode_.push_back(std::move(enc));
      lock.unlock();
      encode_cv_.notify_all();
      continue;  // the encoder answers the job
    } catch (const std::exception& e) {
      result = RenderFailure{protocol::code::kRenderFailed, e.what()};
    }
    // The job's hold on its scene ends before the next job looks for unheld scenes.
    job.scene.reset();
    if (job.done) job.done(std::move(result));
  }

  // Answer what is left, then release GL objects while the context is current.
  std::unique_lock lock(mutex_);
  while (auto left = queue_.pop()) {
    lock.unlock();
    if (left->second.done) left->second.done(RenderFailure{protocol::code::kBusy, "server is shutting down"});
    lock.lock();
  }
  lock.unlock();
  scenes.reset();
  {
    std::lock_guard gone(mutex_);
    gpu_memory_.clear();
  }
  r.reset();
  ctx.reset();
}

}  // namespace vlic::frame
