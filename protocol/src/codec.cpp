#include "vlic/protocol/codec.h"

#include "json_reader.h"
#include "request_readers.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>

namespace vlic::protocol {

using namespace internal;

const char* to_string(ImageFormat f) {
  return f == ImageFormat::kPng ? "png" : "jpeg";
}
const char* to_string(RenderMethod m) {
  return m == RenderMethod::kSlicing ? "slicing" : "raycast";
}
const char* to_string(ClipMethod m) {
  return m == ClipMethod::kStencil ? "stencil" : "texture";
}
const char* to_string(AnimationMode m) {
  return m == AnimationMode::kOff ? "off" : m == AnimationMode::kLut ? "lut" : "clip";
}

namespace {

json vec_json(const Vec3& v) {
  return json::array({v[0], v[1], v[2]});
}

void write_transfer_function(json& j, const TransferFunctionCmd& b) {
  if (b.preset) {
    j["preset"] = *b.preset;
    return;
  }
  json c = json::array(), a = json::array();
  for (const auto& p : b.color) c.push_back({p.x, p.rgb[0], p.rgb[1], p.rgb[2]});
  for (const auto& p : b.alpha) a.push_back({p.x, p.alpha});
  j["color"] = c;
  j["alpha"] = a;
}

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

}  // namespace

Decoded<Request> decode_request(std::string_view text, const Limits& limits) {
  return decode_or_refuse<Request>([&](std::optional<std::int64_t>& id) {
    const json j = parse_checked(text, limits);
    ObjectReader r(j, "message", limits);
    const Envelope env = read_envelope(r, id);
    if (!env.id) refuse("message.id", "missing");
    const std::string& t = env.type;
    const RequestReader read = find_request_reader(t);
    if (!read) throw Refusal{code::kUnknownType, "message.type: unknown message type \"" + t.substr(0, 64) + "\""};
    ObjectReader body(j, t, limits);
    skip_envelope(body);
    Request req{*env.id, read(body)};
    body.no_other_fields();
    return req;
  });
}

std::string encode_request(const Request& r) {
  json j = {{"v", kProtocolVersion}, {"id", r.id}, {"type", request_type(r.body)}};
  std::visit(
      [&](const auto& b) {
        using T = std::decay_t<decltype(b)>;
        if constexpr (std::is_same_v<T, Hello>) {
          j["token"] = b.token;
          if (!b.client.empty()) j["client"] = b.client;
          j["protocol"] = b.protocol;
        } else if constexpr (std::is_same_v<T, CameraCmd>) {
          if (b.eye) j["eye"] = vec_json(*b.eye);
          if (b.target) j["target"] = vec_json(*b.target);
          if (b.up) j["up"] = vec_json(*b.up);
          if (b.fov_deg) j["fov_deg"] = *b.fov_deg;
          if (b.orthographic) j["projection"] = *b.orthographic ? "orthographic" : "perspective";
          if (b.ortho_height) j["ortho_height"] = *b.ortho_height;
          if (b.fit != CameraFit::kNone) j["fit"] = b.fit == CameraFit::kBox ? "box" : "scene";
        } else if constexpr (std::is_same_v<T, SceneInfoCmd>) {
        } else if constexpr (std::is_same_v<T, TransferFunctionCmd>) {
          write_transfer_function(j, b);
        } else if constexpr (std::is_same_v<T, VoiCmd>) {
          j["enabled"] = b.enabled;
          j["field"] = b.field;
          if (b.enabled) {
            j["min"] = b.min;
            j["max"] = b.max;
          }
        } else if constexpr (std::is_same_v<T, FusionCmd>) {
          j["enabled"] = b.enabled;
          j["field"] = b.field;
          if (b.enabled) write_transfer_function(j, b.transfer_function);
        } else if constexpr (std::is_same_v<T, LutShiftCmd>) {
          j["shift"] = b.shift;
        } else if constexpr (std::is_same_v<T, ClipPlaneCmd>) {
          json planes = json::array();
          for (const auto& p : b.planes) planes.push_back({{"normal", vec_json(p.normal)}, {"offset", p.offset}});
          j["planes"] = planes;
        } else if constexpr (std::is_same_v<T, SurfaceCmd>) {
          j["enabled"] = b.enabled;
          j["color"] = vec_json(b.color);
        } else if constexpr (std::is_same_v<T, StatsCmd>) {
        } else if constexpr (std::is_same_v<T, ByeCmd>) {
        } else if constexpr (std::is_same_v<T, SceneListCmd>) {
        } else if constexpr (std::is_same_v<T, LoadSceneCmd>) {
          j["name"] = b.name;
        } else if constexpr (std::is_same_v<T, ClipGeometryCmd>) {
          j["enabled"] = b.enabled;
          j["method"] = to_string(b.method);
          j["keep"] = b.keep_inside ? "inside" : "outside";
          j["volume"] = b.volume;
          j["width"] = b.width;
          if (b.join_box) j["join"] = "box";
        } else if constexpr (std::is_same_v<T, AnimationCmd>) {
          j["mode"] = to_string(b.mode);
          j["frame"] = b.frame;
          j["style"] = b.opacity_style ? "opacity" : "colour";
        } else if constexpr (std::is_same_v<T, VectorPlaneCmd>) {
          j["enabled"] = b.enabled;
          j["point"] = vec_json(b.point);
          j["normal"] = vec_json(b.normal);
          if (b.attach) j["attach"] = *b.attach;
          j["stride"] = b.stride;
          j["min_length"] = b.min_length;
          j["max_length"] = b.max_length;
          j["phase"] = b.phase;
          j["speed_max"] = b.speed_max;
        } else {
          static_assert(std::is_same_v<T, RenderCmd>);
          j["width"] = b.width;
          j["height"] = b.height;
          j["format"] = to_string(b.format);
          j["quality"] = b.quality;
          if (b.reduction != 1) j["reduction"] = b.reduction;
          if (b.method) j["method"] = to_string(*b.method);
          if (b.spacing) j["spacing"] = *b.spacing;
          if (b.background) j["background"] = vec_json(*b.background);
        }
      },
      r.body);
  return j.dump();
}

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
          if (b.scalar) j["scalar"] = {{"name", b.scalar->name}, {"min", b.scalar->min}, {"max", b.scalar->max}};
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

Decoded<Reply> decode_reply(std::string_view text, const Limits& limits) {
  return decode_or_refuse<Reply>([&](std::optional<std::int64_t>& id) {
    const json j = parse_checked(text, limits);
    ObjectReader r(j, "reply", limits);
    const Envelope env = read_envelope(r, id);
    Reply rep;
    rep.id = env.id;
    if (env.type == "welcome") {
      Welcome w;
      if (r.has("protocol")) w.protocol = static_cast<int>(r.integer("protocol", 0, 1 << 20));
      if (r.has("server")) w.server = r.string("server");
      if (r.has("scene")) w.scene = r.string("scene");
      rep.body = w;
    } else if (env.type == "ok") {
      Ok ok;
      if (r.has("camera")) ok.camera = read_camera(r.get("camera"), "reply.camera", limits);
      rep.body = ok;
    } else if (env.type == "bye") {
      rep.body = Bye{r.has("reason") ? r.string("reason") : ""};
    } else if (env.type == "progress") {
      Progress p;
      p.stage = r.has("stage") ? r.string("stage") : "";
      if (r.has("fraction")) p.fraction = r.number("fraction", 0.0, 1.0, false);
      rep.body = p;
    } else if (env.type == "scene_list") {
      SceneList sl;
      if (r.has("current")) sl.current = r.string("current");
      if (r.has("scenes")) {
        const json& a = r.get("scenes");
        if (!a.is_array() || a.size() > 4096) refuse("reply.scenes", "not an array of at most 4096 scenes");
        for (std::size_t i = 0; i < a.size(); ++i) {
          const std::string pi = "reply.scenes[" + std::to_string(i) + "]";
          if (!a[i].is_object()) refuse(pi, "not an object");
          ObjectReader er(a[i], pi, limits);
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
      }
      rep.body = std::move(sl);
    } else if (env.type == "stats") {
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
      rep.body = st;
    } else if (env.type == "scene_info") {
      SceneInfo si;
      si.name = r.has("name") ? r.string("name") : "";
      if (r.has("dims")) {
        const json& d = r.get("dims");
        if (!d.is_array() || d.size() != 3) refuse("reply.dims", "not an array of 3 integers");
        for (int a = 0; a < 3; ++a) {
          if (!d[a].is_number_integer()) refuse("reply.dims", "not an array of 3 integers");
          si.dims[a] = d[a].get<int>();
        }
      }
      if (r.has("origin")) si.origin = r.vec3("origin");
      if (r.has("spacing")) si.spacing = r.vec3("spacing");
      if (r.has("fields")) {
        const json& f = r.get("fields");
        if (!f.is_array() || f.size() > 64) refuse("reply.fields", "not an array of at most 64 strings");
        for (const auto& x : f) {
          if (!x.is_string()) refuse("reply.fields", "not an array of strings");
          si.fields.push_back(x.get<std::string>());
        }
      }
      if (r.has("time_volumes")) si.time_volumes = static_cast<int>(r.integer("time_volumes", 0, 1 << 20));
      if (r.has("histogram")) {
        const json& h = r.get("histogram");
        if (!h.is_array() || h.size() > 256) refuse("reply.histogram", "not an array of at most 256 counts");
        for (const auto& x : h) {
          if (!x.is_number_unsigned() && !(x.is_number_integer() && x.get<std::int64_t>() >= 0)) {
            refuse("reply.histogram", "not an array of non-negative integers");
          }
          si.histogram.push_back(x.get<std::uint64_t>());
        }
      }
      if (r.has("scalar")) {
        const json& s = r.get("scalar");
        const bool ok = s.is_object() && s.contains("name") && s["name"].is_string() && s.contains("min") &&
                        s["min"].is_number() && s.contains("max") && s["max"].is_number();
        if (!ok) refuse("reply.scalar", "not an object of a name and numbers min and max");
        si.scalar = ScalarInfo{s["name"].get<std::string>(), s["min"].get<double>(), s["max"].get<double>()};
      }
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
      rep.body = si;
    } else if (env.type == "error") {
      ErrorReply e;
      e.code = r.has("code") ? r.string("code") : "";
      e.message = r.has("message") ? r.string("message") : "";
      rep.body = e;
    } else {
      throw Refusal{code::kUnknownType, "reply.type: unknown reply type \"" + env.type.substr(0, 64) + "\""};
    }
    // Replies may grow fields in later servers: a client ignores what it does not know.
    return rep;
  });
}

namespace {

// A view file's entries: a key, the request type it stands for, and the reader that reads
// it into its member of ViewDoc. In ViewDoc's order, which the unknown-key refusal lists.
struct ViewEntry {
  const char* key;
  void (*read)(ObjectReader& body, ViewDoc& doc);
};

template <auto Member, auto Read>
void read_entry(ObjectReader& body, ViewDoc& doc) {
  doc.*Member = Read(body);
}

constexpr ViewEntry kViewEntries[] = {
    {"camera", read_entry<&ViewDoc::camera, read_camera_cmd>},
    {"render", read_entry<&ViewDoc::render, read_render_cmd>},
    {"transfer_function", read_entry<&ViewDoc::transfer_function, read_transfer_function_cmd>},
    {"lut_shift", read_entry<&ViewDoc::lut_shift, read_lut_shift_cmd>},
    {"clip_plane", read_entry<&ViewDoc::clip_plane, read_clip_plane_cmd>},
    {"vector_plane", read_entry<&ViewDoc::vector_plane, read_vector_plane_cmd>},
    {"voi", read_entry<&ViewDoc::voi, read_voi_cmd>},
    {"fusion", read_entry<&ViewDoc::fusion, read_fusion_cmd>},
    {"surface", read_entry<&ViewDoc::surface, read_surface_cmd>},
    {"clip_geometry", read_entry<&ViewDoc::clip_geometry, read_clip_geometry_cmd>},
    {"animation", read_entry<&ViewDoc::animation, read_animation_cmd>},
};

const ViewEntry* find_view_entry(const std::string& key) {
  for (const ViewEntry& e : kViewEntries) {
    if (key == e.key) return &e;
  }
  return nullptr;
}

// "camera, render, ...", for the refusal of an unknown key.
std::string view_keys() {
  std::string keys;
  for (const ViewEntry& e : kViewEntries) {
    if (!keys.empty()) keys += ", ";
    keys += e.key;
  }
  return keys;
}

}  // namespace

Decoded<ViewDoc> decode_view(std::string_view text, const Limits& limits) {
  // A view file has no id: its refusals carry none.
  return decode_or_refuse<ViewDoc>([&](std::optional<std::int64_t>&) {
    const json j = parse_checked(text, limits);
    ViewDoc doc;
    for (const auto& [key, value] : j.items()) {
      const ViewEntry* entry = find_view_entry(key);
      if (!entry) refuse("view." + key, "unknown field (" + view_keys() + ")");
      if (!value.is_object()) refuse("view." + key, "not an object");
      // Each entry is read by the reader of the message it stands for, so the rules are the
      // same. Envelope fields in an entry are passed over: view files have been accepted
      // with them.
      ObjectReader body(value, key, limits);
      skip_envelope(body);
      entry->read(body, doc);
      body.no_other_fields();
    }
    return doc;
  });
}

std::vector<std::uint8_t> encode_frame(const FrameHeader& h, std::span<const std::uint8_t> image) {
  const json j = {{"id", h.id},
                  {"seq", h.seq},
                  {"format", to_string(h.format)},
                  {"width", h.width},
                  {"height", h.height},
                  {"render_ms", h.render_ms},
                  {"encode_ms", h.encode_ms},
                  {"still", h.still},
                  {"bytes", image.size()}};
  const std::string head = j.dump();
  std::vector<std::uint8_t> out(4 + head.size() + image.size());
  const auto n = static_cast<std::uint32_t>(head.size());
  out[0] = static_cast<std::uint8_t>(n & 0xff);
  out[1] = static_cast<std::uint8_t>((n >> 8) & 0xff);
  out[2] = static_cast<std::uint8_t>((n >> 16) & 0xff);
  out[3] = static_cast<std::uint8_t>((n >> 24) & 0xff);
  std::copy(head.begin(), head.end(), out.begin() + 4);
  std::copy(image.begin(), image.end(), out.begin() + 4 + static_cast<std::ptrdiff_t>(head.size()));
  return out;
}

Decoded<Frame> decode_frame(std::span<const std::uint8_t> bytes, const Limits& limits) {
  return decode_or_refuse<Frame>([&](std::optional<std::int64_t>& id) {
    if (bytes.size() < 4) throw Refusal{code::kBadMessage, "frame: shorter than its 4-byte length"};
    const std::uint32_t n =
        bytes[0] | (bytes[1] << 8) | (bytes[2] << 16) | (static_cast<std::uint32_t>(bytes[3]) << 24);
    if (n > bytes.size() - 4) throw Refusal{code::kBadMessage, "frame: header length exceeds the frame"};
    const std::string_view head(reinterpret_cast<const char*>(bytes.data() + 4), n);
    const json j = parse_checked(head, limits);
    ObjectReader r(j, "frame", limits);
    Frame f;
    f.header.id = r.integer("id", 0, std::int64_t{1} << 53);
    id = f.header.id;
    f.header.seq = static_cast<std::uint64_t>(r.integer("seq", 0, std::int64_t{1} << 53));
    f.header.format = parse_format(r.string("format"), "frame.format");
    f.header.width = static_cast<int>(r.integer("width", 1, limits.max_image_size));
    f.header.height = static_cast<int>(r.integer("height", 1, limits.max_image_size));
    if (r.has("render_ms")) f.header.render_ms = r.number("render_ms", 0, 1e12, false);
    if (r.has("encode_ms")) f.header.encode_ms = r.number("encode_ms", 0, 1e12, false);
    if (r.has("still")) {
      const json& st = r.get("still");
      if (!st.is_boolean()) refuse("frame.still", "not a boolean");
      f.header.still = st.get<bool>();
    }
    f.image = bytes.subspan(4 + n);
    if (r.has("bytes")) {
      const auto b = r.integer("bytes", 0, std::int64_t{1} << 40);
      if (static_cast<std::uint64_t>(b) != f.image.size()) {
        throw Refusal{code::kBadMessage, "frame.bytes: header says " + std::to_string(b) + " image bytes, frame has " +
                                             std::to_string(f.image.size())};
      }
    }
    return f;
  });
}

}  // namespace vlic::protocol
