#include "request_readers.h"

#include "fields.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <iterator>
#include <type_traits>
#include <utility>
#include <variant>

namespace vlic::protocol::internal {

namespace {

RenderMethod parse_method(const std::string& s, const std::string& path) {
  if (s == "slicing") return RenderMethod::kSlicing;
  if (s == "raycast") return RenderMethod::kRayCasting;
  refuse(path, "must be \"slicing\" or \"raycast\"");
}

// At most the first `n` bytes of UTF-8 text `s`, cut at a character boundary: a cut inside
// a character leaves text that is not UTF-8, which encoding it again throws on (the
// fuzz_request round trip) and a log would show as garbage.
std::string utf8_prefix(const std::string& s, std::size_t n) {
  if (s.size() <= n) return s;
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;  // s[n]: a continuation byte
  return s.substr(0, n);
}

bool read_enabled(ObjectReader& body, const std::string& name) {
  if (!body.has("enabled")) return true;
  const json& e = body.get("enabled");
  if (!e.is_boolean()) refuse(name + ".enabled", "not true or false");
  return e.get<bool>();
}

Hello read_hello(ObjectReader& body) {
  Hello h;
  if (!body.has("token")) refuse("hello.token", "missing");
  h.token = body.string("token");
  if (body.has("client")) h.client = utf8_prefix(body.string("client"), 64);
  if (body.has("protocol")) {
    h.protocol = static_cast<int>(body.integer("protocol", 0, 1 << 20));
    if (h.protocol != kProtocolVersion) {
      throw Refusal{code::kUnsupportedVersion, "hello.protocol: version " + std::to_string(h.protocol) +
                                                   " is not supported (this server speaks 1)"};
    }
  }
  return h;
}

LoadSceneCmd read_load_scene_cmd(ObjectReader& body) {
  if (!body.has("name")) refuse("load_scene.name", "missing");
  LoadSceneCmd c{body.string("name")};
  const bool ok = !c.name.empty() && c.name.size() <= 64 && std::all_of(c.name.begin(), c.name.end(), [](char ch) {
    return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '-';
  });
  if (!ok) refuse("load_scene.name", "must match [A-Za-z0-9_-]{1,64} (a scene name, never a path)");
  return c;
}

// A message without fields: the caller refuses any it has as unknown.
template <class T>
T read_empty(ObjectReader& body) {
  return T{};
}

}  // namespace

CameraCmd read_camera_cmd(ObjectReader& body) {
  CameraCmd c;
  if (body.has("eye")) c.eye = body.vec3("eye");
  if (body.has("target")) c.target = body.vec3("target");
  if (body.has("up")) c.up = body.vec3("up");
  if (body.has("fov_deg")) c.fov_deg = body.number("fov_deg", 0.0, 180.0, true);
  if (body.has("projection")) {
    const std::string pr = body.string("projection");
    if (pr != "perspective" && pr != "orthographic") {
      refuse("camera.projection", "must be \"perspective\" or \"orthographic\"");
    }
    c.orthographic = pr == "orthographic";
  }
  if (body.has("ortho_height")) c.ortho_height = body.number("ortho_height", 0.0, 1e12, true);
  if (body.has("fit")) {
    const std::string f = body.string("fit");
    if (f != "box" && f != "scene") refuse("camera.fit", "must be \"box\" or \"scene\"");
    c.fit = f == "box" ? CameraFit::kBox : CameraFit::kScene;
  }
  return c;
}

RenderCmd read_render_cmd(ObjectReader& body) {
  RenderCmd c;
  if (body.has("width")) c.width = static_cast<int>(body.integer("width", 1, body.limits().max_image_size));
  if (body.has("height")) c.height = static_cast<int>(body.integer("height", 1, body.limits().max_image_size));
  if (body.has("format")) c.format = parse_format(body.string("format"), "render.format");
  if (body.has("quality")) c.quality = static_cast<int>(body.integer("quality", 1, 100));
  if (body.has("reduction")) c.reduction = static_cast<int>(body.integer("reduction", 1, 8));
  if (body.has("method")) c.method = parse_method(body.string("method"), "render.method");
  if (body.has("spacing")) c.spacing = body.number("spacing", 0.05, 8.0, false);
  if (body.has("background")) {
    const json& b = body.get("background");
    if (!b.is_array() || b.size() != 3) refuse("render.background", "not an array of 3 numbers");
    Vec3 rgb{};
    for (int i = 0; i < 3; ++i) rgb[i] = point_number(b[i], "render.background[" + std::to_string(i) + "]", 0.0, 1.0);
    c.background = rgb;
  }
  return c;
}

TransferFunctionCmd read_transfer_function_cmd(ObjectReader& body) {
  return read_transfer_function(body, "transfer_function");
}

LutShiftCmd read_lut_shift_cmd(ObjectReader& body) {
  if (!body.has("shift")) refuse("lut_shift.shift", "missing");
  return LutShiftCmd{static_cast<int>(body.integer("shift", -1000000, 1000000))};
}

ClipPlaneCmd read_clip_plane_cmd(ObjectReader& body) {
  ClipPlaneCmd c;
  if (!body.has("planes")) refuse("clip_plane.planes", "missing (an empty array removes every plane)");
  const json& arr = body.get("planes");
  if (!arr.is_array()) refuse("clip_plane.planes", "not an array");
  if (arr.size() > static_cast<std::size_t>(kMaxClipPlanes)) {
    refuse("clip_plane.planes", std::to_string(arr.size()) + " planes, at most " + std::to_string(kMaxClipPlanes),
           code::kTooLarge);
  }
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string pi = "clip_plane.planes[" + std::to_string(i) + "]";
    if (!arr[i].is_object()) refuse(pi, "not an object");
    ObjectReader pr(arr[i], pi, body.limits());
    ClipPlaneDesc d;
    if (!pr.has("normal")) refuse(pi + ".normal", "missing");
    d.normal = pr.vec3("normal");
    if (!(std::hypot(d.normal[0], d.normal[1], d.normal[2]) > 1e-12)) refuse(pi + ".normal", "is zero");
    if (!pr.has("offset")) refuse(pi + ".offset", "missing");
    d.offset = pr.number("offset", -1e300, 1e300, false);
    pr.no_other_fields();
    c.planes.push_back(d);
  }
  return c;
}

VectorPlaneCmd read_vector_plane_cmd(ObjectReader& body) {
  VectorPlaneCmd c;
  c.enabled = read_enabled(body, "vector_plane");
  if (body.has("point")) c.point = body.vec3("point");
  if (body.has("normal")) {
    c.normal = body.vec3("normal");
    if (!(std::hypot(c.normal[0], c.normal[1], c.normal[2]) > 1e-12)) refuse("vector_plane.normal", "is zero");
  }
  if (body.has("attach")) c.attach = static_cast<int>(body.integer("attach", 0, kMaxClipPlanes - 1));
  if (body.has("stride")) c.stride = static_cast<int>(body.integer("stride", 1, 64));
  if (body.has("min_length")) c.min_length = body.number("min_length", 0.0, 64.0, false);
  if (body.has("max_length")) c.max_length = body.number("max_length", 0.0, 64.0, false);
  if (!(c.min_length > 0.0)) refuse("vector_plane.min_length", "must be above 0");
  if (c.max_length < c.min_length) refuse("vector_plane.max_length", "is below min_length");
  if (body.has("phase")) c.phase = body.number("phase", 0.0, 1.0, false);
  if (body.has("speed_max")) c.speed_max = body.number("speed_max", 0.0, 1e300, false);
  return c;
}

VoiCmd read_voi_cmd(ObjectReader& body) {
  VoiCmd c;
  c.enabled = read_enabled(body, "voi");
  if (body.has("field")) c.field = body.string("field");
  if (c.enabled) {
    if (!body.has("min") || !body.has("max")) refuse("voi", "needs min and max (or enabled: false)");
    c.min = body.number("min", -1e300, 1e300, false);
    c.max = body.number("max", -1e300, 1e300, false);
    if (c.max < c.min) refuse("voi.max", "is below min");
  }
  return c;
}

FusionCmd read_fusion_cmd(ObjectReader& body) {
  FusionCmd c;
  c.enabled = read_enabled(body, "fusion");
  if (body.has("field")) c.field = body.string("field");
  if (c.enabled) c.transfer_function = read_transfer_function(body, "fusion");
  return c;
}

namespace {
// The linear RGB "color" of message `name`, each in [0, 1].
Vec3 read_color(ObjectReader& body, const std::string& name) {
  const Vec3 c = body.vec3("color");
  for (int i = 0; i < 3; ++i) {
    if (c[i] < 0.0 || c[i] > 1.0) refuse(name + ".color[" + std::to_string(i) + "]", "not in [0, 1]");
  }
  return c;
}

// The closed time volume of message `name`: "volume" (first surface), "width" and "join".
void read_time_volume(ObjectReader& body, const std::string& name, int& volume, int& width, bool& join_box) {
  if (body.has("volume")) volume = static_cast<int>(body.integer("volume", 0, 1024));
  if (body.has("width")) width = static_cast<int>(body.integer("width", 1, 1024));
  if (body.has("join")) {
    const std::string jn = body.string("join");
    if (jn == "box")
      join_box = true;
    else if (jn != "surfaces")
      refuse(name + ".join", "must be \"surfaces\" or \"box\"");
  }
  if (join_box && width != 1) refuse(name + ".width", "must be 1 with join \"box\" (one surface joined with the box)");
}
}  // namespace

SurfaceCmd read_surface_cmd(ObjectReader& body) {
  SurfaceCmd c;
  c.enabled = read_enabled(body, "surface");
  if (body.has("color")) c.color = read_color(body, "surface");
  return c;
}

ClipGeometryCmd read_clip_geometry_cmd(ObjectReader& body) {
  ClipGeometryCmd c;
  c.enabled = read_enabled(body, "clip_geometry");
  if (body.has("method")) {
    const std::string m = body.string("method");
    if (m == "stencil")
      c.method = ClipMethod::kStencil;
    else if (m == "texture")
      c.method = ClipMethod::kTexture;
    else
      refuse("clip_geometry.method", "must be \"stencil\" or \"texture\"");
  }
  if (body.has("keep")) {
    const std::string k = body.string("keep");
    if (k == "inside")
      c.keep_inside = true;
    else if (k == "outside")
      c.keep_inside = false;
    else
      refuse("clip_geometry.keep", "must be \"inside\" or \"outside\"");
  }
  if (body.has("mesh")) {
    c.mesh = body.string("mesh");
    if (c.mesh.empty() || c.mesh.size() > 64) refuse("clip_geometry.mesh", "must be a mesh's name, 1 to 64 bytes");
    for (const char* k : {"volume", "width", "join"}) {
      if (body.has(k)) refuse(std::string("clip_geometry.") + k, "not with \"mesh\" (a clip solid is one mesh)");
    }
  }
  read_time_volume(body, "clip_geometry", c.volume, c.width, c.join_box);
  return c;
}

MeshCmd read_mesh_fields(ObjectReader& body, std::string name, const std::string& path) {
  MeshCmd c;
  c.name = std::move(name);
  const bool ok = !c.name.empty() && c.name.size() <= 64 && std::all_of(c.name.begin(), c.name.end(), [](char ch) {
    return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '_' || ch == '-';
  });
  if (!ok) refuse(path == "mesh" ? "mesh.name" : path, "a mesh's name must match [A-Za-z0-9_-]{1,64}");
  c.enabled = read_enabled(body, path);
  if (body.has("color")) c.color = read_color(body, path);
  if (body.has("opacity")) c.opacity = body.number("opacity", 0.0, 1.0, false);
  if (c.opacity && !(*c.opacity > 0.0)) refuse(path + ".opacity", "must be in (0, 1]");
  return c;
}

MeshCmd read_mesh_cmd(ObjectReader& body) {
  if (!body.has("name")) refuse("mesh.name", "missing");
  std::string name = body.string("name");
  return read_mesh_fields(body, std::move(name), "mesh");
}

TimeGeometryCmd read_time_geometry_cmd(ObjectReader& body) {
  TimeGeometryCmd c;
  c.enabled = read_enabled(body, "time_geometry");
  if (body.has("show")) {
    const std::string sh = body.string("show");
    if (sh == "volume")
      c.show_volume = true;
    else if (sh != "surfaces")
      refuse("time_geometry.show", "must be \"surfaces\" or \"volume\"");
  }
  if (body.has("surfaces")) {
    if (c.show_volume) refuse("time_geometry.surfaces", "only with show \"surfaces\"");
    const json& arr = body.get("surfaces");
    if (!arr.is_array()) refuse("time_geometry.surfaces", "not an array");
    if (arr.size() > static_cast<std::size_t>(kMaxTimeGeometrySurfaces)) {
      refuse("time_geometry.surfaces",
             std::to_string(arr.size()) + " surfaces, at most " + std::to_string(kMaxTimeGeometrySurfaces),
             code::kTooLarge);
    }
    std::vector<bool> seen(kMaxTimeGeometrySurfaces, false);
    for (std::size_t i = 0; i < arr.size(); ++i) {
      const std::string pi = "time_geometry.surfaces[" + std::to_string(i) + "]";
      if (!arr[i].is_number_integer()) refuse(pi, "not an integer");
      const auto k = arr[i].get<std::int64_t>();
      if (k < 0 || k >= kMaxTimeGeometrySurfaces) refuse(pi, "not in [0, 1024]");
      if (seen[static_cast<std::size_t>(k)]) refuse(pi, "repeats surface " + std::to_string(k));
      seen[static_cast<std::size_t>(k)] = true;
      c.surfaces.push_back(static_cast<int>(k));
    }
  }
  const bool volume_field = body.has("volume") || body.has("width") || body.has("join");
  if (volume_field && !c.show_volume) refuse("time_geometry", "volume, width and join need show \"volume\"");
  read_time_volume(body, "time_geometry", c.volume, c.width, c.join_box);
  if (body.has("color")) c.color = read_color(body, "time_geometry");
  if (body.has("opacity")) {
    c.opacity = body.number("opacity", 0.0, 1.0, false);
    if (!(c.opacity > 0.0)) refuse("time_geometry.opacity", "must be above 0 (enabled: false removes it)");
  }
  return c;
}

AnimationCmd read_animation_cmd(ObjectReader& body) {
  AnimationCmd c;
  if (!body.has("mode")) refuse("animation.mode", "missing");
  const std::string m = body.string("mode");
  if (m == "off")
    c.mode = AnimationMode::kOff;
  else if (m == "lut")
    c.mode = AnimationMode::kLut;
  else if (m == "clip")
    c.mode = AnimationMode::kClip;
  else if (m == "arrows")
    c.mode = AnimationMode::kArrows;
  else if (m == "surfaces")
    c.mode = AnimationMode::kSurfaces;
  else
    refuse("animation.mode", "must be \"lut\", \"clip\", \"arrows\", \"surfaces\" or \"off\"");
  if (body.has("frame")) c.frame = static_cast<int>(body.integer("frame", 0, 1000000));
  if (body.has("period")) {
    // Only the arrows use it: on another mode it would be dropped when the message is written again.
    if (c.mode != AnimationMode::kArrows) refuse("animation.period", "only for mode \"arrows\"");
    c.period = static_cast<int>(body.integer("period", 2, 1000));
  }
  if (body.has("style")) {
    const std::string st = body.string("style");
    if (st == "colour" || st == "color")
      c.opacity_style = false;
    else if (st == "opacity")
      c.opacity_style = true;
    else
      refuse("animation.style", "must be \"colour\" or \"opacity\"");
  }
  return c;
}

namespace {

// The index of alternative T in RequestBody.
template <class T, std::size_t I = 0>
constexpr std::size_t body_index() {
  if constexpr (std::is_same_v<std::variant_alternative_t<I, RequestBody>, T>) {
    return I;
  } else {
    return body_index<T, I + 1>();
  }
}

struct RequestType {
  const char* name;   // on the wire, "camera"
  std::size_t index;  // of the reader's result in RequestBody
  RequestReader read;
};

template <auto Read>
RequestBody read_body(ObjectReader& body) {
  return Read(body);
}

template <auto Read>
constexpr RequestType request(const char* name) {
  return {name, body_index<decltype(Read(std::declval<ObjectReader&>()))>(), read_body<Read>};
}

// Every request type, in RequestBody's order, so that request_type finds a body's name by
// its alternative.
constexpr RequestType kRequestTypes[] = {
    request<read_hello>("hello"),
    request<read_camera_cmd>("camera"),
    request<read_render_cmd>("render"),
    request<read_empty<SceneInfoCmd>>("scene_info"),
    request<read_transfer_function_cmd>("transfer_function"),
    request<read_lut_shift_cmd>("lut_shift"),
    request<read_clip_plane_cmd>("clip_plane"),
    request<read_vector_plane_cmd>("vector_plane"),
    request<read_voi_cmd>("voi"),
    request<read_fusion_cmd>("fusion"),
    request<read_surface_cmd>("surface"),
    request<read_clip_geometry_cmd>("clip_geometry"),
    request<read_animation_cmd>("animation"),
    request<read_empty<StatsCmd>>("stats"),
    request<read_empty<ByeCmd>>("bye"),
    request<read_empty<SceneListCmd>>("scene_list"),
    request<read_load_scene_cmd>("load_scene"),
    request<read_time_geometry_cmd>("time_geometry"),
    request<read_mesh_cmd>("mesh"),
};
static_assert(std::size(kRequestTypes) == std::variant_size_v<RequestBody>, "a request type without a reader");
static_assert(
    [] {
      for (std::size_t i = 0; i < std::size(kRequestTypes); ++i) {
        if (kRequestTypes[i].index != i) return false;
      }
      return true;
    }(),
    "kRequestTypes is not in RequestBody's order");

}  // namespace

RequestReader find_request_reader(std::string_view type) {
  for (const RequestType& t : kRequestTypes) {
    if (t.name == type) return t.read;
  }
  return nullptr;
}

}  // namespace vlic::protocol::internal

namespace vlic::protocol {

const char* request_type(const RequestBody& b) {
  return std::visit(
      [](const auto& m) { return internal::kRequestTypes[internal::body_index<std::decay_t<decltype(m)>>()].name; }, b);
}

}  // namespace vlic::protocol
