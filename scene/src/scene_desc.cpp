#include "vlic/scene/scene_desc.h"

#include "vlic/scene/internal/file_read.h"

#include "vlic/flow/field.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <deque>
#include <fstream>
#include <initializer_list>
#include <map>
#include <mutex>
#include <sstream>

namespace vlic::scene {

using nlohmann::json;

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw SceneError(path + ": " + what);
}

void only_keys(const json& obj, const std::string& path, std::initializer_list<const char*> keys) {
  if (!obj.is_object()) fail(path, "must be an object");
  for (const auto& item : obj.items()) {
    // Not a structured binding: clang 14 (the fuzz build's) cannot capture one in a lambda.
    const std::string& k = item.key();
    if (std::none_of(keys.begin(), keys.end(), [&](const char* a) { return k == a; })) {
      fail(path.empty() ? k : path + "." + k, "unknown key");
    }
  }
}

double number(const json& v, const std::string& path) {
  if (!v.is_number()) fail(path, "must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) fail(path, "not a finite number");
  return d;
}

double number_in(const json& v, const std::string& path, double lo, double hi, bool open_lo) {
  const double d = number(v, path);
  if ((open_lo ? d <= lo : d < lo) || d > hi) {
    std::ostringstream os;
    os << "is " << d << ", must be in " << (open_lo ? "(" : "[") << lo << ", " << hi << "]";
    fail(path, os.str());
  }
  return d;
}

glm::dvec3 vec3(const json& v, const std::string& path) {
  if (!v.is_array() || v.size() != 3) fail(path, "must be an array of 3 numbers");
  return {number(v[0], path + "[0]"), number(v[1], path + "[1]"), number(v[2], path + "[2]")};
}

std::string string(const json& v, const std::string& path) {
  if (!v.is_string()) fail(path, "must be a string");
  return v.get<std::string>();
}

int integer_in(const json& v, const std::string& path, int lo, int hi) {
  if (!v.is_number_integer()) fail(path, "must be an integer");
  const auto i = v.get<std::int64_t>();
  if (i < lo || i > hi) {
    fail(path, "is " + std::to_string(i) + ", must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(i);
}

double positive(const json& v, const std::string& path) {
  const double d = number(v, path);
  if (!(d > 0.0)) {
    std::ostringstream os;
    os << "is " << d << ", must be > 0";
    fail(path, os.str());
  }
  return d;
}

glm::dvec3 nonzero_vec3(const json& v, const std::string& path) {
  const glm::dvec3 d = vec3(v, path);
  const double len = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
  if (!(len > 0.0) || !std::isfinite(len)) fail(path, "must not be the zero vector");
  return d / len;
}

// A seed's "centre", "normal" and "u_axis" (unit vectors, not parallel).
void read_seed_frame(const json& sd, const std::string& sp, flow::SeedShape& seed) {
  if (sd.contains("centre")) seed.centre = vec3(sd["centre"], sp + ".centre");
  if (sd.contains("normal")) seed.normal = nonzero_vec3(sd["normal"], sp + ".normal");
  if (sd.contains("u_axis")) seed.u_axis = nonzero_vec3(sd["u_axis"], sp + ".u_axis");
  const glm::dvec3& n = seed.normal;
  const glm::dvec3& u = seed.u_axis;
  const glm::dvec3 c{n.y * u.z - n.z * u.y, n.z * u.x - n.x * u.z, n.x * u.y - n.y * u.x};
  if (std::sqrt(c.x * c.x + c.y * c.y + c.z * c.z) < 1e-6) fail(sp + ".u_axis", "must not be parallel to normal");
}

// "priority": "earliest" | "latest" | {"first": [k, ...], "then": "earliest" | "latest"}.
// Only for Lagrangian subsets, after "steps" is known (each k in [0, steps - 1], once).
flow::SubsetPriority parse_priority(const json& v, const std::string& path, const TimeSurfacesDesc& d) {
  if (!d.lagrangian_subsets) {
    fail(path, "only with \"subsets\": \"lagrangian\" (Eulerian subsets cannot overlap: one arrival time per voxel)");
  }
  const auto rule = [](const json& r, const std::string& rp) {
    const std::string s = string(r, rp);
    if (s != "earliest" && s != "latest") fail(rp, "must be \"earliest\" or \"latest\"");
    return s == "latest" ? flow::SubsetPriority::Rule::kLatest : flow::SubsetPriority::Rule::kEarliest;
  };
  flow::SubsetPriority out;
  if (v.is_string()) {
    out.rule = rule(v, path);
    return out;
  }
  if (!v.is_object()) fail(path, "must be \"earliest\", \"latest\" or an object {\"first\": [...], \"then\": ...}");
  only_keys(v, path, {"first", "then"});
  if (v.contains("then")) out.rule = rule(v["then"], path + ".then");
  if (v.contains("first")) {
    const json& f = v["first"];
    const std::string fp = path + ".first";
    if (!f.is_array()) fail(fp, "must be an array of volume indices");
    const int steps = d.options.steps;
    if (f.size() > static_cast<std::size_t>(steps))
      fail(fp, "lists more volumes than the " + std::to_string(steps) + " steps");
    std::vector<bool> seen(static_cast<std::size_t>(steps), false);
    for (std::size_t i = 0; i < f.size(); ++i) {
      const int k = integer_in(f[i], fp + "[" + std::to_string(i) + "]", 0, steps - 1);
      if (seen[static_cast<std::size_t>(k)])
        fail(fp + "[" + std::to_string(i) + "]", "volume " + std::to_string(k) + " listed twice");
      seen[static_cast<std::size_t>(k)] = true;
      out.first.push_back(k);
    }
  }
  return out;
}

// "time_surfaces" (see TimeSurfacesDesc). Defaults are those of TimeSurfacesDesc and
// flow::SeedShape, except max_edge: absent, it is 0 here, meaning "4 voxels of the
// bake grid's smallest spacing", resolved at bake (the grid of a VDB field without a
// "box" is known only then).
TimeSurfacesDesc parse_time_surfaces(const json& t) {
  const std::string p = "time_surfaces";
  only_keys(t, p, {"seed", "dt", "steps", "substeps", "max_edge", "bits", "subsets", "priority", "simplify"});
  TimeSurfacesDesc d;
  d.options.max_edge = 0.0;  // auto, see above
  if (!t.contains("seed")) fail(p + ".seed", "missing");
  const json& sd = t["seed"];
  const std::string sp = p + ".seed";
  if (!sd.is_object()) fail(sp, "must be an object");
  if (!sd.contains("shape")) fail(sp + ".shape", "missing");
  const std::string shape = string(sd["shape"], sp + ".shape");
  flow::SeedShape& seed = d.seed;
  if (shape == "rectangle") {
    only_keys(sd, sp, {"shape", "centre", "normal", "u_axis", "extent", "resolution"});
    seed.kind = flow::SeedShape::Kind::kRectangle;
    read_seed_frame(sd, sp, seed);
    if (sd.contains("extent")) {
      const json& e = sd["extent"];
      if (!e.is_array() || e.size() != 2) fail(sp + ".extent", "must be an array of 2 numbers");
      seed.extent = {positive(e[0], sp + ".extent[0]"), positive(e[1], sp + ".extent[1]")};
    }
    if (sd.contains("resolution")) {
      const json& r = sd["resolution"];
      if (!r.is_array() || r.size() != 2) fail(sp + ".resolution", "must be an array of 2 integers");
      seed.resolution = {integer_in(r[0], sp + ".resolution[0]", 1, 1024),
                         integer_in(r[1], sp + ".resolution[1]", 1, 1024)};
    }
  } else if (shape == "sphere") {
    only_keys(sd, sp, {"shape", "centre", "radius", "subdivisions"});
    seed.kind = flow::SeedShape::Kind::kSphere;
    if (sd.contains("centre")) seed.centre = vec3(sd["centre"], sp + ".centre");
    if (sd.contains("radius")) seed.radius = positive(sd["radius"], sp + ".radius");
    if (sd.contains("subdivisions")) seed.subdivisions = integer_in(sd["subdivisions"], sp + ".subdivisions", 0, 6);
  } else if (shape == "box") {
    only_keys(sd, sp, {"shape", "centre", "size", "normal", "u_axis", "resolution"});
    seed.kind = flow::SeedShape::Kind::kBox;
    seed.normal = {0.0, 0.0, 1.0};
    seed.u_axis = {1.0, 0.0, 0.0};
    seed.resolution = {8, 8};
    read_seed_frame(sd, sp, seed);
    if (sd.contains("size")) {
      const json& e = sd["size"];
      if (!e.is_array() || e.size() != 3) fail(sp + ".size", "must be an array of 3 numbers");
      seed.size = {positive(e[0], sp + ".size[0]"), positive(e[1], sp + ".size[1]"), positive(e[2], sp + ".size[2]")};
    }
    if (sd.contains("resolution")) {
      const int r = integer_in(sd["resolution"], sp + ".resolution", 1, 256);
      seed.resolution = {r, r};
    }
  } else if (shape == "auto") {
    only_keys(sd, sp, {"shape", "point", "resolution"});
    d.seed_auto = true;
    if (sd.contains("point")) d.seed_point = vec3(sd["point"], sp + ".point");
    if (sd.contains("resolution")) d.seed_resolution = integer_in(sd["resolution"], sp + ".resolution", 1, 1024);
  } else {
    fail(sp + ".shape", "must be \"rectangle\", \"sphere\", \"box\" or \"auto\"");
  }
  flow::TimeSurfaceOptions& o = d.options;
  if (t.contains("dt")) o.dt = positive(t["dt"], p + ".dt");
  if (t.contains("steps")) o.steps = integer_in(t["steps"], p + ".steps", 1, 254);
  if (t.contains("substeps")) o.substeps = integer_in(t["substeps"], p + ".substeps", 1, 1024);
  if (t.contains("max_edge")) o.max_edge = positive(t["max_edge"], p + ".max_edge");
  if (t.contains("bits")) d.bits = integer_in(t["bits"], p + ".bits", 1, 5);
  if (t.contains("subsets")) {
    const std::string k = string(t["subsets"], p + ".subsets");
    if (k != "eulerian" && k != "lagrangian") fail(p + ".subsets", "must be \"eulerian\" or \"lagrangian\"");
    d.lagrangian_subsets = k == "lagrangian";
  }
  if (t.contains("priority")) d.priority = parse_priority(t["priority"], p + ".priority", d);
  if (t.contains("simplify")) d.simplify = number_in(t["simplify"], p + ".simplify", 0.0, 0.1, false);
  return d;
}

// "field": an analytic field with its parameters, or a VDB file and its grids.
void parse_field(const json& f, const std::filesystem::path& base_dir, FieldDesc& field) {
  only_keys(f, "field",
            {"kind", "name", "params", "file", "grid", "voi_grid", "scalar_grid", "scalar_grids", "undefined_value"});
  if (f.contains("kind")) field.kind = string(f["kind"], "field.kind");
  if (field.kind == "analytic") {
    for (const char* k : {"file", "grid", "voi_grid", "scalar_grid", "scalar_grids", "undefined_value"}) {
      if (f.contains(k)) fail(std::string("field.") + k, "only for kind \"vdb\"");
    }
    if (f.contains("name")) field.name = string(f["name"], "field.name");
    if (f.contains("params")) {
      const json& p = f["params"];
      if (!p.is_object()) fail("field.params", "must be an object of numbers");
      for (const auto& [k, v] : p.items()) field.params[k] = number(v, "field.params." + k);
    }
    std::string why;
    if (!flow::analytic_field(field.name, field.params, glm::dvec3(0.0), glm::dvec3(1.0), &why)) {
      std::string names;
      for (const auto& n : flow::analytic_field_names()) names += (names.empty() ? "" : ", ") + n;
      const auto known = flow::analytic_field_names();
      if (std::find(known.begin(), known.end(), field.name) == known.end()) {
        fail("field.name", "unknown analytic field \"" + field.name + "\" (known: " + names + ")");
      }
      fail("field.params", why);
    }
  } else if (field.kind == "vdb") {
    for (const char* k : {"name", "params"}) {
      if (f.contains(k)) fail(std::string("field.") + k, "only for kind \"analytic\"");
    }
    if (!f.contains("file")) fail("field.file", "missing");
    if (!f.contains("grid")) fail("field.grid", "missing");
    field.file = base_dir / string(f["file"], "field.file");
    field.grid = string(f["grid"], "field.grid");
    if (f.contains("voi_grid")) field.voi_grid = string(f["voi_grid"], "field.voi_grid");
    if (f.contains("scalar_grid") && f.contains("scalar_grids")) {
      fail("field.scalar_grid", "give scalar_grid (one name) or scalar_grids (a list), not both");
    }
    // The names go to clients as the fields the voi and fusion messages name.
    auto grid_name = [&](const json& j, const std::string& key) {
      std::string g = string(j, key);
      const bool taken =
          g == "lic" || g == "voi" || g == "speed" || g == "subsets" || g == "arrival_time" || g == "surface";
      if (!is_valid_scene_name(g) || taken) {
        fail(key,
             "must be a grid name of [A-Za-z0-9_-]{1,64} other than the volume names lic, "
             "voi, speed, subsets, arrival_time and surface");
      }
      return g;
    };
    if (f.contains("scalar_grid")) field.scalar_grids = {grid_name(f["scalar_grid"], "field.scalar_grid")};
    if (f.contains("scalar_grids")) {
      const json& list = f["scalar_grids"];
      if (!list.is_array() || list.size() > static_cast<std::size_t>(kMaxScalarGrids)) {
        fail("field.scalar_grids", "must be an array of at most " + std::to_string(kMaxScalarGrids) + " grid names");
      }
      for (std::size_t i = 0; i < list.size(); ++i) {
        const std::string key = "field.scalar_grids[" + std::to_string(i) + "]";
        std::string g = grid_name(list[i], key);
        if (std::find(field.scalar_grids.begin(), field.scalar_grids.end(), g) != field.scalar_grids.end()) {
          fail(key, "\"" + g + "\" is named twice");
        }
        field.scalar_grids.push_back(std::move(g));
      }
    }
    if (f.contains("undefined_value")) {
      field.undefined_value = number(f["undefined_value"], "field.undefined_value");
    }
  } else {
    fail("field.kind", "must be \"analytic\" or \"vdb\"");
  }
}

// "resolution": the voxels of the LIC volume on each axis.
void parse_resolution(const json& r, flow::Dims& resolution) {
  if (!r.is_array() || r.size() != 3) fail("resolution", "must be an array of 3 integers");
  int d[3];
  for (int a = 0; a < 3; ++a) {
    const std::string p = "resolution[" + std::to_string(a) + "]";
    if (!r[a].is_number_integer()) fail(p, "must be an integer");
    const auto v = r[a].get<std::int64_t>();
    if (v < 1 || v > flow::kMaxAxisVoxels) {
      fail(p, "is " + std::to_string(v) + ", must be in [1, " + std::to_string(flow::kMaxAxisVoxels) + "]");
    }
    d[a] = static_cast<int>(v);
  }
  resolution = {d[0], d[1], d[2]};
  try {
    flow::check_dims(resolution);
  } catch (const std::invalid_argument& e) {
    fail("resolution", e.what());
  }
}

// "box": the world box of the volumes; it replaces a VDB field's own.
void parse_box(const json& b, SceneDesc& s) {
  only_keys(b, "box", {"min", "max"});
  if (b.contains("min")) s.box_min = vec3(b["min"], "box.min");
  if (b.contains("max")) s.box_max = vec3(b["max"], "box.max");
  for (int a = 0; a < 3; ++a) {
    if (!(s.box_max[a] > s.box_min[a])) fail("box", "max must exceed min on every axis");
  }
  s.box_given = true;
}

// "lic": the method and its options.
void parse_lic(const json& l, LicDesc& lic) {
  only_keys(l, "lic",
            {"method", "integrator", "length_voxels", "step_voxels", "critical_speed_rel", "tolerance", "min_hits",
             "extension", "deposit"});
  flow::LicOptions& o = lic.options;
  if (l.contains("method")) {
    lic.method = string(l["method"], "lic.method");
    if (lic.method != "direct" && lic.method != "fast") fail("lic.method", "must be \"direct\" or \"fast\"");
  }
  if (l.contains("integrator")) {
    const std::string i = string(l["integrator"], "lic.integrator");
    if (i == "rk4")
      o.integrator = flow::Integrator::kRk4;
    else if (i == "dp54")
      o.integrator = flow::Integrator::kDp54;
    else
      fail("lic.integrator", "must be \"rk4\" or \"dp54\"");
  }
  if (l.contains("length_voxels")) {
    o.length_voxels = static_cast<float>(number_in(l["length_voxels"], "lic.length_voxels", 0.0, 512.0, true));
  }
  if (l.contains("step_voxels")) {
    o.step_voxels = static_cast<float>(number_in(l["step_voxels"], "lic.step_voxels", 0.0, 4.0, true));
  }
  if (l.contains("critical_speed_rel")) {
    o.critical_speed_rel =
        static_cast<float>(number_in(l["critical_speed_rel"], "lic.critical_speed_rel", 0.0, 0.999999, false));
  }
  if (l.contains("tolerance")) {
    o.dp54.atol = o.dp54.rtol = number_in(l["tolerance"], "lic.tolerance", 0.0, 1.0, true);
  }
  if (l.contains("min_hits")) {
    o.min_hits = static_cast<int>(number_in(l["min_hits"], "lic.min_hits", 1, 64, false));
  }
  if (l.contains("extension")) {
    o.extension = static_cast<float>(number_in(l["extension"], "lic.extension", 0, 64, false));
  }
  if (l.contains("deposit")) {
    const std::string d = string(l["deposit"], "lic.deposit");
    if (d == "gradient")
      o.deposit = flow::FastDeposit::kGradient;
    else if (d == "nearest")
      o.deposit = flow::FastDeposit::kNearest;
    else
      fail("lic.deposit", "must be \"gradient\" or \"nearest\"");
  }
}

// "noise": the input texture of the LIC.
void parse_noise(const json& n, NoiseDesc& noise) {
  only_keys(n, "noise", {"kind", "seed", "density", "spot_radius", "levels"});
  if (n.contains("kind")) noise.kind = string(n["kind"], "noise.kind");
  if (noise.kind != "white" && noise.kind != "sparse") fail("noise.kind", "must be \"white\" or \"sparse\"");
  if (n.contains("seed")) {
    if (!n["seed"].is_number_unsigned()) fail("noise.seed", "must be a non-negative integer");
    noise.seed = n["seed"].get<std::uint64_t>();
  }
  if (n.contains("density")) noise.density = number_in(n["density"], "noise.density", 0.0, 1.0, true);
  if (n.contains("spot_radius")) {
    noise.spot_radius = number_in(n["spot_radius"], "noise.spot_radius", 0.5, 16.0, false);
  }
  if (n.contains("levels")) {
    if (!n["levels"].is_number_integer()) fail("noise.levels", "must be an integer");
    noise.levels = static_cast<int>(number_in(n["levels"], "noise.levels", 2, 256, false));
  }
}

// "voi": the scalar and range of the volume of interest; a grid of its own only for a
// VDB field, so after "field".
void parse_voi(const json& v, const std::string& field_kind, VoiDesc& voi) {
  only_keys(v, "voi", {"scalar", "min", "max"});
  if (!v.contains("scalar")) fail("voi.scalar", "missing");
  voi.scalar = string(v["scalar"], "voi.scalar");
  if (voi.scalar != "speed" && field_kind != "vdb") {
    fail("voi.scalar", "must be \"speed\" (or, for a VDB field, the name of a float grid in its file)");
  }
  if (voi.scalar.empty()) fail("voi.scalar", "must not be empty");
  if (v.contains("min")) voi.min = number(v["min"], "voi.min");
  if (v.contains("max")) voi.max = number(v["max"], "voi.max");
  if (!(voi.max >= voi.min)) fail("voi", "max must not be below min");
}

// "view": the initial camera.
void parse_view(const json& v, ViewDesc& view) {
  only_keys(v, "view", {"eye", "target", "up", "fov_deg", "preset"});
  view.eye_given = v.contains("eye");
  view.target_given = v.contains("target");
  if (view.eye_given) view.eye = vec3(v["eye"], "view.eye");
  if (view.target_given) view.target = vec3(v["target"], "view.target");
  if (v.contains("up")) view.up = vec3(v["up"], "view.up");
  if (v.contains("fov_deg")) view.fov_deg = number_in(v["fov_deg"], "view.fov_deg", 0, 179, true);
  if (v.contains("preset")) view.preset = string(v["preset"], "view.preset");
}

// "meshes": mesh files for context geometry and clip solids.
std::vector<MeshDesc> parse_meshes(const json& list, const std::filesystem::path& base_dir) {
  if (!list.is_array() || list.size() > static_cast<std::size_t>(kMaxSceneMeshes)) {
    fail("meshes", "must be an array of at most " + std::to_string(kMaxSceneMeshes) + " meshes");
  }
  std::vector<MeshDesc> out;
  int clips = 0;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string path = "meshes[" + std::to_string(i) + "]";
    const json& m = list[i];
    only_keys(m, path, {"name", "file", "scale", "translate", "clip", "show", "color"});
    MeshDesc d;
    if (!m.contains("name")) fail(path + ".name", "missing");
    d.name = string(m["name"], path + ".name");
    if (!is_valid_scene_name(d.name)) fail(path + ".name", "must match [A-Za-z0-9_-]{1,64}");
    for (const MeshDesc& e : out) {
      if (e.name == d.name) fail(path + ".name", "\"" + d.name + "\" is named twice");
    }
    if (!m.contains("file")) fail(path + ".file", "missing");
    const std::string file = string(m["file"], path + ".file");
    std::string ext = std::filesystem::path(file).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext != ".obj" && ext != ".ply" && ext != ".stl") fail(path + ".file", "must be an .obj, .ply or .stl file");
    d.file = base_dir / file;
    if (m.contains("scale")) d.scale = positive(m["scale"], path + ".scale");
    if (m.contains("translate")) d.translate = vec3(m["translate"], path + ".translate");
    for (const char* key : {"clip", "show"}) {
      if (!m.contains(key)) continue;
      if (!m[key].is_boolean()) fail(path + "." + key, "must be true or false");
      (std::string(key) == "clip" ? d.clip : d.show) = m[key].get<bool>();
    }
    if (m.contains("color")) {
      d.color = vec3(m["color"], path + ".color");
      for (int c = 0; c < 3; ++c) {
        if (d.color[c] < 0.0 || d.color[c] > 1.0) fail(path + ".color", "each component must be in [0, 1]");
      }
    }
    if (d.clip && ++clips > kMaxClipMeshes) {
      fail(path + ".clip", "at most " + std::to_string(kMaxClipMeshes) + " meshes of a scene may clip");
    }
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace

flow::Placement SceneDesc::placement() const {
  return {box_min, (box_max - box_min) / glm::dvec3(resolution.vec())};
}

bool is_valid_scene_name(std::string_view name) {
  if (name.empty() || name.size() > 64) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
  });
}

SceneDesc parse_scene(std::string_view json_text, std::string_view origin, const std::filesystem::path& base_dir) {
  if (json_text.size() > kMaxSceneFileBytes) {
    throw SceneError(std::string(origin) + ": larger than " + std::to_string(kMaxSceneFileBytes) + " bytes");
  }
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::exception& e) {
    // parse_error, and out_of_range for numbers beyond double (1e999).
    throw SceneError(std::string(origin) + ": not valid JSON: " + e.what());
  }
  SceneDesc s;
  s.base_dir = base_dir;
  only_keys(
      j, "",
      {"name", "field", "resolution", "box", "lic", "noise", "voi", "view", "time_surfaces", "meshes", "description"});
  if (!j.contains("name")) fail("name", "missing");
  s.name = string(j["name"], "name");
  if (!is_valid_scene_name(s.name)) fail("name", "must match [A-Za-z0-9_-]{1,64}");

  if (j.contains("field")) parse_field(j["field"], base_dir, s.field);
  if (j.contains("resolution")) parse_resolution(j["resolution"], s.resolution);
  if (j.contains("box")) parse_box(j["box"], s);
  if (j.contains("lic")) parse_lic(j["lic"], s.lic);
  if (j.contains("noise")) parse_noise(j["noise"], s.noise);
  if (j.contains("voi")) parse_voi(j["voi"], s.field.kind, s.voi);
  if (j.contains("view")) parse_view(j["view"], s.view);
  if (j.contains("time_surfaces")) s.time_surfaces = parse_time_surfaces(j["time_surfaces"]);
  if (j.contains("meshes")) s.meshes = parse_meshes(j["meshes"], base_dir);
  return s;
}

SceneDesc load_scene_file(const std::filesystem::path& file) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) throw SceneError(file.string() + ": cannot read: " + ec.message());
  if (size > kMaxSceneFileBytes) {
    throw SceneError(file.string() + ": larger than " + std::to_string(kMaxSceneFileBytes) + " bytes");
  }
  std::ifstream in(file, std::ios::binary);
  std::string text(size, '\0');
  if (!in.read(text.data(), static_cast<std::streamsize>(size))) {
    throw SceneError(file.string() + ": cannot read");
  }
  const auto dir = file.has_parent_path() ? file.parent_path() : std::filesystem::path(".");
  try {
    return parse_scene(text, file.string(), dir);
  } catch (const SceneError& e) {
    // Name the file in every error.
    const std::string msg = e.what();
    if (msg.rfind(file.string(), 0) == 0) throw;
    throw SceneError(file.string() + ": " + msg);
  }
}

namespace {

struct Fnv {
  std::uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a 64
  void add(std::string_view s) {
    for (const char c : s) {
      h ^= static_cast<unsigned char>(c);
      h *= 0x100000001b3ull;
    }
    h ^= 0xff;  // separator, so that ("ab","c") != ("a","bc")
    h *= 0x100000001b3ull;
  }
  void add(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    add(std::string_view(buf));
  }
};

// The field file's digest cache: (file version, hash state before) -> hash state after.
struct FileVersion {
  std::uint64_t dev = 0, ino = 0, size = 0;
  std::int64_t mtime_ns = 0, ctime_ns = 0;  // ctime: no tool can set it back
  std::uint64_t before = 0;                 // the hash state the file's bytes were added to
  auto operator<=>(const FileVersion&) const = default;
};
std::mutex g_digest_mutex;
std::map<FileVersion, std::uint64_t> g_digests;
std::deque<FileVersion> g_digest_order;  // oldest first: the first to go past the bound
FieldDigestStats g_digest_stats;
constexpr std::size_t kMaxCachedDigests = 1024;

// Adds the file's bytes to `f` in 64 KiB pieces (as bake_hash always did, so that cached
// bundles keep their names), or takes the result from the cache; returns the new state.
// Refuses anything but a regular file (a FIFO would block the open, /dev/zero would never
// end) and one over `max_bytes`, from the one fstat that also keys the cache.
std::uint64_t digest_field_file(const std::filesystem::path& file, Fnv f, std::uintmax_t max_bytes) {
  internal::RegularFile in(file, "field.file: " + file.string() + ": cannot read the field file: ",
                           "field.file: " + file.string() + " is not a regular file");
  const struct stat& st = in.status();
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes) {
    throw SceneError("field.file: " + file.string() + " is larger than " + std::to_string(max_bytes >> 30) + " GiB");
  }
  const FileVersion key{static_cast<std::uint64_t>(st.st_dev),
                        static_cast<std::uint64_t>(st.st_ino),
                        static_cast<std::uint64_t>(st.st_size),
                        std::int64_t{st.st_mtim.tv_sec} * 1000000000 + st.st_mtim.tv_nsec,
                        std::int64_t{st.st_ctim.tv_sec} * 1000000000 + st.st_ctim.tv_nsec,
                        f.h};
  {
    std::lock_guard lock(g_digest_mutex);
    if (const auto it = g_digests.find(key); it != g_digests.end()) {
      ++g_digest_stats.hits;
      return it->second;
    }
    ++g_digest_stats.reads;
  }
  const std::string cannot = file.string() + ": cannot read the field file: ";
  std::string buf(1 << 16, '\0');
  for (;;) {
    // Whole 64 KiB pieces but the last, as the stream reads did.
    const std::size_t got = in.read(buf.data(), buf.size(), cannot);
    if (got == 0) break;
    f.add(std::string_view(buf.data(), got));
    if (got < buf.size()) break;
  }
  std::lock_guard lock(g_digest_mutex);
  if (g_digests.emplace(key, f.h).second) {
    g_digest_order.push_back(key);
    if (g_digest_order.size() > kMaxCachedDigests) {
      g_digests.erase(g_digest_order.front());
      g_digest_order.pop_front();
    }
  }
  return f.h;
}

}  // namespace

FieldDigestStats field_digest_stats() {
  std::lock_guard lock(g_digest_mutex);
  return g_digest_stats;
}

std::string bake_hash(const SceneDesc& s) {
  // Bump kBakeFormat whenever the bake's output changes for the same inputs.
  // 3: FastLIC seeds eight lock-step lanes from the octants of each block.
  // 5: an RK4 step that folds is cut into substeps instead of ending the line.
  // 6: a LIC of sparse noise is quantised through tail_window, not mean +- 2.5 sigma.
  // 7: an RK4 step beyond its stability bound (the stages' estimate of h rho) is cut too.
  constexpr double kBakeFormat = 7;
  Fnv f;
  f.add(kBakeFormat);
  f.add(s.field.kind);
  if (s.field.kind == "analytic") {
    f.add(s.field.name);
    for (const auto& [k, v] : s.field.params) {
      f.add(k);
      f.add(v);
    }
  } else {
    // The file's bytes, not its name: a re-fetched file with the same content keeps
    // the cache, a changed one re-bakes (only a regular file of sane size is read).
    f.h = digest_field_file(s.field.file, f, kMaxFieldFileBytes);
    f.add(s.field.grid);
    f.add(s.field.voi_grid);
    f.add(s.field.undefined_value ? *s.field.undefined_value : 0.0);
    f.add(s.field.undefined_value ? 1.0 : 0.0);
  }
  for (const int d : {s.resolution.x, s.resolution.y, s.resolution.z}) f.add(double(d));
  f.add(s.box_given ? 1.0 : 0.0);
  if (s.box_given) {
    for (int a = 0; a < 3; ++a) {
      f.add(s.box_min[a]);
      f.add(s.box_max[a]);
    }
  }
  const auto& o = s.lic.options;
  f.add(s.lic.method);
  for (const double v : {double(o.length_voxels), double(o.step_voxels), double(o.critical_speed_rel),
                         double(o.integrator), o.dp54.atol, o.dp54.rtol, o.dp54.h_min, o.dp54.h_max, o.dp54.h_init,
                         double(o.min_hits), double(o.extension), double(o.block_voxels)}) {
    f.add(v);
  }
  // Only FastLIC deposits; the deposit was always "nearest" before it could be chosen, and
  // a bundle baked then must not pass for a gradient one.
  if (s.lic.method == "fast") {
    f.add(std::string_view(o.deposit == flow::FastDeposit::kGradient ? "deposit:gradient" : "deposit:nearest"));
  }
  f.add(s.noise.kind);
  f.add(static_cast<double>(s.noise.seed));
  f.add(std::to_string(s.noise.seed));
  for (const double v : {s.noise.density, s.noise.spot_radius, double(s.noise.levels)}) f.add(v);
  f.add(s.voi.scalar);
  f.add(s.voi.min);
  f.add(s.voi.max);
  if (s.time_surfaces) {
    // Only when present: scenes without time surfaces keep the hash they always had.
    const TimeSurfacesDesc& t = *s.time_surfaces;
    const flow::SeedShape& sd = t.seed;
    f.add(std::string_view("time_surfaces"));
    f.add(t.seed_auto                                 ? std::string_view("auto")
          : sd.kind == flow::SeedShape::Kind::kSphere ? std::string_view("sphere")
          : sd.kind == flow::SeedShape::Kind::kBox    ? std::string_view("box")
                                                      : std::string_view("rectangle"));
    if (t.seed_auto) {
      for (const double v : {t.seed_point.x, t.seed_point.y, t.seed_point.z, double(t.seed_resolution)}) f.add(v);
    } else if (sd.kind == flow::SeedShape::Kind::kSphere) {
      for (const double v : {sd.centre.x, sd.centre.y, sd.centre.z, sd.radius, double(sd.subdivisions)}) f.add(v);
    } else if (sd.kind == flow::SeedShape::Kind::kBox) {
      for (const double v : {sd.centre.x, sd.centre.y, sd.centre.z, sd.size.x, sd.size.y, sd.size.z, sd.normal.x,
                             sd.normal.y, sd.normal.z, sd.u_axis.x, sd.u_axis.y, sd.u_axis.z, double(sd.resolution.x)})
        f.add(v);
    } else {
      for (const double v :
           {sd.centre.x, sd.centre.y, sd.centre.z, sd.normal.x, sd.normal.y, sd.normal.z, sd.u_axis.x, sd.u_axis.y,
            sd.u_axis.z, sd.extent.x, sd.extent.y, double(sd.resolution.x), double(sd.resolution.y)}) {
        f.add(v);
      }
    }
    const flow::TimeSurfaceOptions& to = t.options;
    for (const double v : {to.dt, double(to.steps), double(to.substeps), to.max_edge, to.stall_fraction,
                           double(to.max_vertices), double(t.bits), t.lagrangian_subsets ? 1.0 : 0.0, t.simplify}) {
      f.add(v);
    }
    // The priority changes only Lagrangian subsets (the only ones it parses for): a scene
    // without it hashes as before.
    if (t.priority != flow::SubsetPriority{}) {
      f.add(t.priority.rule == flow::SubsetPriority::Rule::kLatest ? 1.0 : 0.0);
      f.add(double(t.priority.first.size()));
      for (const int k : t.priority.first) f.add(double(k));
    }
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(f.h));
  return hex;
}

}  // namespace vlic::scene
