// Line integral convolution of a noise volume along the streamlines of a vector field.
#pragma once

#include "vlic/flow/volume.h"

#include <functional>

namespace vlic::flow {

/// Parameters of the LIC. Units are voxels.
struct LicOptions {
  float length_voxels = 10.0f;       // L: kernel half-length in arc length, voxels, (0, 512]
  float step_voxels = 0.5f;          // h: arc length between samples, voxels, (0, 4]
  float critical_speed_rel = 1e-6f;  // critical-point threshold relative to max speed, [0, 1)
};

/// Throws std::invalid_argument naming the parameter when `opt` is out of range.
void check_lic_options(const LicOptions& opt);

/// Progress callback: fraction done in [0, 1]. Called from worker threads, one call at
/// a time (the LIC serialises the calls).
using ProgressFn = std::function<void(double)>;

/// Direct LIC with the box kernel of the paper's equation 2:
///   I(x0) = 1/(2n+1) * sum_{i=-n..n} T(x_i),  n = round(L / h),
/// where x_i are RK4 points at arc length i*h along the streamline through the voxel
/// centre x0, and T is the noise sampled trilinearly. Where the streamline ends early
/// (domain boundary, critical point, non-finite field) the sum runs over the points
/// reached and is normalised by their count. Every voxel traces its own streamline: the
/// reference method. Multithreaded; the output does not depend on the thread count.
/// Cost: about 2n * 4 field samples per voxel.
[[nodiscard]] ScalarVolume lic_direct(const VectorVolume& field, const ScalarVolume& noise,
                                      const LicOptions& opt, const ProgressFn& progress = {});

}  // namespace vlic::flow
