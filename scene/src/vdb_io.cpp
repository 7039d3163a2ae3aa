#include "vlic/scene/internal/vdb_io.h"

#include "vlic/scene/internal/file_read.h"
#include "vlic/scene/scene_desc.h"

#include <fcntl.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/Count.h>
#include <poll.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <streambuf>

namespace vlic::scene::internal {

namespace {

// A read-only stream over bytes in memory: the file is read once, and the child that
// checks it and this process parse the same bytes (a file rewritten meanwhile cannot
// pass the check with one content and be parsed with another).
struct MemoryBuf : std::streambuf {
  explicit MemoryBuf(const std::string& bytes) {
    char* p = const_cast<char*>(bytes.data());
    setg(p, p, p + bytes.size());
  }
};

// OpenVDB's readers share a type registry and its lock: one read at a time in this
// process, so that no other read holds it when a checking child is forked. (The child
// uses no TBB, whose locks other threads may hold at the fork; glibc's malloc is safe.)
std::mutex g_read_mutex;
std::atomic<bool> g_contained{true};

openvdb::GridPtrVecPtr parse(const std::string& bytes, const std::filesystem::path& file) {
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

// Every node of every grid, visited on this thread alone (a forked child must not start
// TBB): what the loader does next (counting voxels, bounding boxes) touches them all.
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

std::string read_all(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  const std::string cannot = file.string() + ": cannot read: ";
  RegularFile in(file, cannot, file.string() + ": not a regular file");
  const auto size = static_cast<std::uintmax_t>(in.status().st_size);
  if (size > max_bytes) {
    throw SceneError(file.string() + ": " + std::to_string(size) + " bytes, over the limit of " +
                     std::to_string(max_bytes));
  }
  std::string bytes(static_cast<std::size_t>(size), '\0');
  bytes.resize(in.read(bytes.data(), bytes.size(), cannot));  // shrunk meanwhile: parsed as it is now
  return bytes;
}

// Current virtual size of this process, bytes (0 when unknown).
std::uintmax_t address_space_bytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long long pages = 0;
  const int n = std::fscanf(f, "%llu", &pages);
  std::fclose(f);
  return n == 1 ? pages * static_cast<std::uintmax_t>(::sysconf(_SC_PAGESIZE)) : 0;
}

// Parses `bytes` in a forked child, under an address-space limit and a deadline, and
// throws the child's error, or says how it died. Returns the grids as the child parsed
// them, written again by OpenVDB (the bytes the caller then parses).
std::string parse_in_child(const std::string& bytes, const std::filesystem::path& file) {
  int pipefd[2];
  if (::pipe2(pipefd, O_CLOEXEC) != 0) throw SceneError(file.string() + ": cannot check: pipe failed");
  const int out_fd = ::memfd_create("vlic-vdb", MFD_CLOEXEC);
  if (out_fd < 0) {
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    throw SceneError(file.string() + ": cannot check: memfd_create failed: " + std::strerror(errno));
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } out_closer{out_fd};
  // The child may grow by 16 times the file and 1 GiB beyond what this process maps: a
  // corrupt length inside fails its allocation there, not the machine's memory. (A valid
  // file that expands further, a huge tile of a compressed grid say, is refused too.)
  // Without /proc the process's size is unknown and the child is left unlimited.
  const std::uintmax_t mapped = address_space_bytes();
  const std::uintmax_t budget = mapped + 16 * std::uintmax_t(bytes.size()) + (std::uintmax_t{1} << 30);
  const auto deadline_s = std::chrono::seconds(60) + std::chrono::milliseconds(bytes.size() / 20000);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    throw SceneError(file.string() + ": cannot check: fork failed: " + std::strerror(errno));
  }
  if (pid == 0) {
    // The child: parse, walk, write the grids again, report, and leave without running any
    // destructor or atexit handler of the parent's state. It holds none of the parent's
    // descriptors (a client socket, the listening one) and dies with the parent.
    const int report = ::fcntl(pipefd[1], F_DUPFD, 10), grids_out = ::fcntl(out_fd, F_DUPFD, 10);
    if (report < 0 || grids_out < 0 || ::dup2(report, 3) < 0 || ::dup2(grids_out, 4) < 0) ::_exit(2);
    ::close_range(5, ~0U, 0);
    const int report_fd = 3, grids_fd = 4;
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(2);
    // The parent's handlers (the server's SIGTERM, say) are not the child's.
    for (const int sig : {SIGTERM, SIGINT, SIGHUP, SIGPIPE}) ::signal(sig, SIG_DFL);
    if (mapped > 0) {
      const rlimit as{budget, budget};
      ::setrlimit(RLIMIT_AS, &as);
    }
    const auto cpu = static_cast<rlim_t>(std::chrono::duration_cast<std::chrono::seconds>(deadline_s).count() + 1);
    const rlimit cpu_limit{cpu, cpu};  // a second guard beside the parent's deadline
    ::setrlimit(RLIMIT_CPU, &cpu_limit);
    const rlimit core{0, 0};
    ::setrlimit(RLIMIT_CORE, &core);
    std::string msg;
    int code = 0;
    try {
      const openvdb::GridPtrVecPtr grids = parse(bytes, file);
      walk(*grids);
      // Written again by OpenVDB's writer from the grids as parsed: what the parent parses
      // is the writer's well-formed output, never the file's bytes, so an error that did
      // not crash the child (a silent overflow) cannot reach the parent's parser. Without
      // the grid statistics (they count voxels with TBB, which a forked child must not
      // start) and without compression (pure cost here), inactive values left out.
      std::ostringstream again;
      openvdb::io::Stream writer(again);
      writer.setGridStatsMetadataEnabled(false);
      writer.setCompression(openvdb::io::COMPRESS_ACTIVE_MASK);
      writer.write(*grids);
      const std::string out = again.str();
      for (std::size_t put = 0; put < out.size();) {
        const ssize_t n = ::write(grids_fd, out.data() + put, out.size() - put);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) throw SceneError(file.string() + ": cannot check: writing the parsed grids failed");
        put += static_cast<std::size_t>(n);
      }
    } catch (const std::bad_alloc&) {
      msg = file.string() + ": corrupt VDB file: the VDB reader ran out of memory (its limit is " +
            std::to_string(budget >> 20) + " MiB of address space)";
      code = 1;
    } catch (const std::exception& e) {
      msg = e.what();
      code = 1;
    } catch (...) {
      msg = file.string() + ": not a readable VDB file";
      code = 1;
    }
    if (!msg.empty()) (void)!::write(report_fd, msg.data(), std::min<std::size_t>(msg.size(), 4000));
    ::_exit(code);
  }
  ::close(pipefd[1]);
  // The deadline: a minute, and a second per 20 MB (OpenVDB parses hundreds of MB/s).
  const auto deadline = std::chrono::steady_clock::now() + deadline_s;
  std::string msg;
  bool timed_out = false;
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{pipefd[0], POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      const int err = errno;
      ::kill(pid, SIGKILL);
      timed_out = true;  // reaped below; reported as this error
      msg = std::string("poll failed: ") + std::strerror(err);
      break;
    }
    if (r == 0) continue;
    char buf[1024];
    const ssize_t n = ::read(pipefd[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // the child closed its end: it is done
    msg.append(buf, static_cast<std::size_t>(n));
  }
  ::close(pipefd[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  pid_t waited = -1;
  while ((waited = ::waitpid(pid, &status, 0)) < 0 && errno == EINTR) {
  }
  if (waited != pid) throw SceneError(file.string() + ": cannot check: waitpid failed: " + std::strerror(errno));
  if (timed_out) {
    throw SceneError(file.string() + (msg.empty() ? ": the VDB reader did not finish in time (corrupt file?)"
                                                  : ": cannot check: " + msg));
  }
  if (WIFSIGNALED(status)) {
    throw SceneError(file.string() + ": corrupt VDB file: the VDB reader crashed on it (signal " +
                     std::to_string(WTERMSIG(status)) + ", in a child process; nothing was loaded)");
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    // An error the child reported, or its end without one (a sanitizer's report, say).
    throw SceneError(!msg.empty() ? msg
                                  : file.string() + ": corrupt VDB file: the VDB reader failed on it (exit status " +
                                        std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) +
                                        ", in a child process; nothing was loaded)");
  }
  struct stat st {};
  if (::fstat(out_fd, &st) != 0) throw SceneError(file.string() + ": cannot check: fstat failed");
  std::string out(static_cast<std::size_t>(st.st_size), '\0');
  for (std::size_t got = 0; got < out.size();) {
    const ssize_t n = ::pread(out_fd, out.data() + got, out.size() - got, static_cast<off_t>(got));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw SceneError(file.string() + ": cannot check: reading the parsed grids failed");
    got += static_cast<std::size_t>(n);
  }
  return out;
}

}  // namespace

void set_vdb_containment(bool on) {
  g_contained = on;
}

openvdb::GridPtrVecPtr read_vdb_file(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  openvdb::initialize();
  std::error_code ec;
  if (!std::filesystem::exists(file, ec))
    throw SceneError(file.string() + ": cannot read: " + (ec ? ec.message() : std::string("no such file")));
  std::string bytes = read_all(file, max_bytes);
  std::lock_guard lock(g_read_mutex);
  if (!g_contained) return parse(bytes, file);
  const std::string again = parse_in_child(bytes, file);
  std::string().swap(bytes);  // the file's bytes are not needed beside the grids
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
