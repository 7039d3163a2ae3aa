// Running a parser of untrusted bytes in a child process of its own (the VDB and mesh
// readers): the program vlic-reader, started by posix_spawn, which applies address-space
// and CPU limits, no core file and the parent's death signal before it reads a byte; a
// deadline; none of the parent's descriptors but standard output and error. Included only
// by scene/ sources (scene/app/reader.cpp's main() is contained_reader_main).
#pragma once

#include "vlic/scene/scene_desc.h"

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::scene::internal {

/// How a contained reader names itself in its errors ("<file>: corrupt VDB file: the VDB
/// reader crashed on it ...").
struct ReaderNames {
  std::string reader;   // "the VDB reader"
  std::string corrupt;  // "corrupt VDB file"
};

/// A file that could not be checked for a reason of this machine's, not of the file's: no
/// reader program, one that would not start, no descriptor or memory for the hand-over.
/// A cached bundle is not baked again for it (the bake would meet it too).
class CannotCheck : public SceneError {
 public:
  using SceneError::SceneError;
};

/// Bytes handed to a contained reader: a sealed memfd (neither this process nor the child
/// can change, grow or shrink it), so that the child checks exactly the bytes read once.
class SealedBytes {
 public:
  /// The bytes of a regular file of at most `max_bytes`, refused by size before reading
  /// (copied by the kernel: no second copy in this process). Throws SceneError naming it.
  static SealedBytes of_file(const std::filesystem::path& file, std::uintmax_t max_bytes);
  /// A copy of `bytes`; `file` names them in errors.
  static SealedBytes of_bytes(std::string_view bytes, const std::filesystem::path& file);

  SealedBytes(SealedBytes&& o) noexcept;
  SealedBytes& operator=(SealedBytes&&) = delete;
  SealedBytes(const SealedBytes&) = delete;
  SealedBytes& operator=(const SealedBytes&) = delete;
  ~SealedBytes();

  [[nodiscard]] int fd() const { return fd_; }
  [[nodiscard]] std::size_t size() const { return size_; }

 private:
  SealedBytes(int fd, std::size_t size) : fd_(fd), size_(size) {}
  int fd_ = -1;
  std::size_t size_ = 0;
};

/// What the child runs: one of the readers contained_reader_main knows.
enum class ContainedWork {
  vdb_rewrite,  // read_vdb_file's check: parse, walk every node, write the grids again
  mesh_flat,    // read_mesh_file's import: Assimp, flattened to counts and arrays
};

/// Runs `work` on `input` in a child process (the program vlic-reader: $VLIC_READER, else
/// beside this process's executable) and returns the bytes it wrote, at most
/// `max_output_bytes` (the child can write no more: its file-size limit). `args` are the
/// work's own (the mesh reader's extension and triangle cap). The child may grow by 16
/// times the input and 1 GiB beyond its size at start, runs at most `deadline` (zero: a
/// minute and a second per 20 MB of input) and leaves without running any destructor.
/// A child is a fresh process, so nothing this process's other threads hold at the spawn
/// (a lock of the allocator, of OpenVDB's registries, of TBB) can hang it. Throws
/// SceneError naming `file`: the child's own error (a SceneError's message as it is), its
/// end for lack of memory, a crash (signal), a sanitizer's report (exit status 1), output
/// beyond the limit or the deadline; CannotCheck for a reader program that cannot be
/// found or started, or that ends with another status.
[[nodiscard]] std::string run_contained(const std::filesystem::path& file, const SealedBytes& input,
                                        const ReaderNames& names, ContainedWork work,
                                        const std::vector<std::string>& args = {},
                                        std::uintmax_t max_output_bytes = UINTMAX_MAX,
                                        std::chrono::milliseconds deadline = {});

/// The reader program that run_contained starts: $VLIC_READER when set, else vlic-reader
/// in the folder of this process's executable.
[[nodiscard]] std::filesystem::path reader_program();

/// The child's side, vlic-reader's main(): applies the limits, runs the work named in
/// `argv` on descriptor 5, writes its output to descriptor 4 and any error to 3. Run by
/// hand (without those descriptors) it prints what it is and returns 2.
int contained_reader_main(int argc, char** argv);

/// The works themselves, defined beside their readers (vdb_io.cpp, mesh_file.cpp) and
/// run only in the child. Throw SceneError (or bad_alloc) on bad input.
[[nodiscard]] std::string vdb_rewrite(std::string_view bytes, const std::filesystem::path& file);
[[nodiscard]] std::string mesh_flat(std::string_view bytes, const std::string& ext, const std::string& name,
                                    long max_triangles);

/// Reads a whole regular file of at most `max_bytes` (refused by size before reading).
/// Throws SceneError naming the file.
[[nodiscard]] std::string read_all(const std::filesystem::path& file, std::uintmax_t max_bytes);

}  // namespace vlic::scene::internal
