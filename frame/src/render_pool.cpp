#include "vlic/frame/render_pool.h"

#include <algorithm>
#include <stdexcept>

namespace vlic::frame {

RenderPool::RenderPool(std::vector<RenderBackend*> backends) : backends_(std::move(backends)) {
  if (backends_.empty() || std::find(backends_.begin(), backends_.end(), nullptr) != backends_.end()) {
    throw std::invalid_argument("RenderPool: needs at least one backend, none null");
  }
  sessions_.assign(backends_.size(), 0);
}

void RenderPool::submit(SessionId session, RenderJob job) {
  RenderBackend* to = nullptr;
  {
    std::lock_guard lock(mutex_);
    auto it = assigned_.find(session);
    if (it == assigned_.end()) {
      // The first of the least loaded: ties go to the lower device index.
      const auto least =
          static_cast<std::size_t>(std::min_element(sessions_.begin(), sessions_.end()) - sessions_.begin());
      it = assigned_.emplace(session, least).first;
      ++sessions_[least];
    }
    to = backends_[it->second];
  }
  to->submit(session, std::move(job));  // outside the lock: a superseded job's callback runs here
}

void RenderPool::drop(SessionId session) {
  RenderBackend* to = nullptr;
  {
    std::lock_guard lock(mutex_);
    const auto it = assigned_.find(session);
    if (it == assigned_.end()) return;
    to = backends_[it->second];
    --sessions_[it->second];
    assigned_.erase(it);
  }
  to->drop(session);
}

std::vector<protocol::SceneMemory> RenderPool::gpu_memory() const {
  std::vector<protocol::SceneMemory> all;
  for (const RenderBackend* b : backends_) {
    for (protocol::SceneMemory& sm : b->gpu_memory()) all.push_back(std::move(sm));
  }
  return sum_by_scene(all);
}

int RenderPool::backend_of(SessionId session) const {
  std::lock_guard lock(mutex_);
  const auto it = assigned_.find(session);
  return it == assigned_.end() ? -1 : static_cast<int>(it->second);
}

std::vector<std::size_t> RenderPool::load() const {
  std::lock_guard lock(mutex_);
  return sessions_;
}

}  // namespace vlic::frame
