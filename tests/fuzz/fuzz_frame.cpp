// The clients' binary frame decoder: 4-byte length, JSON header, image bytes. Any input
// must decode or be refused with a DecodeError; the image span must lie inside the input;
// a frame that decodes must encode and decode again to the same header and image.
#include "fuzz_check.h"
#include "vlic/protocol/codec.h"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <variant>

using namespace vlic::protocol;
using vlic::fuzz::check;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  const auto decoded = decode_frame(bytes);
  const auto* f = std::get_if<Frame>(&decoded);
  if (!f) return 0;
  check(f->image.data() >= data && f->image.data() + f->image.size() == data + size, "the image is the input's tail");
  const auto again = encode_frame(f->header, f->image);
  const auto redecoded = decode_frame(again);
  const auto* f2 = std::get_if<Frame>(&redecoded);
  check(f2 != nullptr, "an encoded frame decodes");
  check(f2 && f2->header == f->header && std::ranges::equal(f2->image, f->image),
        "an encoded frame decodes to the same header and image");
  return 0;
}
