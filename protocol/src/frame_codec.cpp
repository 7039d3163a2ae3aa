#include "vlic/protocol/codec.h"

#include "fields.h"
#include "json_reader.h"

#include <algorithm>
#include <cstdint>

namespace vlic::protocol {

using namespace internal;

std::vector<std::uint8_t> encode_frame(const FrameHeader& h, std::span<const std::uint8_t> image) {
  const json j = {{"id", h.id},
                  {"seq", h.seq},
                  {"format", to_string(h.format)},
                  {"width", h.width},
                  {"height", h.height},
                  {"render_ms", h.render_ms},
                  {"encode_ms", h.encode_ms},
                  {"still", h.still},
                  {"bytes", image.size()}};
  const std::string head = j.dump();
  std::vector<std::uint8_t> out(4 + head.size() + image.size());
  const auto n = static_cast<std::uint32_t>(head.size());
  out[0] = static_cast<std::uint8_t>(n & 0xff);
  out[1] = static_cast<std::uint8_t>((n >> 8) & 0xff);
  out[2] = static_cast<std::uint8_t>((n >> 16) & 0xff);
  out[3] = static_cast<std::uint8_t>((n >> 24) & 0xff);
  std::copy(head.begin(), head.end(), out.begin() + 4);
  std::copy(image.begin(), image.end(), out.begin() + 4 + static_cast<std::ptrdiff_t>(head.size()));
  return out;
}

Decoded<Frame> decode_frame(std::span<const std::uint8_t> bytes, const Limits& limits) {
  return decode_or_refuse<Frame>([&](std::optional<std::int64_t>& id) {
    if (bytes.size() < 4) throw Refusal{code::kBadMessage, "frame: shorter than its 4-byte length"};
    const std::uint32_t n =
        bytes[0] | (bytes[1] << 8) | (bytes[2] << 16) | (static_cast<std::uint32_t>(bytes[3]) << 24);
    if (n > bytes.size() - 4) throw Refusal{code::kBadMessage, "frame: header length exceeds the frame"};
    const std::string_view head(reinterpret_cast<const char*>(bytes.data() + 4), n);
    const json j = parse_checked(head, limits);
    ObjectReader r(j, "frame", limits);
    Frame f;
    f.header.id = r.integer("id", 0, std::int64_t{1} << 53);
    id = f.header.id;
    f.header.seq = static_cast<std::uint64_t>(r.integer("seq", 0, std::int64_t{1} << 53));
    f.header.format = parse_format(r.string("format"), "frame.format");
    f.header.width = static_cast<int>(r.integer("width", 1, limits.max_image_size));
    f.header.height = static_cast<int>(r.integer("height", 1, limits.max_image_size));
    if (r.has("render_ms")) f.header.render_ms = r.number("render_ms", 0, 1e12, false);
    if (r.has("encode_ms")) f.header.encode_ms = r.number("encode_ms", 0, 1e12, false);
    if (r.has("still")) {
      const json& st = r.get("still");
      if (!st.is_boolean()) refuse("frame.still", "not a boolean");
      f.header.still = st.get<bool>();
    }
    f.image = bytes.subspan(4 + n);
    if (r.has("bytes")) {
      const auto b = r.integer("bytes", 0, std::int64_t{1} << 40);
      if (static_cast<std::uint64_t>(b) != f.image.size()) {
        throw Refusal{code::kBadMessage, "frame.bytes: header says " + std::to_string(b) + " image bytes, frame has " +
                                             std::to_string(f.image.size())};
      }
    }
    return f;
  });
}

}  // namespace vlic::protocol
