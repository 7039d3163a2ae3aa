// vlic: the thin command-line client. Exit codes: 0 ok, 1 usage or local error,
// 3 connection failed, 4 the server refused the request, 5 protocol violation.
#include "ws_client.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <vector>
#include <iostream>
#include <sstream>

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
  std::string projection;            // perspective | orthographic
  double ortho_height = 0;           // > 0 when given
  std::string method;                // slicing | raycast
  double spacing = 0;                // > 0 when given
  std::string preset;                // opaque | semi-transparent
  std::string tf_file;               // a transfer_function message body (JSON) to send as is
  int lut_shift = 0;
  bool lut_shift_given = false;
  std::vector<std::string> clips;    // NX,NY,NZ,OFFSET each
};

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

int cmd_frame(const FrameArgs& a) {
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
    if (a.method != "slicing" && a.method != "raycast") throw std::invalid_argument("--method must be slicing or raycast");
    rc.method = a.method == "slicing" ? protocol::RenderMethod::kSlicing : protocol::RenderMethod::kRayCasting;
  }
  if (a.spacing > 0) rc.spacing = a.spacing;
  char x = 0;
  std::istringstream is(a.size);
  if (!(is >> rc.width >> x >> rc.height) || x != 'x' || !is.eof()) {
    throw std::invalid_argument("--size must be WIDTHxHEIGHT (got \"" + a.size + "\")");
  }
  if (a.format == "png") rc.format = protocol::ImageFormat::kPng;
  else if (a.format == "jpeg" || a.format == "jpg") rc.format = protocol::ImageFormat::kJpeg;
  else throw std::invalid_argument("--format must be png or jpeg");
  rc.quality = a.quality;
  const std::string out_path = !a.out.empty() ? a.out : rc.format == protocol::ImageFormat::kPng ? "frame.png" : "frame.jpg";
  const std::string token = read_token(a.token_file);

  cli::WsClient c(cli::parse_url(a.url), std::chrono::seconds(a.timeout_s));
  std::int64_t id = 1;
  c.call({id++, protocol::Hello{token, "vlic-cli"}});
  if (camera) c.call({id++, cam});
  if (!a.preset.empty()) c.call({id++, protocol::TransferFunctionCmd{a.preset, {}, {}}});
  if (!a.tf_file.empty()) {
    // The file holds the message body; the server validates it like any message.
    std::ifstream in(a.tf_file);
    if (!in) throw std::invalid_argument("cannot read " + a.tf_file);
    std::stringstream ss;
    ss << in.rdbuf();
    c.call({id++, read_transfer_function(ss.str(), a.tf_file)});
  }
  if (a.lut_shift_given) c.call({id++, protocol::LutShiftCmd{a.lut_shift}});
  if (!a.clips.empty()) {
    protocol::ClipPlaneCmd cp;
    for (const auto& s : a.clips) cp.planes.push_back(parse_clip(s));
    c.call({id++, cp});
  }
  protocol::FrameHeader h;
  const auto image = c.render({id++, rc}, h);
  c.close();
  std::ofstream out(out_path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(image.data()), static_cast<std::streamsize>(image.size()));
  out.close();
  if (!out) {
    std::fprintf(stderr, "vlic: cannot write %s\n", out_path.c_str());
    return kExitLocal;
  }
  std::fprintf(stderr, "vlic: wrote %s (%dx%d %s, %zu bytes, render %.1f ms, encode %.1f ms)\n",
               out_path.c_str(), h.width, h.height, protocol::to_string(h.format), image.size(),
               h.render_ms, h.encode_ms);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic: thin client of the vlic render server"};
  app.require_subcommand(1);
  FrameArgs fa;
  auto* frame = app.add_subcommand("frame", "fetch one frame");
  frame->add_option("--url", fa.url, "server WebSocket URL")->capture_default_str();
  frame->add_option("--token-file", fa.token_file, "file holding the access token")->required();
  frame->add_option("--eye", fa.eye, "camera position X,Y,Z, world units (default: the scene's)");
  frame->add_option("--target", fa.target, "point looked at X,Y,Z (default: the scene's)");
  frame->add_option("--up", fa.up, "up vector X,Y,Z (default: the scene's)");
  auto* fov = frame->add_option("--fov", fa.fov, "vertical field of view, degrees (default: the scene's)");
  frame->add_option("--size", fa.size, "WIDTHxHEIGHT")->capture_default_str();
  frame->add_option("--format", fa.format, "png or jpeg")->capture_default_str();
  frame->add_option("--quality", fa.quality, "JPEG quality 1..100")->capture_default_str();
  frame->add_option("-o,--out", fa.out, "output image file (default frame.png or frame.jpg)");
  frame->add_option("--timeout", fa.timeout_s, "seconds to wait for each step")->capture_default_str();
  frame->add_option("--projection", fa.projection, "perspective or orthographic");
  frame->add_option("--ortho-height", fa.ortho_height, "visible height of an orthographic view, world units");
  frame->add_option("--method", fa.method, "slicing or raycast");
  frame->add_option("--spacing", fa.spacing, "slice / sample distance, voxels, [0.05, 8]");
  frame->add_option("--preset", fa.preset, "transfer function preset: opaque or semi-transparent");
  frame->add_option("--tf", fa.tf_file, "file with a transfer_function message body: {\"color\": [[x,r,g,b],...], \"alpha\": [[x,a],...]}");
  auto* shift = frame->add_option("--lut-shift", fa.lut_shift, "rotate the table's entries 1..255 by this many");
  frame->add_option("--clip", fa.clips, "clip plane NX,NY,NZ,OFFSET keeping dot(n, x) >= offset; repeat for more (at most 6)");
  CLI11_PARSE(app, argc, argv);
  fa.fov_given = fov->count() > 0;
  fa.lut_shift_given = shift->count() > 0;
  try {
    if (*frame) return cmd_frame(fa);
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
