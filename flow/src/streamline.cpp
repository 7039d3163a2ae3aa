#include "vlic/flow/streamline.h"

#include <algorithm>
#include <cmath>

namespace vlic::flow {

const char* to_string(StreamlineStatus s) {
  switch (s) {
    case StreamlineStatus::kOk: return "ok";
    case StreamlineStatus::kLeftDomain: return "left_domain";
    case StreamlineStatus::kCriticalPoint: return "critical_point";
    case StreamlineStatus::kNonFinite: return "non_finite";
    case StreamlineStatus::kStepLimit: return "step_limit";
  }
  return "unknown";
}

Streamline trace_streamline(const DirectionField& f, glm::vec3 seed, int direction,
                            const StreamlineOptions& opt) {
  Streamline line;
  line.points.push_back(seed);
  const float h = opt.step_voxels * (direction < 0 ? -1.0f : 1.0f);
  const auto wanted = static_cast<long>(std::ceil(opt.length_voxels / opt.step_voxels - 1e-4f));
  const long steps = std::min<long>(wanted, opt.max_steps);
  glm::vec3 p = seed;
  for (long n = 0; n < steps; ++n) {
    const StreamlineStatus s = rk4_step(f, p, h);
    if (s != StreamlineStatus::kOk) {
      line.status = s;
      return line;
    }
    line.points.push_back(p);
  }
  line.status = steps < wanted ? StreamlineStatus::kStepLimit : StreamlineStatus::kOk;
  return line;
}

}  // namespace vlic::flow
