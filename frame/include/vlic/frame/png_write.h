// A PNG encoder for frames: 8-bit RGB or RGBA, every row filtered "up", compressed by zlib
// in `strips` horizontal strips at once (TBB), which join into one valid zlib stream.
#pragma once

#include <cstdint>
#include <vector>

namespace vlic::frame {

/// PNG bytes of `pixels` (rows top to bottom, `channels` 3 or 4 interleaved). `level`:
/// zlib level [0, 9] (clamped); `strips`: how many parts to compress in parallel (each at
/// least 16 rows; one strip for an image of fewer). Throws std::invalid_argument for an
/// empty image, null pixels or other channel counts, std::runtime_error when zlib fails.
[[nodiscard]] std::vector<std::uint8_t> write_png(const std::uint8_t* pixels, int width, int height, int channels,
                                                  int level = 1, int strips = 4);

}  // namespace vlic::frame
