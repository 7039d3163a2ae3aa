#include "vlic/frame/loaded_scene.h"

#include "vlic/flow/solid.h"
#include "vlic/frame/aux_volume.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/field_source.h"

#include <spdlog/spdlog.h>

namespace vlic::frame {

// The scene's grids, then the speed: each one a slot of the GPU volume's aux volumes.
static_assert(scene::kMaxScalarGrids + 1 <= renderer::kMaxAuxVolumes);
static_assert(scene::kMaxClipMeshes <= renderer::kMaxSolids);
static_assert(scene::kMaxSceneMeshes <= protocol::kMaxMeshes);

namespace {

// The scene's mesh files, read and checked (before any bake, so that a bad file is refused
// at once).
std::vector<std::shared_ptr<const scene::SceneMesh>> read_meshes(const scene::SceneDesc& desc) {
  std::vector<std::shared_ptr<const scene::SceneMesh>> out;
  for (std::size_t i = 0; i < desc.meshes.size(); ++i) {
    const scene::MeshDesc& md = desc.meshes[i];
    out.push_back(std::make_shared<const scene::SceneMesh>(
        scene::load_scene_mesh(md, "scene " + desc.name + ": meshes[" + std::to_string(i) + "] (" + md.name + ")")));
  }
  return out;
}

// The meshes into the scene's info, and each clip mesh's solid on the LIC's grid.
void add_meshes(const std::string& scene_name, std::vector<std::shared_ptr<const scene::SceneMesh>> meshes,
                const scene::Bundle& b, LoadedScene& out) {
  for (auto& m : meshes) {
    protocol::MeshInfo info;
    info.name = m->name;
    info.triangles = m->triangles();
    info.closed = m->closed();
    info.clip = m->clip;
    info.show = m->show;
    info.color = {m->color.x, m->color.y, m->color.z};
    info.lo = {m->lo.x, m->lo.y, m->lo.z};
    info.hi = {m->hi.x, m->hi.y, m->hi.z};
    out.info.meshes.push_back(info);
    if (m->clip) {
      out.solids.push_back(
          std::make_shared<const flow::ByteVolume>(flow::solid_volume(m->solid, b.lic8.dims(), b.placement)));
    }
    spdlog::info("scene {}: mesh {}: {} triangles{}{}{}", scene_name, m->name, m->triangles(),
                 m->closed() ? ", closed" : ", open (" + scene::why_not_closed(m->watertight) + ")",
                 m->clip ? ", a clip solid" : "",
                 m->degenerate ? ", " + std::to_string(m->degenerate) + " degenerate triangles dropped" : "");
    out.meshes.push_back(std::move(m));
  }
}

}  // namespace

std::vector<protocol::MemoryPart> host_memory(const LoadedScene& s) {
  std::vector<protocol::MemoryPart> out;
  auto add = [&out](const char* part, std::uint64_t bytes) {
    if (bytes > 0) out.push_back({part, bytes});
  };
  auto mesh_bytes = [](const scene::TriangleMesh& m) {
    return m.positions.size() * sizeof(glm::vec3) + m.normals.size() * sizeof(glm::vec3) +
           m.indices.size() * sizeof(std::uint32_t);
  };
  if (s.bundle) {
    const scene::Bundle& b = *s.bundle;
    add("lic_float", b.lic.values().size() * sizeof(float));
    add("lic8", b.lic8.values().size());
    if (b.mask) add("mask", b.mask->values().size());
    if (b.time) {
      const scene::TimeData& t = *b.time;
      std::uint64_t bytes = t.tau.values().size() * sizeof(float) + t.subsets.values().size();
      for (const auto& p : t.surfaces.positions) bytes += p.size() * sizeof(glm::dvec3);
      for (const auto& tr : t.surfaces.triangles) bytes += tr.size() * sizeof(tr[0]);
      add("time", bytes);
    }
  }
  if (s.field) add("field", s.field->values().size() * sizeof(glm::vec3));
  std::uint64_t scalars = 0;
  for (const SceneScalar& sc : s.scalars) scalars += sc.bytes ? sc.bytes->values().size() : 0;
  add("scalars", scalars);
  if (s.surface) add("surface", mesh_bytes(*s.surface));
  std::uint64_t meshes = 0;
  for (const auto& m : s.meshes) {
    meshes += mesh_bytes(m->draw) + m->solid.positions.size() * sizeof(glm::dvec3) +
              m->solid.triangles.size() * sizeof(m->solid.triangles[0]);
  }
  add("meshes", meshes);
  std::uint64_t solids = 0;
  for (const auto& v : s.solids) solids += v->values().size();
  add("solids", solids);
  return out;
}

namespace fs = std::filesystem;

renderer::Camera initial_camera(const scene::ViewDesc& v, const std::pair<glm::dvec3, glm::dvec3>& box) {
  renderer::Camera c{v.eye, v.target, v.up, v.fov_deg};
  if (!v.eye_given) {
    // Frame the box along the default view's direction (not from the default eye to a
    // given target); a given target stays the centre.
    const scene::ViewDesc standard;
    c = renderer::frame_box(box.first, box.second, renderer::Camera{standard.eye, standard.target, v.up, v.fov_deg});
    if (v.target_given) {
      c.eye += v.target - c.target;
      c.target = v.target;
    }
  } else if (!v.target_given) {
    c.target = 0.5 * (box.first + box.second);
  }
  return c;
}

std::optional<renderer::TfPreset> view_preset(const scene::SceneDesc& desc) {
  if (desc.view.preset.empty()) return std::nullopt;
  renderer::TfPreset p{};
  if (!renderer::parse_preset(desc.view.preset, p)) {
    throw scene::SceneError("scene " + desc.name + ": view.preset: unknown preset \"" + desc.view.preset +
                            "\" (opaque or semi-transparent)");
  }
  return p;
}

std::shared_ptr<const LoadedScene> prepare_scene(const scene::SceneDesc& desc, const fs::path& cache,
                                                 const scene::BakeProgress& progress, bool* baked_out,
                                                 const PrepareOptions& opt) {
  const std::optional<renderer::TfPreset> preset = view_preset(desc);  // checked before anything is baked
  std::vector<std::shared_ptr<const scene::SceneMesh>> meshes = read_meshes(desc);
  bool baked = false;
  auto out = std::make_shared<LoadedScene>();
  out->name = desc.name;
  flow::VectorVolume baked_field;  // the bake's own sampled field, when it baked
  std::string rebaked_why;
  out->bundle = std::make_shared<const scene::Bundle>(
      scene::load_or_bake(desc, cache, progress, &baked, &baked_field, &rebaked_why));
  if (!rebaked_why.empty()) {
    spdlog::warn("scene {}: its cached bundle could not be used ({}); baked it again", desc.name, rebaked_why);
  }
  if (baked_out) *baked_out = baked;
  const scene::Bundle& b = *out->bundle;
  if (baked) {
    for (const auto& t : b.timings) spdlog::info("scene {}: bake stage {}: {:.3f} s", desc.name, t.stage, t.seconds);
  }
  const auto d = b.lic8.dims();
  spdlog::info("scene {}: {}x{}x{} voxels ({} bundle {})", desc.name, d.x, d.y, d.z, baked ? "baked" : "cached",
               scene::bundle_dir(cache, desc).string());

  protocol::SceneInfo& si = out->info;
  si.name = desc.name;
  si.dims = {d.x, d.y, d.z};
  si.origin = {b.placement.origin.x, b.placement.origin.y, b.placement.origin.z};
  si.spacing = {b.placement.spacing.x, b.placement.spacing.y, b.placement.spacing.z};
  si.fields = {"lic"};
  if (b.mask) si.fields.push_back("voi");
  si.histogram.assign(b.histogram.begin(), b.histogram.end());
  out->time = time_info(b);
  si.time_volumes = out->time.volumes;
  if (b.time) {
    si.fields.push_back("subsets");
    si.fields.push_back("arrival_time");
    const auto& r = b.time->surfaces.report;
    spdlog::info(
        "scene {}: time surfaces: {} steps of dt {}, {} triangles at the last ({} splits, {} swaps, {} left "
        "the box, {} stalled); {} subsets",
        desc.name, out->time.volumes, out->time.dt, r.triangles, r.splits, r.swaps, r.left_domain, r.stalled,
        b.time->lagrangian ? "Lagrangian" : "Eulerian");
  }
  out->initial_camera = initial_camera(desc.view, scene_box(si));
  si.camera = camera_state(out->initial_camera);
  for (const auto p : {renderer::TfPreset::kOpaque, renderer::TfPreset::kSemiTransparent}) {
    si.presets.push_back({p == renderer::TfPreset::kOpaque ? "opaque" : "semi-transparent",
                          transfer_function_points(renderer::preset_transfer_function(p, b.histogram))});
  }
  renderer::TransferFunction first = renderer::default_transfer_function();
  if (preset) {
    first = renderer::preset_transfer_function(*preset, b.histogram);
    out->initial_lut = renderer::make_lut(first);
  }
  si.transfer_function = transfer_function_points(first);
  add_meshes(desc.name, std::move(meshes), b, *out);
  if (!opt.field) {
    si.host_memory = host_memory(*out);
    return out;
  }

  // The vector field for arrow plots, the speed and the surface: the bake's own when it
  // just baked (and the scene needs no scalar grid beside it), else the bake's first
  // stage again (the bundle keeps only the LIC). TODO(perf): keep it in the bundle, so
  // that serving a cached VDB scene needs no resample either.
  scene::FieldSource source;
  auto keep = [&](AuxVolume&& a) {
    if (a.name != "speed") {
      spdlog::info("scene {}: scalar {} over [{}, {}] ({} undefined voxels) for voi and fusion", desc.name, a.name,
                   a.scale.lo, a.scale.hi, a.undefined);
    }
    out->scalars.push_back(scene_scalar(std::move(a)));
  };
  if (baked && desc.field.scalar_grids.empty()) {
    source.field = std::move(baked_field);
  } else {
    // Each scalar grid quantised as soon as it is resampled: one float volume at a time.
    source = scene::load_field(desc, /*with_scalar=*/true,
                               [&](const std::string& name, flow::ScalarVolume&& v) { keep(scalar_volume(name, v)); });
  }
  keep(speed_volume(source.field));
  out->field = std::make_shared<const flow::VectorVolume>(std::move(source.field));
  for (const SceneScalar& sc : out->scalars) {
    si.fields.push_back(sc.name);
    si.scalars.push_back(protocol::ScalarInfo{sc.name, sc.scale.lo, sc.scale.hi, sc.histogram});
  }
  si.scalar = protocol::ScalarInfo{si.scalars.front().name, si.scalars.front().min, si.scalars.front().max, {}};
  out->surface = std::make_shared<const scene::TriangleMesh>(scene_surface(b, *out->field));
  if (out->has_surface()) {
    si.fields.push_back("surface");
    spdlog::info("scene {}: surface of {} triangles", desc.name, out->surface->indices.size() / 3);
  }
  si.host_memory = host_memory(*out);
  std::uint64_t total = 0;
  std::string parts;
  for (const auto& p : si.host_memory) {
    total += p.bytes;
    parts += fmt::format("{}{} {:.1f}", parts.empty() ? "" : ", ", p.part, static_cast<double>(p.bytes) / (1 << 20));
  }
  spdlog::info("scene {}: {:.1f} MiB of host memory ({:.1f} bytes a voxel; MiB: {})", desc.name,
               static_cast<double>(total) / (1 << 20), static_cast<double>(total) / static_cast<double>(d.count()),
               parts);
  return out;
}

}  // namespace vlic::frame
