#include "vlic/scene/internal/file_read.h"

#include "vlic/scene/scene_desc.h"  // SceneError

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace vlic::scene::internal {

RegularFile::RegularFile(const std::filesystem::path& file, const std::string& open_error,
                         const std::string& not_regular) {
  fd_ = ::open(file.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
  if (fd_ < 0) throw SceneError(open_error + std::strerror(errno));
  if (::fstat(fd_, &st_) != 0) {
    const int err = errno;
    ::close(fd_);
    throw SceneError(open_error + std::strerror(err));
  }
  if (!S_ISREG(st_.st_mode)) {
    ::close(fd_);
    throw SceneError(not_regular);
  }
}

RegularFile::~RegularFile() {
  ::close(fd_);
}

std::size_t RegularFile::read(char* dst, std::size_t n, const std::string& read_error) {
  std::size_t got = 0;
  while (got < n) {
    const ssize_t r = ::read(fd_, dst + got, n - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw SceneError(read_error + std::strerror(errno));
    if (r == 0) break;
    got += static_cast<std::size_t>(r);
  }
  return got;
}

}  // namespace vlic::scene::internal
