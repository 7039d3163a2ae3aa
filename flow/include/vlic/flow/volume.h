// Dense volumes: the value type every stage of vlic passes around.
#pragma once

#include <glm/vec3.hpp>

#include <cstddef>
#include <cstdint>
#include <new>
#include <stdexcept>
#include <string>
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
