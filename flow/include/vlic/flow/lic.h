// Line integral convolution of a noise volume along the streamlines of a vector field:
// the direct method (the reference) and FastLIC (Stalling & Hege 1995).
#pragma once

#include "vlic/flow/streamline.h"
#include "vlic/flow/volume.h"

#include <functional>

namespace vlic::flow {

/// How FastLIC turns the running kernel sums along its long streamlines into voxel values.
/// Each sum is the LIC at a streamline point p, up to half a voxel from the centre c of the
/// voxel nearest to it, where the direct method computes the LIC at c itself.
enum class FastDeposit {
  /// The sum at p as it is, weighted by the tent (1 - 2|dx|)(1 - 2|dy|)(1 - 2|dz|) of
  /// d = c - p (Stalling & Hege's deposit, with the tent). Error against the direct method:
  /// about 0.42 of the LIC's standard deviation at L = 10.
  kNearest,
  /// The sum moved to c to first order: plus the kernel mean of the noise gradient along
  /// the line, dotted with d (the line through c taken as the line through p shifted by d),
  /// weighted by 1 / (1e-4 + |d|^3). The noise is trilinear, so its gradient jumps at every
  /// cell face a shifted sample crosses; that error grows as |d|^1.5, hence the weight.
  /// About 0.27 of the standard deviation at L = 10, for about 10% more time.
  kGradient,
};

/// Parameters of the LIC. Units are voxels.
struct LicOptions {
  float length_voxels = 10.0f;       // L: kernel half-length in arc length, voxels, (0, 512]
  float step_voxels = 0.5f;          // h: arc length between samples, voxels, (0, 4]
  float critical_speed_rel = 1e-6f;  // critical-point threshold relative to max speed, [0, 1)
  Integrator integrator = Integrator::kRk4;
  Dp54Options dp54;  // when integrator == kDp54
  // FastLIC only:
  // A voxel with fewer hits seeds a long streamline when a scan reaches it, [1, 64]: RK4
  // scans each block twice (the first skipping voxels a line in flight will reach), DP5(4)
  // once, and a line that ends at once (a critical point) adds one hit, so such voxels may
  // end with fewer (LicStats::min_hits).
  int min_hits = 1;
  float extension = 3.0f;  // long streamlines: up to (1 + extension) L per side, [0, 64]
  int block_voxels = 32;   // side of the independent blocks, [8, 256]
  FastDeposit deposit = FastDeposit::kGradient;
};

/// Throws std::invalid_argument naming the parameter when `opt` is out of range.
void check_lic_options(const LicOptions& opt);

/// Progress callback: fraction done in [0, 1]. Called from worker threads, one call at
/// a time (the LIC serialises the calls).
using ProgressFn = std::function<void(double)>;

/// What a LIC reads. `field` is in world units per unit time; `voxel_scale` (1 / spacing,
/// from the placement) turns it into voxel space. Voxels where `mask` (when given) is 0
/// are outside the volume of interest: their vectors count as zero, so no streamline
/// enters them, and their output is 0.
struct LicInput {
  const VectorVolume* field = nullptr;
  const ScalarVolume* noise = nullptr;  // the input texture T, same dims
  const ByteVolume* mask = nullptr;     // optional, same dims
  glm::vec3 voxel_scale{1.0f};
  /// The field's largest speed, to which `critical_speed_rel` is relative; 0: taken from
  /// `field`. A LIC by planes whose field holds only a window of the whole one (a slab of
  /// a bake) must give the whole field's.
  float field_scale = 0.0f;
  /// The field's vectors are already zero where `mask` is 0, so the LIC makes no masked
  /// copy of it (a bake by slabs zeroes its window: a copy would be the whole field).
  bool field_masked = false;
};

/// Statistics of a LIC run.
struct LicStats {
  double streamlines = 0;  // streamlines traced (direct: 2 per voxel, masked voxels too)
  double steps = 0;        // integrator steps
  double min_hits = 0;     // FastLIC: the fewest hits of a voxel in the mask (0 if none)
  double mean_hits = 0;    // FastLIC: the mean hits of a voxel in the mask (0 if none)
};

/// Direct LIC with the box kernel of the paper's equation 2:
///   I(x0) = 1/(2n+1) * sum_{i=-n..n} T(x_i),  n = round(L / h),
/// where x_i are points at arc length i*h along the streamline through the voxel centre
/// x0 and T is the noise sampled trilinearly. Where the streamline ends early (domain
/// boundary, critical point, non-finite field) the sum runs over the points reached and
/// is normalised by their count. Every voxel traces its own streamline: the reference.
/// With RK4, eight voxels are traced in lock-step (rk4_lanes_step), with the bits of
/// tracing them one by one. Multithreaded; the output does not depend on the thread count.
/// Cost: about 2n RK4 steps (8n field samples) per voxel.
[[nodiscard]] ScalarVolume lic_direct(const LicInput& in, const LicOptions& opt, const ProgressFn& progress = {},
                                      LicStats* stats = nullptr);

/// FastLIC: the volume is cut into independent blocks (block_voxels^3); in each, voxels
/// are visited in a fixed order and every voxel with fewer than min_hits hits seeds a long
/// streamline ((1 + extension) L per side). With RK4 eight streamlines are traced in
/// lock-step: lane l visits octant l of the block in x-fastest order (then helps the octant
/// with most voxels left), so that the eight seeds lie far apart, and a line is deposited
/// as soon as it is complete, lanes in a fixed order. DP5(4) traces one streamline at a
/// time, visiting the block in x-fastest order. A running box sum along it gives the LIC value
/// at every point whose full kernel lies on the line (or is cut by a real end of the
/// streamline, as in the direct method); each such value is added to the nearest voxel
/// inside the block, which counts a hit, weighted by a tent (1 at the voxel centre, 0 at
/// its faces) so that values taken far from the centre count little. A voxel's result is
/// the weighted mean of its hits.
/// Deterministic: the output does not depend on the thread count.
[[nodiscard]] ScalarVolume lic_fast(const LicInput& in, const LicOptions& opt, const ProgressFn& progress = {},
                                    LicStats* stats = nullptr);

/// The planes k0 <= k < k1 of lic_direct(in, opt) (`fast`: of lic_fast) into `out`, which
/// has the field's dims (other planes are left as they are): the same bits as the whole
/// LIC's there. Such a LIC reads the field, the noise and the mask only at planes within
/// lic_reach_planes(opt, fast) of [k0, k1), so the rest of those volumes may hold anything
/// (a bake by slabs fills only that window), given `in.field_scale`. FastLIC: k0 and k1
/// must be multiples of `block_voxels` (k1 may be the last plane's end), so that each of
/// its blocks lies in one slab. `stats` covers the planes alone. Throws
/// std::invalid_argument for a bad range or `out`.
void lic_planes(const LicInput& in, const LicOptions& opt, bool fast, int k0, int k1, ScalarVolume& out,
                const ProgressFn& progress = {}, LicStats* stats = nullptr);

/// How many planes beyond [k0, k1) lic_planes may read: the farthest a streamline point,
/// an integrator stage or a trilinear corner can lie from the planes it serves. RK4: n h
/// for the direct method and (n + 2) h beyond the block for FastLIC (a line stops n + 1
/// points after leaving it), plus one step for the stages. DP5(4) stages may lie 25 h
/// from the step's start (the sum of its tableau's |a_ij|), and FastLIC's DP5(4) lines
/// run their whole (1 + extension) L; a DP5(4) step may move 1.645 h (its output row's sum
/// of |b_i|). Plus two planes for the corners and rounding.
[[nodiscard]] int lic_reach_planes(const LicOptions& opt, bool fast);

/// Convenience: direct LIC with unit voxel scale and no mask.
[[nodiscard]] ScalarVolume lic_direct(const VectorVolume& field, const ScalarVolume& noise, const LicOptions& opt,
                                      const ProgressFn& progress = {});

}  // namespace vlic::flow
