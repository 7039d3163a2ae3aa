// What a client sent, made fit for a log line.
#pragma once

#include <string>
#include <string_view>

namespace vlic::server {

/// `s` as it may go into a log line: control characters (a newline, the escape that starts
/// a terminal sequence), DEL, quotes, backslashes and bytes above 0x7e are written as \xNN,
/// so that a client's string can neither forge a line nor colour or clear a terminal. At
/// most `max` bytes of `s` are read; "..." marks the cut.
[[nodiscard]] inline std::string printable(std::string_view s, std::size_t max = 200) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  const std::size_t n = s.size() < max ? s.size() : max;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c > 0x7e || c == '"' || c == '\\') {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > max) out += "...";
  return out;
}

}  // namespace vlic::server
