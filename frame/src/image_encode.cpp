// Frames into PNG (png_write.h: zlib in parallel strips) and JPEG (OpenImageIO, whose
// errors are caught here and turned into EncodeError).
#include "vlic/frame/image_encode.h"

#include "vlic/frame/png_write.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <fstream>

namespace vlic::frame {

namespace OIIO = OIIO_NAMESPACE;

namespace {
// PNG strips compressed at once: a few per core of a small server; a 640x400 frame is 4
// strips of 100 rows.
constexpr int kPngStrips = 4;
}  // namespace

std::vector<std::uint8_t> encode_image(const renderer::Image& img, protocol::ImageFormat format,
                                       const EncodeOptions& opt) {
  if (img.width <= 0 || img.height <= 0 || img.rgba.size() != static_cast<std::size_t>(img.width) * img.height * 4) {
    throw EncodeError("encode: image size does not match its pixel buffer");
  }
  const bool jpeg = format == protocol::ImageFormat::kJpeg;
  // An opaque frame (every alpha 255, as frames on an opaque background are) loses nothing
  // as RGB, and PNG encodes a quarter less data.
  const std::size_t n = static_cast<std::size_t>(img.width) * img.height;
  bool opaque = true;  // JPEG has no alpha: no need to look
  for (std::size_t p = 0; p < n && opaque && !jpeg; ++p) opaque = img.rgba[4 * p + 3] == 255;
  const int channels = jpeg || opaque ? 3 : 4;
  std::vector<std::uint8_t> rgb;
  const std::uint8_t* pixels = img.rgba.data();
  if (channels == 3) {
    rgb.resize(n * 3);
    for (std::size_t p = 0; p < n; ++p) {
      std::copy_n(img.rgba.data() + 4 * p, 3, rgb.data() + 3 * p);
    }
    pixels = rgb.data();
  }
  if (!jpeg) {
    try {
      return write_png(pixels, img.width, img.height, channels, opt.png_compression, kPngStrips);
    } catch (const std::exception& e) {
      throw EncodeError(std::string("encode: ") + e.what());
    }
  }
  std::vector<unsigned char> out;
  OIIO::Filesystem::IOVecOutput proxy(out);
  const char* name = "frame.jpg";
  auto writer = OIIO::ImageOutput::create(name, &proxy);
  if (!writer) throw EncodeError(std::string("encode: no writer for ") + name + ": " + OIIO::geterror());
  OIIO::ImageSpec spec(img.width, img.height, channels, OIIO::TypeDesc::UINT8);
  spec.attribute("CompressionQuality", std::clamp(opt.jpeg_quality, 1, 100));
  if (!writer->open(name, spec) || !writer->write_image(OIIO::TypeDesc::UINT8, pixels) || !writer->close()) {
    throw EncodeError(std::string("encode: ") + writer->geterror());
  }
  return {out.begin(), out.end()};
}

protocol::ImageFormat image_format_of(const std::string& path) {
  const std::size_t dot = path.find_last_of('.');
  const std::size_t slash = path.find_last_of('/');
  // No dot in the file's own name: no extension (a file named "png" is not a PNG file).
  std::string ext = dot == std::string::npos || (slash != std::string::npos && dot < slash) ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext == "png") return protocol::ImageFormat::kPng;
  if (ext == "jpg" || ext == "jpeg") return protocol::ImageFormat::kJpeg;
  throw EncodeError(path + ": unknown image extension (use .png, .jpg or .jpeg)");
}

void write_encoded_file(std::span<const std::uint8_t> bytes, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw EncodeError(path + ": cannot write");
}

void write_image_file(const renderer::Image& img, const std::string& path, const EncodeOptions& opt) {
  write_encoded_file(encode_image(img, image_format_of(path), opt), path);
}

}  // namespace vlic::frame
