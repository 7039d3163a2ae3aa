#include "vlic/frame/loaded_scene.h"

#include "vlic/flow/solid.h"
#include "vlic/frame/aux_volume.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/field_source.h"

#include <spdlog/spdlog.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <system_error>

namespace vlic::frame {

namespace fs = std::filesystem;

struct LazyExtras::State {
  Build build;
  std::mutex mutex;  // held through the build
  // Set once, under mutex; `ready` (release) follows it, so that a reader that sees ready
  // sees it without the lock: ready() and a built get() never wait for a build (the I/O
  // thread asks them for scene_info, /metrics and every render it submits).
  std::shared_ptr<const SceneExtras> built;
  std::atomic<bool> ready{false};
  std::string failed;  // under mutex: why the build failed (then it is not tried again)
  std::atomic<bool> has_failed{false};
};

void LazyExtras::set_build(Build build) {
  state_ = std::make_shared<State>();
  state_->build = std::move(build);
}

void LazyExtras::set(SceneExtras extras) {
  state_ = std::make_shared<State>();
  state_->built = std::make_shared<const SceneExtras>(std::move(extras));
  state_->ready.store(true, std::memory_order_release);
}

bool LazyExtras::available() const {
  return state_ != nullptr;
}

bool LazyExtras::ready() const {
  return state_ && state_->ready.load(std::memory_order_acquire);
}

bool LazyExtras::failed() const {
  return state_ && state_->has_failed.load(std::memory_order_acquire);
}

const SceneExtras& LazyExtras::get() const {
  if (!state_) throw std::logic_error("this scene was prepared without its vector field");
  if (ready()) return *state_->built;
  std::lock_guard lock(state_->mutex);  // held through the build: a second caller waits for it
  if (state_->built) return *state_->built;
  // Each frame of a session that asks for them would try a failed build again (seconds
  // each, for a VDB field): the scene must be loaded again instead.
  if (!state_->failed.empty()) throw std::runtime_error(state_->failed);
  try {
    state_->built = std::make_shared<const SceneExtras>(state_->build());
    state_->ready.store(true, std::memory_order_release);
  } catch (const std::exception& e) {
    state_->failed = e.what();
    state_->has_failed.store(true, std::memory_order_release);
    throw;
  }
  return *state_->built;
}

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

// What the extras give the scene_info: the scalars (speed last) and the surface's size.
struct ExtrasSummary {
  std::vector<SceneScalar> scalars;
  long surface_triangles = 0;
  friend bool operator==(const ExtrasSummary&, const ExtrasSummary&) = default;
};

struct BuiltExtras {
  SceneExtras extras;
  ExtrasSummary summary;
};

// The field (the bake's own, `baked`, when it just baked and the scene needs no scalar
// grid beside it; else the bake's first stage again: the bundle keeps only the LIC), each
// scalar grid quantised as soon as it is resampled (one float volume at a time), the
// speed and the surface.
BuiltExtras build_extras(const scene::SceneDesc& desc, const scene::Bundle& b, flow::VectorVolume* baked) {
  BuiltExtras out;
  auto keep = [&](AuxVolume&& a) {
    if (a.name != "speed") {
      spdlog::info("scene {}: scalar {} over [{}, {}] ({} undefined voxels) for voi and fusion", desc.name, a.name,
                   a.scale.lo, a.scale.hi, a.undefined);
    }
    out.summary.scalars.push_back(scene_scalar(a));
    out.extras.scalars.push_back(std::make_shared<const flow::ByteVolume>(std::move(a.bytes)));
  };
  scene::FieldSource source;
  if (baked && desc.field.scalar_grids.empty()) {
    source.field = std::move(*baked);
  } else {
    source = scene::load_field(desc, /*with_scalar=*/true,
                               [&](const std::string& name, flow::ScalarVolume&& v) { keep(scalar_volume(name, v)); });
  }
  keep(speed_volume(source.field));
  out.extras.field = std::make_shared<const flow::VectorVolume>(std::move(source.field));
  out.extras.surface = std::make_shared<const scene::TriangleMesh>(scene_surface(b, *out.extras.field));
  out.summary.surface_triangles = static_cast<long>(out.extras.surface->indices.size() / 3);
  return out;
}

// Raise it whenever what a note records changes: scalar_volume's or speed_volume's scale
// and histogram, or scene_surface (a note of the old code would then refuse every build).
constexpr int kNoteVersion = 1;
constexpr std::uintmax_t kMaxNoteBytes = 1 << 20;  // a few scalars of 256 bins each: kilobytes

// The extras note of `desc` at `path`, when there is one that fits the scene (its scalar
// grids, in order, then the speed); else none, and `why` says what was wrong (empty: no
// note).
std::optional<ExtrasSummary> read_extras_note(const fs::path& path, const scene::SceneDesc& desc, std::string& why) {
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec) return std::nullopt;
  if (size > kMaxNoteBytes) {
    why = std::to_string(size) + " bytes, more than a note can be";
    return std::nullopt;
  }
  try {
    std::ifstream in(path, std::ios::binary);
    const nlohmann::json j = nlohmann::json::parse(in);
    if (j.at("version").get<int>() != kNoteVersion) throw std::runtime_error("another version");
    if (j.at("scalar_grids").get<std::vector<std::string>>() != desc.field.scalar_grids) {
      throw std::runtime_error("made for other scalar grids");
    }
    ExtrasSummary s;
    for (const auto& e : j.at("scalars")) {
      SceneScalar sc;
      sc.name = e.at("name").get<std::string>();
      sc.scale = {e.at("lo").get<double>(), e.at("hi").get<double>(), e.at("undefined_zero").get<bool>()};
      sc.histogram = e.at("histogram").get<std::vector<std::uint64_t>>();
      if (!std::isfinite(sc.scale.lo) || !std::isfinite(sc.scale.hi) || sc.histogram.size() != 256) {
        throw std::runtime_error("a scalar without a finite range or 256 bins");
      }
      s.scalars.push_back(std::move(sc));
    }
    if (s.scalars.size() != desc.field.scalar_grids.size() + 1 || s.scalars.back().name != "speed") {
      throw std::runtime_error("not the scene's scalars and the speed");
    }
    for (std::size_t k = 0; k < desc.field.scalar_grids.size(); ++k) {
      if (s.scalars[k].name != desc.field.scalar_grids[k]) throw std::runtime_error("not the scene's scalars");
    }
    s.surface_triangles = j.at("surface_triangles").get<long>();
    if (s.surface_triangles < 0) throw std::runtime_error("a negative triangle count");
    return s;
  } catch (const std::exception& e) {
    why = e.what();
    return std::nullopt;
  }
}

// Writes the note of `s` at `path` (through a temporary file renamed into place); a cache
// that cannot take it only costs later loads their wait.
void write_extras_note(const fs::path& path, const scene::SceneDesc& desc, const ExtrasSummary& s) {
  nlohmann::json scalars = nlohmann::json::array();
  for (const SceneScalar& sc : s.scalars) {
    scalars.push_back({{"name", sc.name},
                       {"lo", sc.scale.lo},
                       {"hi", sc.scale.hi},
                       {"undefined_zero", sc.scale.undefined_zero},
                       {"histogram", sc.histogram}});
  }
  const nlohmann::json j = {{"version", kNoteVersion},
                            {"scalar_grids", desc.field.scalar_grids},
                            {"scalars", std::move(scalars)},
                            {"surface_triangles", s.surface_triangles}};
  // Its own temporary file: two servers sharing the cache may write the note at once.
  const fs::path tmp = path.string() + ".tmp-" + std::to_string(::getpid());
  std::error_code ec;
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << j.dump();
    if (!out.flush()) ec = std::make_error_code(std::errc::io_error);
  }
  if (!ec) fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    spdlog::warn("scene {}: could not write its extras note {}: later loads build its extras at once", desc.name,
                 path.string());
  }
}

}  // namespace

fs::path extras_note_path(const fs::path& cache, const scene::SceneDesc& desc) {
  return scene::bundle_dir(cache, desc) / "extras.json";
}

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
  if (s.extras.ready()) {
    const SceneExtras& x = s.extras.get();
    if (x.field) add("field", x.field->values().size() * sizeof(glm::vec3));
    std::uint64_t scalars = 0;
    for (const auto& v : x.scalars) scalars += v ? v->values().size() : 0;
    add("scalars", scalars);
    if (x.surface) add("surface", mesh_bytes(*x.surface));
  }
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
  {
    scene::Bundle loaded = scene::load_or_bake(desc, cache, progress, &baked, &baked_field, &rebaked_why);
    // The float LIC is the bundle's on disk; serving reads only its 8-bit quantisation
    // (lic8, made from it at the load): 4 bytes a voxel that no session uses.
    loaded.lic = flow::ScalarVolume();
    out->bundle = std::make_shared<const scene::Bundle>(std::move(loaded));
  }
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

  // The extras: built now when the bake just sampled the field or no note tells what they
  // give the scene_info; else when a session first asks for them.
  const fs::path note = extras_note_path(cache, desc);
  std::string why_not;
  std::optional<ExtrasSummary> noted;
  if (!baked && !opt.eager_extras) noted = read_extras_note(note, desc, why_not);
  if (!why_not.empty())
    spdlog::warn("scene {}: its extras note {} was not used: {}", desc.name, note.string(), why_not);
  ExtrasSummary summary;
  if (noted) {
    summary = *noted;
    out->extras.set_build([desc, bundle = out->bundle, summary, note] {
      const auto t0 = std::chrono::steady_clock::now();
      BuiltExtras x = build_extras(desc, *bundle, nullptr);
      if (!(x.summary == summary)) {
        // The field's scalars are not what the scene_info already told: refused, and the
        // next load builds them at once.
        std::error_code ec;
        fs::remove(note, ec);
        throw std::runtime_error("scene " + desc.name +
                                 ": its field's scalars or surface differ from its extras note: load the scene again");
      }
      spdlog::info("scene {}: field, {} scalars and surface built for a session in {:.3f} s", desc.name,
                   x.summary.scalars.size(),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      return std::move(x.extras);
    });
    spdlog::info("scene {}: its field, scalars and surface wait for a session to need them (extras note {})", desc.name,
                 note.string());
  } else {
    // A bake by slabs never held the whole field: then it is sampled again here.
    BuiltExtras x = build_extras(desc, b, baked && baked_field.size() > 0 ? &baked_field : nullptr);
    summary = x.summary;
    out->extras.set(std::move(x.extras));
    write_extras_note(note, desc, summary);
  }
  out->scalars = summary.scalars;
  out->surface_triangles = summary.surface_triangles;
  for (const SceneScalar& sc : out->scalars) {
    si.fields.push_back(sc.name);
    si.scalars.push_back(protocol::ScalarInfo{sc.name, sc.scale.lo, sc.scale.hi, sc.histogram});
  }
  si.scalar = protocol::ScalarInfo{si.scalars.front().name, si.scalars.front().min, si.scalars.front().max, {}};
  if (out->has_surface()) {
    si.fields.push_back("surface");
    spdlog::info("scene {}: surface of {} triangles", desc.name, out->surface_triangles);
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
