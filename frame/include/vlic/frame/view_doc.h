// A view document (protocol::ViewDoc, one view as a JSON file) applied to a loaded scene:
// the frame that `vlic-server render` draws, made with the translation the sessions use.
#pragma once

#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/render_service.h"
#include "vlic/protocol/codec.h"

#include <memory>

namespace vlic::frame {

/// Whether `doc` needs the scene's vector field: for arrows, the aux volume (voi, fusion)
/// or the surface, each enabled. A one-frame render without them leaves the field unloaded.
[[nodiscard]] bool view_doc_needs_field(const protocol::ViewDoc& doc);

/// The job of `doc` for `scene`: a session's first view of it (the scene's camera and
/// table), then each entry of `doc` as the session applies its message, the render size
/// first so that a camera fit sees the frame's aspect; `job.done` is left empty. Throws
/// ViewError, or renderer::RendererError from the renderer's own checks (sizes up to
/// `max_image_size` a side, the camera against the volume), before any GL work.
[[nodiscard]] RenderJob view_doc_job(std::shared_ptr<const LoadedScene> scene, const protocol::ViewDoc& doc,
                                     int max_image_size);

}  // namespace vlic::frame
