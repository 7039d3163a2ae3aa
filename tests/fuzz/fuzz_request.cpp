// The server's request decoder: every text a client can send. Any input must decode or be
// refused with a DecodeError, never crash, throw or trip a sanitizer; a request that
// decodes must encode and decode again to the same value (the clients' encoder covers
// everything the decoder accepts).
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
  const auto decoded = decode_request(text);
  const auto* req = std::get_if<Request>(&decoded);
  if (!req) return 0;
  const std::string again = encode_request(*req);
  // The encoding may be longer than the input ("1" becomes "1.0"): its size is not the
  // property under test.
  Limits roomy;
  roomy.max_message_bytes = std::numeric_limits<std::size_t>::max();
  const auto redecoded = decode_request(again, roomy);
  const auto* req2 = std::get_if<Request>(&redecoded);
  check(req2 != nullptr, "an encoded request decodes");
  check(req2 && *req2 == *req, "an encoded request decodes to the same value");
  return 0;
}
