#include "vlic/scene/scene_desc.h"

#include "vlic/flow/field.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <sstream>

namespace vlic::scene {

using nlohmann::json;

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw SceneError(path + ": " + what);
}

void only_keys(const json& obj, const std::string& path, std::initializer_list<const char*> keys) {
  if (!obj.is_object()) fail(path, "must be an object");
  for (const auto& [k, v] : obj.items()) {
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

}  // namespace

flow::Placement SceneDesc::placement() const {
  return {box_min, (box_max - box_min) / glm::dvec3(resolution.vec())};
}

bool is_valid_scene_name(std::string_view name) {
  if (name.empty() || name.size() > 64) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
           c == '_' || c == '-';
  });
}

SceneDesc parse_scene(std::string_view json_text, std::string_view origin) {
  if (json_text.size() > kMaxSceneFileBytes) {
    throw SceneError(std::string(origin) + ": larger than " + std::to_string(kMaxSceneFileBytes) +
                     " bytes");
  }
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::parse_error& e) {
    throw SceneError(std::string(origin) + ": not valid JSON: " + e.what());
  }
  SceneDesc s;
  only_keys(j, "", {"name", "field", "resolution", "box", "lic", "noise", "view", "description"});
  if (!j.contains("name")) fail("name", "missing");
  s.name = string(j["name"], "name");
  if (!is_valid_scene_name(s.name)) fail("name", "must match [A-Za-z0-9_-]{1,64}");

  if (j.contains("field")) {
    const json& f = j["field"];
    only_keys(f, "field", {"kind", "name"});
    if (f.contains("kind")) s.field.kind = string(f["kind"], "field.kind");
    if (s.field.kind != "analytic") fail("field.kind", "must be \"analytic\"");
    if (f.contains("name")) s.field.name = string(f["name"], "field.name");
    if (!flow::analytic_field(s.field.name)) {
      std::string names;
      for (const auto& n : flow::analytic_field_names()) names += (names.empty() ? "" : ", ") + n;
      fail("field.name", "unknown analytic field \"" + s.field.name + "\" (known: " + names + ")");
    }
  }
  if (j.contains("resolution")) {
    const json& r = j["resolution"];
    if (!r.is_array() || r.size() != 3) fail("resolution", "must be an array of 3 integers");
    int d[3];
    for (int a = 0; a < 3; ++a) {
      const std::string p = "resolution[" + std::to_string(a) + "]";
      if (!r[a].is_number_integer()) fail(p, "must be an integer");
      const auto v = r[a].get<std::int64_t>();
      if (v < 1 || v > flow::kMaxAxisVoxels) {
        fail(p, "is " + std::to_string(v) + ", must be in [1, " +
                    std::to_string(flow::kMaxAxisVoxels) + "]");
      }
      d[a] = static_cast<int>(v);
    }
    s.resolution = {d[0], d[1], d[2]};
    try {
      flow::check_dims(s.resolution);
    } catch (const std::invalid_argument& e) {
      fail("resolution", e.what());
    }
  }
  if (j.contains("box")) {
    const json& b = j["box"];
    only_keys(b, "box", {"min", "max"});
    if (b.contains("min")) s.box_min = vec3(b["min"], "box.min");
    if (b.contains("max")) s.box_max = vec3(b["max"], "box.max");
    for (int a = 0; a < 3; ++a) {
      if (!(s.box_max[a] > s.box_min[a])) fail("box", "max must exceed min on every axis");
    }
  }
  if (j.contains("lic")) {
    const json& l = j["lic"];
    only_keys(l, "lic", {"length_voxels", "step_voxels", "critical_speed_rel"});
    if (l.contains("length_voxels")) {
      s.lic.length_voxels = static_cast<float>(
          number_in(l["length_voxels"], "lic.length_voxels", 0.0, 512.0, true));
    }
    if (l.contains("step_voxels")) {
      s.lic.step_voxels =
          static_cast<float>(number_in(l["step_voxels"], "lic.step_voxels", 0.0, 4.0, true));
    }
    if (l.contains("critical_speed_rel")) {
      s.lic.critical_speed_rel = static_cast<float>(
          number_in(l["critical_speed_rel"], "lic.critical_speed_rel", 0.0, 0.999999, false));
    }
  }
  if (j.contains("noise")) {
    const json& n = j["noise"];
    only_keys(n, "noise", {"kind", "seed"});
    if (n.contains("kind")) s.noise.kind = string(n["kind"], "noise.kind");
    if (s.noise.kind != "white") fail("noise.kind", "must be \"white\"");
    if (n.contains("seed")) {
      if (!n["seed"].is_number_unsigned()) fail("noise.seed", "must be a non-negative integer");
      s.noise.seed = n["seed"].get<std::uint64_t>();
    }
  }
  if (j.contains("view")) {
    const json& v = j["view"];
    only_keys(v, "view", {"eye", "target", "up", "fov_deg"});
    if (v.contains("eye")) s.view.eye = vec3(v["eye"], "view.eye");
    if (v.contains("target")) s.view.target = vec3(v["target"], "view.target");
    if (v.contains("up")) s.view.up = vec3(v["up"], "view.up");
    if (v.contains("fov_deg")) s.view.fov_deg = number_in(v["fov_deg"], "view.fov_deg", 0, 179, true);
  }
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
  return parse_scene(text, file.string());
}

std::string bake_hash(const SceneDesc& s) {
  // Bump kBakeFormat whenever the bake's output changes for the same inputs.
  constexpr int kBakeFormat = 1;
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "vlic-bake-%d|field=%s:%s|res=%d,%d,%d|box=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g|"
                "lic=%.9g,%.9g,%.9g|noise=%s:%llu",
                kBakeFormat, s.field.kind.c_str(), s.field.name.c_str(), s.resolution.x,
                s.resolution.y, s.resolution.z, s.box_min.x, s.box_min.y, s.box_min.z, s.box_max.x,
                s.box_max.y, s.box_max.z, static_cast<double>(s.lic.length_voxels),
                static_cast<double>(s.lic.step_voxels),
                static_cast<double>(s.lic.critical_speed_rel), s.noise.kind.c_str(),
                static_cast<unsigned long long>(s.noise.seed));
  std::uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a 64
  for (const char* c = buf; *c; ++c) {
    h ^= static_cast<unsigned char>(*c);
    h *= 0x100000001b3ull;
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

}  // namespace vlic::scene
