// vlic: the thin command-line client. Exit codes: 0 ok, 1 usage or local error,
// 3 connection failed, 4 the server refused the request, 5 protocol violation.
#include "ws_client.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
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
};

int cmd_frame(const FrameArgs& a) {
  protocol::CameraCmd cam;
  bool camera = false;
  if (!a.eye.empty()) cam.eye = parse_vec3(a.eye, "--eye"), camera = true;
  if (!a.target.empty()) cam.target = parse_vec3(a.target, "--target"), camera = true;
  if (!a.up.empty()) cam.up = parse_vec3(a.up, "--up"), camera = true;
  if (a.fov_given) cam.fov_deg = a.fov, camera = true;
  protocol::RenderCmd rc;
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
  CLI11_PARSE(app, argc, argv);
  fa.fov_given = fov->count() > 0;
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
