// Parallel loops shared by the flow module's sources (private).
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstddef>

namespace vlic::flow::internal {

/// f(i) for every i in [0, n), in parallel chunks of 16384; f must be safe to call from
/// several threads at once and write only what index i owns.
template <class F>
void for_each_index(std::size_t n, F&& f) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) f(i);
  });
}

}  // namespace vlic::flow::internal
