#include "vlic/flow/streamline.h"

#include <algorithm>
#include <cmath>

namespace vlic::flow {

const char* to_string(StreamlineStatus s) {
  switch (s) {
    case StreamlineStatus::kOk:
      return "ok";
    case StreamlineStatus::kLeftDomain:
      return "left_domain";
    case StreamlineStatus::kCriticalPoint:
      return "critical_point";
    case StreamlineStatus::kNonFinite:
      return "non_finite";
    case StreamlineStatus::kStepLimit:
      return "step_limit";
  }
  return "unknown";
}

}  // namespace vlic::flow
