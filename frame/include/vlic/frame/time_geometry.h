// Time surfaces and closed time volumes as shaded geometry (paper Figs. 5 and 8): the
// triangles that time_geometry (view_translate.h's TimeGeometryKey) draws with the volume.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/view_translate.h"
#include "vlic/renderer/mesh.h"
#include "vlic/scene/bundle.h"

#include <cstdint>
#include <optional>
#include <vector>

namespace vlic::frame {

struct TimeGeometryMesh {
  std::vector<renderer::MeshVertex> vertices;  // world units, unit normals, linear RGB
  std::vector<std::uint32_t> indices;          // three per triangle
};

/// Smooth vertex normals of `mesh`: the sum of the face normals around each vertex,
/// weighted by area, made unit length; (0, 0, 1) where they cancel or no face uses it.
[[nodiscard]] std::vector<glm::vec3> vertex_normals(const flow::TriMesh& mesh);

/// The triangles of `key` in `bundle`: each surface of key.surfaces with its own topology
/// (flow::TimeSurfaces::surface), one after the other, or the closed time volume
/// `*volume` (the mesh clip_volume_of builds for key.volume, which must be given then);
/// with vertex_normals() and the key's colour, or each surface's time_hue() (a volume in
/// that of its first surface). Throws ViewError when the bundle has no time surfaces, a
/// surface is out of range, or a volume key comes without its mesh.
[[nodiscard]] TimeGeometryMesh time_geometry_mesh(const scene::Bundle& bundle, const TimeGeometryKey& key,
                                                  const flow::TriMesh* volume);

/// apply_time_geometry for `scene` (its time surfaces' triangle counts).
[[nodiscard]] std::optional<TimeGeometryKey> scene_time_geometry(const LoadedScene& scene,
                                                                 const std::optional<protocol::AnimationCmd>& anim,
                                                                 const std::optional<protocol::TimeGeometryCmd>& g);

/// Throws ViewError when translucent time geometry meets stencil clipping (`stencil`: by a
/// time volume, as apply_time returns it, or a clip solid): the renderer draws neither then.
void check_time_geometry_with_clip(const std::optional<TimeGeometryKey>& geometry, bool stencil);

}  // namespace vlic::frame
