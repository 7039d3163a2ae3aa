#include "vlic/flow/volume.h"

namespace vlic::flow {

void check_dims(const Dims& d) {
  auto axis = [](int n, const char* name) {
    if (n < 1 || n > kMaxAxisVoxels) {
      throw std::invalid_argument(std::string("volume size along ") + name + " is " +
                                  std::to_string(n) + ", must be in [1, " +
                                  std::to_string(kMaxAxisVoxels) + "]");
    }
  };
  axis(d.x, "x");
  axis(d.y, "y");
  axis(d.z, "z");
  if (d.count() > kMaxTotalVoxels) {
    throw std::invalid_argument("volume of " + std::to_string(d.count()) +
                                " voxels exceeds the limit of " + std::to_string(kMaxTotalVoxels));
  }
}

}  // namespace vlic::flow
