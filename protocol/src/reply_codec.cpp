#include "vlic/protocol/codec.h"

#include "fields.h"
#include "json_reader.h"

#include <array>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <variant>

namespace vlic::protocol {

using namespace internal;

namespace {

json camera_json(const CameraState& c) {
  return {{"eye", vec_json(c.eye)},
          {"target", vec_json(c.target)},
          {"up", vec_json(c.up)},
          {"fov_deg", c.fov_deg},
          {"projection", c.orthographic ? "orthographic" : "perspective"},
          {"ortho_height", c.ortho_height}};
}

CameraState read_camera(const json& j, const std::string& path, const Limits& limits) {
  if (!j.is_object()) refuse(path, "not an object");
  ObjectReader r(j, path, limits);
  CameraState c;
  c.eye = r.vec3("eye");
  c.target = r.vec3("target");
  c.up = r.vec3("up");
  if (r.has("fov_deg")) c.fov_deg = r.number("fov_deg", 0.0, 180.0, true);
  if (r.has("projection")) c.orthographic = r.string("projection") == "orthographic";
  if (r.has("ortho_height")) c.ortho_height = r.number("ortho_height", 0.0, 1e12, true);
  return c;
}

// Memory by part, as scene_info and stats carry it.
json memory_parts_json(const std::vector<MemoryPart>& parts) {
  json list = json::array();
  for (const MemoryPart& p : parts) list.push_back({{"part", p.part}, {"bytes", p.bytes}});
  return list;
}

}  // namespace

std::string encode_reply(const Reply& r) {
  json j = {{"v", kProtocolVersion}};
  if (r.id) j["id"] = *r.id;
  std::visit(
      [&](const auto& b) {
        using T = std::decay_t<decltype(b)>;
        if constexpr (std::is_same_v<T, Welcome>) {
          j["type"] = "welcome";
          j["protocol"] = b.protocol;
          j["server"] = b.server;
          j["scene"] = b.scene;
        } else if constexpr (std::is_same_v<T, Ok>) {
          j["type"] = "ok";
          if (b.camera) j["camera"] = camera_json(*b.camera);
        } else if constexpr (std::is_same_v<T, SceneInfo>) {
          j["type"] = "scene_info";
          j["name"] = b.name;
          j["dims"] = b.dims;
          j["origin"] = vec_json(b.origin);
          j["spacing"] = vec_json(b.spacing);
          j["fields"] = b.fields;
          j["time_volumes"] = b.time_volumes;
          j["histogram"] = b.histogram;
          auto scalar_json = [](const ScalarInfo& x) {
            json o = {{"name", x.name}, {"min", x.min}, {"max", x.max}};
            if (!x.histogram.empty()) o["histogram"] = x.histogram;
            return o;
          };
          if (!b.scalars.empty()) {
            json list = json::array();
            for (const ScalarInfo& x : b.scalars) list.push_back(scalar_json(x));
            j["scalars"] = std::move(list);
          }
          if (b.scalar) j["scalar"] = scalar_json(*b.scalar);
          if (!b.meshes.empty()) {
            json list = json::array();
            for (const MeshInfo& x : b.meshes) {
              list.push_back({{"name", x.name},
                              {"triangles", x.triangles},
                              {"closed", x.closed},
                              {"clip", x.clip},
                              {"show", x.show},
                              {"color", vec_json(x.color)},
                              {"lo", vec_json(x.lo)},
                              {"hi", vec_json(x.hi)}});
            }
            j["meshes"] = std::move(list);
          }
          if (!b.host_memory.empty()) j["host_memory"] = memory_parts_json(b.host_memory);
          if (b.camera) j["camera"] = camera_json(*b.camera);
          if (b.transfer_function) {
            json t = json::object();
            write_transfer_function(t, *b.transfer_function);
            j["transfer_function"] = std::move(t);
          }
          if (!b.presets.empty()) {
            json p = json::object();
            for (const auto& n : b.presets) {
              json t = json::object();
              write_transfer_function(t, n.points);
              p[n.name] = std::move(t);
            }
            j["presets"] = std::move(p);
          }
        } else if constexpr (std::is_same_v<T, Stats>) {
          j["type"] = "stats";
          j["session"] = {{"frames", b.session_frames}, {"bytes", b.session_bytes}};
          j["last_frame"] = {{"render_ms", b.last_render_ms},
                             {"encode_ms", b.last_encode_ms},
                             {"slices", b.last_slices},
                             {"occupied_fraction", b.last_occupied_fraction},
                             {"stencil_slices", b.last_stencil_slices},
                             {"clip_triangles", b.last_clip_triangles}};
          j["server"] = {
              {"frames", b.server_frames}, {"sessions", b.sessions_open}, {"render_ms_mean", b.server_render_ms_mean}};
          if (!b.gpu_memory.empty()) j["gpu_memory"] = memory_parts_json(b.gpu_memory);
        } else if constexpr (std::is_same_v<T, Bye>) {
          j["type"] = "bye";
          j["reason"] = b.reason;
        } else if constexpr (std::is_same_v<T, SceneList>) {
          j["type"] = "scene_list";
          j["current"] = b.current;
          json list = json::array();
          for (const auto& e : b.scenes) list.push_back({{"name", e.name}, {"baked", e.baked}, {"loaded", e.loaded}});
          j["scenes"] = std::move(list);
        } else if constexpr (std::is_same_v<T, Progress>) {
          j["type"] = "progress";
          j["stage"] = b.stage;
          j["fraction"] = b.fraction;
        } else {
          j["type"] = "error";
          j["code"] = b.code;
          j["message"] = b.message;
        }
      },
      r.body);
  // Replace invalid UTF-8 (from echoed client input) rather than throw.
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

namespace {

// One reader per reply type, found through kReplyTypes by the type's name. A reader reads
// the body from an ObjectReader whose path is "reply"; the fields it does not know are
// left alone, since replies may grow fields in later servers.
using ReplyReader = ReplyBody (*)(ObjectReader& r);

ReplyBody read_welcome(ObjectReader& r) {
  Welcome w;
  if (r.has("protocol")) w.protocol = static_cast<int>(r.integer("protocol", 0, 1 << 20));
  if (r.has("server")) w.server = r.string("server");
  if (r.has("scene")) w.scene = r.string("scene");
  return w;
}

ReplyBody read_ok(ObjectReader& r) {
  Ok ok;
  if (r.has("camera")) ok.camera = read_camera(r.get("camera"), "reply.camera", r.limits());
  return ok;
}

ReplyBody read_bye(ObjectReader& r) {
  return Bye{r.has("reason") ? r.string("reason") : ""};
}

ReplyBody read_progress(ObjectReader& r) {
  Progress p;
  p.stage = r.has("stage") ? r.string("stage") : "";
  if (r.has("fraction")) p.fraction = r.number("fraction", 0.0, 1.0, false);
  return p;
}

ReplyBody read_scene_list(ObjectReader& r) {
  SceneList sl;
  if (r.has("current")) sl.current = r.string("current");
  if (!r.has("scenes")) return sl;
  const json& a = r.get("scenes");
  if (!a.is_array() || a.size() > 4096) refuse("reply.scenes", "not an array of at most 4096 scenes");
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::string pi = "reply.scenes[" + std::to_string(i) + "]";
    if (!a[i].is_object()) refuse(pi, "not an object");
    ObjectReader er(a[i], pi, r.limits());
    SceneEntry e;
    if (er.has("name")) e.name = er.string("name");
    auto flag = [&](const char* k) {
      if (!er.has(k)) return false;
      const json& v = er.get(k);
      if (!v.is_boolean()) refuse(er.field_path(k), "not true or false");
      return v.get<bool>();
    };
    e.baked = flag("baked");
    e.loaded = flag("loaded");
    sl.scenes.push_back(std::move(e));
  }
  return sl;
}

// Memory by part: [{"part": name, "bytes": n}, ...], at most 32.
std::vector<MemoryPart> read_memory_parts(const json& list, const char* path) {
  if (!list.is_array() || list.size() > 32) refuse(path, "not an array of at most 32 parts");
  std::vector<MemoryPart> out;
  for (const json& x : list) {
    const bool ok = x.is_object() && x.contains("part") && x["part"].is_string() && x.contains("bytes") &&
                    x["bytes"].is_number_unsigned();
    if (!ok) refuse(path, "not an object of a part's name and its bytes");
    out.push_back({x["part"].get<std::string>(), x["bytes"].get<std::uint64_t>()});
  }
  return out;
}

ReplyBody read_stats(ObjectReader& r) {
  Stats st;
  // Nested objects of numbers; a missing one reads as zero.
  auto num = [&](const char* obj, const char* key) {
    if (!r.has(obj)) return 0.0;
    const json& o = r.get(obj);
    if (!o.is_object() || !o.contains(key)) return 0.0;
    if (!o[key].is_number()) refuse(std::string("reply.") + obj + "." + key, "not a number");
    const double v = o[key].get<double>();
    // Counts and times are non-negative and far below 2^53; anything else is refused
    // before it is converted to an integer.
    if (!(v >= 0.0 && v <= 9007199254740992.0)) refuse(std::string("reply.") + obj + "." + key, "out of range");
    return v;
  };
  // The per-frame counts are ints: a double above INT_MAX converted to int is undefined
  // behaviour.
  auto count = [&](const char* obj, const char* key) {
    const double v = num(obj, key);
    if (v > std::numeric_limits<int>::max()) refuse(std::string("reply.") + obj + "." + key, "out of range");
    return static_cast<int>(v);
  };
  st.session_frames = static_cast<std::uint64_t>(num("session", "frames"));
  st.session_bytes = static_cast<std::uint64_t>(num("session", "bytes"));
  st.last_render_ms = num("last_frame", "render_ms");
  st.last_encode_ms = num("last_frame", "encode_ms");
  st.last_slices = count("last_frame", "slices");
  st.last_occupied_fraction = num("last_frame", "occupied_fraction");
  st.last_stencil_slices = count("last_frame", "stencil_slices");
  st.last_clip_triangles = count("last_frame", "clip_triangles");
  st.server_frames = static_cast<std::uint64_t>(num("server", "frames"));
  st.sessions_open = static_cast<std::uint64_t>(num("server", "sessions"));
  st.server_render_ms_mean = num("server", "render_ms_mean");
  if (r.has("gpu_memory")) st.gpu_memory = read_memory_parts(r.get("gpu_memory"), "reply.gpu_memory");
  return st;
}

// scene_info's parts, each a field of the reply.
std::array<int, 3> read_dims(const json& d) {
  if (!d.is_array() || d.size() != 3) refuse("reply.dims", "not an array of 3 integers");
  std::array<int, 3> dims{};
  for (int a = 0; a < 3; ++a) {
    if (!d[a].is_number_integer()) refuse("reply.dims", "not an array of 3 integers");
    dims[a] = d[a].get<int>();
  }
  return dims;
}

std::vector<std::string> read_field_names(const json& f) {
  if (!f.is_array() || f.size() > 64) refuse("reply.fields", "not an array of at most 64 strings");
  std::vector<std::string> names;
  for (const auto& x : f) {
    if (!x.is_string()) refuse("reply.fields", "not an array of strings");
    names.push_back(x.get<std::string>());
  }
  return names;
}

std::vector<std::uint64_t> read_histogram(const json& h, const char* path = "reply.histogram") {
  if (!h.is_array() || h.size() > 256) refuse(path, "not an array of at most 256 counts");
  std::vector<std::uint64_t> bins;
  for (const auto& x : h) {
    if (!x.is_number_unsigned() && !(x.is_number_integer() && x.get<std::int64_t>() >= 0)) {
      refuse(path, "not an array of non-negative integers");
    }
    bins.push_back(x.get<std::uint64_t>());
  }
  return bins;
}

ScalarInfo read_scalar_info(const json& s) {
  const bool ok = s.is_object() && s.contains("name") && s["name"].is_string() && s.contains("min") &&
                  s["min"].is_number() && s.contains("max") && s["max"].is_number();
  if (!ok) refuse("reply.scalar", "not an object of a name and numbers min and max");
  ScalarInfo out{s["name"].get<std::string>(), s["min"].get<double>(), s["max"].get<double>(), {}};
  if (s.contains("histogram")) out.histogram = read_histogram(s["histogram"], "reply.scalar.histogram");
  return out;
}

MeshInfo read_mesh_info(const json& m, const Limits& limits) {
  if (!m.is_object()) refuse("reply.meshes", "not an array of objects");
  ObjectReader r(m, "reply.meshes", limits);
  MeshInfo out;
  out.name = r.has("name") ? r.string("name") : "";
  if (r.has("triangles")) out.triangles = r.integer("triangles", 0, std::int64_t{1} << 40);
  for (const char* key : {"closed", "clip", "show"}) {
    if (!r.has(key)) continue;
    const json& b = r.get(key);
    if (!b.is_boolean()) refuse(std::string("reply.meshes.") + key, "not true or false");
    (std::string(key) == "closed" ? out.closed : std::string(key) == "clip" ? out.clip : out.show) = b.get<bool>();
  }
  if (r.has("color")) out.color = r.vec3("color");
  if (r.has("lo")) out.lo = r.vec3("lo");
  if (r.has("hi")) out.hi = r.vec3("hi");
  return out;
}

ReplyBody read_scene_info(ObjectReader& r) {
  const Limits& limits = r.limits();
  SceneInfo si;
  si.name = r.has("name") ? r.string("name") : "";
  if (r.has("dims")) si.dims = read_dims(r.get("dims"));
  if (r.has("origin")) si.origin = r.vec3("origin");
  if (r.has("spacing")) si.spacing = r.vec3("spacing");
  if (r.has("fields")) si.fields = read_field_names(r.get("fields"));
  if (r.has("time_volumes")) si.time_volumes = static_cast<int>(r.integer("time_volumes", 0, 1 << 20));
  if (r.has("histogram")) si.histogram = read_histogram(r.get("histogram"));
  if (r.has("scalars")) {
    const json& list = r.get("scalars");
    if (!list.is_array() || list.size() > 16) refuse("reply.scalars", "not an array of at most 16 scalars");
    for (const json& x : list) si.scalars.push_back(read_scalar_info(x));
  }
  if (r.has("scalar")) si.scalar = read_scalar_info(r.get("scalar"));
  if (r.has("meshes")) {
    const json& list = r.get("meshes");
    if (!list.is_array() || list.size() > static_cast<std::size_t>(kMaxMeshes)) {
      refuse("reply.meshes", "not an array of at most " + std::to_string(kMaxMeshes) + " meshes");
    }
    for (const json& x : list) si.meshes.push_back(read_mesh_info(x, limits));
  }
  if (r.has("host_memory")) si.host_memory = read_memory_parts(r.get("host_memory"), "reply.host_memory");
  if (r.has("camera")) si.camera = read_camera(r.get("camera"), "reply.camera", limits);
  if (r.has("transfer_function")) {
    const json& t = r.get("transfer_function");
    if (!t.is_object()) refuse("reply.transfer_function", "not an object");
    ObjectReader tr(t, "reply.transfer_function", limits);
    si.transfer_function = read_transfer_function(tr, "reply.transfer_function");
  }
  if (r.has("presets")) {
    const json& p = r.get("presets");
    if (!p.is_object() || p.size() > 16) refuse("reply.presets", "not an object of at most 16 presets");
    for (const auto& [name, t] : p.items()) {
      const std::string path = "reply.presets." + name.substr(0, 64);
      if (!t.is_object()) refuse(path, "not an object");
      ObjectReader tr(t, path, limits);
      si.presets.push_back({name, read_transfer_function(tr, path)});
    }
  }
  return si;
}

ReplyBody read_error(ObjectReader& r) {
  ErrorReply e;
  e.code = r.has("code") ? r.string("code") : "";
  e.message = r.has("message") ? r.string("message") : "";
  return e;
}

struct ReplyType {
  const char* name;
  ReplyReader read;
};

constexpr ReplyType kReplyTypes[] = {
    {"welcome", read_welcome}, {"ok", read_ok},   {"error", read_error},           {"scene_info", read_scene_info},
    {"stats", read_stats},     {"bye", read_bye}, {"scene_list", read_scene_list}, {"progress", read_progress},
};
static_assert(std::size(kReplyTypes) == std::variant_size_v<ReplyBody>, "a reply type without a reader");

}  // namespace

Decoded<Reply> decode_reply(std::string_view text, const Limits& limits) {
  return decode_or_refuse<Reply>([&](std::optional<std::int64_t>& id) {
    const json j = parse_checked(text, limits);
    ObjectReader r(j, "reply", limits);
    const Envelope env = read_envelope(r, id);
    for (const ReplyType& t : kReplyTypes) {
      if (env.type == t.name) return Reply{env.id, t.read(r)};
    }
    throw Refusal{code::kUnknownType, "reply.type: unknown reply type \"" + env.type.substr(0, 64) + "\""};
  });
}

}  // namespace vlic::protocol
