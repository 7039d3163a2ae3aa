#include "fields.h"

namespace vlic::protocol {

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
  switch (m) {
    case AnimationMode::kOff:
      return "off";
    case AnimationMode::kLut:
      return "lut";
    case AnimationMode::kClip:
      return "clip";
    case AnimationMode::kArrows:
      return "arrows";
    case AnimationMode::kSurfaces:
      return "surfaces";
  }
  return "off";
}

}  // namespace vlic::protocol

namespace vlic::protocol::internal {

ImageFormat parse_format(const std::string& s, const std::string& path) {
  if (s == "png") return ImageFormat::kPng;
  if (s == "jpeg" || s == "jpg") return ImageFormat::kJpeg;
  refuse(path, "must be \"png\" or \"jpeg\"");
}

TransferFunctionCmd read_transfer_function(ObjectReader& body, const std::string& name) {
  TransferFunctionCmd c;
  if (body.has("preset")) {
    c.preset = body.string("preset");
    if (*c.preset != "opaque" && *c.preset != "semi-transparent") {
      refuse(name + ".preset", "must be \"opaque\" or \"semi-transparent\"");
    }
    if (body.has("color") || body.has("alpha")) {
      refuse(name, "give either a preset or the color and alpha points, not both");
    }
  } else {
    if (!body.has("color") || !body.has("alpha")) refuse(name, "needs a preset, or both color and alpha points");
    c.color = read_points<ColorPoint>(body.get("color"), name + ".color", 4, body.limits(), [](const double* v) {
      return ColorPoint{v[0], {v[1], v[2], v[3]}};
    });
    c.alpha = read_points<AlphaPoint>(body.get("alpha"), name + ".alpha", 2, body.limits(), [](const double* v) {
      return AlphaPoint{v[0], v[1]};
    });
  }
  return c;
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

json vec_json(const Vec3& v) {
  return json::array({v[0], v[1], v[2]});
}

}  // namespace vlic::protocol::internal
