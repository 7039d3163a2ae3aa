#include "vlic/server/token.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

namespace vlic::server {

namespace fs = std::filesystem;

std::string generate_token() {
  std::random_device rd;  // /dev/urandom on Linux
  std::string hex;
  for (int i = 0; i < 4; ++i) {
    char buf[9];
    std::snprintf(buf, sizeof buf, "%08x", static_cast<unsigned>(rd()));
    hex += buf;
  }
  return hex;
}

std::string load_or_create_token(const fs::path& file, bool* created) {
  std::error_code ec;
  if (fs::exists(file, ec)) {
    if (fs::file_size(file, ec) > 4096) throw std::runtime_error(file.string() + ": token file too large");
    std::ifstream in(file);
    std::stringstream ss;
    ss << in.rdbuf();
    std::string t = ss.str();
    const auto b = t.find_first_not_of(" \t\r\n");
    const auto e = t.find_last_not_of(" \t\r\n");
    t = b == std::string::npos ? "" : t.substr(b, e - b + 1);
    if (t.size() < 16 || t.size() > 256) {
      throw std::runtime_error(file.string() + ": token must be 16 to 256 characters");
    }
    for (const char c : t) {
      if (c < 0x21 || c > 0x7e) throw std::runtime_error(file.string() + ": token has a non-printable character");
    }
    if (created) *created = false;
    return t;
  }
  if (file.has_parent_path()) {
    fs::create_directories(file.parent_path(), ec);
    ::chmod(file.parent_path().c_str(), 0700);
  }
  const std::string t = generate_token();
  const fs::path tmp = file.string() + ".tmp";
  {
    const mode_t old = ::umask(077);
    std::ofstream out(tmp);
    ::umask(old);
    out << t << '\n';
    if (!out) throw std::runtime_error(file.string() + ": cannot write token file");
  }
  ::chmod(tmp.c_str(), 0600);
  fs::rename(tmp, file);
  if (created) *created = true;
  return t;
}

fs::path default_token_file(int port) {
  const char* xdg = std::getenv("XDG_RUNTIME_DIR");
  const std::string name = "token-" + std::to_string(port);
  if (xdg && *xdg && fs::is_directory(xdg)) return fs::path(xdg) / "vlic" / name;
  return fs::path("/tmp") / ("vlic-" + std::to_string(::getuid())) / name;
}

bool constant_time_equal(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}

}  // namespace vlic::server
