// The browser viewer's files, embedded into the binary at build time
// (cmake/EmbedAssets.cmake): what vlic-server serves at GET / and GET /NAME.
#pragma once

#include <span>
#include <string_view>

namespace vlic::client_web {

struct Asset {
  std::string_view path;          // "/index.html", "/app.js", ...
  std::string_view content_type;  // with charset
  std::string_view etag;          // strong ETag, quoted: a digest of the bytes
  std::span<const unsigned char> bytes;
};

/// Every embedded file, sorted by path.
[[nodiscard]] std::span<const Asset> assets();

/// The file served at `target` (an HTTP request target: a query string is ignored, "/"
/// is "/index.html"); null when there is none.
[[nodiscard]] const Asset* find_asset(std::string_view target);

}  // namespace vlic::client_web
