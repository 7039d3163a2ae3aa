// Render benchmark: frames per second at 640x400 of both GL methods on 128^3 and 256^3
// LIC volumes, dense and sparse transfer functions, beside VTK 9's GPU ray-cast mapper
// (bench/vtk_raycast.py under xvfb-run: same volume, table, sample distance, size and
// camera path) and the bare reference programs of shared/reference-bench, all in the same
// run; empty-space skipping on a 90%-transparent volume; the cost of features compiled in
// but off; PNG/JPEG encode times. Writes a Markdown section to stdout; bench/run.sh puts
// it into docs/performance.md.
#include "timing.h"
#include "vlic/frame/image_encode.h"
#include "vlic/renderer/malloc_pages.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/bundle.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace vlic;
using clock_type = std::chrono::steady_clock;

namespace {

using bench::cpu_model;
using bench::median;

template <class F>
std::vector<double> time_ms(int warmup, int runs, F&& f) {
  for (int i = 0; i < warmup; ++i) f(i);
  std::vector<double> t;
  for (int i = 0; i < runs; ++i) {
    const auto t0 = clock_type::now();
    f(i);
    t.push_back(std::chrono::duration<double, std::milli>(clock_type::now() - t0).count());
  }
  return t;
}

// Runs `cmd` and returns the number after `key=` in its output, or NaN.
double run_for(const std::string& cmd, const std::string& key) {
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return NAN;
  char buf[4096];
  double v = NAN;
  while (std::fgets(buf, sizeof buf, p)) {
    const std::string s(buf);
    const auto a = s.find(key + "=");
    if (a != std::string::npos) v = std::stod(s.substr(a + key.size() + 1));
  }
  ::pclose(p);
  return v;
}

struct Row {
  std::string what;
  double ms;
};

std::string fmt(const char* f, double a, double b = 0, double c = 0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, f, a, b, c);
  return buf;
}

struct Options {
  std::string scene_file = "scenes/cavity.json";
  std::string cache = "build/bundles";
  std::string volbench, vtk_script, work = "build/bench-render";
  int frames = 30;
  bool quick = false;
};

// The command line into `o`; an exit code where the program ends here (--help, a usage error).
std::optional<int> parse_options(int argc, char** argv, Options& o) {
  CLI::App app{"vlic render benchmark"};
  app.add_option("--scene", o.scene_file)->capture_default_str();
  app.add_option("--cache", o.cache)->capture_default_str();
  app.add_option("--frames", o.frames)->capture_default_str();
  app.add_option("--volbench", o.volbench, "path of the built shared/reference-bench/volbench");
  app.add_option("--vtk", o.vtk_script, "path of bench/vtk_raycast.py (run under xvfb-run)");
  app.add_option("--work", o.work, "scratch folder for the files VTK reads")->capture_default_str();
  app.add_flag("--quick", o.quick, "128^3 only");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return std::nullopt;
}

// What the sections write: the table's rows and the notes under it, in order.
struct Report {
  std::vector<Row> rows;
  std::vector<std::string> notes;
};

// The scene at n^3 voxels.
scene::SceneDesc at_size(scene::SceneDesc desc, int n) {
  desc.resolution = {n, n, n};
  return desc;
}

// One volume size: the scene baked at n^3 and uploaded to `r`, the view, the two tables,
// and the frame timings along an orbit that every section uses.
struct SizeBench {
  SizeBench(renderer::EglContext& gl, renderer::VolumeRenderer& default_renderer, const scene::SceneDesc& base,
            int size, const Options& o, renderer::Image& last_frame)
      : ctx(gl),
        r(default_renderer),
        n(size),
        frames(o.frames),
        desc(at_size(base, size)),
        bundle(scene::load_or_bake(desc, o.cache)),
        vol(r.upload(bundle.lic8, bundle.placement)),
        last(last_frame) {
    view.method = renderer::RenderMethod::kSlicing;  // rows that do not say otherwise
    view.camera = {desc.view.eye, desc.view.target, desc.view.up, desc.view.fov_deg};
    centre = desc.view.target;
    radius = glm::length(desc.view.eye - desc.view.target);
    dense = view.lut;
    sparse =
        renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, bundle.histogram));
  }

  // An orbit, so that every frame has a different slice set.
  glm::dvec3 eye_at(int i) const {
    const double a = 0.7 + 2.0 * 3.14159265358979 * i / std::max(frames, 1);
    return centre + radius * glm::dvec3(std::cos(a) * 0.8, 0.35, std::sin(a) * 0.8);
  }

  // The percentage of the voxels that `lut` shows.
  double visible(const renderer::Lut& lut) const {
    std::uint64_t v = 0, all = 0;
    for (int i = 0; i < 256; ++i) {
      all += bundle.histogram[i];
      if (lut[i].a > 0) v += bundle.histogram[i];
    }
    return 100.0 * static_cast<double>(v) / static_cast<double>(std::max<std::uint64_t>(all, 1));
  }

  double measure(const renderer::ViewState& v0) {
    renderer::ViewState v = v0;
    return median(time_ms(3, frames, [&](int i) {
      v.camera.eye = eye_at(i);
      last = r.render(vol, v);
    }));
  }

  // Two settings alternated frame by frame, so that both see the same machine state: the
  // ratio of their medians is robust where separate runs drift by 10-20% on this VM.
  // (The two may come from two renderers on the one context.)
  std::pair<double, double> measure_renderers(renderer::VolumeRenderer& ra, const renderer::GpuVolume& va,
                                              const renderer::ViewState& a0, renderer::VolumeRenderer& rb,
                                              const renderer::GpuVolume& vb, const renderer::ViewState& b0) {
    renderer::ViewState a = a0, b = b0;
    std::vector<double> ta, tb;
    for (int i = -3; i < frames; ++i) {
      a.camera.eye = b.camera.eye = eye_at(std::max(i, 0));
      const auto t0 = clock_type::now();
      last = ra.render(va, a);
      const auto t1 = clock_type::now();
      last = rb.render(vb, b);
      const auto t2 = clock_type::now();
      if (i < 0) continue;
      ta.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      tb.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    }
    return std::pair<double, double>(median(ta), median(tb));
  }

  std::pair<double, double> measure_pair(const renderer::GpuVolume& gv, const renderer::ViewState& a0,
                                         const renderer::ViewState& b0) {
    return measure_renderers(r, gv, a0, r, gv, b0);
  }

  renderer::EglContext& ctx;
  renderer::VolumeRenderer& r;  // the default options
  const int n;
  const int frames;
  const scene::SceneDesc desc;
  const scene::Bundle bundle;
  const renderer::GpuVolume vol;  // of `r`
  renderer::ViewState view;
  glm::dvec3 centre;
  double radius;
  renderer::Lut dense, sparse;
  renderer::Image& last;             // the last frame rendered, which the encode rows encode
  std::map<std::string, double> ms;  // the figures that later notes compare
};

void table_note(const SizeBench& s, Report& out) {
  out.notes.push_back(
      fmt("Dense table: the default (%.0f%% of the voxels visible); sparse: the `semi-transparent` "
          "preset placed from the histogram (%.0f%% visible).",
          s.visible(s.dense), s.visible(s.sparse)));
}

// Both methods with both tables (the VTK notes compare these).
void method_rows(SizeBench& s, Report& out) {
  for (const auto method : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    for (const bool is_sparse : {false, true}) {
      renderer::ViewState v = s.view;
      v.method = method;
      v.lut = is_sparse ? s.sparse : s.dense;
      const std::string key = std::string(renderer::to_string(method)) + (is_sparse ? " sparse" : " dense");
      s.ms[key] = s.measure(v);
      out.rows.push_back({"vlic " + key + ", " + std::to_string(s.n) + "^3, step 1 voxel", s.ms[key]});
    }
  }
}

// Features compiled in, off; and one clip plane that keeps everything (the clip variant's cost).
void feature_rows(SizeBench& s, Report& out) {
  const int n = s.n;
  renderer::ViewState v = s.view;
  // volbench draws N slices through the box's depth along the view; the default view
  // sees a depth of about 1.651 N voxels, so this spacing draws as many slices.
  v.slice_spacing_voxels = 1.651f;
  s.ms["equal slices"] = s.measure(v);
  out.rows.push_back({"vlic slicing dense, " + std::to_string(n) + "^3, the reference's slice count (spacing 1.651)",
                      s.ms["equal slices"]});
  v.slice_spacing_voxels = 1.0f;
  renderer::ViewState clipped = v;
  clipped.clip_planes = {{{0, 0, 1}, -1e6}};
  const auto [plain, clip] = s.measure_pair(s.vol, v, clipped);
  s.ms["plain"] = plain;
  s.ms["clip"] = clip;
  out.rows.push_back(
      {"vlic slicing dense, " + std::to_string(n) + "^3, no clip plane (interleaved with the next row)", plain});
  out.rows.push_back({"vlic slicing dense, " + std::to_string(n) + "^3, one clip plane keeping everything", clip});
}

// The tables read by texelFetch (where this GL's filtered R8 fetch is on the 8-bit
// grid) against the filtered reads, frames interleaved on one context: the ratio is
// the texel path's gain.
void table_fetch_rows(SizeBench& s, Report& out) {
  const int n = s.n;
  renderer::RendererOptions fo;
  fo.table_fetch = renderer::TableFetch::kFiltered;
  renderer::VolumeRenderer rf(s.ctx, fo);
  const renderer::GpuVolume fvol = rf.upload(s.bundle.lic8, s.bundle.placement);
  for (const auto method : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    renderer::ViewState v = s.view;
    v.method = method;
    v.lut = s.sparse;
    const auto [tf, tt] = s.measure_renderers(rf, fvol, v, s.r, s.vol, v);
    const std::string what =
        std::string("vlic ") + renderer::to_string(method) + " sparse, " + std::to_string(n) + "^3, ";
    out.rows.push_back({what + "tables filtered (interleaved with the next row)", tf});
    out.rows.push_back({what + "tables by texelFetch (the default here)", tt});
    out.notes.push_back(std::to_string(n) + "^3 " + renderer::to_string(method) +
                        " sparse: reading the tables by "
                        "texelFetch takes " +
                        fmt("%.2f", tt / tf) + "x the filtered reads' frame time " +
                        (method == renderer::RenderMethod::kSlicing
                             ? "(the same image to one level: slicing's filtered R8 sample is on the 8-bit grid on "
                               "this GL)."
                             : "(the nearest entry of the float-filtered sample: within 2 levels, gl test)."));
  }
  // A masked volume (byte 0 outside: here the first fifth along x cut out), whose
  // sample is the ratio R / G of an RG8 texture: by texelFetch too, the nearest entry.
  flow::ByteVolume holes = s.bundle.lic8;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n / 5; ++i) holes.at(i, j, k) = 0;
  const renderer::GpuVolume fmask = rf.upload(holes, s.bundle.placement), tmask = s.r.upload(holes, s.bundle.placement);
  renderer::ViewState v = s.view;
  v.method = renderer::RenderMethod::kRayCasting;
  v.lut = s.sparse;
  const auto [tf, tt] = s.measure_renderers(rf, fmask, v, s.r, tmask, v);
  const std::string what = "vlic raycast sparse, " + std::to_string(n) + "^3, masked volume (a fifth cut out), ";
  out.rows.push_back({what + "tables filtered (interleaved with the next row)", tf});
  out.rows.push_back({what + "tables by texelFetch (the default here)", tt});
  out.notes.push_back(std::to_string(n) + "^3 raycast sparse, masked volume: reading the tables by texelFetch takes " +
                      fmt("%.2f", tt / tf) +
                      "x the filtered reads' frame time (the nearest entry of R / G: within "
                      "2 levels, gl test).");
}

// A ray-caster option against its default, dense and sparse, frames interleaved on one
// context: `other` renders with the option changed, `s.r` with the default. The note reads
// "<size> raycast <table>: <subject> takes <ratio><rest>".
void against_default(SizeBench& s, Report& out, const renderer::RendererOptions& other, const char* other_label,
                     const char* default_label, const char* subject, const char* rest) {
  renderer::VolumeRenderer ro(s.ctx, other);
  const renderer::GpuVolume ovol = ro.upload(s.bundle.lic8, s.bundle.placement);
  for (const bool is_sparse : {false, true}) {
    renderer::ViewState v = s.view;
    v.method = renderer::RenderMethod::kRayCasting;
    v.lut = is_sparse ? s.sparse : s.dense;
    const auto [to, td] = s.measure_renderers(ro, ovol, v, s.r, s.vol, v);
    const std::string table = is_sparse ? "sparse" : "dense";
    const std::string what = "vlic raycast " + table + ", " + std::to_string(s.n) + "^3, ";
    out.rows.push_back({what + other_label + " (interleaved with the next row)", to});
    out.rows.push_back({what + default_label + " (the default)", td});
    out.notes.push_back(std::to_string(s.n) + "^3 raycast " + table + ": " + subject + " takes " +
                        fmt("%.2f", td / to) + rest);
  }
}

// Two of the ray caster's options against their defaults.
void ray_option_rows(SizeBench& s, Report& out) {
  // The volume sampler: mirror-clamp-to-edge (llvmpipe filters in float) against
  // clamp-to-edge (llvmpipe's 8-bit fixed-point sampler).
  against_default(s, out, {.ray_volume_wrap = renderer::VolumeWrap::kClampToEdge}, "volume sampled clamp-to-edge",
                  "volume sampled mirror-clamp-to-edge", "the mirror-clamp sampler",
                  "x the clamp-to-edge sampler's frame time (the same texels; on llvmpipe float filtering "
                  "instead of 8-bit fixed point).");
  // The volume layout: z-pairs (4 texel reads a sample) against the 3D texture (8).
  against_default(s, out, {.ray_volume_layout = renderer::RayVolumeLayout::k3D}, "volume read as a 3D texture",
                  "volume read as z-pairs", "reading the volume as z-pairs",
                  "x the 3D texture's frame time (the same trilinear sample from 4 texel reads instead of 8; "
                  "the same image on llvmpipe, gl test).");
}

// Fusion with an aux volume (a smooth ramp along the box's diagonal, red where it is
// high) and a volume of interest on it: the aux volume read as z-pairs too, against both
// read as 3D textures.
void fusion_rows(SizeBench& s, Report& out) {
  const int n = s.n;
  renderer::VolumeRenderer& r = s.r;
  flow::ByteVolume ramp(s.bundle.lic8.dims());
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) ramp.at(i, j, k) = static_cast<std::uint8_t>(1 + (i + j + k) * 254 / (3 * (n - 1)));
  renderer::RendererOptions lo;
  lo.ray_volume_layout = renderer::RayVolumeLayout::k3D;
  renderer::VolumeRenderer r3(s.ctx, lo);
  renderer::GpuVolume v3 = r3.upload(s.bundle.lic8, s.bundle.placement),
                      vp = r.upload(s.bundle.lic8, s.bundle.placement);
  r3.upload_aux(v3, ramp);
  r.upload_aux(vp, ramp);
  renderer::Lut red{};
  for (int i = 0; i < 256; ++i) red[i] = {255, 60, 40, static_cast<std::uint8_t>(i > 160 ? 12 : 0)};
  renderer::ViewState v = s.view;
  v.method = renderer::RenderMethod::kRayCasting;
  v.lut = s.sparse;
  v.fusion_lut = red;
  v.aux_range = renderer::ViewState::AuxRange{0.2f, 1.0f};
  const auto [t3, tp] = s.measure_renderers(r3, v3, v, r, vp, v);
  const std::string what = "vlic raycast sparse, " + std::to_string(n) + "^3, fusion and an aux range, ";
  out.rows.push_back({what + "LIC and aux volume read as 3D textures (interleaved with the next row)", t3});
  out.rows.push_back({what + "both read as z-pairs (the default)", tp});
  out.notes.push_back(std::to_string(n) +
                      "^3 raycast sparse with fusion and an aux range: reading the LIC and the aux "
                      "volume as z-pairs takes " +
                      fmt("%.2f", tp / t3) +
                      "x the 3D textures' frame time (the same "
                      "image on llvmpipe, gl test).");
  // Fusion of another scalar than the range's (paper §8: the anatomy fused, cut by the
  // speed): a second aux volume in slot 1, a copy of the first, so that the image and the
  // bricks skipped are the same and only its fetch per sample differs.
  {
    r.upload_aux(vp, ramp, false, 1);
    renderer::ViewState two = v;
    two.fusion_aux = 1;
    const auto [t1, t2] = s.measure_renderers(r, vp, v, r, vp, two);
    out.rows.push_back({what + "one aux volume for both (interleaved with the next row)", t1});
    out.rows.push_back({what + "fusion of a second aux volume", t2});
    out.notes.push_back(std::to_string(n) +
                        "^3 raycast sparse with fusion and an aux range: fusing a second aux volume (the same "
                        "image, its own fetch per sample) takes " +
                        fmt("%.2f", t2 / t1) + "x the frame time of fusing the range's own.");
  }
  // Fusion's table by texelFetch, as the LIC's is here, against the filtered reads.
  if (r.texel_table_fetch()) {
    renderer::RendererOptions fo;
    fo.table_fetch = renderer::TableFetch::kFiltered;
    renderer::VolumeRenderer rf(s.ctx, fo);
    renderer::GpuVolume vf = rf.upload(s.bundle.lic8, s.bundle.placement);
    rf.upload_aux(vf, ramp);
    const auto [tf, tt] = s.measure_renderers(rf, vf, v, r, vp, v);
    out.rows.push_back({what + "tables filtered (interleaved with the next row)", tf});
    out.rows.push_back({what + "tables by texelFetch (the default here)", tt});
    out.notes.push_back(std::to_string(n) +
                        "^3 raycast sparse with fusion and an aux range: reading the LIC's and "
                        "fusion's tables by texelFetch takes " +
                        fmt("%.2f", tt / tf) +
                        "x the filtered reads' frame "
                        "time (the nearest entries: within 2 levels on a ramp table, gl test).");
  }
}

// VTK with the same volume, table, sample distance, size and camera path.
void vtk_rows(SizeBench& s, Report& out, const std::string& vtk_script, const std::string& work) {
  const int n = s.n;
  auto& ms = s.ms;
  const std::string raw = work + "/vol_" + std::to_string(n) + ".raw";
  std::ofstream(raw, std::ios::binary)
      .write(reinterpret_cast<const char*>(s.bundle.lic8.data()),
             static_cast<std::streamsize>(s.bundle.lic8.values().size()));
  {
    std::ofstream cams(work + "/cameras.txt");
    const auto& c = s.centre;
    const auto& up = s.desc.view.up;
    for (int i = 0; i < s.frames; ++i) {
      const glm::dvec3 e = s.eye_at(i);
      cams << e.x << ' ' << e.y << ' ' << e.z << ' ' << c.x << ' ' << c.y << ' ' << c.z << ' ' << up.x << ' ' << up.y
           << ' ' << up.z << ' ' << s.desc.view.fov_deg << '\n';
    }
  }
  const auto& pl = s.bundle.placement;
  for (const bool is_sparse : {false, true}) {
    const std::string lut_file = work + (is_sparse ? "/lut_sparse.txt" : "/lut_dense.txt");
    {
      std::ofstream lf(lut_file);
      for (const auto& e : is_sparse ? s.sparse : s.dense)
        lf << int(e.r) << ' ' << int(e.g) << ' ' << int(e.b) << ' ' << int(e.a) << '\n';
    }
    // vlic's ray caster is measured again just before and just after VTK's two runs: this
    // VM's speed drifts by 10-20% over minutes, and the mean of the two medians compares
    // frames measured within seconds of VTK's.
    renderer::ViewState rv = s.view;
    rv.method = renderer::RenderMethod::kRayCasting;
    rv.lut = is_sparse ? s.sparse : s.dense;
    const double rc_before = s.measure(rv);
    // VTK twice: as llvmpipe runs it, and with llvmpipe's float sampler forced for every
    // texture (GALLIVM_PERF=no_aos_sampling), the sampler vlic's ray caster picks by its
    // wrap mode; the ratios below are against the faster of the two.
    double vtk_best = INFINITY;
    for (const bool float_sampler : {false, true}) {
      std::ostringstream cmd;
      cmd << (float_sampler ? "GALLIVM_PERF=no_aos_sampling " : "")
          << "xvfb-run -a -s '-screen 0 1280x1024x24' /usr/bin/python3 " << vtk_script << " --raw " << raw << " --dims "
          << n << ' ' << n << ' ' << n << " --spacing " << pl.spacing.x << ' ' << pl.spacing.y << ' ' << pl.spacing.z
          << " --origin " << pl.origin.x + 0.5 * pl.spacing.x << ' ' << pl.origin.y + 0.5 * pl.spacing.y << ' '
          << pl.origin.z + 0.5 * pl.spacing.z << " --lut " << lut_file << " --cameras " << work
          << "/cameras.txt --step 1 2>/dev/null";
      const double vtk_ms = run_for(cmd.str(), "ms_med");
      if (vtk_ms < vtk_best) vtk_best = vtk_ms;
      out.rows.push_back({"VTK 9.1 vtkGPUVolumeRayCastMapper " + std::string(is_sparse ? "sparse" : "dense") + ", " +
                              std::to_string(n) + "^3, step 1 voxel" +
                              (float_sampler ? ", GALLIVM_PERF=no_aos_sampling" : ""),
                          vtk_ms});
    }
    ms[is_sparse ? "vtk sparse" : "vtk dense"] = vtk_best;
    const double around = 0.5 * (rc_before + s.measure(rv));
    ms[std::string("raycast around ") + (is_sparse ? "sparse" : "dense")] = around;
    out.rows.push_back({"vlic raycast " + std::string(is_sparse ? "sparse" : "dense") + ", " + std::to_string(n) +
                            "^3, step 1 voxel, around VTK's runs (mean of the medians just before and after)",
                        around});
  }
  for (const char* t : {"dense", "sparse"}) {
    const double best = std::min(ms[std::string("slicing ") + t], ms[std::string("raycast ") + t]);
    out.notes.push_back(std::to_string(n) + "^3 " + t + ": vlic slicing " +
                        fmt("%.2f", ms["vtk " + std::string(t)] / ms[std::string("slicing ") + t]) + "x, ray casting " +
                        fmt("%.2f", ms["vtk " + std::string(t)] / ms[std::string("raycast ") + t]) +
                        "x VTK's frame rate (best " + fmt("%.2f", ms["vtk " + std::string(t)] / best) +
                        "x; VTK's faster run of the two); ray casting measured around VTK's runs " +
                        fmt("%.2f", ms["vtk " + std::string(t)] / ms[std::string("raycast around ") + t]) + "x.");
  }
}

void volbench_rows(SizeBench& s, Report& out, const std::string& volbench) {
  const int n = s.n;
  for (const char* m : {"slice", "ray"}) {
    const std::string cmd = volbench + " -N " + std::to_string(n) + " -m " + m + " -lut dense 2>/dev/null";
    const double t = run_for(cmd, "ms_med");
    s.ms[std::string("volbench ") + m] = t;
    out.rows.push_back({std::string("bare reference ") + (m[0] == 's' ? "slicer" : "ray caster") + " (volbench -N " +
                            std::to_string(n) + " -m " + m + " -lut dense)",
                        t});
  }
  out.notes.push_back(std::to_string(n) +
                      "^3: at the bare slicer's slice count vlic's slicing, with every tool "
                      "compiled in and off (including the read-back and row flip), takes " +
                      fmt("%.2f", s.ms["equal slices"] / s.ms["volbench slice"]) + "x its frame time.");
}

// The clip plane of feature_rows against none.
void clip_note(SizeBench& s, Report& out) {
  out.notes.push_back(std::to_string(s.n) + "^3: a clip plane that removes nothing (the clip shader variant) costs " +
                      fmt("%+.1f%%", 100.0 * (s.ms["clip"] / s.ms["plain"] - 1.0)) +
                      " against none (frames interleaved). With every tool off a frame runs the plain shader: the "
                      "variants compile unused features out.");
}

// Empty-space skipping: only a ball holding 10% of the volume keeps values; the rest is
// 0 ("outside the volume of interest"), transparent under every table.
void skipping_rows(SizeBench& s, Report& out) {
  flow::ByteVolume ball = s.bundle.lic8;
  const flow::Dims d = ball.dims();
  const double r2 = std::pow(0.1 * 3.0 / (4.0 * 3.14159265358979), 2.0 / 3.0);  // (4/3) pi r^3 = 0.1
  std::size_t kept = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = (i + 0.5) / d.x - 0.5, y = (j + 0.5) / d.y - 0.5, z = (k + 0.5) / d.z - 0.5;
        if (x * x + y * y + z * z > r2)
          ball.at(i, j, k) = 0;
        else
          ++kept;
      }
  const renderer::GpuVolume gv = s.r.upload(ball, s.bundle.placement);
  for (const auto method : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    renderer::ViewState off = s.view, on = s.view;
    off.method = on.method = method;
    off.empty_space_skipping = false;
    const auto [t_off, t_on] = s.measure_pair(gv, off, on);
    for (const bool is_on : {false, true}) {
      out.rows.push_back({std::string("vlic ") + renderer::to_string(method) + ", " + std::to_string(s.n) +
                              "^3 with 90% transparent, skipping " + (is_on ? "on" : "off") + " (interleaved)",
                          is_on ? t_on : t_off});
    }
    out.notes.push_back(std::string("Empty-space skipping, ") + renderer::to_string(method) + ", " +
                        std::to_string(s.n) + "^3 with " + fmt("%.1f", 100.0 * kept / d.count()) +
                        "% of the voxels visible: " + fmt("%.2f", t_off / t_on) + "x faster (same image).");
  }
}

// The encoders on the last frame rendered.
void encode_rows(const renderer::Image& last, Report& out) {
  using frame::encode_image;
  out.rows.push_back({"PNG encode, zlib level 1 (server default)", median(time_ms(2, 15, [&](int) {
                        (void)encode_image(last, protocol::ImageFormat::kPng, {90, 1});
                      }))});
  out.rows.push_back({"PNG encode, zlib level 6", median(time_ms(2, 15, [&](int) {
                        (void)encode_image(last, protocol::ImageFormat::kPng, {90, 6});
                      }))});
  out.rows.push_back({"JPEG encode, quality 90", median(time_ms(2, 15, [&](int) {
                        (void)encode_image(last, protocol::ImageFormat::kJpeg, {90, 1});
                      }))});
}

// The section for docs/performance.md: the machine, the table and the notes.
void print_markdown(const renderer::EglContext& ctx, const scene::SceneDesc& base, int frames, const Report& rep) {
  std::cout << "## Render and encode (`bench/run.sh`)\n\n";
  std::cout << "Machine: " << cpu_model() << ", " << std::thread::hardware_concurrency()
            << " hardware threads; GL: " << ctx.info().renderer << " (" << ctx.info().version << ", EGL "
            << ctx.info().platform << "). Scene `" << base.name << "` baked at each size, 640x400, " << frames
            << " frames of an orbit, medians. vlic's times include the read-back of every frame; VTK's stop "
               "at its glFinish.\n\n";
  std::cout << "| what | median ms | fps |\n|---|---:|---:|\n";
  for (const auto& row : rep.rows) {
    std::cout << "| " << row.what << " | " << fmt("%.2f", row.ms) << " | " << fmt("%.1f", 1000.0 / row.ms) << " |\n";
  }
  std::cout << "\n";
  for (const auto& n : rep.notes) std::cout << "- " << n << "\n";
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  // As vlic-server does: llvmpipe's buffers in huge pages (renderer/malloc_pages.h), so that a
  // run by hand measures what bench/run.sh does.
  renderer::restart_with_huge_page_malloc(argv);
  Options opt;
  if (const auto code = parse_options(argc, argv, opt)) return *code;
  std::filesystem::create_directories(opt.work);

  renderer::EglContext ctx;
  renderer::VolumeRenderer r(ctx);
  Report rep;
  renderer::Image last;
  const scene::SceneDesc base = scene::load_scene_file(opt.scene_file);

  std::vector<int> sizes = {128};
  if (!opt.quick) sizes.push_back(256);
  for (const int n : sizes) {
    SizeBench s(ctx, r, base, n, opt, last);
    if (n == sizes.front()) table_note(s, rep);
    method_rows(s, rep);
    feature_rows(s, rep);
    if (r.texel_table_fetch()) table_fetch_rows(s, rep);
    ray_option_rows(s, rep);
    fusion_rows(s, rep);
    if (!opt.vtk_script.empty()) vtk_rows(s, rep, opt.vtk_script, opt.work);
    if (!opt.volbench.empty()) volbench_rows(s, rep, opt.volbench);
    clip_note(s, rep);
    if (n == sizes.back()) skipping_rows(s, rep);
  }
  encode_rows(last, rep);
  print_markdown(ctx, base, opt.frames, rep);
  return 0;
}
