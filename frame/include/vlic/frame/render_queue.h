// The render queue's policy, apart from any thread or GPU: at most one pending job per
// session (a newer one supersedes the older), served round-robin between sessions in
// the order they first queued. Not thread-safe by itself; RenderService locks it.
#pragma once

#include <cstdint>
#include <deque>
#include <optional>
#include <unordered_map>
#include <utility>

namespace vlic::frame {

using SessionId = std::uint64_t;

template <class Job>
class RenderQueue {
 public:
  /// Queues `job` for `session`; returns the job it superseded, if any. A superseding
  /// job keeps the older one's place in line, so a busy session cannot starve others
  /// by re-queueing, nor lose its turn.
  std::optional<Job> push(SessionId session, Job job) {
    auto it = pending_.find(session);
    if (it != pending_.end()) return std::exchange(it->second, std::move(job));
    pending_.emplace(session, std::move(job));
    order_.push_back(session);
    return std::nullopt;
  }

  /// Takes the next job, oldest session first.
  std::optional<std::pair<SessionId, Job>> pop() {
    while (!order_.empty()) {
      const SessionId s = order_.front();
      order_.pop_front();
      auto it = pending_.find(s);
      if (it == pending_.end()) continue;  // removed by drop()
      std::pair<SessionId, Job> out{s, std::move(it->second)};
      pending_.erase(it);
      return out;
    }
    return std::nullopt;
  }

  /// Removes the pending job of a session that went away.
  std::optional<Job> drop(SessionId session) {
    auto it = pending_.find(session);
    if (it == pending_.end()) return std::nullopt;
    Job j = std::move(it->second);
    pending_.erase(it);
    return j;
  }

  [[nodiscard]] std::size_t size() const { return pending_.size(); }
  [[nodiscard]] bool empty() const { return pending_.empty(); }

 private:
  std::unordered_map<SessionId, Job> pending_;
  std::deque<SessionId> order_;
};

}  // namespace vlic::frame
