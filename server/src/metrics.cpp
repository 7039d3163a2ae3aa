#include "vlic/server/metrics.h"

#include <cstdio>
#include <sstream>

namespace vlic::server {

namespace {
void memory(std::ostringstream& os, const char* name, const char* help, const std::vector<SceneMemory>& scenes) {
  os << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " gauge\n";
  for (const SceneMemory& sm : scenes) {
    // Scene names are [A-Za-z0-9_-]: nothing to escape in a label.
    for (const auto& p : sm.parts)
      os << name << "{scene=\"" << sm.scene << "\",part=\"" << p.part << "\"} " << p.bytes << '\n';
  }
}

void histogram(std::ostringstream& os, const char* name, const char* help, const Histogram& h) {
  os << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " histogram\n";
  char le[32];
  for (std::size_t i = 0; i < Histogram::kBoundsMs.size(); ++i) {
    std::snprintf(le, sizeof le, "%g", Histogram::kBoundsMs[i]);
    os << name << "_bucket{le=\"" << le << "\"} " << h.cumulative(i) << '\n';
  }
  os << name << "_bucket{le=\"+Inf\"} " << h.count() << '\n';
  os << name << "_sum " << h.sum() << '\n' << name << "_count " << h.count() << '\n';
}
}  // namespace

std::string to_prometheus(const Metrics& m, const std::vector<SceneMemory>& host, const std::vector<SceneMemory>& gpu) {
  std::ostringstream os;
  os << "# HELP vlic_frames_sent_total Frames sent to clients.\n# TYPE vlic_frames_sent_total counter\n"
     << "vlic_frames_sent_total " << m.frames_sent << '\n'
     << "# HELP vlic_frame_bytes_sent_total Bytes of frames sent.\n# TYPE vlic_frame_bytes_sent_total counter\n"
     << "vlic_frame_bytes_sent_total " << m.frame_bytes_sent << '\n'
     << "# HELP vlic_sessions_opened_total WebSocket sessions opened.\n# TYPE vlic_sessions_opened_total counter\n"
     << "vlic_sessions_opened_total " << m.sessions_opened << '\n'
     << "# HELP vlic_sessions_open WebSocket sessions open now.\n# TYPE vlic_sessions_open gauge\n"
     << "vlic_sessions_open " << m.sessions_open << '\n'
     << "# HELP vlic_connections_open TCP connections held now.\n# TYPE vlic_connections_open gauge\n"
     << "vlic_connections_open " << m.connections_open << '\n'
     << "# HELP vlic_connections_evicted_total Idle or unauthenticated connections closed to make room.\n"
     << "# TYPE vlic_connections_evicted_total counter\n"
     << "vlic_connections_evicted_total " << m.connections_evicted << '\n'
     << "# HELP vlic_connections_refused_total Connections closed at accept: at the cap, nothing could give way.\n"
     << "# TYPE vlic_connections_refused_total counter\n"
     << "vlic_connections_refused_total " << m.connections_refused << '\n'
     << "# HELP vlic_wrong_token_pauses_total Upgrades refused (429): their address sent too many wrong tokens.\n"
     << "# TYPE vlic_wrong_token_pauses_total counter\n"
     << "vlic_wrong_token_pauses_total " << m.wrong_token_pauses << '\n'
     << "# HELP vlic_errors_total Error replies sent, by code.\n# TYPE vlic_errors_total counter\n";
  for (const auto& [code, n] : m.errors_by_code) os << "vlic_errors_total{code=\"" << code << "\"} " << n << '\n';
  histogram(os, "vlic_render_ms", "Render time per frame, milliseconds.", m.render_ms);
  histogram(os, "vlic_encode_ms", "Encode time per frame, milliseconds.", m.encode_ms);
  memory(os, "vlic_scene_host_bytes", "Host memory of each loaded scene, by part.", host);
  memory(os, "vlic_scene_gpu_bytes", "GPU memory of each scene on the GPU, by part (textures and meshes).", gpu);
  return os.str();
}

}  // namespace vlic::server
