// The clients' reply decoder (vlic, the benchmark client): what a server, or whatever
// answers in its place, sends. Any input must decode or be refused with a DecodeError; a
// reply that decodes must encode and decode again to the same value.
#include "fuzz_check.h"
#include "vlic/protocol/codec.h"

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <variant>

using namespace vlic::protocol;
using vlic::fuzz::check;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto decoded = decode_reply(text);
  const auto* rep = std::get_if<Reply>(&decoded);
  if (!rep) return 0;
  Limits roomy;  // the encoding may be longer than the input
  roomy.max_message_bytes = std::numeric_limits<std::size_t>::max();
  const auto redecoded = decode_reply(encode_reply(*rep), roomy);
  const auto* rep2 = std::get_if<Reply>(&redecoded);
  check(rep2 != nullptr, "an encoded reply decodes");
  check(rep2 && *rep2 == *rep, "an encoded reply decodes to the same value");
  return 0;
}
