#include "vlic/frame/view_doc.h"

#include "vlic/frame/time_geometry.h"
#include "vlic/frame/view_translate.h"

namespace vlic::frame {

bool view_doc_needs_field(const protocol::ViewDoc& doc) {
  auto on = [](const auto& cmd) { return cmd && cmd->enabled; };
  return on(doc.vector_plane) || on(doc.voi) || on(doc.fusion) || on(doc.surface);
}

RenderJob view_doc_job(std::shared_ptr<const LoadedScene> shared, const protocol::ViewDoc& doc, int max_image_size) {
  const LoadedScene& scene = *shared;
  RenderJob job;
  renderer::ViewState& view = job.view;
  view.camera = scene.initial_camera;
  view.lut = scene.initial_lut;
  apply_render(view, doc.render);
  if (doc.camera) {
    apply_camera_fit(view.camera, *doc.camera, scene.initial_camera, scene_box(scene.info),
                     static_cast<double>(view.width) / view.height);
  }
  if (doc.transfer_function) view.lut = transfer_function_lut(*doc.transfer_function, scene.info.histogram);
  if (doc.lut_shift) view.lut_shift = doc.lut_shift->shift;
  if (doc.clip_plane) apply_clip_planes(view, *doc.clip_plane);
  if (doc.vector_plane) job.arrows = arrow_plane(*doc.vector_plane, view.clip_planes);
  apply_arrow_animation(job.arrows, doc.animation);
  if (doc.voi) view.aux_range = aux_range(*doc.voi, scene.scalars);
  if (doc.fusion) apply_fusion(view, *doc.fusion, scene.scalars);
  if (doc.surface && doc.surface->enabled) {
    if (!scene.has_surface()) throw ViewError("surface: this scene has no surface");
    const auto& c = doc.surface->color;
    job.surface_color = glm::vec3(glm::dvec3(c[0], c[1], c[2]));
  }
  std::vector<protocol::MeshCmd> meshes = initial_meshes(scene.info.meshes);
  for (const protocol::MeshCmd& m : doc.meshes) apply_mesh(meshes, m, scene.info.meshes);
  job.meshes = mesh_draws(meshes);
  job.clip_volume = apply_time(view, doc.animation, doc.clip_geometry, scene.time);
  job.clip_scene_mesh = apply_mesh_clip(view, doc.animation, doc.clip_geometry, scene.info.meshes);
  job.time_geometry = scene_time_geometry(scene, doc.animation, doc.time_geometry);
  const bool stencil = job.clip_volume || job.clip_scene_mesh;
  check_time_geometry_with_clip(job.time_geometry, stencil);
  check_meshes_with_clip(job.meshes, stencil);
  check_renderable(view, scene.info, max_image_size);
  job.scene = std::move(shared);
  job.format = doc.render.format;
  job.quality = doc.render.quality;
  return job;
}

}  // namespace vlic::frame
