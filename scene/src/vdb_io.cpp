#include "vlic/scene/internal/vdb_io.h"

#include "vlic/scene/internal/contained.h"
#include "vlic/scene/scene_desc.h"

#include <openvdb/io/Stream.h>
#include <openvdb/tools/Count.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>
#include <streambuf>
#include <string_view>

namespace vlic::scene::internal {

namespace {

// A read-only stream over bytes in memory.
struct MemoryBuf : std::streambuf {
  explicit MemoryBuf(std::string_view bytes) {
    char* p = const_cast<char*>(bytes.data());
    setg(p, p, p + bytes.size());
  }
};

// One read at a time in this process: a read holds the file's bytes, the child's output
// and the parsed grids at once, several times the file; two at once would double that.
std::mutex g_read_mutex;
std::atomic<bool> g_contained{true};

openvdb::GridPtrVecPtr parse(std::string_view bytes, const std::filesystem::path& file) {
  MemoryBuf buf(bytes);
  std::istream in(&buf);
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

// Every node of every grid, visited: what the loader does next (counting voxels, bounding
// boxes) touches them all. On one thread: the child's cost is bounded by its CPU limit.
void walk(const openvdb::GridPtrVec& grids) {
  for (const auto& g : grids) {
    if (!g) continue;
    g->apply<openvdb::GridTypes>([](const auto& grid) {
      (void)openvdb::tools::countActiveVoxels(grid.tree(), /*threaded=*/false);
      openvdb::CoordBBox bb;
      (void)grid.tree().evalActiveVoxelBoundingBox(bb);
    });
  }
}

}  // namespace

// The child's work (contained_reader_main): parses `bytes`, walks every node and returns
// the grids written again by OpenVDB (the bytes the parent then parses).
std::string vdb_rewrite(std::string_view bytes, const std::filesystem::path& file) {
  openvdb::initialize();
  const openvdb::GridPtrVecPtr grids = parse(bytes, file);
  walk(*grids);
  // Written again by OpenVDB's writer from the grids as parsed: what the parent parses is
  // the writer's well-formed output, never the file's bytes, so an error that did not
  // crash the child (a silent overflow) cannot reach the parent's parser. Without the
  // grid statistics (a second pass over every voxel) and without compression (pure cost
  // here), inactive values left out.
  std::ostringstream again;
  try {
    openvdb::io::Stream writer(again);
    writer.setGridStatsMetadataEnabled(false);
    writer.setCompression(openvdb::io::COMPRESS_ACTIVE_MASK);
    writer.write(*grids);
  } catch (const openvdb::Exception& e) {
    throw SceneError(file.string() + ": corrupt VDB file: its grids cannot be written again: " + e.what());
  }
  return again.str();
}

void set_vdb_containment(bool on) {
  g_contained = on;
}

openvdb::GridPtrVecPtr read_vdb_file(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  openvdb::initialize();
  std::error_code ec;
  if (!std::filesystem::exists(file, ec))
    throw SceneError(file.string() + ": cannot read: " + (ec ? ec.message() : std::string("no such file")));
  std::lock_guard lock(g_read_mutex);
  if (!g_contained) return parse(read_all(file, max_bytes), file);
  std::string again;
  {
    const SealedBytes bytes = SealedBytes::of_file(file, max_bytes);  // gone before the parse below
    // The child cannot write more than it may hold: 16 times the file and 1 GiB.
    const std::uintmax_t max_output = 16 * std::uintmax_t{bytes.size()} + (std::uintmax_t{1} << 30);
    again =
        run_contained(file, bytes, {"the VDB reader", "corrupt VDB file"}, ContainedWork::vdb_rewrite, {}, max_output);
  }
  return parse(again, file);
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
