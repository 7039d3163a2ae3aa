#include "vlic/protocol/codec.h"

#include "fields.h"
#include "json_reader.h"
#include "request_readers.h"

#include <type_traits>
#include <variant>

namespace vlic::protocol {

using namespace internal;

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
          if (!b.mesh.empty()) {
            j["mesh"] = b.mesh;
          } else {
            j["volume"] = b.volume;
            j["width"] = b.width;
            if (b.join_box) j["join"] = "box";
          }
        } else if constexpr (std::is_same_v<T, MeshCmd>) {
          j["name"] = b.name;
          j["enabled"] = b.enabled;
          if (b.color) j["color"] = vec_json(*b.color);
          if (b.opacity) j["opacity"] = *b.opacity;
        } else if constexpr (std::is_same_v<T, TimeGeometryCmd>) {
          j["enabled"] = b.enabled;
          j["show"] = b.show_volume ? "volume" : "surfaces";
          if (b.show_volume) {
            j["volume"] = b.volume;
            j["width"] = b.width;
            if (b.join_box) j["join"] = "box";
          } else if (!b.surfaces.empty()) {
            j["surfaces"] = b.surfaces;
          }
          if (b.color) j["color"] = vec_json(*b.color);
          j["opacity"] = b.opacity;
        } else if constexpr (std::is_same_v<T, AnimationCmd>) {
          j["mode"] = to_string(b.mode);
          j["frame"] = b.frame;
          j["style"] = b.opacity_style ? "opacity" : "colour";
          if (b.mode == AnimationMode::kArrows) j["period"] = b.period;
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

}  // namespace vlic::protocol
