// Proxy geometry of 3D-texture slicing (paper §3, Fig. 1): planes parallel to the image
// plane clipped to the volume's bounding box. Pure CPU; no GL.
#pragma once

#include <glm/vec3.hpp>

#include <vector>

namespace vlic::renderer {

/// The polygon where the plane {x : dot(n, x) = d} cuts the box [lo, hi], vertices in
/// order around the polygon (3 to 6 of them), or empty when the plane misses the box.
/// `n` must be a unit vector.
[[nodiscard]] std::vector<glm::dvec3> clip_plane_to_box(const glm::dvec3& lo, const glm::dvec3& hi, const glm::dvec3& n,
                                                        double d);

/// Triangles (3 vertices each, world positions) of the slices perpendicular to the
/// unit view direction `forward`, spaced `spacing` apart, ordered back to front, keeping
/// only slices farther than `near_dist` from `eye` along `forward`.
/// Where `spans` is given, it receives each slice's vertices [first, first + count) and its
/// depth along `forward` from the eye, in the same back-to-front order.
struct SliceSpan {
  int first = 0;
  int count = 0;
  double depth = 0.0;
};
[[nodiscard]] std::vector<glm::vec3> build_slices(const glm::dvec3& lo, const glm::dvec3& hi, const glm::dvec3& eye,
                                                  const glm::dvec3& forward, double spacing, double near_dist,
                                                  std::vector<SliceSpan>* spans = nullptr);

}  // namespace vlic::renderer
