#include "vlic/scene/internal/vdb_io.h"

#include "vlic/scene/scene_desc.h"

#include <openvdb/io/Stream.h>

#include <cstdio>
#include <fstream>

namespace vlic::scene::internal {

openvdb::GridPtrVecPtr read_vdb_file(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  openvdb::initialize();
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) throw SceneError(file.string() + ": cannot read: " + ec.message());
  if (size > max_bytes) {
    throw SceneError(file.string() + ": " + std::to_string(size) + " bytes, over the limit of " +
                     std::to_string(max_bytes));
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) throw SceneError(file.string() + ": cannot open");
  in.exceptions(std::ios::failbit | std::ios::badbit | std::ios::eofbit);
  try {
    openvdb::io::Stream stream(in, /*delayLoad=*/false);
    return stream.getGrids();
  } catch (const std::ios_base::failure&) {
    throw SceneError(file.string() + ": truncated or corrupt VDB file (read past its end)");
  } catch (const openvdb::Exception& e) {
    throw SceneError(file.string() + ": not a readable VDB file: " + e.what());
  } catch (const std::bad_alloc&) {
    throw SceneError(file.string() + ": corrupt VDB file (absurd sizes inside)");
  } catch (const std::length_error&) {
    throw SceneError(file.string() + ": corrupt VDB file (absurd sizes inside)");
  }
}

openvdb::GridBase::Ptr find_grid(const openvdb::GridPtrVec& grids, const std::string& name) {
  for (const auto& g : grids) {
    if (g && g->getName() == name) return g;
  }
  return nullptr;
}

std::string grid_names(const openvdb::GridPtrVec& grids) {
  std::string s;
  for (const auto& g : grids) s += (s.empty() ? "" : ", ") + g->getName();
  return s.empty() ? "none" : s;
}

std::string file_digest(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw SceneError(file.string() + ": cannot read");
  std::uint64_t h = 0xcbf29ce484222325ull;
  std::string buf(1 << 16, '\0');
  while (in.read(buf.data(), static_cast<std::streamsize>(buf.size())) || in.gcount() > 0) {
    for (std::streamsize i = 0; i < in.gcount(); ++i) {
      h ^= static_cast<unsigned char>(buf[static_cast<std::size_t>(i)]);
      h *= 0x100000001b3ull;
    }
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

}  // namespace vlic::scene::internal
