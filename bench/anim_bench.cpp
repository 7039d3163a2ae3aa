// The paper's Table 1 at 640x400: colour-table animation of the cavity at 128^3, and
// clipping by a closed time volume on three data sets (cavity 128^3, a closed seed in the
// tornado at 128x128x256, cavity 256^3), by the stencil method (keeping the inside and
// the outside) and by the arrival-time texture, each beside the unclipped slicer measured
// interleaved in the same run; then, on the first data set, the table's triangle axis (the
// clip mesh from coarse to about a hundred thousand triangles, stencil against texture),
// the arrow plot's length animation, and time surfaces drawn as geometry. Writes a
// Markdown section to stdout (bench/run.sh puts it into docs/performance.md).
#include "timing.h"
#include "vlic/flow/solid.h"
#include "vlic/flow/subset.h"
#include "vlic/flow/time_surface.h"
#include "vlic/frame/aux_volume.h"
#include "vlic/frame/time_geometry.h"
#include "vlic/renderer/malloc_pages.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/mesh_file.h"
#include "vlic/scene/time_volume.h"

#include <CLI/CLI.hpp>
#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <utility>
#include <vector>

using namespace vlic;
using clock_type = std::chrono::steady_clock;

namespace {

struct DataSet {
  const char* label;
  const char* scene_json;
  double paper_fps;  // SGI Octane MXE, paper Table 1 (midpoint of the range)
  const char* paper;
  int paper_triangles;
};

// A variant of a frame: the view edits and the clip mesh it needs.
struct Variant {
  std::string name;
  std::function<void(renderer::ViewState&)> edit;
  bool stencil_mesh = false;
  // The volume it renders: the LIC packed with its arrival times, the plain LIC, or the
  // plain LIC with the subset texture (what the server uploads for Lagrangian subsets).
  enum class Volume { kPacked, kPlain, kSubsets } volume = Volume::kPacked;
};

double time_frame(renderer::VolumeRenderer& r, const renderer::GpuVolume& vol, const renderer::ViewState& v,
                  const renderer::GpuMesh* mesh) {
  const auto t0 = clock_type::now();
  const renderer::Image img = r.render(vol, v, {}, mesh);
  (void)img;
  return std::chrono::duration<double, std::milli>(clock_type::now() - t0).count();
}

// Clipping by the closed time volume of arrival times [lo, hi]: by method m, keeping its
// inside or its outside.
renderer::ViewState::GeometryClip time_clip(renderer::ViewState::GeometryClipMethod m, bool inside, double lo,
                                            double hi) {
  renderer::ViewState::GeometryClip g;
  g.method = m;
  g.keep_inside = inside;
  g.tau_lo = lo;
  g.tau_hi = hi;
  return g;
}

// The arrow plot's length animation (paper §5) on `b`'s plain volume: a still arrow plot,
// the animated one (the full-length mesh scaled in the vertex shader, as the server draws
// it), and the mesh built and uploaded again for every phase (the server's way before),
// interleaved frame by frame on the orbit of the table above. Returns the section.
std::string arrow_section(renderer::VolumeRenderer& r, const scene::SceneDesc& desc, const scene::Bundle& b,
                          const renderer::GpuVolume& plain, const renderer::ViewState& base, const glm::dvec3& centre,
                          double dist, int frames, const char* label) {
  const flow::VectorVolume field = scene::load_field(desc, false).field;
  renderer::ArrowPlane plane;
  plane.point = centre;
  plane.normal = {0.0, 0.0, 1.0};
  plane.stride = 4;
  plane.min_length = 1.0;
  plane.max_length = 4.0;
  const auto tb = clock_type::now();
  const renderer::ArrowMesh full = renderer::build_arrows(field, b.placement, renderer::at_full_length(plane));
  const renderer::GpuMesh full_gpu = r.upload_arrows(full);
  const double build_ms = std::chrono::duration<double, std::milli>(clock_type::now() - tb).count();
  constexpr int kPeriod = 16;
  std::vector<double> still, scaled, rebuilt;
  for (int f = -2; f < frames; ++f) {
    renderer::ViewState v = base;
    v.method = renderer::RenderMethod::kRayCasting;  // the server's default
    const double a = 0.6 + 0.05 * f;
    v.camera.eye = centre + dist * glm::dvec3(std::cos(a) * 0.8, 0.45, std::sin(a) * 0.8);
    plane.phase = static_cast<double>((f + 2) % kPeriod) / (kPeriod - 1);
    const renderer::GpuMesh* with_full[] = {&full_gpu};
    auto timed = [&](const std::function<void()>& frame) {
      const auto t0 = clock_type::now();
      frame();
      return std::chrono::duration<double, std::milli>(clock_type::now() - t0).count();
    };
    const double t_still = timed([&] { (void)r.render(plain, v, with_full); });
    const double t_scaled = timed([&] {
      renderer::ViewState w = v;
      w.arrow_length_scale = renderer::arrow_length(plane) / renderer::arrow_length(renderer::at_full_length(plane));
      (void)r.render(plain, w, with_full);
    });
    const double t_rebuilt = timed([&] {
      const renderer::ArrowMesh m = renderer::build_arrows(field, b.placement, plane);
      const renderer::GpuMesh g = r.upload_mesh(m.vertices, m.indices);
      const renderer::GpuMesh* with[] = {&g};
      (void)r.render(plain, v, with);
    });
    if (f >= 0) {
      still.push_back(t_still);
      scaled.push_back(t_scaled);
      rebuilt.push_back(t_rebuilt);
    }
  }
  const double ms_still = bench::median(still), ms_scaled = bench::median(scaled), ms_rebuilt = bench::median(rebuilt);
  std::string out;
  char line[512];
  std::snprintf(line, sizeof line,
                "### Arrow length animation (paper §5)\n\n%s, 640×400, ray casting through the semi-transparent "
                "preset, an arrow plot on the plane z = 0.5 (stride 4: %d arrows, %zu triangles; built and uploaded "
                "in %.0f ms), its phase stepping through %d frames; the median of %d frames per variant, interleaved "
                "frame by frame on the orbit above, in the same run (%s, Mesa llvmpipe).\n\n",
                label, full.arrows, full.indices.size() / 3, build_ms, kPeriod, frames, bench::cpu_model().c_str());
  out += line;
  out += "| variant | ms per frame | × still arrows |\n|---|---:|---:|\n";
  auto row = [&](const char* name, double ms) {
    std::snprintf(line, sizeof line, "| %s | %.1f | %.2f |\n", name, ms, ms / ms_still);
    out += line;
  };
  row("still arrow plot", ms_still);
  row("animated length: one mesh, scaled in the vertex shader (the server)", ms_scaled);
  row("animated length: the mesh built and uploaded for every phase (before)", ms_rebuilt);
  out += "\nAim (issue 24): the animated arrow plot within 1.1× the frame time of the still one.\n";
  return out;
}

// One clip mesh of the triangle axis: how it was made, its upload and the fraction of the
// voxels it holds.
struct ClipLevel {
  std::string name;
  long triangles = 0;
  double kept = 0.0;
  renderer::GpuMesh mesh;
};

// Which method was faster at one mesh size, by more than 5%, or neither.
enum class Faster { kStencil, kTie, kTexture };

// "the stencil faster at 794-6760 triangles, the two within 5% of each other at 27040
// triangles, texture clipping faster at 108160 triangles": the levels' verdicts (ascending
// triangles) in runs.
std::string faster_ranges(const std::vector<std::pair<long, Faster>>& v) {
  std::string out;
  for (std::size_t i = 0; i < v.size();) {
    std::size_t j = i;
    while (j + 1 < v.size() && v[j + 1].second == v[i].second) ++j;
    const char* what = v[i].second == Faster::kStencil   ? "the stencil faster"
                       : v[i].second == Faster::kTexture ? "texture clipping faster"
                                                         : "the two within 5% of each other";
    char part[160];
    if (i == j)
      std::snprintf(part, sizeof part, "%s at %ld triangles", what, v[i].first);
    else
      std::snprintf(part, sizeof part, "%s at %ld–%ld triangles", what, v[i].first, v[j].first);
    out += (out.empty() ? "" : ", ") + std::string(part);
    i = j + 1;
  }
  return out;
}

// Table 1's triangle axis (issue 24): the stencil method draws the clip mesh once per slab
// of slices, so its cost grows with the mesh's triangles, while texture clipping reads the
// arrival times whatever the mesh. The clip volume between surfaces `first` and
// `first + width` of `t` at several simplification bounds (the scene's and finer ones, and
// none; a bound giving as many triangles as the one before is left out), then the full
// mesh split in four and in sixteen at the edges' midpoints (the same surface, so the same
// voxels kept), each by stencil (inside and outside) beside texture clipping and the
// unclipped slicer, interleaved frame by frame on the orbit of the table above. Returns
// the section.
std::string triangle_section(renderer::VolumeRenderer& r, const scene::TimeData& t, const flow::Placement& placement,
                             const renderer::GpuVolume& plain, const renderer::GpuVolume& packed,
                             const renderer::ViewState& base, const glm::dvec3& centre, double dist, double diagonal,
                             int first, int width, double tex_kept, int frames, const char* label) {
  const flow::Dims dims = t.tau.dims();
  const double voxels = static_cast<double>(t.tau.size());
  auto kept_by = [&](const flow::TriMesh& m) {
    const flow::ByteVolume inside = flow::voxelize_closed(m, dims, placement);
    return static_cast<double>(std::count(inside.values().begin(), inside.values().end(), std::uint8_t{1})) / voxels;
  };
  std::vector<ClipLevel> levels;
  flow::TriMesh fine;  // the full mesh, the last bound's
  for (const double factor : {1.0, 0.25, 1.0 / 16.0, 1.0 / 64.0, 0.0}) {
    scene::ClipVolume cv = scene::clip_volume(t, first, width, diagonal, factor * t.simplify);
    if (factor == 0.0) fine = cv.mesh;
    if (!levels.empty() && cv.triangles_after <= levels.back().triangles) continue;
    char name[128];
    // A bound the simplifier could not meet watertight gives the full mesh (simplify_closed).
    if (!cv.simplified)
      std::snprintf(name, sizeof name, "the full mesh (not simplified)");
    else
      std::snprintf(name, sizeof name, "simplified to %.2g of the diagonal%s", factor * t.simplify,
                    factor == 1.0 ? " (the scene's)" : "");
    levels.push_back({name, cv.triangles_after, kept_by(cv.mesh), frame::upload_clip_volume(r, cv.mesh)});
  }
  for (const char* name : {"the full mesh split in 4", "the full mesh split in 16"}) {
    fine = flow::subdivide_midpoint(fine);
    levels.push_back(
        {name, static_cast<long>(fine.triangles.size()), kept_by(fine), frame::upload_clip_volume(r, fine)});
  }
  const double lo = first * t.surfaces.dt, hi = (first + width) * t.surfaces.dt;
  using M = renderer::ViewState::GeometryClipMethod;
  auto clipped = [&](renderer::ViewState v, M m, bool inside) {
    v.geometry_clip = time_clip(m, inside, lo, hi);
    return v;
  };
  // Per frame: the unclipped slicer, texture inside and outside, then every level's
  // stencil inside and outside.
  std::vector<std::vector<double>> ms(3 + 2 * levels.size());
  for (int f = -2; f < frames; ++f) {
    renderer::ViewState v = base;
    const double a = 0.6 + 0.05 * f;
    v.camera.eye = centre + dist * glm::dvec3(std::cos(a) * 0.8, 0.45, std::sin(a) * 0.8);
    std::vector<double> row = {time_frame(r, plain, v, nullptr),
                               time_frame(r, packed, clipped(v, M::kTexture, true), nullptr),
                               time_frame(r, packed, clipped(v, M::kTexture, false), nullptr)};
    for (const ClipLevel& l : levels) {
      row.push_back(time_frame(r, packed, clipped(v, M::kStencil, true), &l.mesh));
      row.push_back(time_frame(r, packed, clipped(v, M::kStencil, false), &l.mesh));
    }
    if (f >= 0)
      for (std::size_t k = 0; k < row.size(); ++k) ms[k].push_back(row[k]);
  }
  const double fps0 = 1000.0 / bench::median(ms[0]);
  const double tex_in = 1000.0 / bench::median(ms[1]), tex_out = 1000.0 / bench::median(ms[2]);
  std::string out;
  char line[1280];
  std::snprintf(line, sizeof line,
                "### Clip mesh size (Table 1's triangle axis)\n\n%s, 640×400, slicing at one slice per voxel, the "
                "clip volume between surfaces %d and %d as above, its mesh at several sizes: simplified to the "
                "scene's bound and finer ones (a bound that gave no more triangles than the one before is left "
                "out), not simplified, and the full mesh with every triangle split in four at its edges' midpoints "
                "(once, twice: the same surface). Kept: the fraction of voxel centres inside the mesh (for texture "
                "clipping, with the arrival time in the window). Stencil clipping draws the mesh for every slab of "
                "slices (each triangle in the slabs it reaches, binned on the CPU for every frame); texture clipping "
                "reads the arrival times and no mesh. Frames per second from the median of %d frames per variant, "
                "all interleaved frame by frame with the unclipped slicer on the orbit above, in one run (%s, Mesa "
                "llvmpipe). The paper's meshes had 269 to 4367 triangles.\n\n",
                label, first, first + width, frames, bench::cpu_model().c_str());
  out += line;
  out +=
      "| clip | triangles | kept | inside: fps | × unclipped | outside: fps | × unclipped |\n"
      "|---|---:|---:|---:|---:|---:|---:|\n";
  std::snprintf(line, sizeof line, "| unclipped slicer | | | %.1f | 1.00 | | |\n", fps0);
  out += line;
  std::snprintf(line, sizeof line, "| texture (arrival times, no mesh) | | %.2f%% | %.1f | %.2f | %.1f | %.2f |\n",
                100.0 * tex_kept, tex_in, tex_in / fps0, tex_out, tex_out / fps0);
  out += line;
  std::vector<std::pair<long, Faster>> inside, outside;
  auto verdict = [](double texture, double stencil) {
    return texture > 1.05 * stencil ? Faster::kTexture : stencil > 1.05 * texture ? Faster::kStencil : Faster::kTie;
  };
  for (std::size_t i = 0; i < levels.size(); ++i) {
    const double in = 1000.0 / bench::median(ms[3 + 2 * i]), away = 1000.0 / bench::median(ms[4 + 2 * i]);
    std::snprintf(line, sizeof line, "| stencil, %s | %ld | %.2f%% | %.1f | %.2f | %.1f | %.2f |\n",
                  levels[i].name.c_str(), levels[i].triangles, 100.0 * levels[i].kept, in, in / fps0, away,
                  away / fps0);
    out += line;
    inside.emplace_back(levels[i].triangles, verdict(tex_in, in));
    outside.emplace_back(levels[i].triangles, verdict(tex_out, away));
  }
  out +=
      "\nWhere texture clipping's cost, the same at every mesh size, wins (from the rows above; faster means by "
      "more than 5%): keeping the inside, " +
      faster_ranges(inside) + "; keeping the outside, " + faster_ranges(outside) + ".\n";
  return out;
}

// A clip solid from a mesh file (the example ring, scenes/meshes/ring.stl) on a copy of
// `b`'s plain volume: what loading it costs (the contained read, the solid volume, its upload), then
// texture clipping by its solid and stencil clipping by its mesh, inside and outside, by
// slicing, and texture clipping by ray casting, each beside its unclipped method,
// interleaved frame by frame on the orbit of the table above. Returns the section.
std::string solid_section(renderer::VolumeRenderer& r, const scene::Bundle& b, const renderer::ViewState& base,
                          const glm::dvec3& centre, double dist, int frames, const char* label,
                          const std::string& ring) {
  using clock = clock_type;
  auto ms_since = [](clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(clock::now() - t0).count();
  };
  scene::MeshDesc desc;
  desc.name = "ring";
  desc.file = ring;
  desc.clip = true;
  std::vector<double> load_ms, solid_ms;
  scene::SceneMesh m;
  flow::ByteVolume solid;
  for (int k = 0; k < 3; ++k) {
    auto t0 = clock::now();
    m = scene::load_scene_mesh(desc, "meshes[0]");
    load_ms.push_back(ms_since(t0));
    t0 = clock::now();
    solid = flow::solid_volume(m.solid, b.lic8.dims(), b.placement);
    solid_ms.push_back(ms_since(t0));
  }
  renderer::GpuVolume plain = r.upload(b.lic8, b.placement);  // its own copy, which takes the solid
  auto t0 = clock::now();
  r.upload_solid(plain, solid, 0);
  const double upload_ms = ms_since(t0);
  const renderer::GpuMesh mesh = frame::upload_clip_volume(r, m.solid);
  std::size_t inside = 0;
  for (const std::uint8_t v : solid.values()) inside += v >= 128;
  const double kept = static_cast<double>(inside) / static_cast<double>(solid.values().size());
  using M = renderer::ViewState::GeometryClipMethod;
  auto clipped = [](renderer::ViewState v, M method, bool keep_inside) {
    v.geometry_clip = renderer::ViewState::GeometryClip{method, keep_inside, 0.0, 0.0, 0};
    return v;
  };
  // Per frame: slicing unclipped, texture in and out, stencil in and out; ray casting
  // unclipped, texture in and out.
  std::vector<std::vector<double>> ms(8);
  for (int f = -2; f < frames; ++f) {
    renderer::ViewState v = base;
    const double a = 0.6 + 0.05 * f;
    v.camera.eye = centre + dist * glm::dvec3(std::cos(a) * 0.8, 0.45, std::sin(a) * 0.8);
    renderer::ViewState rays = v;
    rays.method = renderer::RenderMethod::kRayCasting;
    const double row[] = {time_frame(r, plain, v, nullptr),
                          time_frame(r, plain, clipped(v, M::kTexture, true), nullptr),
                          time_frame(r, plain, clipped(v, M::kTexture, false), nullptr),
                          time_frame(r, plain, clipped(v, M::kStencil, true), &mesh),
                          time_frame(r, plain, clipped(v, M::kStencil, false), &mesh),
                          time_frame(r, plain, rays, nullptr),
                          time_frame(r, plain, clipped(rays, M::kTexture, true), nullptr),
                          time_frame(r, plain, clipped(rays, M::kTexture, false), nullptr)};
    if (f >= 0)
      for (std::size_t k = 0; k < 8; ++k) ms[k].push_back(row[k]);
  }
  auto fps = [&](int k) { return 1000.0 / bench::median(ms[static_cast<std::size_t>(k)]); };
  std::string out;
  char line[1400];
  std::snprintf(line, sizeof line,
                "### Clip solids from mesh files\n\n%s, 640×400, one slice or sample per voxel, clipped by the "
                "example ring (`scenes/meshes/ring.stl`, %ld triangles, closed; %.2f%% of the voxels inside): texture "
                "clipping tests the ring's solid (a signed-distance volume on the LIC's grid, one byte a voxel), "
                "stencil clipping draws its triangles per slab of slices. Loading it, medians of 3: the contained "
                "read, weld and closed-mesh check %.1f ms; its solid on the %d×%d×%d grid %.1f ms; the solid's "
                "upload %.1f ms (once). Frames per second from the median of %d frames per variant, interleaved "
                "frame by frame on the orbit above, in one run (%s, Mesa llvmpipe).\n\n",
                label, m.triangles(), 100.0 * kept, bench::median(load_ms), b.lic8.dims().x, b.lic8.dims().y,
                b.lic8.dims().z, bench::median(solid_ms), upload_ms, frames, bench::cpu_model().c_str());
  out += line;
  out += "| method | clip | inside: fps | × unclipped | outside: fps | × unclipped |\n|---|---|---:|---:|---:|---:|\n";
  std::snprintf(line, sizeof line, "| slicing | none | %.1f | 1.00 | | |\n", fps(0));
  out += line;
  std::snprintf(line, sizeof line, "| slicing | texture (solid) | %.1f | %.2f | %.1f | %.2f |\n", fps(1),
                fps(1) / fps(0), fps(2), fps(2) / fps(0));
  out += line;
  std::snprintf(line, sizeof line, "| slicing | stencil (mesh) | %.1f | %.2f | %.1f | %.2f |\n", fps(3),
                fps(3) / fps(0), fps(4), fps(4) / fps(0));
  out += line;
  std::snprintf(line, sizeof line, "| ray casting | none | %.1f | 1.00 | | |\n", fps(5));
  out += line;
  std::snprintf(line, sizeof line, "| ray casting | texture (solid) | %.1f | %.2f | %.1f | %.2f |\n", fps(6),
                fps(6) / fps(5), fps(7), fps(7) / fps(5));
  out += line;
  return out;
}

// Time surfaces shown as geometry (paper Figs. 5 and 8) on `b`'s plain volume: every second
// surface and the closed volume of the clip rows, opaque and at opacity 1/2, by both
// methods, each beside the same method without geometry, interleaved frame by frame on the
// orbit of the table above. Returns the section.
std::string geometry_section(renderer::VolumeRenderer& r, const scene::Bundle& b, const flow::TriMesh& clip_mesh,
                             const renderer::GpuVolume& plain, const renderer::ViewState& base,
                             const glm::dvec3& centre, double dist, int frames, const char* label) {
  const int steps = b.time->surfaces.steps();
  frame::TimeGeometryKey surfaces;
  for (int k = 0; k <= steps; k += 2) surfaces.surfaces.push_back(k);
  const frame::TimeGeometryMesh sm = frame::time_geometry_mesh(b, surfaces, nullptr);
  frame::TimeGeometryKey volume;
  volume.volume = frame::ClipVolumeKey{6, 2, false};
  const frame::TimeGeometryMesh vm = frame::time_geometry_mesh(b, volume, &clip_mesh);
  const renderer::GpuMesh s_opaque = r.upload_mesh(sm.vertices, sm.indices, true, true, 1.0f);
  const renderer::GpuMesh s_half = r.upload_mesh(sm.vertices, sm.indices, true, true, 0.5f);
  const renderer::GpuMesh v_half = r.upload_mesh(vm.vertices, vm.indices, true, true, 0.5f);
  struct Row {
    const char* name;
    renderer::RenderMethod method;
    const renderer::GpuMesh* mesh;
    std::vector<double> ms;
    long fragments = 0;
    int slabs = 0;
  };
  using RM = renderer::RenderMethod;
  std::vector<Row> rows = {{"no geometry", RM::kRayCasting, nullptr, {}},
                           {"surfaces, opaque", RM::kRayCasting, &s_opaque, {}},
                           {"surfaces, opacity 0.5", RM::kRayCasting, &s_half, {}},
                           {"closed volume 6–8, opacity 0.5", RM::kRayCasting, &v_half, {}},
                           {"no geometry", RM::kSlicing, nullptr, {}},
                           {"surfaces, opaque", RM::kSlicing, &s_opaque, {}},
                           {"surfaces, opacity 0.5", RM::kSlicing, &s_half, {}},
                           {"closed volume 6–8, opacity 0.5", RM::kSlicing, &v_half, {}}};
  for (int f = -2; f < frames; ++f) {
    renderer::ViewState v = base;
    const double a = 0.6 + 0.05 * f;
    v.camera.eye = centre + dist * glm::dvec3(std::cos(a) * 0.8, 0.45, std::sin(a) * 0.8);
    for (Row& row : rows) {
      renderer::ViewState w = v;
      w.method = row.method;
      std::vector<const renderer::GpuMesh*> meshes;
      if (row.mesh) meshes.push_back(row.mesh);
      const auto t0 = clock_type::now();
      (void)r.render(plain, w, meshes);
      const double t = std::chrono::duration<double, std::milli>(clock_type::now() - t0).count();
      if (f >= 0) row.ms.push_back(t);
      row.fragments = std::max(row.fragments, r.last_stats().translucent_fragments);
      row.slabs = std::max(row.slabs, r.last_stats().translucent_slabs);
    }
  }
  std::string out;
  char line[1024];
  std::snprintf(line, sizeof line,
                "### Time surfaces as geometry (paper Figs. 5 and 8)\n\n%s, 640×400 through the semi-transparent "
                "preset: every second time surface (%zu of %d, %zu triangles) or the closed volume between surfaces 6 "
                "and 8 (%zu triangles), drawn opaque or at opacity 0.5 with the LIC, beside the same method without "
                "geometry; the median of %d frames per row, interleaved frame by frame on the orbit above, in the same "
                "run (%s, Mesa llvmpipe). Fragments: the most translucent fragments ray casting listed in a frame (it "
                "composites the nearest %d of a pixel's); slabs: the most slabs between slices that slicing drew "
                "translucent triangles in.\n\n",
                label, surfaces.surfaces.size(), steps + 1, sm.indices.size() / 3, vm.indices.size() / 3, frames,
                bench::cpu_model().c_str(), renderer::kMaxTranslucentLayers);
  out += line;
  out += "| method | geometry | ms per frame | × no geometry | fragments | slabs |\n|---|---|---:|---:|---:|---:|\n";
  for (const Row& row : rows) {
    const Row& none = row.method == RM::kRayCasting ? rows[0] : rows[4];
    const double ms = bench::median(row.ms);
    std::snprintf(line, sizeof line, "| %s | %s | %.1f | %.2f | %ld | %d |\n",
                  row.method == RM::kRayCasting ? "ray casting" : "slicing", row.name, ms, ms / bench::median(none.ms),
                  row.fragments, row.slabs);
    out += line;
  }
  return out + "\n";
}

}  // namespace

int main(int argc, char** argv) {
  // As vlic-server does: llvmpipe's buffers in huge pages (renderer/malloc_pages.h), so that a
  // run by hand measures what bench/run.sh does.
  renderer::restart_with_huge_page_malloc(argv);
  CLI::App app{"vlic animation benchmark (the paper's Table 1)"};
  std::string cache = "build/bundles";
  int frames = 15;
  bool quick = false;
  app.add_option("--cache", cache)->capture_default_str();
  app.add_option("--frames", frames, "frames per variant (interleaved)")->capture_default_str();
  app.add_flag("--quick", quick, "the 128^3 rows only");
  std::string ring = "scenes/meshes/ring.stl";
  app.add_option("--ring", ring, "the example mesh of the clip-solid rows")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  // The cavity: a rectangle seed on a spoke of the primary vortex, where the flow crosses it
  // at right angles (scenes/cavity-animated.json); the tornado: a flat seed placed
  // perpendicular to the flow (Fig. 10 places a flat box into a turbulent flow).
  const std::vector<DataSet> sets = {
      {"cavity 128³", R"({"name":"bench-anim-cavity128","resolution":[128,128,128],
        "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.5,0.275,0.5],"normal":[1,0,0],"u_axis":[0,1,0],
          "extent":[0.45,0.9],"resolution":[16,32]},"dt":0.08,"steps":16,"substeps":1,"bits":3,"simplify":0.006}})",
       3.5, "3–4", 269},
      {"tornado 128×128×256", R"({"name":"bench-anim-tornado","field":{"name":"tornado"},"resolution":[128,128,256],
        "box":{"min":[0,0,0],"max":[1,1,2]},
        "time_surfaces":{"seed":{"shape":"auto","point":[0.3,0.5,0.8],"resolution":16},
          "dt":0.1,"steps":16,"substeps":1,"bits":3,"simplify":0.002}})",
       2.5, "2–3", 653},
      {"cavity 256³", R"({"name":"bench-anim-cavity256","resolution":[256,256,256],
        "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.5,0.275,0.5],"normal":[1,0,0],"u_axis":[0,1,0],
          "extent":[0.45,0.9],"resolution":[32,64]},"dt":0.08,"steps":16,"substeps":1,"bits":3,"simplify":0.0005}})",
       0.8, "< 1", 4367},
  };

  renderer::EglContext ctx;
  renderer::VolumeRenderer r(ctx);
  std::printf("## Animation (the paper's Table 1)\n\n");
  std::printf(
      "640×400, slicing at one slice per voxel (the paper's method) unless a row says ray casting; "
      "the unclipped rows read the plain 8-bit LIC, the subset-texture row the plain LIC and an 8-bit subset per voxel "
      "(read nearest; what the server uploads for Lagrangian subsets or more than 32 steps), the others the LIC packed "
      "with its arrival times (RGBA8, what the server uploads for a scene with Eulerian subsets; its frames without "
      "colour animation or time window, the rows marked \"animated scene's volume\" and the stencil rows, read the "
      "copy of the LIC alone that it keeps beside it); frames per second from the median of %d frames per variant, the "
      "variants interleaved frame by frame "
      "with the unclipped slicer on the same volume and camera path (a slow orbit), in one run on this machine "
      "(%s, Mesa llvmpipe). The paper's figures are from an SGI Octane MXE. The clip volume is the region the "
      "time surfaces sweep between surfaces 6 and 8 (kept: the fraction of voxels inside it).\n\n",
      frames, bench::cpu_model().c_str());
  // The program starts itself again with malloc in huge pages, unless VLIC_MALLOC_AS_IS
  // (or a GLIBC_TUNABLES of the caller's choosing) says otherwise.
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  if (!tunables || !std::strstr(tunables, "glibc.malloc.hugetlb=1")) {
    std::printf(
        "This run's malloc did not use transparent huge pages (VLIC_MALLOC_AS_IS set, or GLIBC_TUNABLES without "
        "`glibc.malloc.hugetlb=1`): its stencil rows can be several times slower, and vary from run to run "
        "(bench/README.md).\n\n");
  }
  std::printf("| data set | variant | triangles | kept | fps | × unclipped slicer | paper fps |\n");
  std::printf("|---|---|---:|---:|---:|---:|---|\n");
  std::vector<std::string> notes;
  std::vector<std::string> spread;  // rows whose frame times' quartiles lie more than 1.5x apart
  std::string arrows;               // the arrow animation's section, on the first data set
  std::string triangles;            // the triangle axis's section, on the first data set
  std::string geometry;             // time surfaces as geometry, on the first data set
  std::string solids;               // clip solids from a mesh file, on the first data set
  for (std::size_t si = 0; si < sets.size(); ++si) {
    if (quick && si > 0) break;
    const DataSet& ds = sets[si];
    const scene::SceneDesc desc = scene::parse_scene(ds.scene_json, ds.label);
    const auto tb = clock_type::now();
    bool baked = false;
    const scene::Bundle b = scene::load_or_bake(desc, cache, {}, &baked);
    const double bake_s = std::chrono::duration<double>(clock_type::now() - tb).count();
    if (!b.time) {
      std::fprintf(stderr, "%s: the bundle has no time data\n", ds.label);
      return 1;
    }
    const scene::TimeData& t = *b.time;
    // The unclipped slicer reads the plain 8-bit LIC, as a scene without time surfaces
    // does; animation and clipping read the LIC packed with its arrival times (what the
    // server uploads for a scene with Eulerian subsets).
    const double tau_max = t.surfaces.steps() * t.surfaces.dt;
    const renderer::GpuVolume plain = r.upload(b.lic8, b.placement);
    renderer::GpuVolume with_subsets = r.upload(b.lic8, b.placement);
    r.upload_subsets(with_subsets, t.subsets);
    const renderer::GpuVolume vol = r.upload_packed(b.lic8, b.placement, t.tau, tau_max, t.surfaces.dt);
    const int first = 6, width = 2;
    const glm::dvec3 size = glm::dvec3(b.lic8.dims().vec()) * b.placement.spacing;
    const auto tc = clock_type::now();
    const scene::ClipVolume cv = scene::clip_volume(t, first, width, glm::length(size));
    const double clip_ms = std::chrono::duration<double, std::milli>(clock_type::now() - tc).count();
    const renderer::GpuMesh mesh = frame::upload_clip_volume(r, cv.mesh);
    std::size_t kept = 0;
    const double lo = first * t.surfaces.dt, hi = (first + width) * t.surfaces.dt;
    for (const float x : t.tau.values()) kept += x >= lo && x <= hi;
    const double kept_frac = static_cast<double>(kept) / static_cast<double>(t.tau.size());

    renderer::ViewState base;
    base.width = 640;
    base.height = 400;
    base.method = renderer::RenderMethod::kSlicing;
    base.slice_spacing_voxels = 1.0f;
    const glm::dvec3 centre = b.placement.origin + 0.5 * size;
    base.camera.target = centre;
    const double dist = 2.4 * glm::length(size);
    base.lut =
        renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, b.histogram));

    auto clip = [&](renderer::ViewState::GeometryClipMethod m, bool inside) {
      return [=](renderer::ViewState& v) { v.geometry_clip = time_clip(m, inside, lo, hi); };
    };
    using M = renderer::ViewState::GeometryClipMethod;
    std::vector<Variant> variants = {{"unclipped slicer", [](renderer::ViewState&) {}, false, Variant::Volume::kPlain},
                                     {"unclipped slicer, animated scene's volume", [](renderer::ViewState&) {}}};
    // The colour-table animation rows (cavity 128³ only), by slicing and by ray casting.
    const renderer::Lut table = renderer::make_animation_table(base.lut, t.bits, renderer::AnimationStyle::kColour);
    if (si == 0) {
      variants.push_back({"colour-table animation", [=](renderer::ViewState& v) {
                            v.subset_animation = renderer::ViewState::SubsetAnimation{table, t.bits};
                          }});
      variants.push_back({"colour-table animation, subset texture",
                          [=](renderer::ViewState& v) {
                            v.subset_animation = renderer::ViewState::SubsetAnimation{table, t.bits};
                          },
                          false, Variant::Volume::kSubsets});
    }
    variants.push_back({"stencil, inside", clip(M::kStencil, true), true});
    variants.push_back({"stencil, outside", clip(M::kStencil, false), true});
    variants.push_back({"texture, inside", clip(M::kTexture, true)});
    variants.push_back({"texture, outside", clip(M::kTexture, false)});
    variants.push_back({"unclipped, ray casting",
                        [](renderer::ViewState& v) { v.method = renderer::RenderMethod::kRayCasting; }, false,
                        Variant::Volume::kPlain});
    variants.push_back({"unclipped, ray casting, animated scene's volume",
                        [](renderer::ViewState& v) { v.method = renderer::RenderMethod::kRayCasting; }});
    if (si == 0) {
      variants.push_back({"colour-table animation, ray casting", [=](renderer::ViewState& v) {
                            v.method = renderer::RenderMethod::kRayCasting;
                            v.subset_animation = renderer::ViewState::SubsetAnimation{table, t.bits};
                          }});
    }
    variants.push_back({"texture, inside, ray casting", [=](renderer::ViewState& v) {
                          v.method = renderer::RenderMethod::kRayCasting;
                          clip(M::kTexture, true)(v);
                        }});

    std::vector<std::vector<double>> ms(variants.size());
    for (int f = -2; f < frames; ++f) {
      renderer::ViewState v = base;
      const double a = 0.6 + 0.05 * f;  // slow orbit
      v.camera.eye = centre + dist * glm::dvec3(std::cos(a) * 0.8, 0.45, std::sin(a) * 0.8);
      for (std::size_t k = 0; k < variants.size(); ++k) {
        renderer::ViewState vk = v;
        variants[k].edit(vk);
        const Variant::Volume which = variants[k].volume;
        const double tms = time_frame(r,
                                      which == Variant::Volume::kPlain     ? plain
                                      : which == Variant::Volume::kSubsets ? with_subsets
                                                                           : vol,
                                      vk, variants[k].stencil_mesh ? &mesh : nullptr);
        if (f >= 0) ms[k].push_back(tms);
      }
    }
    const double base_fps = 1000.0 / bench::median(ms[0]);
    const double base_rc_fps = [&] {
      for (std::size_t k = 0; k < variants.size(); ++k)
        if (variants[k].name == "unclipped, ray casting") return 1000.0 / bench::median(ms[k]);
      return base_fps;
    }();
    for (std::size_t k = 0; k < variants.size(); ++k) {
      const double fps = 1000.0 / bench::median(ms[k]);
      const bool clipped =
          variants[k].name.find("inside") != std::string::npos || variants[k].name.find("outside") != std::string::npos;
      const bool stencil = variants[k].stencil_mesh;
      const bool rc = variants[k].name.find("ray casting") != std::string::npos;
      std::string paper = "";
      if (si == 0 && variants[k].name == "colour-table animation") paper = "16–20";
      if (stencil && variants[k].name == "stencil, inside")
        paper = std::string(ds.paper) + " (" + std::to_string(ds.paper_triangles) + " triangles)";
      char tri[32] = "";
      if (stencil) std::snprintf(tri, sizeof tri, "%ld", cv.triangles_after);
      char keep[32] = "";
      if (clipped)
        std::snprintf(keep, sizeof keep, "%.0f%%",
                      100.0 * (variants[k].name.find("outside") != std::string::npos ? 1.0 - kept_frac : kept_frac));
      char of_rc[64] = "";
      if (rc) std::snprintf(of_rc, sizeof of_rc, " (of ray casting; %.2f of the slicer)", fps / base_fps);
      std::printf("| %s | %s | %s | %s | %.1f | %.2f%s | %s |\n", k == 0 ? ds.label : "", variants[k].name.c_str(), tri,
                  keep, fps, fps / (rc ? base_rc_fps : base_fps), of_rc, paper.c_str());
      const double q1 = bench::percentile(ms[k], 25), q3 = bench::percentile(ms[k], 75);
      if (q3 > 1.5 * q1) {
        char s[256];
        std::snprintf(s, sizeof s, "%s, %s (%.1f to %.1f ms)", ds.label, variants[k].name.c_str(), q1, q3);
        spread.push_back(s);
      }
    }
    // Both subset forms compared here (a bake for serving makes the scene's form only).
    flow::SubsetAgreement agree;
    {
      const scene::FieldSource src = scene::load_field(desc, /*with_scalar=*/false);
      const flow::ByteVolume lagrangian =
          flow::lagrangian_subsets(t.surfaces, t.tau.dims(), b.placement, desc.time_surfaces->priority);
      const flow::ByteVolume eulerian = flow::eulerian_subsets(t.tau, t.surfaces.dt, t.surfaces.steps());
      agree = flow::compare_subsets(lagrangian, eulerian, t.tau, flow::sampled_velocity(src.field, src.placement),
                                    t.surfaces.dt, b.placement);
    }
    char note[512];
    std::snprintf(note, sizeof note,
                  "%s: bake %s in %.1f s; time surfaces: %ld triangles at the last step (%ld splits, %ld swaps, %ld "
                  "vertices left the box, %ld stalled); clip volume built in %.0f ms, %ld triangles before "
                  "simplification, %ld after "
                  "(error %.2g world units, %s); subsets Lagrangian vs Eulerian disagree on %.2f%% of %ld voxels.",
                  ds.label, baked ? "baked" : "loaded from the cache", bake_s, t.surfaces.report.triangles,
                  t.surfaces.report.splits, t.surfaces.report.swaps, t.surfaces.report.left_domain,
                  t.surfaces.report.stalled, clip_ms, cv.triangles_before, cv.triangles_after, cv.error,
                  cv.watertight.describe().c_str(), 100.0 * agree.disagree_fraction(), agree.voxels);
    notes.push_back(note);
    if (si == 0) arrows = arrow_section(r, desc, b, plain, base, centre, dist, frames, ds.label);
    if (si == 0) geometry = geometry_section(r, b, cv.mesh, plain, base, centre, dist, frames, ds.label);
    if (si == 0) solids = solid_section(r, b, base, centre, dist, frames, ds.label, ring);
    if (si == 0)
      triangles = triangle_section(r, t, b.placement, plain, vol, base, centre, dist, glm::length(size), first, width,
                                   kept_frac, frames, ds.label);
  }
  std::printf("\n");
  for (const auto& n : notes) {
    if (!n.empty()) std::printf("- %s\n", n.c_str());
  }
  // A median of frames that alternate between two speeds says little: such rows are named.
  std::string varied;
  for (const auto& v : spread) varied += (varied.empty() ? "" : "; ") + v;
  std::printf(
      "\nRows whose frame times varied more than 1.5× between the first and third quartile (their fps, from "
      "the median, can differ much from run to run): %s.\n",
      varied.empty() ? "none" : varied.c_str());
  std::printf(
      "\nAims (issue 6): colour-animated 128³ ≥ 0.9× the unclipped slicer; stencil keeping the inside ≥ 1× "
      "on every row, the outside ≥ 0.6×; texture clipping ≥ 0.75×.\n");
  std::printf("\n%s\n%s\n%s\n%s", triangles.c_str(), solids.c_str(), arrows.c_str(), geometry.c_str());
  return 0;
}
