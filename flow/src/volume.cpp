#include "vlic/flow/volume.h"

#ifdef __linux__
#include <sys/mman.h>
#endif

#include <cstdint>
#include <new>

namespace vlic::flow {

namespace detail {

namespace {
constexpr std::size_t kMapBytes = std::size_t{1} << 21;  // smallest block mapped directly: 2 MiB
constexpr std::size_t kHuge = std::size_t{1} << 21;      // transparent huge page size on x86-64

std::size_t mapped_bytes(std::size_t bytes) {
  return (bytes + kHuge - 1) / kHuge * kHuge;
}
}  // namespace

void* allocate_volume_bytes(std::size_t bytes) {
#ifdef __linux__
  if (bytes >= kMapBytes) {
    // Map 2 MiB more than needed, keep a 2 MiB-aligned run and ask for huge pages on it.
    const std::size_t len = mapped_bytes(bytes);
    void* raw = ::mmap(nullptr, len + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED) throw std::bad_alloc();
    const auto start = reinterpret_cast<std::uintptr_t>(raw);
    const std::uintptr_t aligned = (start + kHuge - 1) / kHuge * kHuge;
    if (aligned > start) ::munmap(raw, aligned - start);
    const std::uintptr_t end = start + len + kHuge;
    if (end > aligned + len) ::munmap(reinterpret_cast<void*>(aligned + len), end - (aligned + len));
    void* p = reinterpret_cast<void*>(aligned);
    (void)::madvise(p, len, MADV_HUGEPAGE);  // a hint: without THP these stay 4 KiB pages
    return p;
  }
#endif
  return ::operator new(bytes);
}

void free_volume_bytes(void* p, std::size_t bytes) noexcept {
  if (!p) return;
#ifdef __linux__
  if (bytes >= kMapBytes) {
    ::munmap(p, mapped_bytes(bytes));
    return;
  }
#endif
  ::operator delete(p);
}

bool volume_bytes_mapped(std::size_t bytes) noexcept {
#ifdef __linux__
  return bytes >= kMapBytes;
#else
  (void)bytes;
  return false;
#endif
}

void release_volume_bytes(void* p, std::size_t from, std::size_t to) noexcept {
#ifdef __linux__
  constexpr std::size_t kPage = 4096;
  const std::size_t first = (from + kPage - 1) / kPage * kPage, last = to / kPage * kPage;
  if (p && last > first) (void)::madvise(static_cast<char*>(p) + first, last - first, MADV_DONTNEED);
#else
  (void)p;
  (void)from;
  (void)to;
#endif
}

}  // namespace detail

void check_dims(const Dims& d) {
  auto axis = [](int n, const char* name) {
    if (n < 1 || n > kMaxAxisVoxels) {
      throw std::invalid_argument(std::string("volume size along ") + name + " is " + std::to_string(n) +
                                  ", must be in [1, " + std::to_string(kMaxAxisVoxels) + "]");
    }
  };
  axis(d.x, "x");
  axis(d.y, "y");
  axis(d.z, "z");
  if (d.count() > kMaxTotalVoxels) {
    throw std::invalid_argument("volume of " + std::to_string(d.count()) + " voxels exceeds the limit of " +
                                std::to_string(kMaxTotalVoxels));
  }
}

}  // namespace vlic::flow
