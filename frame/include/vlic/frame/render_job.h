// A render job and its answer: what sessions submit and get back, apart from the service
// that draws them (render_service.h), so that the sessions and the transport see no GL
// context, renderer or scene upload.
#pragma once

#include "vlic/frame/render_queue.h"
#include "vlic/frame/view_translate.h"
#include "vlic/protocol/messages.h"
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/frame_stats.h"
#include "vlic/renderer/view_state.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace vlic::flow {
struct TriMesh;
}  // namespace vlic::flow

namespace vlic::frame {

struct LoadedScene;

struct EncodedFrame {
  std::vector<std::uint8_t> bytes;  // the encoded image
  protocol::ImageFormat format = protocol::ImageFormat::kPng;
  int width = 0;
  int height = 0;
  double render_ms = 0.0;
  double encode_ms = 0.0;
  renderer::FrameStats stats;  // what the renderer did for it
  int arrows = 0;              // arrows of its arrow plot (0: none drawn)
  bool still = false;          // the still frame after interactive ones
  // Its scene on the GPU that drew it, by part (GpuScenes::gpu_memory): textures and meshes.
  std::vector<protocol::MemoryPart> gpu_memory;
};

struct RenderFailure {
  std::string code;  // protocol::code::*
  std::string message;
};

/// The answer to a job that a newer one of the same session replaced before it was drawn.
[[nodiscard]] RenderFailure superseded_failure();

/// `parts` summed by scene name and part, in name and part order (scenes without parts
/// left out): a scene held twice (two GPUs, or an old and a reloaded copy) counts once.
[[nodiscard]] std::vector<protocol::SceneMemory> sum_by_scene(const std::vector<protocol::SceneMemory>& parts);

/// A job's failure as an exception: RenderService::render_now and preload throw it.
class RenderFailed : public std::runtime_error {
 public:
  explicit RenderFailed(RenderFailure f) : std::runtime_error(f.code + ": " + f.message), failure(std::move(f)) {}
  RenderFailure failure;
};

using RenderResult = std::variant<EncodedFrame, RenderFailure>;
/// Called exactly once per submitted job, except for one still pending (queued, or waiting
/// for its clip volume) when its session is dropped: a job already taken for drawing or
/// encoding is answered anyway. Called on the render, the encoder or the clip-volume
/// builder thread, or on the submitting thread for a job superseded there or submitted
/// after stop(): keep it short and thread-safe.
using RenderCallback = std::function<void(RenderResult)>;

struct RenderJob {
  std::shared_ptr<const LoadedScene> scene;  // what to draw (kept on the GPU while jobs name it)
  renderer::ViewState view;
  std::optional<renderer::ArrowPlane> arrows;  // an arrow plot drawn with the volume
  std::optional<glm::vec3> surface_color;      // draw the scene's surface in this colour
  std::vector<MeshDraw> meshes;                // the scene's mesh files drawn as context geometry
  std::optional<int> clip_scene_mesh;          // stencil clipping by this scene mesh (a clip solid)
  std::optional<ClipVolumeKey> clip_volume;    // stencil clipping by this closed time volume
  // That volume's mesh: RenderService::submit fills it in, from its cache or after
  // building it on its builder thread (never the render thread).
  std::shared_ptr<const flow::TriMesh> clip_mesh;
  std::optional<TimeGeometryKey> time_geometry;  // time surfaces or a closed time volume drawn as geometry
  // Its closed time volume's mesh (with TimeGeometryKey::volume), filled in as clip_mesh is.
  std::shared_ptr<const flow::TriMesh> time_geometry_volume;
  protocol::ImageFormat format = protocol::ImageFormat::kPng;
  int quality = 90;
  bool still = false;        // passed on to the frame
  bool upload_only = false;  // only make sure the scene is on the GPU (answered with an empty frame)
  RenderCallback done;
};

/// Where render jobs go: RenderService, or a fake in tests.
class RenderBackend {
 public:
  virtual ~RenderBackend() = default;
  /// Queues a job; a pending job of the same session is answered "superseded".
  virtual void submit(SessionId session, RenderJob job) = 0;
  /// Forgets a session's pending job (its callback is not called).
  virtual void drop(SessionId session) = 0;
  /// The GPU memory of each scene on the GPU by part, as of the last job drawn, in scene
  /// name order. Thread-safe.
  [[nodiscard]] virtual std::vector<protocol::SceneMemory> gpu_memory() const = 0;
};

}  // namespace vlic::frame
