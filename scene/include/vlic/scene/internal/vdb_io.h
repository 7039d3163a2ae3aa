// Reading VDB files safely. Included only by scene/ sources (OpenVDB headers are heavy).
#pragma once

#include <openvdb/openvdb.h>

#include <filesystem>
#include <string>

namespace vlic::scene::internal {

/// Reads every grid of a VDB file through a stream that throws at the first read past
/// the end: a truncated or corrupt file fails at once with a clear SceneError naming the
/// file, instead of letting OpenVDB parse garbage lengths (which it does slowly and with
/// huge allocations). Refuses files larger than `max_bytes` before reading.
[[nodiscard]] openvdb::GridPtrVecPtr read_vdb_file(const std::filesystem::path& file,
                                                   std::uintmax_t max_bytes = std::uintmax_t{2} << 30);

/// The grid named `name`, or nullptr.
[[nodiscard]] openvdb::GridBase::Ptr find_grid(const openvdb::GridPtrVec& grids, const std::string& name);

/// Names of all grids, comma-separated, for error messages.
[[nodiscard]] std::string grid_names(const openvdb::GridPtrVec& grids);

/// FNV-1a 64 of a file's bytes as 16 hex digits (throws SceneError when unreadable).
[[nodiscard]] std::string file_digest(const std::filesystem::path& file);

}  // namespace vlic::scene::internal
