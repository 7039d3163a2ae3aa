#include "vlic/renderer/slice_geometry.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::renderer {

std::vector<glm::dvec3> clip_plane_to_box(const glm::dvec3& lo, const glm::dvec3& hi, const glm::dvec3& n, double d) {
  const glm::dvec3 c[8] = {{lo.x, lo.y, lo.z}, {hi.x, lo.y, lo.z}, {lo.x, hi.y, lo.z}, {hi.x, hi.y, lo.z},
                           {lo.x, lo.y, hi.z}, {hi.x, lo.y, hi.z}, {lo.x, hi.y, hi.z}, {hi.x, hi.y, hi.z}};
  static constexpr int kEdges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                        {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  std::vector<glm::dvec3> pts;
  pts.reserve(6);
  for (const auto& e : kEdges) {
    const double da = glm::dot(n, c[e[0]]) - d;
    const double db = glm::dot(n, c[e[1]]) - d;
    // An edge crosses when its ends lie on opposite sides; an end exactly on the plane
    // is taken from the edge where it is the first end only, so it is not repeated.
    if ((da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0)) {
      pts.push_back(c[e[0]] + (c[e[1]] - c[e[0]]) * (da / (da - db)));
    } else if (da == 0.0) {
      if (std::none_of(pts.begin(), pts.end(), [&](const glm::dvec3& p) { return p == c[e[0]]; })) {
        pts.push_back(c[e[0]]);
      }
    } else if (db == 0.0) {
      if (std::none_of(pts.begin(), pts.end(), [&](const glm::dvec3& p) { return p == c[e[1]]; })) {
        pts.push_back(c[e[1]]);
      }
    }
  }
  if (pts.size() < 3) return {};
  glm::dvec3 centre(0.0);
  for (const auto& p : pts) centre += p;
  centre /= static_cast<double>(pts.size());
  // Sort by angle around the centre in a basis of the plane.
  const glm::dvec3 a = std::abs(n.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
  const glm::dvec3 u = glm::normalize(glm::cross(n, a));
  const glm::dvec3 v = glm::cross(n, u);
  std::sort(pts.begin(), pts.end(), [&](const glm::dvec3& p, const glm::dvec3& q) {
    const glm::dvec3 dp = p - centre, dq = q - centre;
    return std::atan2(glm::dot(dp, v), glm::dot(dp, u)) < std::atan2(glm::dot(dq, v), glm::dot(dq, u));
  });
  return pts;
}

std::vector<glm::vec3> build_slices(const glm::dvec3& lo, const glm::dvec3& hi, const glm::dvec3& eye,
                                    const glm::dvec3& forward, double spacing, double near_dist,
                                    std::vector<SliceSpan>* spans) {
  std::vector<glm::vec3> tris;
  if (spans) spans->clear();
  if (!(spacing > 0.0)) return tris;
  // Range of the box's depth along the view direction.
  double dmin = INFINITY, dmax = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const glm::dvec3 c((i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z);
    const double t = glm::dot(forward, c - eye);
    dmin = std::min(dmin, t);
    dmax = std::max(dmax, t);
  }
  dmin = std::max(dmin, near_dist);
  if (!(dmax > dmin)) return tris;
  // Slices at depths anchored to the eye (k * spacing), so that a small camera motion
  // does not make the slice pattern crawl through the volume.
  const double first = std::floor(dmax / spacing) * spacing;
  const double base = glm::dot(forward, eye);
  for (double t = first; t > dmin; t -= spacing) {
    const auto poly = clip_plane_to_box(lo, hi, forward, base + t);
    if (spans && poly.size() >= 3) {
      spans->push_back({static_cast<int>(tris.size()), static_cast<int>(3 * (poly.size() - 2)), t});
    }
    for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
      tris.emplace_back(poly[0]);
      tris.emplace_back(poly[k]);
      tris.emplace_back(poly[k + 1]);
    }
  }
  return tris;
}

}  // namespace vlic::renderer
