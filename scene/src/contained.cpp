#include "vlic/scene/internal/contained.h"

#include "vlic/scene/internal/file_read.h"
#include "vlic/scene/scene_desc.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/sendfile.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

extern char** environ;

namespace vlic::scene::internal {

namespace {

// The descriptors the child finds its work on (contained_reader_main).
constexpr int kReportFd = 3, kOutputFd = 4, kInputFd = 5;
// The child's exit statuses: the file's fault (its message on kReportFd; also a
// sanitizer's report), and the reader's own (it could not set itself up: CannotCheck).
constexpr int kFileFailed = 1, kSetupFailed = 3;
// The child's first byte on kReportFd once it has set itself up.
constexpr char kStarted = '\x06';
// At most this much of the child's error message is kept.
constexpr std::size_t kMaxMessage = 4000;

// Current virtual size of this process, bytes (0 when unknown).
std::uintmax_t address_space_bytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long long pages = 0;
  const int n = std::fscanf(f, "%llu", &pages);
  std::fclose(f);
  return n == 1 ? pages * static_cast<std::uintmax_t>(::sysconf(_SC_PAGESIZE)) : 0;
}

// A descriptor closed with it.
struct Fd {
  int fd = -1;
  explicit Fd(int f) : fd(f) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  void close() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

const char* work_name(ContainedWork w) {
  return w == ContainedWork::vdb_rewrite ? "vdb" : "mesh";
}

// A sealed-for-good memfd of `size` bytes, or SceneError naming `file`.
void seal(int fd, const std::filesystem::path& file) {
  if (::fcntl(fd, F_ADD_SEALS, F_SEAL_SHRINK | F_SEAL_GROW | F_SEAL_WRITE | F_SEAL_SEAL) != 0) {
    throw CannotCheck(file.string() + ": cannot check: sealing its bytes failed: " + std::strerror(errno));
  }
}

int new_memfd(const char* name, const std::filesystem::path& file, unsigned flags) {
  const int fd = ::memfd_create(name, MFD_CLOEXEC | flags);
  if (fd < 0) throw CannotCheck(file.string() + ": cannot check: memfd_create failed: " + std::strerror(errno));
  return fd;
}

void write_all(int fd, const char* data, std::size_t n, const std::string& error) {
  for (std::size_t put = 0; put < n;) {
    const ssize_t w = ::write(fd, data + put, n - put);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) throw CannotCheck(error + (w < 0 ? std::string(": ") + std::strerror(errno) : std::string()));
    put += static_cast<std::size_t>(w);
  }
}

// The open file's size, refused over `max_bytes` before anything is read.
std::uintmax_t size_within(const RegularFile& in, const std::filesystem::path& file, std::uintmax_t max_bytes) {
  const auto size = static_cast<std::uintmax_t>(in.status().st_size);
  if (size > max_bytes) {
    throw SceneError(file.string() + ": " + std::to_string(size) + " bytes, over the limit of " +
                     std::to_string(max_bytes));
  }
  return size;
}

}  // namespace

// ---- the bytes handed over

SealedBytes SealedBytes::of_file(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  const std::string cannot = file.string() + ": cannot read: ";
  RegularFile in(file, cannot, file.string() + ": not a regular file");
  const std::uintmax_t size = size_within(in, file, max_bytes);
  SealedBytes out(new_memfd("vlic-input", file, MFD_ALLOW_SEALING), 0);
  // The file's first `size` bytes (shrunk meanwhile: as it is now), copied by the kernel.
  std::size_t got = 0;
  while (got < size) {
    const ssize_t n = ::sendfile(out.fd_, in.fd(), nullptr, static_cast<std::size_t>(size) - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && got == 0 && (errno == EINVAL || errno == ENOSYS)) {
      // A file system sendfile cannot read: through this process, a MiB at a time.
      std::string buf(std::size_t{1} << 20, '\0');
      while (got < size) {
        const std::size_t r = in.read(buf.data(), std::min<std::size_t>(buf.size(), size - got), cannot);
        if (r == 0) break;
        write_all(out.fd_, buf.data(), r, file.string() + ": cannot check: copying its bytes failed");
        got += r;
      }
      break;
    }
    if (n < 0) throw SceneError(cannot + std::strerror(errno));
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  seal(out.fd_, file);
  out.size_ = got;
  return out;
}

SealedBytes SealedBytes::of_bytes(std::string_view bytes, const std::filesystem::path& file) {
  SealedBytes out(new_memfd("vlic-input", file, MFD_ALLOW_SEALING), bytes.size());
  write_all(out.fd_, bytes.data(), bytes.size(), file.string() + ": cannot check: copying its bytes failed");
  seal(out.fd_, file);
  return out;
}

SealedBytes::SealedBytes(SealedBytes&& o) noexcept : fd_(o.fd_), size_(o.size_) {
  o.fd_ = -1;
  o.size_ = 0;
}

SealedBytes::~SealedBytes() {
  if (fd_ >= 0) ::close(fd_);
}

// ---- the parent's side

std::filesystem::path reader_program() {
  if (const char* env = std::getenv("VLIC_READER"); env && *env) return env;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return {};
  return exe.parent_path() / "vlic-reader";
}

std::string read_all(const std::filesystem::path& file, std::uintmax_t max_bytes) {
  const std::string cannot = file.string() + ": cannot read: ";
  RegularFile in(file, cannot, file.string() + ": not a regular file");
  const std::uintmax_t size = size_within(in, file, max_bytes);
  std::string bytes(static_cast<std::size_t>(size), '\0');
  bytes.resize(in.read(bytes.data(), bytes.size(), cannot));  // shrunk meanwhile: parsed as it is now
  return bytes;
}

std::string run_contained(const std::filesystem::path& file, const SealedBytes& input, const ReaderNames& names,
                          ContainedWork work, const std::vector<std::string>& args, std::uintmax_t max_output_bytes,
                          std::chrono::milliseconds deadline_given) {
  const std::string cannot = file.string() + ": cannot check: ";
  const std::filesystem::path program = reader_program();
  if (program.empty()) {
    throw CannotCheck(cannot + "the reader program's folder is unknown (no /proc/self/exe): set VLIC_READER");
  }
  int pipefd[2];
  if (::pipe2(pipefd, O_CLOEXEC) != 0) throw CannotCheck(cannot + "pipe failed: " + std::strerror(errno));
  Fd report_r(pipefd[0]), report_w(pipefd[1]);
  const Fd out(new_memfd("vlic-contained", file, 0));
  // Above 9, so that the child's dup2 onto 3, 4 and 5 overwrites none of the three.
  Fd w_hi(::fcntl(report_w.fd, F_DUPFD_CLOEXEC, 10));
  const Fd out_hi(::fcntl(out.fd, F_DUPFD_CLOEXEC, 10)), in_hi(::fcntl(input.fd(), F_DUPFD_CLOEXEC, 10));
  if (w_hi.fd < 0 || out_hi.fd < 0 || in_hi.fd < 0) throw CannotCheck(cannot + "fcntl failed: " + std::strerror(errno));
  const auto deadline_ms =
      deadline_given.count() > 0 ? deadline_given : std::chrono::milliseconds(60000 + input.size() / 20000);

  std::vector<std::string> words = {program.string(),
                                    "--contained",
                                    work_name(work),
                                    std::to_string(::getpid()),
                                    std::to_string(deadline_ms.count()),
                                    max_output_bytes == UINTMAX_MAX ? "-" : std::to_string(max_output_bytes),
                                    file.string(),
                                    names.reader,
                                    names.corrupt};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);

  // posix_spawn, not fork: the child runs no code of this process's image after the split
  // (no atfork handler, no lock another thread held), and nothing of its memory is copied.
  // It gets the three descriptors, /dev/null for input, and this process's standard output
  // and error (where a sanitizer in the child reports).
  posix_spawn_file_actions_t actions;
  posix_spawnattr_t attr;
  if (posix_spawn_file_actions_init(&actions) != 0) throw CannotCheck(cannot + "posix_spawn_file_actions_init failed");
  if (posix_spawnattr_init(&attr) != 0) {
    posix_spawn_file_actions_destroy(&actions);
    throw CannotCheck(cannot + "posix_spawnattr_init failed");
  }
  // Every signal at its default and none blocked: the server ignores SIGPIPE and may block
  // others in the thread that loads.
  sigset_t all, none;
  sigfillset(&all);
  sigemptyset(&none);
  int set_up = posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  if (set_up == 0) set_up = posix_spawn_file_actions_adddup2(&actions, w_hi.fd, kReportFd);
  if (set_up == 0) set_up = posix_spawn_file_actions_adddup2(&actions, out_hi.fd, kOutputFd);
  if (set_up == 0) set_up = posix_spawn_file_actions_adddup2(&actions, in_hi.fd, kInputFd);
  if (set_up == 0) set_up = posix_spawn_file_actions_addclosefrom_np(&actions, kInputFd + 1);  // no server socket
  if (set_up == 0) set_up = posix_spawnattr_setsigdefault(&attr, &all);
  if (set_up == 0) set_up = posix_spawnattr_setsigmask(&attr, &none);
  if (set_up == 0) set_up = posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETSIGMASK);
  pid_t pid = -1;
  const int spawned = set_up != 0 ? set_up : ::posix_spawn(&pid, argv[0], &actions, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (spawned != 0) {
    throw CannotCheck(cannot + "cannot start the reader program " + program.string() + ": " + std::strerror(spawned));
  }
  // Killed and reaped on every way out, an exception included, unless waited for below.
  struct Child {
    pid_t pid;
    bool reaped = false;
    ~Child() {
      if (reaped) return;
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, nullptr, 0) < 0 && errno == EINTR) {
      }
    }
  } child{pid};
  report_w.close();  // the child's copy is the pipe's last writer: its end is the pipe's
  w_hi.close();

  const auto deadline = std::chrono::steady_clock::now() + deadline_ms;
  std::string msg;
  bool timed_out = false;
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{report_r.fd, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      timed_out = true;  // the child is killed and reaped below; reported as this error
      msg = std::string("poll failed: ") + std::strerror(errno);
      break;
    }
    if (r == 0) continue;
    char buf[1024];
    const ssize_t n = ::read(report_r.fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // the child closed its end: it is done
    msg.append(buf, std::min(static_cast<std::size_t>(n), kMaxMessage - std::min(kMaxMessage, msg.size())));
  }
  report_r.close();
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  pid_t waited = -1;
  while ((waited = ::waitpid(pid, &status, 0)) < 0 && errno == EINTR) {
  }
  if (waited != pid) throw CannotCheck(cannot + "waitpid failed: " + std::strerror(errno));
  child.reaped = true;
  // The reader's first byte says it has set itself up (limits, the bytes mapped): what
  // goes wrong before it is the reader's or this machine's, not the file's.
  const bool started = !msg.empty() && msg[0] == kStarted;
  if (started) msg.erase(0, 1);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (!started) {
    throw CannotCheck(!msg.empty() ? msg
                      : timed_out  ? cannot + "the reader program " + program.string() + " did not start in time"
                      : WIFSIGNALED(status)
                          ? cannot + "the reader program " + program.string() + " was ended by signal " +
                                std::to_string(WTERMSIG(status)) + " before it read the file"
                          : cannot + "the reader program " + program.string() + " ended with exit status " +
                                std::to_string(code) + " before it read the file (not this build's vlic-reader?)");
  }
  if (timed_out) {
    throw SceneError(file.string() + (msg.empty() ? ": " + names.reader + " did not finish in time (corrupt file?)"
                                                  : ": cannot check: " + msg));
  }
  if (WIFSIGNALED(status)) {
    throw SceneError(file.string() + ": " + names.corrupt + ": " + names.reader + " crashed on it (signal " +
                     std::to_string(WTERMSIG(status)) + ", in a child process; nothing was loaded)");
  }
  if (code == kSetupFailed) throw CannotCheck(msg.empty() ? cannot + "the reader failed" : msg);
  if (code != 0) {
    // An error the child reported, or its end without one (a sanitizer's report, say).
    throw SceneError(!msg.empty()
                         ? msg
                         : file.string() + ": " + names.corrupt + ": " + names.reader + " failed on it (exit status " +
                               std::to_string(code) + ", in a child process; nothing was loaded)");
  }
  struct stat st {};
  if (::fstat(out.fd, &st) != 0) throw CannotCheck(cannot + "fstat failed");
  if (static_cast<std::uintmax_t>(st.st_size) > max_output_bytes) {
    throw SceneError(file.string() + ": " + names.corrupt + ": " + names.reader + "'s output is over its limit of " +
                     std::to_string(max_output_bytes) + " bytes");
  }
  std::string result(static_cast<std::size_t>(st.st_size), '\0');
  for (std::size_t got = 0; got < result.size();) {
    const ssize_t n = ::pread(out.fd, result.data() + got, result.size() - got, static_cast<off_t>(got));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw CannotCheck(cannot + "reading the parsed data failed");
    got += static_cast<std::size_t>(n);
  }
  return result;
}

// ---- the child's side

namespace {

[[noreturn]] void report_and_exit(const std::string& msg, int code) {
  if (!msg.empty()) (void)!::write(kReportFd, msg.data(), std::min(msg.size(), kMaxMessage));
  ::_exit(code);
}

bool open_fd(int fd) {
  return ::fcntl(fd, F_GETFD) >= 0;
}

}  // namespace

int contained_reader_main(int argc, char** argv) {
  // argv: --contained WORK PARENT DEADLINE_MS MAX_OUTPUT FILE READER CORRUPT [ARGS...]
  if (argc < 9 || std::strcmp(argv[1], "--contained") != 0 || !open_fd(kReportFd) || !open_fd(kOutputFd) ||
      !open_fd(kInputFd)) {
    std::fprintf(stderr,
                 "vlic-reader: the contained reader that vlic's scene loads start to parse a VDB or mesh file "
                 "(on descriptors 3, 4 and 5); not a program to run by hand\n");
    return 2;
  }
  const std::string work = argv[2];
  const auto parent = static_cast<pid_t>(std::strtol(argv[3], nullptr, 10));
  const auto deadline_ms = std::strtoull(argv[4], nullptr, 10);
  const std::uintmax_t max_output = std::strcmp(argv[5], "-") == 0 ? UINTMAX_MAX : std::strtoull(argv[5], nullptr, 10);
  const std::filesystem::path file = argv[6];
  // Dies with the parent (a server killed mid-load leaves no reader behind), before any
  // byte is read.
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(kSetupFailed);
  const std::string cannot = file.string() + ": cannot check: ";
  struct stat st {};
  if (::fstat(kInputFd, &st) != 0) report_and_exit(cannot + "fstat of its bytes failed", kSetupFailed);
  const auto input_bytes = static_cast<std::uintmax_t>(st.st_size);
  // It may grow by 16 times the input and 1 GiB beyond its size now: a corrupt length
  // inside fails its allocation here, not the machine's memory. Without /proc its size is
  // unknown and it is left unlimited.
  const std::uintmax_t mapped = address_space_bytes();
  const std::uintmax_t budget = mapped + 16 * input_bytes + (std::uintmax_t{1} << 30);
  if (mapped > 0) {
    const rlimit as{budget, budget};
    ::setrlimit(RLIMIT_AS, &as);
  }
  const auto cpu = static_cast<rlim_t>(deadline_ms / 1000 + 1);
  const rlimit cpu_limit{cpu, cpu};  // a second guard beside the parent's deadline
  ::setrlimit(RLIMIT_CPU, &cpu_limit);
  const rlimit core{0, 0};
  ::setrlimit(RLIMIT_CORE, &core);
  if (max_output != UINTMAX_MAX) {
    // The output memfd is memory: no more of it than the parent reads.
    const rlimit fsize{static_cast<rlim_t>(max_output), static_cast<rlim_t>(max_output)};
    ::setrlimit(RLIMIT_FSIZE, &fsize);
    ::signal(SIGXFSZ, SIG_IGN);  // a write beyond it fails (EFBIG) rather than killing the child
  }
  const std::string reader = argv[7], corrupt = argv[8];
  std::string_view bytes;
  if (input_bytes > 0) {
    // Private: a shared mapping of a write-sealed memfd is refused (EPERM) by kernels
    // before 6.7 and again in 6.12 until its fix, even read-only.
    void* p = ::mmap(nullptr, static_cast<std::size_t>(input_bytes), PROT_READ, MAP_PRIVATE, kInputFd, 0);
    if (p == MAP_FAILED) report_and_exit(cannot + "mapping its bytes failed: " + std::strerror(errno), kSetupFailed);
    bytes = std::string_view(static_cast<const char*>(p), static_cast<std::size_t>(input_bytes));
  }
  if (::write(kReportFd, &kStarted, 1) != 1) ::_exit(kSetupFailed);
  std::string msg;
  int code = 0;
  try {
    std::string out;
    if (work == "vdb") {
      out = vdb_rewrite(bytes, file);
    } else if (work == "mesh" && argc >= 11) {
      out = mesh_flat(bytes, argv[9], file.string(), std::strtol(argv[10], nullptr, 10));
    } else {
      report_and_exit(cannot + "the reader was asked for an unknown work " + work, kSetupFailed);
    }
    if (out.size() > max_output) {
      throw SceneError(file.string() + ": " + corrupt + ": " + reader + " made " + std::to_string(out.size()) +
                       " bytes of output, more than the limit of " + std::to_string(max_output));
    }
    write_all(kOutputFd, out.data(), out.size(), file.string() + ": cannot check: writing the parsed data failed");
  } catch (const CannotCheck& e) {
    msg = e.what();
    code = kSetupFailed;
  } catch (const std::bad_alloc&) {
    msg = file.string() + ": " + corrupt + ": " + reader + " ran out of memory" +
          (mapped > 0 ? " (its limit is " + std::to_string(budget >> 20) + " MiB of address space)" : "");
    code = kFileFailed;
  } catch (const std::exception& e) {
    msg = e.what();
    code = kFileFailed;
  } catch (...) {
    msg = file.string() + ": " + corrupt;
    code = kFileFailed;
  }
  report_and_exit(msg, code);
}

}  // namespace vlic::scene::internal
