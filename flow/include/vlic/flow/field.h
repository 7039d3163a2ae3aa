// Vector fields: analytic definitions and their sampling onto dense grids.
#pragma once

#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::flow {

/// An analytic velocity field v(p), p in world units. Must be safe to call from several
/// threads at once.
using AnalyticField = std::function<glm::dvec3(const glm::dvec3&)>;

/// The default scene's field, `cavity`: a steady, divergence-free, recirculating flow in
/// the unit cube [0,1]^3, superposing a primary vortex about the z axis and a weaker
/// secondary vortex about the x axis (two Taylor-Green cells):
///
///   u =  sin(pi x) cos(pi y)
///   v = -cos(pi x) sin(pi y) + e sin(pi y) cos(pi z)
///   w =                      - e cos(pi y) sin(pi z),      e = 0.5
///
/// Each cell is divergence-free on its own (du/dx = -dv/dy, and likewise), so is the sum;
/// the normal component vanishes on every face of the cube (u = 0 at x = 0, 1; v = 0 at
/// y = 0, 1; w = 0 at z = 0, 1), so streamlines stay inside and recirculate.
[[nodiscard]] glm::dvec3 cavity_velocity(const glm::dvec3& p);

/// Named numeric parameters of an analytic field (for example {"k": 1000} for `stiff`).
using FieldParams = std::map<std::string, double>;

/// Analytic field by name with parameters; every field is documented in docs/fields.md.
/// Fields are defined in world units on the scene's box [lo, hi] (default the unit cube),
/// centred at c = (lo + hi) / 2 where they have a centre:
///
///  - `cavity`   : see cavity_velocity(); scaled to the box.
///  - `uniform`  : v = (vx, vy, vz), defaults (1, 0, 0).
///  - `rotation` : rigid rotation about the axis through c parallel to z,
///                 v = omega * (-(y - cy), x - cx, 0), omega = 1: exact circles.
///  - `abc`      : Arnold-Beltrami-Childress flow with X = 2 pi (p - lo) / (hi - lo):
///                 v = (A sin Z + C cos Y, B sin X + A cos Z, C sin Y + B cos X),
///                 A = sqrt 3, B = sqrt 2, C = 1.
///  - `hill`     : Hill's spherical vortex of radius a (default 0.35 of the box's smallest
///                 side) in a stream U = 1 along z, in the vortex's frame; Stokes stream
///                 function psi = 3U/(4a^2) r^2 (a^2 - R^2) inside, U/2 r^2 (1 - a^3/R^3)
///                 outside (r distance from the axis, R from c); streamlines are psi = const.
///  - `saddle`   : v = (x - cx, y - cy, -2 (z - cz)): divergence-free, critical point at c.
///  - `tornado`  : Crawfis' synthetic tornado (gen_tornado), on the box mapped to [0,1]^3,
///                 parameter `time` (default 1000).
///  - `cylinder` : potential flow U = 1 along x past a cylinder of radius R (default 0.15
///                 of the box's xy extent) parallel to z through c; zero inside (an
///                 obstacle the streamlines stop at).
///  - `stiff`    : v = (1, -k (y - cy), 0), k = 1000 per world unit: streamlines
///                 y - cy = (y0 - cy) exp(-k (x - x0)) collapse onto y = cy over a length
///                 1/k, far below a voxel.
///
/// Returns std::nullopt and sets `error` for an unknown name or parameter, or a parameter
/// value that is not finite.
[[nodiscard]] std::optional<AnalyticField> analytic_field(std::string_view name, const FieldParams& params,
                                                          const glm::dvec3& lo, const glm::dvec3& hi,
                                                          std::string* error = nullptr);

/// `analytic_field(name, {}, 0, 1)`: the field on the unit cube with default parameters.
[[nodiscard]] std::optional<AnalyticField> analytic_field(std::string_view name);

/// Names accepted by analytic_field(), for error messages and scene_info.
[[nodiscard]] std::vector<std::string> analytic_field_names();

/// Hill's vortex's Stokes stream function about centre c with radius a and stream U:
/// constant along every streamline, the exact answer for integrator error studies.
[[nodiscard]] double hill_stream_function(const glm::dvec3& p, const glm::dvec3& c, double a, double U);

/// Samples `f` at every voxel centre of a volume of `dims` placed by `placement`.
/// Multithreaded; the result does not depend on the thread count.
[[nodiscard]] VectorVolume sample_field(const AnalyticField& f, Dims dims, const Placement& placement);

/// The planes k0 <= k < k1 of sample_field(f, out.dims(), placement) into `out`, the same
/// bits (a bake by slabs samples its window plane by plane).
void sample_field_planes(const AnalyticField& f, const Placement& placement, int k0, int k1, VectorVolume& out);

/// Largest finite speed |v| in the volume (0 when none is finite): the field's scale, to
/// which the critical-point threshold of the integrator is relative.
[[nodiscard]] float max_speed(const VectorVolume& field);

/// max_speed over the planes k0 <= k < k1 alone.
[[nodiscard]] float max_speed_planes(const VectorVolume& field, int k0, int k1);

}  // namespace vlic::flow
