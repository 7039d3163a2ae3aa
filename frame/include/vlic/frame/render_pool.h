// Several render backends (one RenderService per EGL device) behind one: each session is
// served by one of them for its whole life (its scenes' GPU copies live there), the one
// with the fewest sessions when it first renders.
#pragma once

#include "vlic/frame/render_service.h"

#include <cstddef>
#include <mutex>
#include <unordered_map>
#include <vector>

namespace vlic::frame {

class RenderPool final : public RenderBackend {
 public:
  /// `backends` must outlive the pool; at least one.
  explicit RenderPool(std::vector<RenderBackend*> backends);

  void submit(SessionId session, RenderJob job) override;
  void drop(SessionId session) override;  // also ends the session's assignment
  /// Every backend's, summed by scene and part (each holds its own copy).
  [[nodiscard]] std::vector<protocol::SceneMemory> gpu_memory() const override;

  /// The backend serving `session` (-1: none yet).
  [[nodiscard]] int backend_of(SessionId session) const;
  /// Sessions assigned to each backend.
  [[nodiscard]] std::vector<std::size_t> load() const;

 private:
  std::vector<RenderBackend*> backends_;
  mutable std::mutex mutex_;
  std::unordered_map<SessionId, std::size_t> assigned_;
  std::vector<std::size_t> sessions_;  // per backend
};

}  // namespace vlic::frame
