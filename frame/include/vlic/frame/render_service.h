// The render thread: owns the EGL context and every GL object; other threads submit
// jobs and get encoded frames back through callbacks.
#pragma once

#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/render_job.h"
#include "vlic/frame/render_queue.h"
#include "vlic/renderer/egl_context.h"
#include "vlic/renderer/renderer.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <utility>

namespace vlic::frame {

struct RenderServiceOptions {
  renderer::EglOptions egl;
  int max_image_size = 4096;  // pixels per side
  renderer::TableFetch table_fetch = renderer::TableFetch::kAuto;
  renderer::RayVolumeLayout ray_volume_layout = renderer::RayVolumeLayout::kZPairs;
  // Called on the builder thread just before each clip volume is built: tests hold it to
  // order events; empty in the server.
  std::function<void()> before_clip_build;
};

class RenderService final : public RenderBackend {
 public:
  /// Starts the render thread and creates the context. A scene is uploaded when a job
  /// first names it (or by preload), and its GPU objects are released at the render
  /// thread's next job after its last holder (a job, a session, the registry's recent
  /// scenes) has let it go (or at stop()).
  /// Throws renderer::RendererError when no context (or renderer) can be made.
  explicit RenderService(const RenderServiceOptions& opt);
  ~RenderService() override;  // stop()
  /// Stops the render thread and joins it; pending jobs are answered "busy". Idempotent.
  /// Call it before destroying whatever the callbacks post to.
  void stop();
  RenderService(const RenderService&) = delete;
  RenderService& operator=(const RenderService&) = delete;

  void submit(SessionId session, RenderJob job) override;
  void drop(SessionId session) override;
  [[nodiscard]] std::vector<protocol::SceneMemory> gpu_memory() const override;
  /// Uploads `scene` now (on the render thread) so that its first frame does not wait for
  /// it; returns once done. Throws RenderFailed when the upload fails (or the service has
  /// stopped).
  void preload(std::shared_ptr<const LoadedScene> scene);
  /// Renders and encodes `job` (its `done` is replaced) and waits for it: the one-frame
  /// path of `vlic-server render`. Throws RenderFailed with the failure's code and message.
  /// One caller at a time: with preload, it shares one session, whose newer job replaces
  /// a pending one ("superseded").
  [[nodiscard]] EncodedFrame render_now(RenderJob job);

  [[nodiscard]] const renderer::GlInfo& gl_info() const { return gl_info_; }
  /// Whether this thread's renderer reads its tables by texelFetch (RendererOptions::table_fetch, resolved).
  [[nodiscard]] bool texel_table_fetch() const { return texel_tables_; }
  [[nodiscard]] std::uint64_t frames_rendered() const;
  /// Triangles of the last closed time volume drawn for stencil clipping (0: none yet).
  [[nodiscard]] long clip_triangles() const;
  /// Closed time volumes built so far (each once per scene while it stays cached).
  [[nodiscard]] std::uint64_t clip_volumes_built() const;
  /// Arrow plots built and uploaded so far: once per plane, whatever its phase.
  [[nodiscard]] std::uint64_t arrow_plots_built() const { return arrow_builds_.load(std::memory_order_relaxed); }
  /// Time geometry meshes uploaded so far (one per shape and colour while it stays cached,
  /// whatever its opacity).
  [[nodiscard]] std::uint64_t time_geometry_uploads() const { return time_uploads_.load(std::memory_order_relaxed); }
  /// Scalars uploaded into aux slots so far (the render thread's; each once per scene).
  [[nodiscard]] std::uint64_t aux_uploads() const { return aux_uploads_.load(std::memory_order_relaxed); }

 private:
  static constexpr SessionId kPreloadSession = 0;  // preload's and render_now's jobs (sessions count from 1)
  // Frames rendered and waiting for the encoder thread, in order.
  struct ToEncode {
    renderer::Image image;
    EncodedFrame frame;  // everything but the bytes and the encode time
    int quality = 90;
    RenderCallback done;
  };
  static constexpr std::size_t kMaxToEncode = 2;  // the render thread waits beyond this
  void run(std::promise<void>* started);
  void encode_loop();
  // Builds the closed time volumes jobs wait for (scene::clip_volume: tens of ms), so that
  // the render thread goes on with other sessions' frames meanwhile.
  void build_loop();

  RenderServiceOptions opt_;
  renderer::GlInfo gl_info_;
  bool texel_tables_ = false;  // set before the constructor returns
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  RenderQueue<RenderJob> queue_;
  bool stop_ = false;
  std::uint64_t frames_ = 0;
  std::vector<protocol::SceneMemory> gpu_memory_;  // under mutex_: GpuScenes::memory after the last job
  long clip_triangles_ = 0;
  std::deque<ToEncode> to_encode_;  // under mutex_
  std::condition_variable encode_cv_;
  bool encode_stop_ = false;
  int png_to_encode_ = 0;        // under mutex_: PNG frames handed to the encoder, not yet encoded
  bool cpu_rasterizer_ = false;  // the render thread's: GL is llvmpipe (run())
  // Jobs waiting for their clip volume, in order, each with its session's job number.
  struct ClipBuild {
    SessionId session = 0;
    std::uint64_t seq = 0;
    RenderJob job;
  };
  std::deque<ClipBuild> builds_;  // under mutex_
  std::condition_variable build_cv_;
  // Under mutex_: each session's newest job, whether it waits for its clip volume, and the
  // newest of its jobs that went into the render queue (none older may follow it there).
  struct Newest {
    std::uint64_t seq = 0;
    bool building = false;
    std::uint64_t queued = 0;
  };
  std::unordered_map<SessionId, Newest> newest_;
  std::uint64_t seq_ = 0;  // under mutex_
  // Built clip volumes by scene and key; `owner` tells a live scene from a new one at the
  // same address.
  struct CachedClip {
    std::weak_ptr<const LoadedScene> owner;
    std::shared_ptr<const flow::TriMesh> mesh;
    std::uint64_t used = 0;  // clip_clock_ at its last use: the least recent goes first
  };
  std::map<std::pair<const LoadedScene*, ClipVolumeKey>, CachedClip> clip_cache_;  // under mutex_
  std::uint64_t clip_clock_ = 0;                                                   // under mutex_
  std::uint64_t clip_builds_ = 0;                                                  // under mutex_
  std::atomic<std::uint64_t> arrow_builds_{0};  // the render thread's GpuScenes::arrow_builds()
  std::atomic<std::uint64_t> time_uploads_{0};  // the render thread's GpuScenes::time_geometry_uploads()
  std::atomic<std::uint64_t> aux_uploads_{0};   // the render thread's GpuScenes::aux_uploads()
  // The cached mesh of `job`'s closed time volume `key` (null: none), marked used. Call
  // with mutex_ held.
  std::shared_ptr<const flow::TriMesh> cached_clip(const RenderJob& job, const ClipVolumeKey& key);
  // Fills in the meshes of `job`'s closed time volumes (clip_mesh, time_geometry_volume)
  // that the cache has. Call with mutex_ held.
  void fill_cached(RenderJob& job);
  std::thread thread_;
  std::thread encoder_;  // one thread, so that a session's frames leave in the order rendered
  std::thread builder_;
};

}  // namespace vlic::frame
