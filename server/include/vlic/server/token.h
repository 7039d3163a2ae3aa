// The access token: random per start unless a token file supplies one.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace vlic::server {

/// 128 random bits from the OS as 32 lowercase hex digits.
[[nodiscard]] std::string generate_token();

/// Reads the token from `file` when it exists (surrounding white space trimmed; must be
/// 16 to 256 printable characters), otherwise generates one and writes it there with
/// mode 0600, creating the directory with mode 0700. Throws std::runtime_error.
[[nodiscard]] std::string load_or_create_token(const std::filesystem::path& file, bool* created = nullptr);

/// Default token file: $XDG_RUNTIME_DIR/vlic/token-PORT, else /tmp/vlic-UID/token-PORT.
[[nodiscard]] std::filesystem::path default_token_file(int port);

/// Comparison whose time depends only on the lengths, not on where the strings differ.
[[nodiscard]] bool constant_time_equal(std::string_view a, std::string_view b);

}  // namespace vlic::server
