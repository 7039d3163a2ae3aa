// The JSON layer under the decoders, private to protocol/: the checked parse, readers
// that check each field's type and range and name its path when they refuse it, and the
// one place where refusals become DecodeError.
#pragma once

#include "vlic/protocol/codec.h"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::protocol::internal {

using nlohmann::json;

// Thrown inside the decoders only, caught by decode_or_refuse and turned into DecodeError.
struct Refusal {
  std::string code;
  std::string message;
};

[[noreturn]] void refuse(const std::string& path, const std::string& why, const char* c = code::kBadMessage);

/// Runs `decode(id)`, which sets `id` once it has read the message's id. A Refusal, or an
/// exception of nlohmann's (a field read that the checks missed), becomes a DecodeError
/// carrying the id read so far.
template <class T, class Decode>
Decoded<T> decode_or_refuse(Decode&& decode) {
  std::optional<std::int64_t> id;
  try {
    return decode(id);
  } catch (const Refusal& e) {
    return DecodeError{e.code, e.message, id};
  } catch (const json::exception& e) {
    return DecodeError{code::kBadMessage, e.what(), id};
  }
}

/// Parses a message, refusing it before parsing when it is larger or deeper than `limits`
/// allow, and after when it is not an object or repeats a key in one object.
[[nodiscard]] json parse_checked(std::string_view text, const Limits& limits);

// Reads the fields of one JSON object, tracking which were used so that unknown
// fields can be refused.
class ObjectReader {
 public:
  ObjectReader(const json& obj, std::string path, const Limits& limits)
      : obj_(obj), path_(std::move(path)), limits_(limits) {}

  [[nodiscard]] bool has(const char* key) const { return obj_.contains(key); }
  /// The field `key`, marked used; nlohmann throws when it is missing.
  const json& get(const char* key);
  /// Marks `key` used, whether the object has it or not.
  void skip(const char* key) { used_.emplace_back(key); }
  [[nodiscard]] std::string field_path(const char* key) const { return path_ + "." + key; }
  /// The limits of the message the object is part of, for the readers of nested objects.
  [[nodiscard]] const Limits& limits() const { return limits_; }
  /// The object itself (a reader that walks its keys marks them used with skip()).
  [[nodiscard]] const json& whole() const { return obj_; }

  /// A finite number in [lo, hi], or (lo, hi) when `open`.
  double number(const char* key, double lo, double hi, bool open);
  std::int64_t integer(const char* key, std::int64_t lo, std::int64_t hi);
  /// A string of at most Limits::max_string_bytes.
  std::string string(const char* key);
  /// An array of 3 finite numbers.
  Vec3 vec3(const char* key);
  /// Refuses the first field that no read above used.
  void no_other_fields() const;

 private:
  const json& obj_;
  std::string path_;
  const Limits& limits_;
  std::vector<std::string> used_;
};

// The envelope fields every message has: "v", "id", "type".
struct Envelope {
  std::optional<std::int64_t> id;
  std::string type;
};

/// Reads the envelope; `id_out` gets the id as soon as it is read, so that the refusals
/// after it carry it.
Envelope read_envelope(ObjectReader& r, std::optional<std::int64_t>& id_out);
/// Marks the envelope's fields used in `body`, a reader of a message's other fields.
void skip_envelope(ObjectReader& body);

// A number of a point array, checked against [lo, hi].
double point_number(const json& v, const std::string& path, double lo, double hi);

// A list of control points, each an array [x, v1, ..., v(n-1)]: x in [0, 255] and sorted,
// the values in [0, 1]. `make` builds a point from the numbers.
template <class P, class Make>
std::vector<P> read_points(const json& arr, const std::string& path, std::size_t n, const Limits& limits, Make make) {
  if (!arr.is_array()) refuse(path, "not an array of points");
  if (arr.empty() || arr.size() > limits.max_points) {
    refuse(path, "needs 1 to " + std::to_string(limits.max_points) + " points, has " + std::to_string(arr.size()),
           arr.empty() ? code::kBadMessage : code::kTooLarge);
  }
  std::vector<P> out;
  out.reserve(arr.size());
  double last_x = 0.0;
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string pi = path + "[" + std::to_string(i) + "]";
    const json& p = arr[i];
    if (!p.is_array() || p.size() != n) refuse(pi, "not an array of " + std::to_string(n) + " numbers");
    double v[4] = {};
    for (std::size_t c = 0; c < n; ++c) {
      v[c] = point_number(p[c], pi + "[" + std::to_string(c) + "]", 0.0, c == 0 ? 255.0 : 1.0);
    }
    if (i > 0 && v[0] < last_x) refuse(pi + "[0]", "below the x of the point before it (points must be sorted)");
    last_x = v[0];
    out.push_back(make(v));
  }
  return out;
}

}  // namespace vlic::protocol::internal
