// Dense volumes: the value type every stage of vlic passes around.
#pragma once

#include <glm/vec3.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <new>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace vlic::flow {

/// Number of voxels along x, y, z. Each component is >= 1.
struct Dims {
  int x = 1;
  int y = 1;
  int z = 1;

  [[nodiscard]] std::size_t count() const {
    return static_cast<std::size_t>(x) * static_cast<std::size_t>(y) * static_cast<std::size_t>(z);
  }
  [[nodiscard]] glm::ivec3 vec() const { return {x, y, z}; }
  friend bool operator==(const Dims&, const Dims&) = default;
};

/// Hard upper bound on voxels per axis and in total: anything larger is refused before
/// allocation (4096 per axis, 2^31 voxels in total, i.e. 2 GiB at one byte per voxel).
inline constexpr int kMaxAxisVoxels = 4096;
inline constexpr std::size_t kMaxTotalVoxels = std::size_t{1} << 31;

/// Throws std::invalid_argument naming the problem when `d` is not a valid volume size.
void check_dims(const Dims& d);

/// Placement of a volume in world space: voxel (i,j,k) has its centre at
/// origin + (i + 0.5, j + 0.5, k + 0.5) * spacing; the bounding box is
/// [origin, origin + dims * spacing].
struct Placement {
  glm::dvec3 origin{0.0};   // world units
  glm::dvec3 spacing{1.0};  // world units per voxel, each > 0
  friend bool operator==(const Placement&, const Placement&) = default;
};

namespace detail {
/// Memory of `bytes` for a volume. On Linux, blocks of 2 MiB and more are mapped from the
/// kernel, 2 MiB-aligned, with transparent huge pages requested (madvise): first touching
/// 4 KiB pages cost about 2 us each in the VM the bake was tuned on, 0.4 s for a 256^3
/// vector field, against 0.02 s in huge pages. Smaller blocks come from operator new.
/// Throws std::bad_alloc.
[[nodiscard]] void* allocate_volume_bytes(std::size_t bytes);
void free_volume_bytes(void* p, std::size_t bytes) noexcept;
/// Whether a block of `bytes` is mapped from the kernel (and so reads as zero until written).
[[nodiscard]] bool volume_bytes_mapped(std::size_t bytes) noexcept;
/// Gives back to the kernel the whole pages of bytes [from, to) of a mapped block `p`: they
/// read as zero again, and cost nothing until written.
void release_volume_bytes(void* p, std::size_t from, std::size_t to) noexcept;

/// The allocator of Volume storage (stateless; every instance is interchangeable).
template <class T>
struct VolumeAllocator {
  using value_type = T;
  VolumeAllocator() = default;
  template <class U>
  VolumeAllocator(const VolumeAllocator<U>&) noexcept {}  // NOLINT: rebinding is implicit
  [[nodiscard]] T* allocate(std::size_t n) {
    if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_alloc();
    return static_cast<T*>(allocate_volume_bytes(n * sizeof(T)));
  }
  void deallocate(T* p, std::size_t n) noexcept { free_volume_bytes(p, n * sizeof(T)); }
  // Default-initialising (no write for the volumes' trivial T), so that Volume::uncommitted
  // touches no page; every other construction as usual.
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... A>
  void construct(U* p, A&&... a) {
    ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
  }
  template <class U>
  friend bool operator==(const VolumeAllocator&, const VolumeAllocator<U>&) noexcept {
    return true;
  }
};
}  // namespace detail

/// A dense, x-fastest volume of T. A value: copyable, movable, comparable.
template <class T>
class Volume {
 public:
  Volume() = default;
  explicit Volume(Dims dims, T fill = T{}) : dims_(dims) {
    check_dims(dims);
    data_.assign(dims.count(), fill);
  }

  /// A volume of `dims` whose memory is not yet touched: each page costs nothing until
  /// written and reads as zero bits meanwhile (a volume of 2 MiB or more, mapped from the
  /// kernel; a smaller one is filled with T{}). For a bake by slabs, which fills the planes
  /// it needs and gives back those it is done with (release_planes).
  [[nodiscard]] static Volume uncommitted(Dims dims) {
    check_dims(dims);
    Volume v;
    v.dims_ = dims;
    v.data_.resize(dims.count());  // default-initialised by VolumeAllocator: no write
    if (!detail::volume_bytes_mapped(dims.count() * sizeof(T))) std::fill(v.data_.begin(), v.data_.end(), T{});
    return v;
  }

  /// Gives the memory of the planes k0 <= k < k1 back where it can (the whole pages inside
  /// them, in a mapped volume): they read as zero bits again. Nothing for a small volume.
  void release_planes(int k0, int k1) noexcept {
    const std::size_t plane = static_cast<std::size_t>(dims_.x) * dims_.y * sizeof(T);
    if (k1 <= k0 || !detail::volume_bytes_mapped(data_.size() * sizeof(T))) return;
    detail::release_volume_bytes(data_.data(), plane * k0, plane * k1);
  }

  [[nodiscard]] const Dims& dims() const { return dims_; }
  [[nodiscard]] std::size_t size() const { return data_.size(); }
  [[nodiscard]] std::size_t index(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * dims_.y + j) * dims_.x + i;
  }
  [[nodiscard]] T& at(int i, int j, int k) { return data_[index(i, j, k)]; }
  [[nodiscard]] const T& at(int i, int j, int k) const { return data_[index(i, j, k)]; }
  [[nodiscard]] T* data() { return data_.data(); }
  [[nodiscard]] const T* data() const { return data_.data(); }
  [[nodiscard]] std::vector<T, detail::VolumeAllocator<T>>& values() { return data_; }
  [[nodiscard]] const std::vector<T, detail::VolumeAllocator<T>>& values() const { return data_; }

  friend bool operator==(const Volume&, const Volume&) = default;

 private:
  Dims dims_{};
  std::vector<T, detail::VolumeAllocator<T>> data_;
};

using ScalarVolume = Volume<float>;
using ByteVolume = Volume<std::uint8_t>;
using VectorVolume = Volume<glm::vec3>;

}  // namespace vlic::flow
