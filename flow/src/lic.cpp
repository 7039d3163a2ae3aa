#include "vlic/flow/lic.h"

#include "vlic/flow/field.h"
#include "vlic/flow/sampler.h"
#include "vlic/flow/streamline.h"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>

namespace vlic::flow {

void check_lic_options(const LicOptions& opt) {
  if (!(opt.length_voxels > 0.0f && opt.length_voxels <= 512.0f)) {
    throw std::invalid_argument("lic.length_voxels is " + std::to_string(opt.length_voxels) +
                                ", must be in (0, 512]");
  }
  if (!(opt.step_voxels > 0.0f && opt.step_voxels <= 4.0f)) {
    throw std::invalid_argument("lic.step_voxels is " + std::to_string(opt.step_voxels) +
                                ", must be in (0, 4]");
  }
  if (!(opt.critical_speed_rel >= 0.0f && opt.critical_speed_rel < 1.0f)) {
    throw std::invalid_argument("lic.critical_speed_rel must be in [0, 1)");
  }
}

ScalarVolume lic_direct(const VectorVolume& field, const ScalarVolume& noise,
                        const LicOptions& opt, const ProgressFn& progress) {
  check_lic_options(opt);
  if (!(field.dims() == noise.dims())) {
    throw std::invalid_argument("lic: field and noise volumes differ in size");
  }
  const Dims d = field.dims();
  const DirectionField dir(field, max_speed(field), opt.critical_speed_rel);
  const int n = std::max(1, static_cast<int>(std::lround(opt.length_voxels / opt.step_voxels)));
  const float h = opt.step_voxels;

  ScalarVolume out(d);
  std::atomic<long> rows_done{0};
  const long rows_total = static_cast<long>(d.y) * d.z;
  std::mutex progress_mutex;

  tbb::parallel_for(
      tbb::blocked_range2d<int>(0, d.z, 0, d.y), [&](const tbb::blocked_range2d<int>& r) {
        for (int k = r.rows().begin(); k != r.rows().end(); ++k) {
          for (int j = r.cols().begin(); j != r.cols().end(); ++j) {
            for (int i = 0; i < d.x; ++i) {
              const glm::vec3 seed(i, j, k);
              float sum = noise.at(i, j, k);
              int count = 1;
              for (const float sign : {1.0f, -1.0f}) {
                glm::vec3 p = seed;
                for (int s = 0; s < n; ++s) {
                  if (rk4_step(dir, p, sign * h) != StreamlineStatus::kOk) break;
                  sum += sample_trilinear(noise, p);
                  ++count;
                }
              }
              out.at(i, j, k) = sum / static_cast<float>(count);
            }
          }
        }
        const long done = rows_done += static_cast<long>(r.rows().size()) * r.cols().size();
        if (progress) {
          std::lock_guard lock(progress_mutex);
          progress(static_cast<double>(done) / static_cast<double>(rows_total));
        }
      });
  return out;
}

}  // namespace vlic::flow
