// PNG written around zlib, its rows compressed in strips in parallel (OpenImageIO's PNG
// writer runs on one thread; see docs/design.md, "Frame encoding"). Each strip is its own
// raw deflate stream ended by a sync flush, so that the strips join into one zlib stream
// (the way pigz does it); the Adler-32 of the whole is combined from the strips'.
#include "vlic/frame/png_write.h"

#include <tbb/parallel_for.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstddef>
#include <stdexcept>

namespace vlic::frame {

namespace {

void put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<std::uint8_t>(v >> s));
}

// A chunk: length, type, data, CRC-32 of type and data.
void put_chunk(std::vector<std::uint8_t>& out, const char type[4], const std::uint8_t* data, std::size_t n) {
  put32(out, static_cast<std::uint32_t>(n));
  const std::size_t at = out.size();
  out.insert(out.end(), type, type + 4);
  if (n > 0) out.insert(out.end(), data, data + n);
  uLong crc = crc32(0L, Z_NULL, 0);
  crc = crc32_z(crc, out.data() + at, n + 4);
  put32(out, static_cast<std::uint32_t>(crc));
}

struct Strip {
  std::vector<std::uint8_t> deflated;
  uLong adler = 1;
  std::size_t raw = 0;  // filtered bytes
};

}  // namespace

std::vector<std::uint8_t> write_png(const std::uint8_t* pixels, int width, int height, int channels, int level,
                                    int strips) {
  if (width <= 0 || height <= 0 || (channels != 3 && channels != 4) || !pixels) {
    throw std::invalid_argument("write_png: needs a non-empty image of 3 or 4 channels");
  }
  level = std::clamp(level, 0, 9);
  const std::size_t row = static_cast<std::size_t>(width) * channels;
  // Strips of whole rows, at least 16 rows each: small frames are one strip.
  const int n = std::clamp(std::min(strips, height / 16), 1, height);
  std::vector<Strip> parts(static_cast<std::size_t>(n));
  std::atomic<bool> failed{false};
  tbb::parallel_for(0, n, [&](int s) {
    const int y0 = static_cast<int>(static_cast<long long>(height) * s / n);
    const int y1 = static_cast<int>(static_cast<long long>(height) * (s + 1) / n);
    // Filter "up" (type 2) on every row: the byte minus the one above (0 above row 0).
    std::vector<std::uint8_t> filtered(static_cast<std::size_t>(y1 - y0) * (row + 1));
    for (int y = y0; y < y1; ++y) {
      std::uint8_t* f = filtered.data() + static_cast<std::size_t>(y - y0) * (row + 1);
      const std::uint8_t* cur = pixels + static_cast<std::size_t>(y) * row;
      *f++ = 2;
      if (y == 0) {
        std::copy_n(cur, row, f);
      } else {
        const std::uint8_t* up = cur - row;
        for (std::size_t i = 0; i < row; ++i) f[i] = static_cast<std::uint8_t>(cur[i] - up[i]);
      }
    }
    Strip& st = parts[static_cast<std::size_t>(s)];
    st.raw = filtered.size();
    st.adler = adler32_z(1L, filtered.data(), filtered.size());
    z_stream z{};
    if (deflateInit2(&z, level, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
      failed = true;
      return;
    }
    st.deflated.resize(deflateBound(&z, filtered.size()) + 16);
    z.next_in = filtered.data();
    z.avail_in = static_cast<uInt>(filtered.size());
    z.next_out = st.deflated.data();
    z.avail_out = static_cast<uInt>(st.deflated.size());
    // The last strip ends the stream; the others end on a byte boundary with an empty
    // stored block, so that the next strip's blocks follow them.
    const int r = deflate(&z, s == n - 1 ? Z_FINISH : Z_SYNC_FLUSH);
    // avail_out > 0: the flush is complete (zlib returns Z_OK with output pending when
    // the buffer fills, which deflateBound rules out).
    if (r != (s == n - 1 ? Z_STREAM_END : Z_OK) || z.avail_in != 0 || z.avail_out == 0) failed = true;
    // Shrinks to what zlib wrote (never grows: GCC's -Wstringop-overflow under ASan took a
    // resize here for one that might).
    st.deflated.erase(st.deflated.end() - static_cast<std::ptrdiff_t>(z.avail_out), st.deflated.end());
    deflateEnd(&z);
  });
  if (failed) throw std::runtime_error("write_png: zlib failed");

  std::vector<std::uint8_t> idat;
  std::size_t total = 2 + 4;
  for (const Strip& st : parts) total += st.deflated.size();
  idat.reserve(total);
  // zlib header: deflate with a 32 KiB window, no preset dictionary, the level's hint;
  // the check bits make the 16-bit header a multiple of 31.
  const int hint = level <= 1 ? 0 : level <= 5 ? 1 : level == 6 ? 2 : 3;
  const unsigned cmf = 0x78, flg0 = static_cast<unsigned>(hint) << 6;
  idat.push_back(static_cast<std::uint8_t>(cmf));
  idat.push_back(static_cast<std::uint8_t>(flg0 + (31 - (cmf * 256 + flg0) % 31) % 31));
  uLong adler = 1;
  for (const Strip& st : parts) {
    idat.insert(idat.end(), st.deflated.begin(), st.deflated.end());
    adler = adler32_combine(adler, st.adler, static_cast<z_off_t>(st.raw));
  }
  put32(idat, static_cast<std::uint32_t>(adler));

  static constexpr std::array<std::uint8_t, 8> kSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<std::uint8_t> out(kSignature.begin(), kSignature.end());
  out.reserve(idat.size() + 64);
  std::vector<std::uint8_t> ihdr;
  put32(ihdr, static_cast<std::uint32_t>(width));
  put32(ihdr, static_cast<std::uint32_t>(height));
  // 8 bits per sample; colour type 2 (RGB) or 6 (RGBA); deflate; adaptive filtering; no
  // interlace.
  for (const std::uint8_t b :
       {std::uint8_t{8}, std::uint8_t(channels == 3 ? 2 : 6), std::uint8_t{0}, std::uint8_t{0}, std::uint8_t{0}}) {
    ihdr.push_back(b);
  }
  put_chunk(out, "IHDR", ihdr.data(), ihdr.size());
  put_chunk(out, "IDAT", idat.data(), idat.size());
  put_chunk(out, "IEND", nullptr, 0);
  return out;
}

}  // namespace vlic::frame
