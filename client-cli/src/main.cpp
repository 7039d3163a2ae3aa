// vlic: the thin command-line client. Exit codes: 0 ok, 1 usage or local error,
// 3 connection failed, 4 the server refused the request, 5 protocol violation.
#include "bench.h"
#include "ws_client.h"

#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

using namespace vlic;

namespace {

constexpr int kExitLocal = 1;
constexpr int kExitConnect = 3;
constexpr int kExitRefused = 4;
constexpr int kExitProtocol = 5;

protocol::Vec3 parse_vec3(const std::string& s, const char* what) {
  protocol::Vec3 v{};
  char c1 = 0, c2 = 0;
  std::istringstream is(s);
  if (!(is >> v[0] >> c1 >> v[1] >> c2 >> v[2]) || c1 != ',' || c2 != ',' || !is.eof()) {
    throw std::invalid_argument(std::string(what) + " must be X,Y,Z (got \"" + s + "\")");
  }
  return v;
}

std::string read_token(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::invalid_argument("cannot read token file " + file);
  std::string t;
  in >> t;
  if (t.empty()) throw std::invalid_argument("token file " + file + " is empty");
  return t;
}

struct FrameArgs {
  std::string url = "ws://127.0.0.1:8765/ws";
  std::string token_file;
  std::string eye, target, up;
  double fov = 30.0;
  bool fov_given = false;
  std::string size = "640x400";
  std::string format = "png";
  int quality = 90;
  std::string out;  // default frame.png or frame.jpg by format
  int timeout_s = 60;
  std::string projection;   // perspective | orthographic
  double ortho_height = 0;  // > 0 when given
  std::string method;       // slicing | raycast
  double spacing = 0;       // > 0 when given
  std::string preset;       // opaque | semi-transparent
  std::string tf_file;      // a transfer_function message body (JSON) to send as is
  int lut_shift = 0;
  bool lut_shift_given = false;
  std::vector<std::string> clips;   // NX,NY,NZ,OFFSET each
  std::string clip_geometry;        // METHOD[,KEEP[,VOLUME[,WIDTH]]]
  std::string animation;            // MODE[,FRAME[,STYLE|PERIOD]]
  std::string time_geometry;        // surfaces|volume|off[,OPACITY[,...]]
  std::string time_color;           // R,G,B of the time geometry (default: each surface's hue)
  std::string arrows;               // PX,PY,PZ,NX,NY,NZ[,STRIDE[,MIN,MAX]]: an arrow plot
  std::string voi;                  // FIELD,MIN,MAX: the render-time volume of interest
  std::string fusion;               // FIELD[,PRESET|FILE]: fusion of a scalar
  std::string surface;              // R,G,B: the scene's surface in this colour
  std::vector<std::string> meshes;  // NAME[,R,G,B[,OPACITY]] or NAME,off each: a scene mesh shown or hidden
  std::string clip_mesh;            // NAME[,stencil|texture[,inside|outside]]: clip by a clip solid
  int reduction = 1;                // interactive frames at 1 / reduction of the size
  std::string scene;                // load this scene first (baking it when needed)
};

struct AnimateArgs {
  std::string mode = "lut";  // lut | clip | shift | arrows | surfaces
  int frames = 8;
  int period = 16;  // arrows: frames of one growth from the shortest to the longest
  std::string out_dir = "frames";
  std::string style = "colour";  // lut: colour | opacity
  int shift_step = 32;           // shift: table entries per frame
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream is(s);
  while (std::getline(is, part, ',')) parts.push_back(part);
  return parts;
}

// `s` read whole by `read` (std::stoi, std::stod), else invalid_argument naming `what`.
template <class Read>
auto parse_whole(const std::string& s, const char* what, const char* kind, Read read) {
  std::size_t used = 0;
  decltype(read(s, &used)) v{};
  try {
    v = read(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size() || s.empty()) {
    throw std::invalid_argument(std::string(what) + " must be " + kind + " (got \"" + s + "\")");
  }
  return v;
}

double parse_number(const std::string& s, const char* what) {
  return parse_whole(s, what, "a number", [](const std::string& x, std::size_t* n) { return std::stod(x, n); });
}

int parse_int(const std::string& s, const char* what) {
  return parse_whole(s, what, "an integer", [](const std::string& x, std::size_t* n) { return std::stoi(x, n); });
}

// "NAME[,R,G,B[,OPACITY]]" or "NAME,off": a mesh message (absent colour and opacity keep the
// session's).
protocol::MeshCmd parse_mesh(const std::string& s) {
  const auto p = split(s);
  const char* form = "--mesh must be NAME[,R,G,B[,OPACITY]] or NAME,off";
  if (p.empty() || p[0].empty() || (p.size() != 1 && p.size() != 2 && p.size() != 4 && p.size() != 5)) {
    throw std::invalid_argument(form);
  }
  protocol::MeshCmd m;
  m.name = p[0];
  if (p.size() == 2) {
    if (p[1] != "off") throw std::invalid_argument(form);
    m.enabled = false;
    return m;
  }
  if (p.size() >= 4) {
    m.color = std::array<double, 3>{};
    for (int i = 0; i < 3; ++i) (*m.color)[i] = parse_number(p[1 + i], "--mesh R,G,B");
  }
  if (p.size() == 5) m.opacity = parse_number(p[4], "--mesh OPACITY");
  return m;
}

// "NAME[,METHOD[,KEEP]]": clip by the scene's clip solid NAME, texture (default) or stencil.
protocol::ClipGeometryCmd parse_clip_mesh(const std::string& s) {
  const auto p = split(s);
  if (p.empty() || p[0].empty() || p.size() > 3) {
    throw std::invalid_argument("--clip-mesh must be NAME[,stencil|texture[,inside|outside]]");
  }
  protocol::ClipGeometryCmd c;
  c.mesh = p[0];
  if (p.size() > 1) {
    if (p[1] != "stencil" && p[1] != "texture")
      throw std::invalid_argument("--clip-mesh: METHOD is stencil or texture");
    c.method = p[1] == "stencil" ? protocol::ClipMethod::kStencil : protocol::ClipMethod::kTexture;
  }
  if (p.size() > 2) {
    if (p[2] != "inside" && p[2] != "outside") throw std::invalid_argument("--clip-mesh: KEEP is inside or outside");
    c.keep_inside = p[2] == "inside";
  }
  return c;
}

// "METHOD[,KEEP[,VOLUME[,WIDTH]]]": stencil|texture, inside|outside, first surface, surfaces spanned.
protocol::ClipGeometryCmd parse_clip_geometry(const std::string& s) {
  protocol::ClipGeometryCmd c;
  const auto p = split(s);
  if (p.empty() || p.size() > 4) throw std::invalid_argument("--clip-geometry must be METHOD[,KEEP[,VOLUME[,WIDTH]]]");
  if (p[0] == "off") {
    c.enabled = false;
    return c;
  }
  if (p[0] != "stencil" && p[0] != "texture")
    throw std::invalid_argument("--clip-geometry: METHOD is stencil, texture or off");
  c.method = p[0] == "stencil" ? protocol::ClipMethod::kStencil : protocol::ClipMethod::kTexture;
  if (p.size() > 1) {
    if (p[1] != "inside" && p[1] != "outside")
      throw std::invalid_argument("--clip-geometry: KEEP is inside or outside");
    c.keep_inside = p[1] == "inside";
  }
  if (p.size() > 2) c.volume = parse_int(p[2], "--clip-geometry VOLUME");
  if (p.size() > 3) c.width = parse_int(p[3], "--clip-geometry WIDTH");
  return c;
}

// "surfaces[,OPACITY[,K...]]" (every surface without a list), "volume,OPACITY,FIRST[,WIDTH|box]"
// or "off", with `color` "R,G,B" (none: each surface in its time's hue). The server checks
// the ranges against the scene.
protocol::TimeGeometryCmd parse_time_geometry(const std::string& s, const std::string& color) {
  protocol::TimeGeometryCmd g;
  const auto p = split(s);
  const char* form = "--time-geometry must be surfaces[,OPACITY[,K...]], volume,OPACITY,FIRST[,WIDTH|box] or off";
  if (p.empty()) throw std::invalid_argument(form);
  if (p[0] == "off") {
    if (p.size() != 1) throw std::invalid_argument(form);
    if (!color.empty()) throw std::invalid_argument("--time-color has nothing to colour with --time-geometry off");
    g.enabled = false;
    return g;
  }
  if (p[0] != "surfaces" && p[0] != "volume") throw std::invalid_argument(form);
  g.show_volume = p[0] == "volume";
  if (p.size() > 1) g.opacity = parse_number(p[1], "--time-geometry OPACITY");
  if (g.show_volume) {
    if (p.size() < 3 || p.size() > 4) throw std::invalid_argument(form);
    g.volume = parse_int(p[2], "--time-geometry FIRST");
    if (p.size() > 3 && p[3] == "box") {
      g.join_box = true;
    } else if (p.size() > 3) {
      g.width = parse_int(p[3], "--time-geometry WIDTH");
    }
  } else {
    for (std::size_t i = 2; i < p.size(); ++i) g.surfaces.push_back(parse_int(p[i], "--time-geometry K"));
  }
  if (!color.empty()) {
    const auto c = split(color);
    if (c.size() != 3) throw std::invalid_argument("--time-color must be R,G,B (got \"" + color + "\")");
    std::array<double, 3> rgb{};
    for (int i = 0; i < 3; ++i) rgb[i] = parse_number(c[i], "--time-color R,G,B");
    g.color = rgb;
  }
  return g;
}

// "PX,PY,PZ,NX,NY,NZ[,STRIDE[,MIN,MAX]]": a point on the plane and its normal (world),
// an arrow every STRIDE-th voxel, lengths in voxels. The server checks the ranges.
protocol::VectorPlaneCmd parse_arrows(const std::string& s) {
  const auto p = split(s);
  if (p.size() != 6 && p.size() != 7 && p.size() != 9) {
    throw std::invalid_argument("--arrows must be PX,PY,PZ,NX,NY,NZ[,STRIDE[,MIN,MAX]] (got \"" + s + "\")");
  }
  protocol::VectorPlaneCmd v;
  for (int i = 0; i < 3; ++i) {
    v.point[i] = parse_number(p[i], "--arrows PX,PY,PZ");
    v.normal[i] = parse_number(p[3 + i], "--arrows NX,NY,NZ");
  }
  if (p.size() > 6) v.stride = parse_int(p[6], "--arrows STRIDE");
  if (p.size() > 7) {
    v.min_length = parse_number(p[7], "--arrows MIN");
    v.max_length = parse_number(p[8], "--arrows MAX");
  }
  return v;
}

// "MODE[,FRAME[,STYLE|PERIOD]]": lut|clip|arrows|off, frame number, then colour|opacity
// (lut) or the frames of one growth (arrows; the server checks [2, 1000]).
protocol::AnimationCmd parse_animation(const std::string& s) {
  protocol::AnimationCmd a;
  const auto p = split(s);
  if (p.empty() || p.size() > 3) throw std::invalid_argument("--animation must be MODE[,FRAME[,STYLE|PERIOD]]");
  if (p[0] == "lut")
    a.mode = protocol::AnimationMode::kLut;
  else if (p[0] == "clip")
    a.mode = protocol::AnimationMode::kClip;
  else if (p[0] == "arrows")
    a.mode = protocol::AnimationMode::kArrows;
  else if (p[0] == "surfaces")
    a.mode = protocol::AnimationMode::kSurfaces;
  else if (p[0] == "off")
    a.mode = protocol::AnimationMode::kOff;
  else
    throw std::invalid_argument("--animation: MODE is lut, clip, arrows, surfaces or off");
  if (p.size() > 1) a.frame = parse_int(p[1], "--animation FRAME");
  if (p.size() > 2 && a.mode == protocol::AnimationMode::kArrows) {
    a.period = parse_int(p[2], "--animation PERIOD");
  } else if (p.size() > 2) {
    if (p[2] != "colour" && p[2] != "color" && p[2] != "opacity")
      throw std::invalid_argument("--animation: STYLE is colour or opacity (PERIOD only for arrows)");
    a.opacity_style = p[2] == "opacity";
  }
  return a;
}

// "NX,NY,NZ,D": a clip plane keeping dot(n, x) >= d.
protocol::ClipPlaneDesc parse_clip(const std::string& s) {
  protocol::ClipPlaneDesc p;
  char c[3] = {};
  std::istringstream is(s);
  if (!(is >> p.normal[0] >> c[0] >> p.normal[1] >> c[1] >> p.normal[2] >> c[2] >> p.offset) || c[0] != ',' ||
      c[1] != ',' || c[2] != ',' || !is.eof()) {
    throw std::invalid_argument("--clip must be NX,NY,NZ,OFFSET (got \"" + s + "\")");
  }
  return p;
}

// A transfer_function message body from a file, checked with the protocol's own rules.
protocol::TransferFunctionCmd read_transfer_function(std::string body, const std::string& file) {
  const auto first = body.find_first_not_of(" \t\r\n");
  const auto last = body.find_last_not_of(" \t\r\n");
  if (first == std::string::npos || body[first] != '{' || body[last] != '}') {
    throw std::invalid_argument(file + ": not a JSON object");
  }
  const std::string inner = body.substr(first + 1, last - first - 1);
  const bool empty = inner.find_first_not_of(" \t\r\n") == std::string::npos;
  const std::string msg = std::string(R"({"v":1,"id":0,"type":"transfer_function")") + (empty ? "" : ",") + inner + "}";
  auto d = protocol::decode_request(msg);
  if (auto* e = std::get_if<protocol::DecodeError>(&d)) throw std::invalid_argument(file + ": " + e->message);
  const auto* tf = std::get_if<protocol::TransferFunctionCmd>(&std::get<protocol::Request>(d).body);
  if (!tf) throw std::invalid_argument(file + ": must hold only transfer-function fields (preset, or color and alpha)");
  return *tf;
}

// The transfer_function message body in `file`, as read_transfer_function checks it.
protocol::TransferFunctionCmd read_transfer_function_file(const std::string& file, const std::string& what) {
  std::ifstream in(file);
  if (!in) throw std::invalid_argument(what + ": cannot read " + file);
  std::stringstream ss;
  ss << in.rdbuf();
  return read_transfer_function(ss.str(), file);
}

// "FIELD,MIN,MAX": the render-time volume of interest over one of the scene's scalars
// (vlic info lists them), in its units.
protocol::VoiCmd parse_voi(const std::string& s) {
  const auto p = split(s);
  if (p.size() != 3 || p[0].empty()) throw std::invalid_argument("--voi must be FIELD,MIN,MAX (got \"" + s + "\")");
  protocol::VoiCmd v;
  v.field = p[0];
  v.min = parse_number(p[1], "--voi MIN");
  v.max = parse_number(p[2], "--voi MAX");
  return v;
}

// "FIELD[,PRESET|FILE]": fusion of one of the scene's scalars through a preset (opaque,
// semi-transparent; the default) or the table of a file as --tf reads it.
protocol::FusionCmd parse_fusion(const std::string& s) {
  const auto comma = s.find(',');
  protocol::FusionCmd f;
  f.field = s.substr(0, comma);
  if (f.field.empty()) throw std::invalid_argument("--fusion must be FIELD[,PRESET|FILE] (got \"" + s + "\")");
  const std::string table = comma == std::string::npos ? "semi-transparent" : s.substr(comma + 1);
  if (table == "opaque" || table == "semi-transparent") {
    f.transfer_function.preset = table;
    return f;
  }
  if (!std::ifstream(table))
    throw std::invalid_argument("--fusion: " + table + " is neither a preset nor a readable file");
  f.transfer_function = read_transfer_function_file(table, "--fusion");
  return f;
}

// Switches the session to `name` (load_scene), with a progress bar on a terminal while
// the server bakes it (plain lines otherwise). Returns the scene's scene_info.
protocol::SceneInfo load_scene(cli::WsClient& c, std::int64_t id, const std::string& name) {
  const bool tty = isatty(fileno(stderr)) != 0;
  std::string stage;
  int last = -100;
  bool drawn = false;
  const protocol::Reply r = c.call({id, protocol::LoadSceneCmd{name}}, [&](const protocol::Progress& p) {
    const int pct = static_cast<int>(p.fraction * 100.0);
    if (p.stage != stage) {
      stage = p.stage;
      last = -100;
    }
    if (tty) {
      const int filled = static_cast<int>(p.fraction * 30);
      std::fprintf(stderr, "\rvlic: baking %s: %-10s [%s%s] %3d%%", name.c_str(), stage.c_str(),
                   std::string(filled, '#').c_str(), std::string(30 - filled, '.').c_str(), pct);
      drawn = true;
    } else if (pct / 25 != last / 25) {
      std::fprintf(stderr, "vlic: baking %s: %s %d%%\n", name.c_str(), stage.c_str(), pct);
    }
    last = pct;
  });
  if (drawn) std::fputc('\n', stderr);
  const auto* si = std::get_if<protocol::SceneInfo>(&r.body);
  if (!si) throw cli::ProtocolViolation("load_scene: expected scene_info");
  return *si;
}

// The server's scenes; `--json` prints the scene_list reply.
int cmd_scenes(const FrameArgs& a, bool as_json) {
  const std::string token = read_token(a.token_file);
  cli::WsClient c(cli::parse_url(a.url), std::chrono::seconds(a.timeout_s));
  c.call({1, protocol::Hello{token, "vlic-cli"}});
  const protocol::Reply r = c.call({2, protocol::SceneListCmd{}});
  c.call({3, protocol::ByeCmd{}});
  const auto* l = std::get_if<protocol::SceneList>(&r.body);
  if (!l) throw cli::ProtocolViolation("scene_list: expected scene_list");
  if (as_json) {
    std::printf("%s\n", protocol::encode_reply(r).c_str());
    return 0;
  }
  for (const auto& e : l->scenes) {
    std::printf("%-24s %s%s\n", e.name.c_str(),
                e.loaded  ? "loaded"
                : e.baked ? "baked"
                          : "not baked",
                e.name == l->current ? "  (this session)" : "");
  }
  return 0;
}

using cli::Session;

// A connected session with the view of `a` applied; `rc` receives the render request.
Session open_session(const FrameArgs& a) {
  protocol::CameraCmd cam;
  bool camera = false;
  if (!a.eye.empty()) cam.eye = parse_vec3(a.eye, "--eye"), camera = true;
  if (!a.target.empty()) cam.target = parse_vec3(a.target, "--target"), camera = true;
  if (!a.up.empty()) cam.up = parse_vec3(a.up, "--up"), camera = true;
  if (a.fov_given) cam.fov_deg = a.fov, camera = true;
  if (!a.projection.empty()) {
    if (a.projection != "perspective" && a.projection != "orthographic") {
      throw std::invalid_argument("--projection must be perspective or orthographic");
    }
    cam.orthographic = a.projection == "orthographic", camera = true;
  }
  if (a.ortho_height > 0) cam.ortho_height = a.ortho_height, camera = true;
  protocol::RenderCmd rc;
  if (!a.method.empty()) {
    if (a.method != "slicing" && a.method != "raycast")
      throw std::invalid_argument("--method must be slicing or raycast");
    rc.method = a.method == "slicing" ? protocol::RenderMethod::kSlicing : protocol::RenderMethod::kRayCasting;
  }
  if (a.spacing > 0) rc.spacing = a.spacing;
  char x = 0;
  std::istringstream is(a.size);
  if (!(is >> rc.width >> x >> rc.height) || x != 'x' || !is.eof()) {
    throw std::invalid_argument("--size must be WIDTHxHEIGHT (got \"" + a.size + "\")");
  }
  if (a.format == "png")
    rc.format = protocol::ImageFormat::kPng;
  else if (a.format == "jpeg" || a.format == "jpg")
    rc.format = protocol::ImageFormat::kJpeg;
  else
    throw std::invalid_argument("--format must be png or jpeg");
  rc.quality = a.quality;
  if (a.reduction < 1 || a.reduction > 8) throw std::invalid_argument("--reduction must be in [1, 8]");
  rc.reduction = a.reduction;
  const std::string token = read_token(a.token_file);
  if (!a.clip_geometry.empty() && !a.clip_mesh.empty()) {
    throw std::invalid_argument("--clip-geometry and --clip-mesh both set the one clip_geometry: give one");
  }
  const std::optional<protocol::ClipGeometryCmd> clip_geometry =
      !a.clip_mesh.empty()      ? std::optional(parse_clip_mesh(a.clip_mesh))
      : a.clip_geometry.empty() ? std::nullopt
                                : std::optional(parse_clip_geometry(a.clip_geometry));
  std::vector<protocol::MeshCmd> meshes;
  for (const auto& m : a.meshes) meshes.push_back(parse_mesh(m));
  const std::optional<protocol::AnimationCmd> animation =
      a.animation.empty() ? std::nullopt : std::optional(parse_animation(a.animation));
  const std::optional<protocol::VectorPlaneCmd> arrows =
      a.arrows.empty() ? std::nullopt : std::optional(parse_arrows(a.arrows));
  if (a.time_geometry.empty() && !a.time_color.empty()) {
    throw std::invalid_argument("--time-color needs --time-geometry");
  }
  std::optional<protocol::TimeGeometryCmd> time_geometry;
  if (!a.time_geometry.empty()) time_geometry = parse_time_geometry(a.time_geometry, a.time_color);
  const std::optional<protocol::VoiCmd> voi = a.voi.empty() ? std::nullopt : std::optional(parse_voi(a.voi));
  const std::optional<protocol::FusionCmd> fusion =
      a.fusion.empty() ? std::nullopt : std::optional(parse_fusion(a.fusion));
  std::optional<protocol::SurfaceCmd> surface;
  if (!a.surface.empty()) {
    const auto p = split(a.surface);
    if (p.size() != 3) throw std::invalid_argument("--surface must be R,G,B (got \"" + a.surface + "\")");
    surface.emplace();
    for (int i = 0; i < 3; ++i) surface->color[i] = parse_number(p[i], "--surface R,G,B");
  }

  Session session;
  session.client = std::make_unique<cli::WsClient>(cli::parse_url(a.url), std::chrono::seconds(a.timeout_s));
  cli::WsClient& c = *session.client;
  std::int64_t& id = session.next_id;
  c.call({id++, protocol::Hello{token, "vlic-cli"}});
  if (!a.scene.empty()) load_scene(c, id++, a.scene);
  if (camera) c.call({id++, cam});
  if (!a.preset.empty()) c.call({id++, protocol::TransferFunctionCmd{a.preset, {}, {}}});
  // The file holds the message body; the server validates it like any message.
  if (!a.tf_file.empty()) c.call({id++, read_transfer_function_file(a.tf_file, "--tf")});
  if (a.lut_shift_given) c.call({id++, protocol::LutShiftCmd{a.lut_shift}});
  if (!a.clips.empty()) {
    protocol::ClipPlaneCmd cp;
    for (const auto& s : a.clips) cp.planes.push_back(parse_clip(s));
    c.call({id++, cp});
  }
  for (const auto& m : meshes) c.call({id++, m});  // before the clip: a translucent mesh meets a stencil there
  if (clip_geometry) c.call({id++, *clip_geometry});
  if (time_geometry) c.call({id++, *time_geometry});
  if (arrows) c.call({id++, *arrows});  // before the animation, which may animate them
  if (voi) c.call({id++, *voi});
  if (fusion) c.call({id++, *fusion});
  if (surface) c.call({id++, *surface});
  if (animation) c.call({id++, *animation});
  session.rc = rc;
  return session;
}

bool write_file(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) std::fprintf(stderr, "vlic: cannot write %s\n", path.c_str());
  return static_cast<bool>(out);
}

int cmd_frame(const FrameArgs& a) {
  Session s = open_session(a);
  const std::string out_path = !a.out.empty()                               ? a.out
                               : s.rc.format == protocol::ImageFormat::kPng ? "frame.png"
                                                                            : "frame.jpg";
  protocol::FrameHeader h;
  const auto image = s.client->render({s.next_id++, s.rc}, h);
  s.client->close();
  if (!write_file(out_path, image)) return kExitLocal;
  std::fprintf(stderr, "vlic: wrote %s (%dx%d %s, %zu bytes, render %.1f ms, encode %.1f ms)\n", out_path.c_str(),
               h.width, h.height, protocol::to_string(h.format), image.size(), h.render_ms, h.encode_ms);
  return 0;
}

// Sends the protocol messages of a JSON Lines file in order (each line one message
// without "v" and "id", which are added; blank lines and lines starting with # are
// skipped) and saves every frame as DIR/frame_0001.png, ... Every line is checked with
// the protocol's own rules before anything is sent; a refused message stops the run.
int cmd_script(const FrameArgs& a, const std::string& file, const std::string& out_dir) {
  std::ifstream in(file);
  if (!in) throw std::invalid_argument("cannot read " + file);
  std::vector<protocol::Request> reqs;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto last = line.find_last_not_of(" \t\r");
    if (line[first] != '{' || line[last] != '}') {
      throw std::invalid_argument(file + ":" + std::to_string(n) + ": not a JSON object");
    }
    const std::string inner = line.substr(first + 1, last - first - 1);
    const std::string msg = R"({"v":1,"id":)" + std::to_string(reqs.size() + 2) + "," + inner + "}";
    auto d = protocol::decode_request(msg);
    if (auto* e = std::get_if<protocol::DecodeError>(&d)) {
      throw std::invalid_argument(file + ":" + std::to_string(n) + ": " + e->code + ": " + e->message);
    }
    auto& r = std::get<protocol::Request>(d);
    if (std::holds_alternative<protocol::Hello>(r.body) || std::holds_alternative<protocol::ByeCmd>(r.body)) {
      throw std::invalid_argument(file + ":" + std::to_string(n) + ": hello and bye are the client's own");
    }
    reqs.push_back(std::move(r));
  }
  std::filesystem::create_directories(out_dir);
  const std::string token = read_token(a.token_file);
  cli::WsClient c(cli::parse_url(a.url), std::chrono::seconds(a.timeout_s));
  c.call({1, protocol::Hello{token, "vlic-cli script"}});
  int frames = 0;
  for (const auto& r : reqs) {
    if (const auto* rc = std::get_if<protocol::RenderCmd>(&r.body)) {
      protocol::FrameHeader h;
      const auto image = c.render(r, h);
      char name[32];
      std::snprintf(name, sizeof name, "frame_%04d.%s", ++frames,
                    rc->format == protocol::ImageFormat::kPng ? "png" : "jpg");
      if (!write_file((std::filesystem::path(out_dir) / name).string(), image)) return kExitLocal;
      std::fprintf(stderr, "vlic: %s (%dx%d, render %.1f ms)\n", name, h.width, h.height, h.render_ms);
    } else {
      c.call(r);
    }
  }
  c.call({static_cast<std::int64_t>(reqs.size() + 2), protocol::ByeCmd{}});
  std::fprintf(stderr, "vlic: %zu messages, %d frames in %s\n", reqs.size(), frames, out_dir.c_str());
  return 0;
}

// A histogram of 256 bins in one line: 32 columns of 8 bins each, their sums on a log
// scale (" .:-=+*#%@": empty to the fullest column), then the fullest bin.
std::string histogram_line(const std::vector<std::uint64_t>& bins) {
  if (bins.empty()) return "(no histogram)";
  constexpr std::string_view kRamp = " .:-=+*#%@";
  const std::size_t per = (bins.size() + 31) / 32;
  std::vector<std::uint64_t> cols;
  for (std::size_t i = 0; i < bins.size(); i += per) {
    std::uint64_t sum = 0;
    for (std::size_t j = i; j < std::min(bins.size(), i + per); ++j) sum += bins[j];
    cols.push_back(sum);
  }
  const std::uint64_t top = *std::max_element(cols.begin(), cols.end());
  std::string line = "|";
  for (const std::uint64_t c : cols) {
    const double t = top > 0 && c > 0 ? std::log1p(double(c)) / std::log1p(double(top)) : 0.0;
    line += kRamp[c == 0 ? 0 : std::max<std::size_t>(1, std::min(kRamp.size() - 1, std::size_t(t * 9.0 + 0.5)))];
  }
  const auto peak = std::max_element(bins.begin(), bins.end());
  return line + "| bins 0.." + std::to_string(bins.size() - 1) + ", log scale; fullest bin " +
         std::to_string(peak - bins.begin()) + " (" + std::to_string(*peak) + " voxels)";
}

// The scene and the server's figures; `--json` prints one JSON object for scripts.
int cmd_info(const FrameArgs& a, bool as_json) {
  const std::string token = read_token(a.token_file);
  cli::WsClient c(cli::parse_url(a.url), std::chrono::seconds(a.timeout_s));
  const protocol::Reply w = c.call({1, protocol::Hello{token, "vlic-cli"}});
  if (!a.scene.empty()) (void)load_scene(c, 5, a.scene);
  const protocol::Reply si = c.call({2, protocol::SceneInfoCmd{}});
  const protocol::Reply st = c.call({3, protocol::StatsCmd{}});
  const protocol::Reply bye = c.call({4, protocol::ByeCmd{}});
  (void)bye;
  const auto* info = std::get_if<protocol::SceneInfo>(&si.body);
  const auto* stats = std::get_if<protocol::Stats>(&st.body);
  const auto* welcome = std::get_if<protocol::Welcome>(&w.body);
  if (!info || !stats || !welcome) throw cli::ProtocolViolation("unexpected reply to hello, scene_info or stats");
  if (as_json) {
    // The server's own replies, one object: {"welcome": ..., "scene_info": ..., "stats": ...}.
    std::printf("{\"welcome\":%s,\"scene_info\":%s,\"stats\":%s}\n", protocol::encode_reply(w).c_str(),
                protocol::encode_reply(si).c_str(), protocol::encode_reply(st).c_str());
    return 0;
  }
  std::uint64_t voxels = 0;
  for (const auto n : info->histogram) voxels += n;
  std::printf("server   %s, protocol %d\n", welcome->server.c_str(), welcome->protocol);
  std::printf("scene    %s: %d x %d x %d voxels, origin (%g, %g, %g), spacing (%g, %g, %g)\n", info->name.c_str(),
              info->dims[0], info->dims[1], info->dims[2], info->origin[0], info->origin[1], info->origin[2],
              info->spacing[0], info->spacing[1], info->spacing[2]);
  std::string fields;
  for (const auto& f : info->fields) fields += (fields.empty() ? "" : ", ") + f;
  std::printf("fields   %s\n", fields.c_str());
  std::printf("lic      %s\n", histogram_line(info->histogram).c_str());
  for (const auto& sc : info->scalars) {
    std::printf("scalar   %s over [%g, %g] (a field of voi and fusion)\n", sc.name.c_str(), sc.min, sc.max);
    if (!sc.histogram.empty()) std::printf("         %s\n", histogram_line(sc.histogram).c_str());
  }
  if (info->scalars.empty() && info->scalar) {  // a server of one scalar
    std::printf("scalar   %s over [%g, %g] (the field of voi and fusion)\n", info->scalar->name.c_str(),
                info->scalar->min, info->scalar->max);
  }
  for (const auto& m : info->meshes) {
    std::printf("mesh     %s: %lld triangles, %s%s%s, box (%g, %g, %g) to (%g, %g, %g)\n", m.name.c_str(),
                static_cast<long long>(m.triangles), m.closed ? "closed" : "open", m.clip ? ", a clip solid" : "",
                m.show ? ", shown" : ", hidden", m.lo[0], m.lo[1], m.lo[2], m.hi[0], m.hi[1], m.hi[2]);
  }
  if (!info->host_memory.empty()) {
    std::uint64_t total = 0;
    std::string parts;
    char part[96];
    for (const auto& p : info->host_memory) {
      total += p.bytes;
      std::snprintf(part, sizeof part, "%s%s %.1f", parts.empty() ? "" : ", ", p.part.c_str(),
                    static_cast<double>(p.bytes) / (1 << 20));
      parts += part;
    }
    const double grid = static_cast<double>(info->dims[0]) * info->dims[1] * info->dims[2];
    std::printf("memory   %.1f MiB on the server's host, %.1f bytes a voxel (MiB: %s)\n",
                static_cast<double>(total) / (1 << 20), grid > 0 ? static_cast<double>(total) / grid : 0.0,
                parts.c_str());
  }
  std::printf("time     %d time volumes%s\n", info->time_volumes,
              info->time_volumes ? " (animation: vlic animate --mode lut|clip|surfaces)" : "");
  std::printf("voxels   %llu in the histogram, %llu outside the volume of interest\n",
              static_cast<unsigned long long>(voxels),
              static_cast<unsigned long long>(info->histogram.empty() ? 0 : info->histogram[0]));
  std::printf("server   %llu frames sent, %llu sessions open, mean render %.1f ms\n",
              static_cast<unsigned long long>(stats->server_frames),
              static_cast<unsigned long long>(stats->sessions_open), stats->server_render_ms_mean);
  return 0;
}

// Frames 0..N-1 of an animation into DIR/frame_0000.png ...: "lut" and "clip" send the
// animation message per frame (scenes with time surfaces); "shift" rotates the table by
// `shift_step` entries per frame (any scene); "arrows" grows the arrow plot of --arrows
// over `period` frames (any scene; the server scales the one mesh it built); "surfaces"
// shows time surface k at frame k (with --time-geometry's settings, if given).
int cmd_animate(const FrameArgs& a, const AnimateArgs& an) {
  if (an.mode != "lut" && an.mode != "clip" && an.mode != "shift" && an.mode != "arrows" && an.mode != "surfaces") {
    throw std::invalid_argument("--mode must be lut, clip, shift, arrows or surfaces");
  }
  if (an.mode == "arrows" && a.arrows.empty())
    throw std::invalid_argument("--mode arrows needs an arrow plot (--arrows)");
  if (an.period < 2 || an.period > 1000) throw std::invalid_argument("--period must be in [2, 1000]");
  if (an.frames < 1 || an.frames > 100000) throw std::invalid_argument("--frames must be in [1, 100000]");
  if (an.style != "colour" && an.style != "color" && an.style != "opacity") {
    throw std::invalid_argument("--style must be colour or opacity");
  }
  std::filesystem::create_directories(an.out_dir);
  Session s = open_session(a);
  const char* ext = s.rc.format == protocol::ImageFormat::kPng ? "png" : "jpg";
  const bool tty = isatty(fileno(stderr)) != 0;
  double render_ms = 0.0;
  std::size_t bytes = 0;
  for (int k = 0; k < an.frames; ++k) {
    if (an.mode == "shift") {
      // The table's entries 1..255 rotate with period 255: the shift stays small for any run.
      const auto shift = static_cast<int>((static_cast<std::int64_t>(k) * an.shift_step) % 255);
      s.client->call({s.next_id++, protocol::LutShiftCmd{shift}});
    } else {
      protocol::AnimationCmd cmd;
      cmd.mode = an.mode == "lut"        ? protocol::AnimationMode::kLut
                 : an.mode == "clip"     ? protocol::AnimationMode::kClip
                 : an.mode == "surfaces" ? protocol::AnimationMode::kSurfaces
                                         : protocol::AnimationMode::kArrows;
      cmd.frame = k;
      cmd.opacity_style = an.style == "opacity";
      cmd.period = an.period;
      s.client->call({s.next_id++, cmd});
    }
    protocol::FrameHeader h;
    const auto image = s.client->render({s.next_id++, s.rc}, h);
    char name[32];
    std::snprintf(name, sizeof name, "frame_%04d.%s", k, ext);
    if (!write_file((std::filesystem::path(an.out_dir) / name).string(), image)) return kExitLocal;
    render_ms += h.render_ms;
    bytes += image.size();
    if (tty) std::fprintf(stderr, "\rvlic: frame %d/%d", k + 1, an.frames);
  }
  s.client->close();
  std::fprintf(stderr, "%svlic: wrote %d frames to %s (mean render %.1f ms, %zu bytes)\n", tty ? "\n" : "", an.frames,
               an.out_dir.c_str(), render_ms / an.frames, bytes);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic: thin client of the vlic render server"};
  app.require_subcommand(1);
  FrameArgs fa;
  AnimateArgs aa;
  auto* frame = app.add_subcommand("frame", "fetch one frame");
  auto* animate = app.add_subcommand("animate", "fetch the frames of an animation into a directory");
  auto* info = app.add_subcommand("info", "print the scene and the server's figures");
  auto* script = app.add_subcommand("script", "send the messages of a JSON Lines file, save every frame");
  auto* scenes = app.add_subcommand("scenes", "list the server's scenes (load one with --scene NAME)");
  bool scenes_json = false;
  scenes->add_option("--url", fa.url, "server WebSocket URL")->capture_default_str();
  scenes->add_option("--token-file", fa.token_file, "file holding the access token")->required();
  scenes->add_option("--timeout", fa.timeout_s, "seconds to wait for each step")->capture_default_str();
  scenes->add_flag("--json", scenes_json, "print the server's scene_list reply");
  auto* bench = app.add_subcommand("bench", "measure frame latency and rate over one or more connections");
  cli::BenchOptions bo;
  cli::add_bench_options(*bench, bo);
  std::string script_file, script_out = "frames";
  script->add_option("file", script_file, "FILE.jsonl: one protocol message a line, without v and id")->required();
  script->add_option("--url", fa.url, "server WebSocket URL")->capture_default_str();
  script->add_option("--token-file", fa.token_file, "file holding the access token")->required();
  script->add_option("--timeout", fa.timeout_s, "seconds to wait for each step")->capture_default_str();
  script->add_option("--out", script_out, "directory for frame_0001.png ...")->capture_default_str();
  bool info_json = false;
  info->add_option("--url", fa.url, "server WebSocket URL")->capture_default_str();
  info->add_option("--token-file", fa.token_file, "file holding the access token")->required();
  info->add_option("--timeout", fa.timeout_s, "seconds to wait for each step")->capture_default_str();
  info->add_option("--scene", fa.scene, "load this scene first (the server bakes it when needed)");
  info->add_flag("--json", info_json, "one JSON object: the server's welcome, scene_info and stats replies");
  // The view options, shared by frame, animate and bench.
  std::vector<CLI::Option*> fovs, shifts;
  for (CLI::App* sub : {frame, animate, bench}) {
    sub->add_option("--url", fa.url, "server WebSocket URL")->capture_default_str();
    sub->add_option("--token-file", fa.token_file, "file holding the access token")->required();
    sub->add_option("--scene", fa.scene, "load this scene first (the server bakes it when needed; see vlic scenes)");
    sub->add_option("--eye", fa.eye, "camera position X,Y,Z, world units (default: the scene's)");
    sub->add_option("--target", fa.target, "point looked at X,Y,Z (default: the scene's)");
    sub->add_option("--up", fa.up, "up vector X,Y,Z (default: the scene's)");
    fovs.push_back(sub->add_option("--fov", fa.fov, "vertical field of view, degrees (default: the scene's)"));
    sub->add_option("--size", fa.size, "WIDTHxHEIGHT")->capture_default_str();
    sub->add_option("--format", fa.format, "png or jpeg")->capture_default_str();
    sub->add_option("--quality", fa.quality, "JPEG quality 1..100")->capture_default_str();
    sub->add_option("--reduction", fa.reduction,
                    "interactive frames at 1/N of the size (the server sends "
                    "the full-size still frame after a pause), [1, 8]")
        ->capture_default_str();
    sub->add_option("--timeout", fa.timeout_s, "seconds to wait for each step")->capture_default_str();
    sub->add_option("--projection", fa.projection, "perspective or orthographic");
    sub->add_option("--ortho-height", fa.ortho_height, "visible height of an orthographic view, world units");
    sub->add_option("--method", fa.method, "slicing or raycast");
    sub->add_option("--spacing", fa.spacing, "slice / sample distance, voxels, [0.05, 8]");
    sub->add_option("--preset", fa.preset, "transfer function preset: opaque or semi-transparent");
    sub->add_option("--tf", fa.tf_file,
                    "file with a transfer_function message body: {\"color\": [[x,r,g,b],...], \"alpha\": [[x,a],...]}");
    shifts.push_back(sub->add_option("--lut-shift", fa.lut_shift, "rotate the table's entries 1..255 by this many"));
    sub->add_option("--clip", fa.clips,
                    "clip plane NX,NY,NZ,OFFSET keeping dot(n, x) >= offset; repeat for more (at most 6)");
    sub->add_option("--clip-geometry", fa.clip_geometry,
                    "clip by a time volume: stencil|texture[,inside|outside[,FIRST[,WIDTH]]], or off");
    sub->add_option("--time-geometry", fa.time_geometry,
                    "show time surfaces as geometry: surfaces[,OPACITY[,K...]] (every surface without K), "
                    "volume,OPACITY,FIRST[,WIDTH|box], or off");
    sub->add_option("--time-color", fa.time_color, "R,G,B of --time-geometry (default: each surface's hue by time)");
    sub->add_option("--voi", fa.voi,
                    "render-time volume of interest FIELD,MIN,MAX over a scalar of the scene (vlic info lists "
                    "them), in its units");
    sub->add_option("--fusion", fa.fusion,
                    "fuse scalar FIELD with the LIC: FIELD[,opaque|semi-transparent|FILE] (a preset, default "
                    "semi-transparent, or a table file as --tf reads)");
    sub->add_option("--surface", fa.surface, "show the scene's surface in colour R,G,B (linear, [0, 1])");
    sub->add_option("--mesh", fa.meshes,
                    "show a mesh of the scene (vlic info lists them): NAME[,R,G,B[,OPACITY]], or NAME,off to hide "
                    "it; repeat for more");
    sub->add_option("--clip-mesh", fa.clip_mesh,
                    "clip by a clip solid of the scene: NAME[,stencil|texture[,inside|outside]] (default texture, "
                    "inside)");
    sub->add_option("--arrows", fa.arrows,
                    "arrow plot on a plane: PX,PY,PZ,NX,NY,NZ[,STRIDE[,MIN,MAX]] (world point and normal; "
                    "stride and lengths in voxels)");
  }
  frame->add_option("-o,--out", fa.out, "output image file (default frame.png or frame.jpg)");
  frame->add_option("--animation", fa.animation,
                    "animation state: lut|clip|arrows|surfaces|off[,FRAME[,colour|opacity (lut) or PERIOD "
                    "(arrows)]]");
  animate
      ->add_option("--mode", aa.mode,
                   "lut (colour table through the subsets), clip (time volume k at frame k), "
                   "shift (table shift, for scenes without time surfaces), arrows (the --arrows plot's "
                   "length, any scene) or surfaces (time surface k at frame k)")
      ->capture_default_str();
  animate->add_option("--frames", aa.frames, "number of frames")->capture_default_str();
  animate->add_option("--out", aa.out_dir, "directory for frame_0000.png ...")->capture_default_str();
  animate->add_option("--style", aa.style, "lut: colour or opacity")->capture_default_str();
  animate->add_option("--shift-step", aa.shift_step, "shift: table entries per frame")->capture_default_str();
  animate->add_option("--period", aa.period, "arrows: frames from the shortest arrows to the longest")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitLocal;  // usage errors are local errors (exit 1)
  }
  fa.fov_given = std::any_of(fovs.begin(), fovs.end(), [](CLI::Option* o) { return o->count() > 0; });
  fa.lut_shift_given = std::any_of(shifts.begin(), shifts.end(), [](CLI::Option* o) { return o->count() > 0; });
  try {
    if (*frame) return cmd_frame(fa);
    if (*animate) return cmd_animate(fa, aa);
    if (*info) return cmd_info(fa, info_json);
    if (*script) return cmd_script(fa, script_file, script_out);
    if (*scenes) return cmd_scenes(fa, scenes_json);
    if (*bench) return cli::run_bench(bo, [&] { return open_session(fa); });
  } catch (const cli::ConnectError& e) {
    std::fprintf(stderr, "vlic: connection failed: %s\n", e.what());
    return kExitConnect;
  } catch (const cli::ServerError& e) {
    std::fprintf(stderr, "vlic: server refused: %s\n", e.what());
    return kExitRefused;
  } catch (const cli::ProtocolViolation& e) {
    std::fprintf(stderr, "vlic: protocol violation: %s\n", e.what());
    return kExitProtocol;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlic: %s\n", e.what());
    return kExitLocal;
  }
  return 0;
}
