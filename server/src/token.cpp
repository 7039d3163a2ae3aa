#include "vlic/server/token.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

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

namespace {

std::string octal_mode(const struct stat& st) {
  char b[8];
  std::snprintf(b, sizeof b, "%03o", static_cast<unsigned>(st.st_mode & 0777));
  return b;
}

std::string describe_owner(const struct stat& st) {
  return "owned by uid " + std::to_string(st.st_uid) + ", not by this user (uid " + std::to_string(::geteuid()) + ")";
}

// The directory that holds the token file: ours, or root's with the sticky bit set (such as
// /tmp, where no one else can replace our file); never writable by others otherwise.
void check_directory(const fs::path& dir) {
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) throw std::runtime_error(dir.string() + ": cannot stat the token's directory");
  if (!S_ISDIR(st.st_mode)) throw std::runtime_error(dir.string() + ": not a directory");
  const bool sticky_root = st.st_uid == 0 && (st.st_mode & S_ISVTX);
  if (st.st_uid != ::geteuid() && !sticky_root) {
    throw std::runtime_error(dir.string() + ": the token's directory is " + describe_owner(st) +
                             ": another user could know or replace the token; choose another --token-file");
  }
  if ((st.st_mode & 022) && !(st.st_mode & S_ISVTX)) {
    throw std::runtime_error(dir.string() + ": the token's directory is writable by other users (mode " +
                             octal_mode(st) + "): one could replace the token");
  }
}

// Creates the missing directories of `dir` with mode 0700; never changes an existing one.
void create_private_directories(const fs::path& dir) {
  if (dir.empty()) return;
  std::error_code ec;
  if (fs::exists(dir, ec)) return;
  create_private_directories(dir.parent_path());
  if (::mkdir(dir.c_str(), 0700) != 0 && errno != EEXIST) {
    throw std::runtime_error(dir.string() + ": cannot create the token's directory: " + std::strerror(errno));
  }
}

}  // namespace

std::string load_or_create_token(const fs::path& file, bool* created) {
  const fs::path dir = file.has_parent_path() ? file.parent_path() : fs::path(".");
  create_private_directories(file.has_parent_path() ? file.parent_path() : fs::path());
  check_directory(dir);
  struct stat st {};
  if (::lstat(file.c_str(), &st) == 0) {
    // An existing token is used only when no one else can have chosen or read it.
    if (S_ISLNK(st.st_mode)) throw std::runtime_error(file.string() + ": the token file is a symbolic link");
    if (!S_ISREG(st.st_mode)) throw std::runtime_error(file.string() + ": the token file is not a regular file");
    if (st.st_uid != ::geteuid()) throw std::runtime_error(file.string() + ": the token file is " + describe_owner(st));
    if (st.st_mode & 077) {
      throw std::runtime_error(file.string() + ": the token file is open to other users (mode " + octal_mode(st) +
                               "); make it 0600 or remove it");
    }
    if (st.st_size > 4096) throw std::runtime_error(file.string() + ": token file too large");
    const int fd = ::open(file.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0) throw std::runtime_error(file.string() + ": cannot read the token file: " + std::strerror(errno));
    std::string t(4097, '\0');
    const ssize_t n = ::read(fd, t.data(), t.size());
    ::close(fd);
    if (n < 0) throw std::runtime_error(file.string() + ": cannot read the token file");
    t.resize(static_cast<std::size_t>(n));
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
  // A new file, made only by us (O_EXCL: not one someone prepared; O_NOFOLLOW: not through
  // a link), then renamed into place.
  const std::string t = generate_token() + "\n";
  const fs::path tmp = file.string() + ".tmp-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) throw std::runtime_error(tmp.string() + ": cannot create the token file: " + std::strerror(errno));
  const bool written = ::write(fd, t.data(), t.size()) == static_cast<ssize_t>(t.size());
  ::close(fd);
  std::error_code ec;
  if (written) fs::rename(tmp, file, ec);
  if (!written || ec) {
    fs::remove(tmp, ec);
    throw std::runtime_error(file.string() + ": cannot write the token file");
  }
  if (created) *created = true;
  return t.substr(0, t.size() - 1);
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
