// View files (`vlic-server render --view VIEW.json`): any input must decode or be refused
// with a DecodeError, never crash, throw or trip a sanitizer.
#include "vlic/protocol/codec.h"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)vlic::protocol::decode_view(text);
  return 0;
}
