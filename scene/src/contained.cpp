#include "vlic/scene/internal/contained.h"

#include "vlic/scene/internal/file_read.h"
#include "vlic/scene/scene_desc.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <new>

namespace vlic::scene::internal {

namespace {

// Current virtual size of this process, bytes (0 when unknown).
std::uintmax_t address_space_bytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long long pages = 0;
  const int n = std::fscanf(f, "%llu", &pages);
  std::fclose(f);
  return n == 1 ? pages * static_cast<std::uintmax_t>(::sysconf(_SC_PAGESIZE)) : 0;
}

struct FdCloser {
  int fd;
  ~FdCloser() { ::close(fd); }
};

// The child's side: limits, `work`, its output into descriptor 4 and any error into 3;
// never returns.
[[noreturn]] void child_main(int report_pipe, int out_fd, pid_t parent, std::uintmax_t mapped, std::uintmax_t budget,
                             std::chrono::milliseconds deadline, std::uintmax_t max_output,
                             const std::filesystem::path& file, const ReaderNames& names,
                             const std::function<std::string()>& work) {
  // It holds none of the parent's descriptors (a client socket, the listening one) and
  // dies with the parent.
  const int report = ::fcntl(report_pipe, F_DUPFD, 10), output = ::fcntl(out_fd, F_DUPFD, 10);
  if (report < 0 || output < 0 || ::dup2(report, 3) < 0 || ::dup2(output, 4) < 0) ::_exit(2);
  ::close_range(5, ~0U, 0);
  const int report_fd = 3, output_fd = 4;
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(2);
  // The parent's handlers (the server's SIGTERM, say) are not the child's.
  for (const int sig : {SIGTERM, SIGINT, SIGHUP, SIGPIPE}) ::signal(sig, SIG_DFL);
  if (mapped > 0) {
    const rlimit as{budget, budget};
    ::setrlimit(RLIMIT_AS, &as);
  }
  const auto cpu = static_cast<rlim_t>(std::chrono::duration_cast<std::chrono::seconds>(deadline).count() + 1);
  const rlimit cpu_limit{cpu, cpu};  // a second guard beside the parent's deadline
  ::setrlimit(RLIMIT_CPU, &cpu_limit);
  const rlimit core{0, 0};
  ::setrlimit(RLIMIT_CORE, &core);
  if (max_output != UINTMAX_MAX) {
    // The output memfd is memory: no more of it than the caller reads.
    const rlimit fsize{static_cast<rlim_t>(max_output), static_cast<rlim_t>(max_output)};
    ::setrlimit(RLIMIT_FSIZE, &fsize);
    ::signal(SIGXFSZ, SIG_IGN);  // a write beyond it fails (EFBIG) rather than killing the child
  }
  std::string msg;
  int code = 0;
  try {
    const std::string out = work();
    if (out.size() > max_output) {
      throw SceneError(file.string() + ": " + names.corrupt + ": " + names.reader + " made " +
                       std::to_string(out.size()) + " bytes of output, more than the limit of " +
                       std::to_string(max_output));
    }
    for (std::size_t put = 0; put < out.size();) {
      const ssize_t n = ::write(output_fd, out.data() + put, out.size() - put);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw SceneError(file.string() + ": cannot check: writing the parsed data failed");
      put += static_cast<std::size_t>(n);
    }
  } catch (const std::bad_alloc&) {
    msg = file.string() + ": " + names.corrupt + ": " + names.reader + " ran out of memory (its limit is " +
          std::to_string(budget >> 20) + " MiB of address space)";
    code = 1;
  } catch (const std::exception& e) {
    msg = e.what();
    code = 1;
  } catch (...) {
    msg = file.string() + ": " + names.corrupt;
    code = 1;
  }
  if (!msg.empty()) (void)!::write(report_fd, msg.data(), std::min<std::size_t>(msg.size(), 4000));
  ::_exit(code);
}

}  // namespace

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

std::string run_contained(const std::filesystem::path& file, std::size_t input_bytes, const ReaderNames& names,
                          const std::function<std::string()>& work, std::uintmax_t max_output_bytes,
                          std::chrono::milliseconds deadline_given) {
  int pipefd[2];
  if (::pipe2(pipefd, O_CLOEXEC) != 0) throw SceneError(file.string() + ": cannot check: pipe failed");
  const int out_fd = ::memfd_create("vlic-contained", MFD_CLOEXEC);
  if (out_fd < 0) {
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    throw SceneError(file.string() + ": cannot check: memfd_create failed: " + std::strerror(errno));
  }
  const FdCloser out_closer{out_fd};
  // The child may grow by 16 times the input and 1 GiB beyond what this process maps: a
  // corrupt length inside fails its allocation there, not the machine's memory. Without
  // /proc the process's size is unknown and the child is left unlimited.
  const std::uintmax_t mapped = address_space_bytes();
  const std::uintmax_t budget = mapped + 16 * std::uintmax_t(input_bytes) + (std::uintmax_t{1} << 30);
  const auto deadline_ms =
      deadline_given.count() > 0 ? deadline_given : std::chrono::milliseconds(60000 + input_bytes / 20000);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    throw SceneError(file.string() + ": cannot check: fork failed: " + std::strerror(errno));
  }
  if (pid == 0) child_main(pipefd[1], out_fd, parent, mapped, budget, deadline_ms, max_output_bytes, file, names, work);
  ::close(pipefd[1]);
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
    throw SceneError(file.string() + (msg.empty() ? ": " + names.reader + " did not finish in time (corrupt file?)"
                                                  : ": cannot check: " + msg));
  }
  if (WIFSIGNALED(status)) {
    throw SceneError(file.string() + ": " + names.corrupt + ": " + names.reader + " crashed on it (signal " +
                     std::to_string(WTERMSIG(status)) + ", in a child process; nothing was loaded)");
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    // An error the child reported, or its end without one (a sanitizer's report, say).
    throw SceneError(!msg.empty()
                         ? msg
                         : file.string() + ": " + names.corrupt + ": " + names.reader + " failed on it (exit status " +
                               std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) +
                               ", in a child process; nothing was loaded)");
  }
  struct stat st {};
  if (::fstat(out_fd, &st) != 0) throw SceneError(file.string() + ": cannot check: fstat failed");
  if (static_cast<std::uintmax_t>(st.st_size) > max_output_bytes) {
    throw SceneError(file.string() + ": " + names.corrupt + ": " + names.reader + "'s output is over its limit of " +
                     std::to_string(max_output_bytes) + " bytes");
  }
  std::string out(static_cast<std::size_t>(st.st_size), '\0');
  for (std::size_t got = 0; got < out.size();) {
    const ssize_t n = ::pread(out_fd, out.data() + got, out.size() - got, static_cast<off_t>(got));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw SceneError(file.string() + ": cannot check: reading the parsed data failed");
    got += static_cast<std::size_t>(n);
  }
  return out;
}

}  // namespace vlic::scene::internal
