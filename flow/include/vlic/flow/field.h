// Vector fields: analytic definitions and their sampling onto dense grids.
#pragma once

#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <functional>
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

/// Analytic field by name ("cavity"); std::nullopt for an unknown name.
[[nodiscard]] std::optional<AnalyticField> analytic_field(std::string_view name);

/// Names accepted by analytic_field(), for error messages and scene_info.
[[nodiscard]] std::vector<std::string> analytic_field_names();

/// Samples `f` at every voxel centre of a volume of `dims` placed by `placement`.
/// Multithreaded; the result does not depend on the thread count.
[[nodiscard]] VectorVolume sample_field(const AnalyticField& f, Dims dims,
                                        const Placement& placement);

/// Largest finite speed |v| in the volume (0 when none is finite): the field's scale, to
/// which the critical-point threshold of the integrator is relative.
[[nodiscard]] float max_speed(const VectorVolume& field);

}  // namespace vlic::flow
