// Protocol messages into the renderer's plain view state: the one place that translates.
#pragma once

#include "vlic/protocol/messages.h"
#include "vlic/renderer/view_state.h"

namespace vlic::server {

[[nodiscard]] inline renderer::Camera to_camera(const protocol::CameraCmd& c) {
  return {{c.eye[0], c.eye[1], c.eye[2]},
          {c.target[0], c.target[1], c.target[2]},
          {c.up[0], c.up[1], c.up[2]},
          c.fov_deg};
}

/// Applies a render request's size to a view.
inline void apply_render(renderer::ViewState& v, const protocol::RenderCmd& r) {
  v.width = r.width;
  v.height = r.height;
}

}  // namespace vlic::server
