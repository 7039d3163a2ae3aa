// PNG (png_write.h: zlib, in parallel strips) and JPEG (OpenImageIO) encoding into memory.
#pragma once

#include "vlic/protocol/messages.h"
#include "vlic/renderer/view_state.h"

#include <cstdint>
#include <stdexcept>
#include <vector>

namespace vlic::server {

class EncodeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct EncodeOptions {
  int jpeg_quality = 90;    // [1, 100]
  int png_compression = 1;  // zlib level [0, 9]; 1 took 0.6x the time of 6 (docs/performance.md, render table)
};

/// Encodes an RGBA8 image (rows top to bottom). PNG keeps alpha unless every pixel is
/// opaque (then it is RGB, which decodes to the same picture); JPEG drops it (frames are
/// opaque). Throws EncodeError when the pixel buffer does not match the size, or with the
/// encoder's (zlib's or OpenImageIO's) message on failure.
[[nodiscard]] std::vector<std::uint8_t> encode_image(const renderer::Image& img, protocol::ImageFormat format,
                                                     const EncodeOptions& opt = {});

/// Writes an encoded image to a file, choosing the format from the extension
/// (.png, .jpg, .jpeg). Throws EncodeError.
void write_image_file(const renderer::Image& img, const std::string& path, const EncodeOptions& opt = {});

}  // namespace vlic::server
