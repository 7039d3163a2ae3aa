#include "vlic/server/render_service.h"

#include "vlic/renderer/renderer.h"
#include "vlic/scene/time_volume.h"
#include "vlic/server/aux_volume.h"
#include "vlic/server/image_encode.h"

#include <glm/geometric.hpp>
#include <map>

#include <chrono>
#include <future>

namespace vlic::server {

namespace {
double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

RenderService::RenderService(std::shared_ptr<const scene::Bundle> bundle, const RenderServiceOptions& opt,
                             std::shared_ptr<const flow::VectorVolume> field,
                             std::shared_ptr<const flow::ByteVolume> aux,
                             std::shared_ptr<const scene::TriangleMesh> surface)
    : bundle_(std::move(bundle)),
      field_(std::move(field)),
      aux_(std::move(aux)),
      surface_(std::move(surface)),
      opt_(opt) {
  std::promise<void> started;
  auto ready = started.get_future();
  thread_ = std::thread([this, &started] { run(&started); });
  try {
    ready.get();  // rethrows a failure to create the context
  } catch (...) {
    thread_.join();
    throw;
  }
}

RenderService::~RenderService() { stop(); }

void RenderService::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void RenderService::submit(SessionId session, RenderJob job) {
  std::optional<RenderJob> old;
  bool stopping = false;
  {
    std::lock_guard lock(mutex_);
    stopping = stop_;
    if (stopping) {
      old = std::move(job);
    } else {
      old = queue_.push(session, std::move(job));
    }
  }
  cv_.notify_one();
  if (old && old->done) {
    old->done(stopping ? RenderFailure{protocol::code::kBusy, "server is shutting down"}
                       : RenderFailure{protocol::code::kSuperseded,
                                       "a newer render request of this session replaced it"});
  }
}

void RenderService::drop(SessionId session) {
  std::lock_guard lock(mutex_);
  queue_.drop(session);
}

long RenderService::clip_triangles() const {
  std::lock_guard lock(mutex_);
  return clip_triangles_;
}

std::uint64_t RenderService::frames_rendered() const {
  std::lock_guard lock(mutex_);
  return frames_;
}

void RenderService::run(std::promise<void>* started) {
  std::unique_ptr<renderer::EglContext> ctx;
  std::unique_ptr<renderer::VolumeRenderer> r;
  renderer::GpuVolume volume{};
  // The last arrow plot: rebuilt only when its plane changes.
  std::optional<renderer::ArrowPlane> arrow_plane;
  renderer::GpuMesh arrow_mesh;
  // The scene's surface, uploaded again when its colour changes.
  std::optional<glm::vec3> surface_color;
  renderer::GpuMesh surface_mesh;
  // Closed time volumes built for stencil clipping, by surfaces spanned.
  std::map<ClipVolumeKey, renderer::GpuMesh> clip_meshes;
  try {
    ctx = std::make_unique<renderer::EglContext>(opt_.egl);
    r = std::make_unique<renderer::VolumeRenderer>(*ctx,
                                                  renderer::RendererOptions{opt_.max_image_size});
    volume = upload_scene_volume(*r, *bundle_);
    if (aux_) r->upload_aux(volume, *aux_);
    gl_info_ = ctx->info();
    started->set_value();
  } catch (...) {
    started->set_exception(std::current_exception());
    return;
  }

  for (;;) {
    std::pair<SessionId, RenderJob> item;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (stop_) break;
      item = std::move(*queue_.pop());
    }
    RenderJob& job = item.second;
    RenderResult result;
    try {
      const auto t0 = std::chrono::steady_clock::now();
      std::vector<const renderer::GpuMesh*> meshes;
      if (job.arrows) {
        if (!field_) throw renderer::RendererError("this scene has no vector field loaded for arrow plots");
        if (arrow_plane != job.arrows) {
          arrow_plane.reset();
          const renderer::ArrowMesh am = renderer::build_arrows(*field_, bundle_->placement, *job.arrows,
                                                                bundle_->mask ? &*bundle_->mask : nullptr);
          arrow_mesh = r->upload_mesh(am.vertices, am.indices);
          arrow_plane = job.arrows;
        }
        meshes.push_back(&arrow_mesh);
      }
      if (job.surface_color) {
        if (!surface_ || surface_->indices.empty()) throw renderer::RendererError("this scene has no surface");
        if (surface_color != job.surface_color) {
          surface_color.reset();
          std::vector<renderer::MeshVertex> v(surface_->positions.size());
          for (std::size_t i = 0; i < v.size(); ++i) v[i] = {surface_->positions[i], surface_->normals[i], *job.surface_color};
          surface_mesh = r->upload_mesh(v, surface_->indices, /*lit=*/true, /*clipped=*/true);
          surface_color = job.surface_color;
        }
        meshes.push_back(&surface_mesh);
      }
      const renderer::GpuMesh* clip_mesh = nullptr;
      if (job.clip_volume) {
        if (!bundle_->time) throw renderer::RendererError("clip_geometry: this scene has no time surfaces");
        auto it = clip_meshes.find(*job.clip_volume);
        if (it == clip_meshes.end()) {
          if (clip_meshes.size() >= 64) clip_meshes.clear();  // bounded: at most 64 meshes kept
          const glm::dvec3 size = glm::dvec3(bundle_->lic8.dims().vec()) * bundle_->placement.spacing;
          const scene::ClipVolume cv =
              scene::clip_volume(*bundle_->time, job.clip_volume->first, job.clip_volume->width, glm::length(size));
          it = clip_meshes.emplace(*job.clip_volume, upload_clip_volume(*r, cv.mesh)).first;
        }
        clip_mesh = &it->second;
        std::lock_guard lock(mutex_);
        clip_triangles_ = clip_mesh->index_count / 3;
      }
      const renderer::Image img = r->render(volume, job.view, meshes, clip_mesh);
      const double render_ms = ms_since(t0);
      // TODO(perf): encode on a worker pool so the GPU thread only renders.
      const auto t1 = std::chrono::steady_clock::now();
      EncodedFrame f;
      f.bytes = encode_image(img, job.format, EncodeOptions{job.quality});
      f.encode_ms = ms_since(t1);
      f.render_ms = render_ms;
      f.stats = r->last_stats();
      f.still = job.still;
      f.format = job.format;
      f.width = img.width;
      f.height = img.height;
      result = std::move(f);
      std::lock_guard lock(mutex_);
      ++frames_;
    } catch (const std::exception& e) {
      result = RenderFailure{protocol::code::kRenderFailed, e.what()};
    }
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
  volume = {};
  arrow_mesh = {};
  surface_mesh = {};
  clip_meshes.clear();
  r.reset();
  ctx.reset();
}

}  // namespace vlic::server
