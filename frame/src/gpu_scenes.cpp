#include "gpu_scenes.h"

#include "vlic/frame/aux_volume.h"

#include <algorithm>
#include <iterator>
#include <vector>

namespace vlic::frame {

std::shared_ptr<const flow::TriMesh> build_clip_mesh(const scene::Bundle& bundle, const ClipVolumeKey& key) {
  return std::make_shared<const flow::TriMesh>(clip_volume_of(bundle, key).mesh);
}

GpuScenes::Scene& GpuScenes::acquire(const std::shared_ptr<const LoadedScene>& scene) {
  for (auto it = scenes_.begin(); it != scenes_.end();) {
    it = it->second.owner.expired() ? scenes_.erase(it) : std::next(it);
  }
  auto [at, fresh] = scenes_.try_emplace(scene.get());
  if (!fresh) return at->second;
  try {
    Scene& g = at->second;
    g.owner = scene;
    g.volume = upload_scene_volume(r_, *scene->bundle);
    if (scene->aux) r_.upload_aux(g.volume, *scene->aux, scene->aux_scale.undefined_zero);
    return g;
  } catch (...) {
    scenes_.erase(at);
    throw;
  }
}

const renderer::GpuMesh& GpuScenes::arrows(Scene& g, const LoadedScene& s, const renderer::ArrowPlane& plane) {
  if (!s.field) throw ViewError("this scene has no vector field loaded for arrow plots");
  if (g.arrow_plane != plane) {
    g.arrow_plane.reset();
    const scene::Bundle& b = *s.bundle;
    const renderer::ArrowMesh am = renderer::build_arrows(*s.field, b.placement, plane, b.mask ? &*b.mask : nullptr);
    g.arrow_mesh = r_.upload_arrows(am);
    g.arrows = am.arrows;
    g.arrow_plane = plane;
    ++arrow_builds_;
  }
  return g.arrow_mesh;
}

const renderer::GpuMesh& GpuScenes::surface(Scene& g, const LoadedScene& s, const glm::vec3& color) {
  if (!s.has_surface()) throw ViewError("this scene has no surface");
  if (g.surface_color != color) {
    g.surface_color.reset();
    const scene::TriangleMesh& m = *s.surface;
    std::vector<renderer::MeshVertex> v(m.positions.size());
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = {m.positions[i], m.normals[i], color};
    g.surface_mesh = r_.upload_mesh(v, m.indices, /*lit=*/true, /*clipped=*/true);
    g.surface_color = color;
  }
  return g.surface_mesh;
}

const renderer::GpuMesh& GpuScenes::clip_volume(Scene& g, const LoadedScene& s, const ClipVolumeKey& key,
                                                const std::shared_ptr<const flow::TriMesh>& mesh) {
  if (!s.bundle->time) throw ViewError("clip_geometry: this scene has no time surfaces");
  auto it = g.clip_meshes.find(key);
  if (it == g.clip_meshes.end()) {
    if (g.clip_meshes.size() >= kMaxClipMeshes) {
      g.clip_meshes.erase(std::min_element(g.clip_meshes.begin(), g.clip_meshes.end(),
                                           [](const auto& x, const auto& y) { return x.second.used < y.second.used; }));
    }
    const std::shared_ptr<const flow::TriMesh> m = mesh ? mesh : build_clip_mesh(*s.bundle, key);
    it = g.clip_meshes.emplace(key, Scene::ClipMesh{upload_clip_volume(r_, *m)}).first;
  }
  it->second.used = ++g.clip_clock;
  return it->second.mesh;
}

}  // namespace vlic::frame
