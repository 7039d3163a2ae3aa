// Reading a VDB file through the child-process check (scene/src/vdb_io.cpp): what this
// process parses is OpenVDB's own output of the grids the child read, and a file that
// breaks Debian's OpenVDB 10 ends as a SceneError, not a crash of the reader.
#include "vlic/scene/internal/contained.h"
#include "vlic/scene/internal/vdb_io.h"
#include "vlic/scene/scene_desc.h"

#include <gtest/gtest.h>
#include <openvdb/tools/Count.h>

#include <stdlib.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

using namespace vlic;
namespace fs = std::filesystem;

namespace {

fs::path data_file(const char* name) {
  return fs::path(VLIC_TEST_DATA_DIR) / name;
}

std::string read_error_of(const fs::path& file) {
  try {
    (void)scene::internal::read_vdb_file(file);
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

fs::path write_grid_file(const fs::path& dir) {
  fs::create_directories(dir);
  openvdb::initialize();
  auto g = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  g->setName("v");
  auto a = g->getAccessor();
  for (int k = 0; k < 9; ++k)
    for (int j = 0; j < 7; ++j)
      for (int i = 0; i < 5; ++i) a.setValueOn(openvdb::Coord(i, j, k), openvdb::Vec3s(float(i), float(j), float(-k)));
  auto f = openvdb::FloatGrid::create(-1.0f);
  f->setName("speed");
  f->tree().setValueOn(openvdb::Coord(100, -3, 7), 2.5f);
  const fs::path file = dir / "two.vdb";
  openvdb::io::File(file.string()).write({g, f});
  return file;
}

}  // namespace

// The grids parsed from the child's output are the file's: names, types, voxels, values.
TEST(VdbContainment, GridsComeThroughTheChildUnchanged) {
  const fs::path file = write_grid_file(fs::temp_directory_path() / ("vlic-vdbchild-" + std::to_string(::getpid())));
  scene::internal::set_vdb_containment(true);
  const auto grids = scene::internal::read_vdb_file(file);
  ASSERT_EQ(grids->size(), 2u);
  const auto v = openvdb::gridPtrCast<openvdb::Vec3SGrid>(scene::internal::find_grid(*grids, "v"));
  const auto s = openvdb::gridPtrCast<openvdb::FloatGrid>(scene::internal::find_grid(*grids, "speed"));
  ASSERT_TRUE(v && s);
  EXPECT_EQ(openvdb::tools::countActiveVoxels(v->tree()), 5u * 7u * 9u);
  EXPECT_EQ(v->tree().getValue(openvdb::Coord(4, 6, 8)), openvdb::Vec3s(4.0f, 6.0f, -8.0f));
  EXPECT_EQ(s->tree().getValue(openvdb::Coord(100, -3, 7)), 2.5f);
  EXPECT_EQ(s->background(), -1.0f);
  fs::remove_all(file.parent_path());
}

// Found by tests/fuzz/fuzz_vdb with the check off: OpenVDB 10's reader overflows a heap
// buffer on this file (AddressSanitizer: heap-buffer-overflow), which a plain build may
// not notice, corrupting the server's heap. Through the check it is a SceneError, or
// grids parsed from OpenVDB's own output; the test process lives on either way.
TEST(VdbContainment, AFileThatOverflowsOpenVdbsReaderNeverReachesThisProcesssParser) {
  scene::internal::set_vdb_containment(true);
  try {
    (void)scene::internal::read_vdb_file(data_file("openvdb10-heap-overflow.vdb"));
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("openvdb10-heap-overflow.vdb"), std::string::npos) << e.what();
  }
  // Still reading: the lock is released and the next file is served.
  const fs::path file = write_grid_file(fs::temp_directory_path() / ("vlic-vdbnext-" + std::to_string(::getpid())));
  EXPECT_EQ(scene::internal::read_vdb_file(file)->size(), 2u);
  fs::remove_all(file.parent_path());
}

// Truncations and garbage are refused with the file's name, by the child.
TEST(VdbContainment, TruncatedAndGarbageFilesAreSceneErrors) {
  const fs::path dir = fs::temp_directory_path() / ("vlic-vdbbad-" + std::to_string(::getpid()));
  const fs::path good = write_grid_file(dir);
  std::ifstream in(good, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const std::size_t keep : {std::size_t{0}, std::size_t{7}, bytes.size() / 3, bytes.size() - 1}) {
    const fs::path cut = dir / ("cut-" + std::to_string(keep) + ".vdb");
    std::ofstream(cut, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(keep));
    const std::string err = read_error_of(cut);
    EXPECT_NE(err.find(cut.filename().string()), std::string::npos) << keep << ": " << err;
  }
  fs::remove_all(dir);
}

// A reader child used to be this process forked, so it inherited every lock that another
// thread held at the fork, and a child whose parse then took one hung until the deadline:
// a minute, then "did not finish in time (corrupt file?)" for a good file (and a cached
// bundle baked again). Here a thread takes OpenVDB's grid and metadata registry locks
// without pause, which the child's parse takes too; every read must still succeed at once.
TEST(VdbContainment, LocksOtherThreadsHoldCannotHangTheChild) {
  const fs::path file = write_grid_file(fs::temp_directory_path() / ("vlic-vdblocks-" + std::to_string(::getpid())));
  scene::internal::set_vdb_containment(true);
  std::atomic<bool> stop{false};
  std::atomic<long> taken{0};
  std::thread busy([&] {
    const openvdb::Name grid_type = openvdb::FloatGrid::gridType(), meta_type = "float";
    while (!stop) {
      (void)openvdb::GridBase::isRegistered(grid_type);
      (void)openvdb::Metadata::isRegisteredType(meta_type);
      taken.fetch_add(1, std::memory_order_relaxed);
    }
  });
  int read = 0;
  std::string error;
  for (; read < 12 && error.empty(); ++read) {
    try {
      EXPECT_EQ(scene::internal::read_vdb_file(file)->size(), 2u);
    } catch (const scene::SceneError& e) {
      error = e.what();
    }
  }
  stop = true;
  busy.join();
  EXPECT_EQ(error, "");
  EXPECT_EQ(read, 12);
  EXPECT_GT(taken.load(), 1000);  // the locks were taken all along
  fs::remove_all(file.parent_path());
}

// The reader program is found beside this executable, or where VLIC_READER says. One
// that cannot be started, or that is not a vlic-reader (it never says it has started), is
// CannotCheck: this machine's fault, not the file's, so a cached bundle is not baked again.
TEST(VdbContainment, AReaderProgramThatCannotStartIsCannotCheck) {
  const fs::path file = write_grid_file(fs::temp_directory_path() / ("vlic-vdbnoreader-" + std::to_string(::getpid())));
  scene::internal::set_vdb_containment(true);
  EXPECT_TRUE(fs::exists(scene::internal::reader_program())) << scene::internal::reader_program();
  auto error_with = [&](const char* reader) {
    ::setenv("VLIC_READER", reader, 1);
    std::string what;
    try {
      (void)scene::internal::read_vdb_file(file);
      what = "read";
    } catch (const scene::internal::CannotCheck& e) {
      what = e.what();
    } catch (const std::exception& e) {
      what = std::string("not CannotCheck: ") + e.what();
    }
    ::unsetenv("VLIC_READER");
    return what;
  };
  const std::string missing = error_with("/nonexistent/vlic-reader");
  EXPECT_NE(missing.find("two.vdb: cannot check: cannot start the reader program /nonexistent/vlic-reader: No such "
                         "file"),
            std::string::npos)
      << missing;
  for (const char* other : {"/bin/true", "/bin/false"}) {
    const std::string e = error_with(other);
    EXPECT_NE(e.find(std::string("cannot check: the reader program ") + other + " ended with exit status"),
              std::string::npos)
        << e;
  }
  EXPECT_EQ(scene::internal::read_vdb_file(file)->size(), 2u);  // found beside this program again
  fs::remove_all(file.parent_path());
}
