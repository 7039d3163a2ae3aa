// The render thread: owns the EGL context and every GL object; other threads submit
// jobs and get encoded frames back through callbacks.
#pragma once

#include "vlic/protocol/messages.h"
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/egl_context.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/view_state.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/surface.h"
#include "vlic/server/render_queue.h"
#include "vlic/server/view_translate.h"

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <variant>
#include <vector>

namespace vlic::server {

struct EncodedFrame {
  std::vector<std::uint8_t> bytes;  // the encoded image
  protocol::ImageFormat format = protocol::ImageFormat::kPng;
  int width = 0;
  int height = 0;
  double render_ms = 0.0;
  double encode_ms = 0.0;
  renderer::FrameStats stats;  // what the renderer did for it
  bool still = false;          // the still frame after interactive ones
};

struct RenderFailure {
  std::string code;  // protocol::code::*
  std::string message;
};

using RenderResult = std::variant<EncodedFrame, RenderFailure>;
/// Called exactly once per submitted job, on the render thread (or on the submitting
/// thread for a superseded job): keep it short and thread-safe.
using RenderCallback = std::function<void(RenderResult)>;

struct RenderJob {
  renderer::ViewState view;
  std::optional<renderer::ArrowPlane> arrows;  // an arrow plot drawn with the volume
  std::optional<glm::vec3> surface_color;      // draw the scene's surface in this colour
  std::optional<ClipVolumeKey> clip_volume;    // stencil clipping by this closed time volume
  protocol::ImageFormat format = protocol::ImageFormat::kPng;
  int quality = 90;
  bool still = false;  // passed on to the frame
  RenderCallback done;
};

struct RenderServiceOptions {
  renderer::EglOptions egl;
  int max_image_size = 4096;  // pixels per side
};

class RenderService {
 public:
  /// Starts the render thread, creates the context and uploads the scene's volume.
  /// `field` (optional) is the scene's vector field for arrow plots; without it a job
  /// with arrows fails with render_failed. Throws renderer::RendererError when no context
  /// can be made.
  /// `aux` (optional, same grid) is the second volume of voi and fusion.
  RenderService(std::shared_ptr<const scene::Bundle> bundle, const RenderServiceOptions& opt,
                std::shared_ptr<const flow::VectorVolume> field = nullptr,
                std::shared_ptr<const flow::ByteVolume> aux = nullptr,
                std::shared_ptr<const scene::TriangleMesh> surface = nullptr);
  ~RenderService();  // stop()
  /// Stops the render thread and joins it; pending jobs are answered "busy". Idempotent.
  /// Call it before destroying whatever the callbacks post to.
  void stop();
  RenderService(const RenderService&) = delete;
  RenderService& operator=(const RenderService&) = delete;

  /// Queues a job; a pending job of the same session is answered "superseded".
  void submit(SessionId session, RenderJob job);
  /// Forgets a session's pending job (its callback is not called).
  void drop(SessionId session);

  [[nodiscard]] const renderer::GlInfo& gl_info() const { return gl_info_; }
  [[nodiscard]] std::uint64_t frames_rendered() const;
  /// Triangles of the last closed time volume drawn for stencil clipping (0: none yet).
  [[nodiscard]] long clip_triangles() const;

 private:
  void run(std::promise<void>* started);

  std::shared_ptr<const scene::Bundle> bundle_;
  std::shared_ptr<const flow::VectorVolume> field_;
  std::shared_ptr<const flow::ByteVolume> aux_;
  std::shared_ptr<const scene::TriangleMesh> surface_;
  RenderServiceOptions opt_;
  renderer::GlInfo gl_info_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  RenderQueue<RenderJob> queue_;
  bool stop_ = false;
  std::uint64_t frames_ = 0;
  long clip_triangles_ = 0;
  std::thread thread_;
};

}  // namespace vlic::server
