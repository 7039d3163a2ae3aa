// Reading a file that a scene names, safely: a regular file only (a FIFO or a device is
// refused, and cannot block the open), its status from one fstat, reads that retry
// interrupted and short reads. Included only by scene/ sources.
#pragma once

#include <sys/stat.h>

#include <cstddef>
#include <filesystem>
#include <string>

namespace vlic::scene::internal {

/// An open regular file: its descriptor (closed with it) and its status at the open.
class RegularFile {
 public:
  /// Opens `file` read-only and non-blocking and checks it is a regular file. Throws
  /// SceneError: `open_error` followed by the system's reason when the open (or its fstat)
  /// fails, `not_regular` when it is something else.
  RegularFile(const std::filesystem::path& file, const std::string& open_error, const std::string& not_regular);
  RegularFile(const RegularFile&) = delete;
  RegularFile& operator=(const RegularFile&) = delete;
  ~RegularFile();

  [[nodiscard]] const struct stat& status() const { return st_; }
  [[nodiscard]] int fd() const { return fd_; }

  /// Reads up to `n` bytes into `dst`, as many as the file still holds: fewer only at its
  /// end. Throws SceneError (`read_error` and the system's reason) when a read fails.
  std::size_t read(char* dst, std::size_t n, const std::string& read_error);

 private:
  int fd_ = -1;
  struct stat st_ {};
};

}  // namespace vlic::scene::internal
