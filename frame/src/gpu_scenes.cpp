#include "gpu_scenes.h"

#include "vlic/frame/aux_volume.h"
#include "vlic/frame/render_job.h"
#include "vlic/frame/time_geometry.h"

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
    return g;
  } catch (...) {
    scenes_.erase(at);
    throw;
  }
}

void GpuScenes::view_scalars(Scene& g, const LoadedScene& s, const renderer::ViewState& view) {
  auto need = [&](int k) {
    // A slot the scene lacks is left for the renderer to refuse.
    if (k < 0 || static_cast<std::size_t>(k) >= s.scalars.size() || g.volume.aux_at(k)) return;
    if (!s.extras.available()) return;
    const auto& bytes = s.extras.get().scalars;
    const auto slot = static_cast<std::size_t>(k);
    if (slot >= bytes.size() || !bytes[slot]) return;
    r_.upload_aux(g.volume, *bytes[slot], s.scalars[slot].scale.undefined_zero, k);
    ++aux_uploads_;
  };
  if (view.aux_range) need(view.aux_range->aux);
  if (view.fusion_lut) need(view.fusion_aux);
}

namespace {
// A scene's triangle mesh in one colour, lit and cut by the clip planes (the surface, a mesh file).
renderer::GpuMesh upload_lit(renderer::VolumeRenderer& r, const scene::TriangleMesh& m, const glm::vec3& color) {
  std::vector<renderer::MeshVertex> v(m.positions.size());
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = {m.positions[i], m.normals[i], color};
  return r.upload_mesh(v, m.indices, /*lit=*/true, /*clipped=*/true);
}

GpuScenes::Scene::SceneMeshGpu& mesh_slot(GpuScenes::Scene& g, const LoadedScene& s, int index) {
  if (index < 0 || static_cast<std::size_t>(index) >= s.meshes.size()) {
    throw ViewError("mesh: this scene has no mesh " + std::to_string(index));
  }
  if (g.meshes.size() != s.meshes.size()) g.meshes.resize(s.meshes.size());
  return g.meshes[static_cast<std::size_t>(index)];
}
}  // namespace

const renderer::GpuMesh& GpuScenes::scene_mesh(Scene& g, const LoadedScene& s, const MeshDraw& draw) {
  Scene::SceneMeshGpu& e = mesh_slot(g, s, draw.mesh);
  if (e.color != draw.color) {
    e.color.reset();
    e.mesh = upload_lit(r_, s.meshes[static_cast<std::size_t>(draw.mesh)]->draw,
                        glm::vec3(draw.color[0], draw.color[1], draw.color[2]));
    e.color = draw.color;
  }
  e.mesh.opacity = draw.opacity;
  return e.mesh;
}

const renderer::GpuMesh& GpuScenes::scene_clip_mesh(Scene& g, const LoadedScene& s, int index) {
  Scene::SceneMeshGpu& e = mesh_slot(g, s, index);
  const scene::SceneMesh& m = *s.meshes[static_cast<std::size_t>(index)];
  if (!m.clip) throw ViewError("clip_geometry.mesh: \"" + m.name + "\" is not a clip solid");
  if (e.clip.index_count == 0) e.clip = upload_clip_volume(r_, m.solid);
  return e.clip;
}

void GpuScenes::view_solids(Scene& g, const LoadedScene& s, const renderer::ViewState& view) {
  if (!view.geometry_clip || view.geometry_clip->method != renderer::ViewState::GeometryClipMethod::kTexture) return;
  const int k = view.geometry_clip->solid;
  // A slot the scene lacks is left for the renderer to refuse.
  if (k < 0 || static_cast<std::size_t>(k) >= s.solids.size() || g.volume.solid_at(k)) return;
  r_.upload_solid(g.volume, *s.solids[static_cast<std::size_t>(k)], k);
}

std::vector<protocol::SceneMemory> GpuScenes::memory() const {
  std::vector<protocol::SceneMemory> each;
  for (const auto& [key, g] : scenes_) {
    if (const auto owner = g.owner.lock()) each.push_back({owner->name, gpu_memory(g)});
  }
  return sum_by_scene(each);
}

std::vector<protocol::MemoryPart> GpuScenes::gpu_memory(const Scene& g) {
  std::vector<protocol::MemoryPart> out;
  for (auto& [part, bytes] : renderer::gpu_bytes(g.volume)) out.push_back({part, bytes});
  std::uint64_t meshes = 0;
  auto add = [&meshes](const renderer::GpuMesh& m) {
    meshes += m.cpu_positions.size() * sizeof(renderer::MeshVertex) +
              static_cast<std::uint64_t>(m.index_count) * sizeof(std::uint32_t);
  };
  add(g.arrow_mesh);
  add(g.surface_mesh);
  for (const auto& [key, m] : g.clip_meshes) add(m.mesh);
  for (const auto& [key, m] : g.time_meshes) add(m.mesh);
  for (const auto& m : g.meshes) {
    add(m.mesh);
    add(m.clip);
  }
  if (meshes > 0) out.push_back({"meshes", meshes});
  return out;
}

const renderer::GpuMesh& GpuScenes::arrows(Scene& g, const LoadedScene& s, const renderer::ArrowPlane& plane) {
  if (!s.extras.available()) throw ViewError("this scene has no vector field loaded for arrow plots");
  if (g.arrow_plane != plane) {
    g.arrow_plane.reset();
    const scene::Bundle& b = *s.bundle;
    const renderer::ArrowMesh am =
        renderer::build_arrows(*s.extras.get().field, b.placement, plane, b.mask ? &*b.mask : nullptr);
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
    g.surface_mesh = upload_lit(r_, *s.extras.get().surface, color);
    g.surface_color = color;
  }
  return g.surface_mesh;
}

namespace {
// The mesh of `key` in `cache`, made by `make` (and the least recently used one dropped
// beyond `limit`) when it is not there; marked used at `++clock`.
template <class Key, class Make>
const renderer::GpuMesh& cached_mesh(std::map<Key, GpuScenes::Scene::ClipMesh>& cache, const Key& key,
                                     std::uint64_t& clock, std::size_t limit, const Make& make) {
  auto it = cache.find(key);
  if (it == cache.end()) {
    if (cache.size() >= limit) {
      cache.erase(std::min_element(cache.begin(), cache.end(),
                                   [](const auto& x, const auto& y) { return x.second.used < y.second.used; }));
    }
    it = cache.emplace(key, GpuScenes::Scene::ClipMesh{make()}).first;
  }
  it->second.used = ++clock;
  return it->second.mesh;
}
}  // namespace

const renderer::GpuMesh& GpuScenes::clip_volume(Scene& g, const LoadedScene& s, const ClipVolumeKey& key,
                                                const std::shared_ptr<const flow::TriMesh>& mesh) {
  if (!s.bundle->time) throw ViewError("clip_geometry: this scene has no time surfaces");
  return cached_mesh(g.clip_meshes, key, g.clip_clock, kMaxClipMeshes, [&] {
    const std::shared_ptr<const flow::TriMesh> m = mesh ? mesh : build_clip_mesh(*s.bundle, key);
    return upload_clip_volume(r_, *m);
  });
}

const renderer::GpuMesh& GpuScenes::time_geometry(Scene& g, const LoadedScene& s, const TimeGeometryKey& key,
                                                  const std::shared_ptr<const flow::TriMesh>& volume) {
  if (!s.bundle->time) throw ViewError("time_geometry: this scene has no time surfaces");
  // One entry per shape and colour: the opacity is the drawn mesh's field, set per frame.
  TimeGeometryKey shape = key;
  shape.opacity = 1.0f;
  auto it = g.time_meshes.find(shape);
  if (it == g.time_meshes.end()) {
    std::shared_ptr<const flow::TriMesh> m = volume;
    if (key.volume && !m) m = build_clip_mesh(*s.bundle, *key.volume);
    const TimeGeometryMesh tm = time_geometry_mesh(*s.bundle, key, m.get());
    const long triangles = static_cast<long>(tm.indices.size() / 3);
    // Bounded by count and by triangles: the least recently used go first, so that a
    // client stepping through colours or lists cannot pile meshes up on the GPU.
    auto total = [&] {
      long t = 0;
      for (const auto& [k, e] : g.time_meshes) t += e.mesh.index_count / 3;
      return t;
    };
    while (!g.time_meshes.empty() &&
           (g.time_meshes.size() >= kMaxClipMeshes || total() + triangles > kMaxTimeGeometryTriangles)) {
      g.time_meshes.erase(std::min_element(g.time_meshes.begin(), g.time_meshes.end(),
                                           [](const auto& x, const auto& y) { return x.second.used < y.second.used; }));
    }
    it = g.time_meshes
             .emplace(shape, Scene::ClipMesh{r_.upload_mesh(tm.vertices, tm.indices, /*lit=*/true, /*clipped=*/true)})
             .first;
    ++time_uploads_;
  }
  it->second.used = ++g.clip_clock;
  it->second.mesh.opacity = key.opacity;
  return it->second.mesh;
}

}  // namespace vlic::frame
