// PNG (png_write.h: zlib, in parallel strips) and JPEG (OpenImageIO) encoding into memory.
#pragma once

#include "vlic/protocol/messages.h"
#include "vlic/renderer/view_state.h"

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlic::frame {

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

/// The format a file name's extension names: .png, .jpg or .jpeg, in any case. Throws
/// EncodeError for any other.
[[nodiscard]] protocol::ImageFormat image_format_of(const std::string& path);

/// Writes encoded bytes to the file `path`. Throws EncodeError.
void write_encoded_file(std::span<const std::uint8_t> bytes, const std::string& path);

/// Encodes an image in the format its file's extension names (image_format_of) and writes
/// it there. Throws EncodeError.
void write_image_file(const renderer::Image& img, const std::string& path, const EncodeOptions& opt = {});

}  // namespace vlic::frame
