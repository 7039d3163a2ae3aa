// Subset volumes (paper §6, Fig. 7): every voxel gets the index of the pair of adjacent
// time surfaces it lies between, in two forms. Lagrangian, as the paper: the closed time
// volume between surfaces k and k+1 is voxelized. Eulerian: the arrival-time field tau(x),
// found by tracing each voxel backwards in time to the seed; subsets are floor(tau / dt),
// time surfaces are iso-surfaces of tau, and intersecting surfaces cannot make the
// assignment ambiguous. Then the paper's merge into one 8-bit volume (§6, §8).
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"

#include <cstdint>
#include <limits>
#include <vector>

namespace vlic::flow {

/// 1 at every voxel centre inside the closed mesh, 0 outside: parity of the crossings of
/// a ray along +x from the centre (a self-intersecting mesh counts by parity too). Exact
/// for the voxel centres; a ray through an edge or vertex is counted by one of the
/// triangles sharing it (a top-left rule on the yz projection), and a crossing at a
/// centre's own x counts only for the centres before it (centre i is inside when an odd
/// number of crossings lie at x > i), so centres on the surface go to one side
/// consistently (a box with corners on centres holds exactly its extent in voxels).
/// Throws std::invalid_argument for an index out of range, a non-finite vertex, bad dims
/// or a placement whose origin is not finite or whose spacing is not finite and > 0.
[[nodiscard]] ByteVolume voxelize_closed(const TriMesh& closed, Dims dims, const Placement& placement);

/// Subset value meaning "no time surface passes here".
inline constexpr std::uint8_t kNoSubset = 0;

/// Which time volume takes a voxel where several overlap: where time surfaces intersect
/// (a surface that comes back to where it has been, as in a recirculation, or folds), the
/// Lagrangian assignment is ambiguous, and the paper lets the user set priorities. The
/// volumes listed in `first` win over all others, the first listed first; among the rest,
/// the earliest (lowest k: the first time a surface swept the voxel) or the latest.
struct SubsetPriority {
  enum class Rule : std::uint8_t { kEarliest, kLatest };
  Rule rule = Rule::kEarliest;
  std::vector<int> first;  // volume indices k (between surfaces k and k + 1), each once
  friend bool operator==(const SubsetPriority&, const SubsetPriority&) = default;
};

/// The order in which the K volumes claim voxels under `p`: p.first, then the others by
/// p.rule. Throws std::invalid_argument for an index in p.first outside [0, K - 1] or
/// listed twice.
[[nodiscard]] std::vector<int> priority_order(const SubsetPriority& p, int steps);

/// Lagrangian subsets: voxel = k + 1 where it lies inside the closed time volume between
/// surfaces k and k+1 (k = 0..K-1), kNoSubset elsewhere. Where volumes overlap, `priority`
/// decides (by default the lowest k wins: the earliest time a surface swept the voxel, as
/// the Eulerian form's smallest arrival time does). Throws std::invalid_argument when
/// K > 254, or as priority_order().
[[nodiscard]] ByteVolume lagrangian_subsets(const TimeSurfaces& ts, Dims dims, const Placement& placement,
                                            const SubsetPriority& priority = {});

struct ArrivalOptions {
  double dt = 0.05;    // the time surfaces' step, > 0; integration uses dt / substeps
  int substeps = 4;    // [1, 1024]
  double t_max = 0.8;  // tracing stops here (K dt for K surfaces), >= 0, at most 1e8 steps
};

/// Value of tau where the seed is not reached within t_max backwards.
inline constexpr float kNotReached = std::numeric_limits<float>::infinity();

/// Arrival time tau at every voxel centre: the time it takes the seed surface, moving with
/// the flow, to reach the voxel; found by tracing backwards in time (RK4) until the path
/// crosses the seed (the rectangle's plane within its extents, linearly interpolated
/// between the two steps that straddle it; the sphere's or the box's surface, from outside
/// to inside, where the step's chord meets it).
/// kNotReached where it does not within t_max or the path leaves the box, stalls (speed
/// below 1e-12 box diagonals per unit time) or meets a non-finite velocity. Voxels on the
/// seed (on the rectangle, or inside the sphere or the box) get 0. Multithreaded; the result does not
/// depend on the thread count. Throws std::invalid_argument for bad options, a degenerate
/// seed (zero normal, u_axis parallel to it, extent, radius or box size <= 0; the extent is
/// checked for a box seed too) or box.
[[nodiscard]] ScalarVolume arrival_time(const VelocityField& v, const SeedShape& seed, const Box& box, Dims dims,
                                        const Placement& placement, const ArrivalOptions& opt);

/// The same for the sampled field `field` placed by `field_placement`, sampled as
/// sampled_velocity(field, field_placement) does (trilinear between voxel centres, clamped
/// at the border, world units) inline, without the std::function: the result equals
/// arrival_time(sampled_velocity(field, field_placement), ...), about 4-5 times faster
/// (several paths are traced side by side, and a path stops as soon as the seed is out
/// of its reach in the time left, the interpolated velocity being bounded by the
/// voxels': that changes no value). Throws as the other overload, and for a field
/// placement whose spacing is not finite and > 0.
[[nodiscard]] ScalarVolume arrival_time(const VectorVolume& field, const Placement& field_placement,
                                        const SeedShape& seed, const Box& box, Dims dims, const Placement& placement,
                                        const ArrivalOptions& opt);

/// Eulerian subsets from tau: floor(tau / dt) + 1 for 0 <= tau < steps * dt, kNoSubset
/// elsewhere (NaN, kNotReached). Throws std::invalid_argument when steps is outside
/// [1, 254] or dt is not finite and > 0.
[[nodiscard]] ByteVolume eulerian_subsets(const ScalarVolume& tau, double dt, int steps);

/// How often the two forms disagree, and where.
struct SubsetAgreement {
  long voxels = 0;           // voxels with a subset in either form
  long disagree = 0;         // of those, with different subsets
  long near_surface = 0;     // of the disagreeing ones, within one voxel's travel of a time
                             // surface (|tau - m dt| |v| < the largest spacing, m whole) or of
                             // the region's border (a 6-neighbour without subset in one form
                             // or both, or outside the volume)
  long only_lagrangian = 0;  // subset in one form and not the other
  long only_eulerian = 0;
  [[nodiscard]] double disagree_fraction() const { return voxels ? double(disagree) / double(voxels) : 0.0; }
};
/// Throws std::invalid_argument when the volumes differ in size or dt is not > 0.
[[nodiscard]] SubsetAgreement compare_subsets(const ByteVolume& lagrangian, const ByteVolume& eulerian,
                                              const ScalarVolume& tau, const VelocityField& v, double dt,
                                              const Placement& placement);

/// The paper's merge into 8 bits: value = ((subset - 1) mod 2^b) << (8 - b) | (lic >> b)
/// for voxels with a subset; voxels without keep lic >> b in the lowest segment and are
/// reported through `no_subset` (may be null). b in [1, 7]; throws otherwise or when
/// sizes differ.
[[nodiscard]] ByteVolume merge_subsets(const ByteVolume& lic, const ByteVolume& subsets, int bits,
                                       std::size_t* no_subset = nullptr);

}  // namespace vlic::flow
