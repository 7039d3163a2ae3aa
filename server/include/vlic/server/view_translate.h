// Protocol messages into the renderer's plain view state: the one place that translates.
#pragma once

#include "vlic/protocol/messages.h"
#include "vlic/renderer/view_state.h"

namespace vlic::server {

/// Merges a camera command into `cam`: present fields replace, absent ones stay.
inline void apply_camera(renderer::Camera& cam, const protocol::CameraCmd& c) {
  auto v = [](const protocol::Vec3& a) { return glm::dvec3(a[0], a[1], a[2]); };
  if (c.eye) cam.eye = v(*c.eye);
  if (c.target) cam.target = v(*c.target);
  if (c.up) cam.up = v(*c.up);
  if (c.fov_deg) cam.fov_deg = *c.fov_deg;
}

/// Applies a render request's size to a view.
inline void apply_render(renderer::ViewState& v, const protocol::RenderCmd& r) {
  v.width = r.width;
  v.height = r.height;
}

}  // namespace vlic::server
