// Reading VDB files safely. Included only by scene/ sources (OpenVDB headers are heavy).
#pragma once

#include <openvdb/openvdb.h>

#include <filesystem>
#include <string>

namespace vlic::scene::internal {

/// Reads every grid of a VDB file through a stream that throws at the first read past
/// the end: a truncated or corrupt file fails at once with a clear SceneError naming the
/// file, instead of letting OpenVDB parse garbage lengths (which it does slowly and with
/// huge allocations). Refuses files larger than `max_bytes`, and anything but a regular
/// file, before reading.
///
/// Contained (the default): Debian's OpenVDB 10 predates upstream fixes for crashes on
/// invalid files, so the file's bytes, read once into a sealed memfd, are first parsed, and
/// every node of every grid visited, in a child process (vlic-reader, run_contained) under
/// an address-space limit (16 times the file and 1 GiB beyond its size at start; none where
/// /proc/self/statm cannot be read) and a deadline (a minute and a second per 20 MB). A
/// child that crashes, runs out of memory or of time becomes a SceneError saying so. The
/// child writes the grids again with OpenVDB's writer, and this process parses only that
/// output, never the file's bytes: an error that did not crash the child (a silent
/// overflow) cannot reach this process's parser. The child is started by posix_spawn, not
/// forked, so no lock that another thread of this process holds can hang it. Reads are
/// serialised (one read's bytes, output and grids at a time). Bundles' own files, whose
/// checksum is checked first, go through it too (docs/reliability.md has the cost).
[[nodiscard]] openvdb::GridPtrVecPtr read_vdb_file(const std::filesystem::path& file,
                                                   std::uintmax_t max_bytes = std::uintmax_t{2} << 30);

/// Turns the child-process check of read_vdb_file off (benchmarks of its cost; a caller
/// already sandboxed) or on again. Process-wide.
void set_vdb_containment(bool on);

/// The grid named `name`, or nullptr.
[[nodiscard]] openvdb::GridBase::Ptr find_grid(const openvdb::GridPtrVec& grids, const std::string& name);

/// Names of all grids, comma-separated, for error messages.
[[nodiscard]] std::string grid_names(const openvdb::GridPtrVec& grids);

/// FNV-1a 64 of a file's bytes as 16 hex digits (throws SceneError when unreadable).
[[nodiscard]] std::string file_digest(const std::filesystem::path& file);

}  // namespace vlic::scene::internal
