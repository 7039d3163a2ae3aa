// Running a parser of untrusted bytes in a forked child (the VDB and mesh readers):
// address-space and CPU limits, a deadline, no core file, none of the parent's
// descriptors, killed with its parent. Included only by scene/ sources.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

namespace vlic::scene::internal {

/// How a contained reader names itself in its errors ("<file>: corrupt VDB file: the VDB
/// reader crashed on it ...").
struct ReaderNames {
  std::string reader;   // "the VDB reader"
  std::string corrupt;  // "corrupt VDB file"
};

/// Runs `work` in a forked child and returns the bytes it returned, at most
/// `max_output_bytes` (the child can write no more: its file-size limit). The child may grow by
/// 16 times `input_bytes` and 1 GiB beyond what this process maps (none where
/// /proc/self/statm cannot be read), runs at most `deadline` (zero: a minute and a second
/// per 20 MB of input), starts no thread of the parent's (TBB's locks may be held at the fork) and
/// leaves without running any destructor. Throws SceneError naming `file`: the child's own
/// error (a SceneError's message as it is), its end for lack of memory, a crash (signal),
/// a non-zero exit, output beyond the limit or the deadline.
[[nodiscard]] std::string run_contained(const std::filesystem::path& file, std::size_t input_bytes,
                                        const ReaderNames& names, const std::function<std::string()>& work,
                                        std::uintmax_t max_output_bytes = UINTMAX_MAX,
                                        std::chrono::milliseconds deadline = {});

/// Reads a whole regular file of at most `max_bytes` (refused by size before reading).
/// Throws SceneError naming the file.
[[nodiscard]] std::string read_all(const std::filesystem::path& file, std::uintmax_t max_bytes);

}  // namespace vlic::scene::internal
