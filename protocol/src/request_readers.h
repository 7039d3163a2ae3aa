// One reader per request type, private to protocol/. A reader reads a message's body (the
// fields besides the envelope's, which decode_request has read) from an ObjectReader whose
// path is the type's name, so that its refusals say "camera.eye[2]: not a finite number";
// the caller refuses the fields no reader used. decode_request finds the readers by the
// type's name; decode_view calls those of its entries directly.
#pragma once

#include "json_reader.h"

#include <string_view>

namespace vlic::protocol::internal {

using RequestReader = RequestBody (*)(ObjectReader& body);

/// The reader of request type `type`, or nullptr for a type Protocol v1 does not have.
[[nodiscard]] RequestReader find_request_reader(std::string_view type);

// The readers of the types a view file carries.
CameraCmd read_camera_cmd(ObjectReader& body);
RenderCmd read_render_cmd(ObjectReader& body);
TransferFunctionCmd read_transfer_function_cmd(ObjectReader& body);
LutShiftCmd read_lut_shift_cmd(ObjectReader& body);
ClipPlaneCmd read_clip_plane_cmd(ObjectReader& body);
VectorPlaneCmd read_vector_plane_cmd(ObjectReader& body);
VoiCmd read_voi_cmd(ObjectReader& body);
FusionCmd read_fusion_cmd(ObjectReader& body);
SurfaceCmd read_surface_cmd(ObjectReader& body);
ClipGeometryCmd read_clip_geometry_cmd(ObjectReader& body);
TimeGeometryCmd read_time_geometry_cmd(ObjectReader& body);
MeshCmd read_mesh_cmd(ObjectReader& body);
/// A mesh message's fields but its name, which `name` gives (a view file's "meshes" keys);
/// refusals name `path` ("mesh", "view.meshes.NAME").
MeshCmd read_mesh_fields(ObjectReader& body, std::string name, const std::string& path);
AnimationCmd read_animation_cmd(ObjectReader& body);

}  // namespace vlic::protocol::internal
