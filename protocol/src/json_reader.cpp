#include "json_reader.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace vlic::protocol {

int json_depth(std::string_view text) {
  int depth = 0, max_depth = 0;
  bool in_string = false, escaped = false;
  for (const char c : text) {
    if (in_string) {
      if (escaped)
        escaped = false;
      else if (c == '\\')
        escaped = true;
      else if (c == '"')
        in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '{' || c == '[') {
      max_depth = std::max(max_depth, ++depth);
    } else if (c == '}' || c == ']') {
      --depth;
    }
  }
  return max_depth;
}

}  // namespace vlic::protocol

namespace vlic::protocol::internal {

void refuse(const std::string& path, const std::string& why, const char* c) {
  throw Refusal{c, path + ": " + why};
}

const json& ObjectReader::get(const char* key) {
  used_.emplace_back(key);
  return obj_.at(key);
}

double ObjectReader::number(const char* key, double lo, double hi, bool open) {
  const std::string p = field_path(key);
  const json& v = get(key);
  if (!v.is_number()) refuse(p, "not a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) refuse(p, "not a finite number");
  if ((open ? d <= lo || d >= hi : d < lo || d > hi)) {
    std::ostringstream os;
    os << "out of range: " << d << " not in " << (open ? "(" : "[") << lo << ", " << hi << (open ? ")" : "]");
    refuse(p, os.str());
  }
  return d;
}

std::int64_t ObjectReader::integer(const char* key, std::int64_t lo, std::int64_t hi) {
  const std::string p = field_path(key);
  const json& v = get(key);
  if (!v.is_number_integer()) refuse(p, "not an integer");
  if (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) {
    refuse(p, "out of range: " + std::to_string(v.get<std::uint64_t>()) + " not in [" + std::to_string(lo) + ", " +
                  std::to_string(hi) + "]");
  }
  const auto i = v.get<std::int64_t>();
  if (i < lo || i > hi) {
    refuse(p,
           "out of range: " + std::to_string(i) + " not in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return i;
}

std::string ObjectReader::string(const char* key) {
  const std::string p = field_path(key);
  const json& v = get(key);
  if (!v.is_string()) refuse(p, "not a string");
  auto s = v.get<std::string>();
  if (s.size() > limits_.max_string_bytes) {
    refuse(p, "longer than " + std::to_string(limits_.max_string_bytes) + " bytes", code::kTooLarge);
  }
  return s;
}

Vec3 ObjectReader::vec3(const char* key) {
  const std::string p = field_path(key);
  const json& v = get(key);
  if (!v.is_array() || v.size() != 3) refuse(p, "not an array of 3 numbers");
  Vec3 out{};
  for (int i = 0; i < 3; ++i) {
    const std::string pi = p + "[" + std::to_string(i) + "]";
    if (!v[i].is_number()) refuse(pi, "not a number");
    out[i] = v[i].get<double>();
    if (!std::isfinite(out[i])) refuse(pi, "not a finite number");
  }
  return out;
}

void ObjectReader::no_other_fields() const {
  for (const auto& [k, v] : obj_.items()) {
    if (std::find(used_.begin(), used_.end(), k) == used_.end()) {
      refuse(field_path(k.c_str()), "unknown field");
    }
  }
}

json parse_checked(std::string_view text, const Limits& limits) {
  if (text.size() > limits.max_message_bytes) {
    throw Refusal{code::kTooLarge, "message of " + std::to_string(text.size()) + " bytes exceeds the limit of " +
                                       std::to_string(limits.max_message_bytes)};
  }
  const int depth = json_depth(text);
  if (depth > limits.max_depth) {
    throw Refusal{code::kTooDeep, "nesting depth " + std::to_string(depth) + " exceeds the limit of " +
                                      std::to_string(limits.max_depth)};
  }
  // A key twice in one object is refused: JSON leaves its meaning open (nlohmann keeps
  // the last), and a filter in front of the server may read the first.
  std::vector<std::vector<std::string>> keys;  // per open object, at most max_depth deep
  std::optional<std::string> duplicate;
  const json::parser_callback_t check = [&](int, json::parse_event_t event, json& parsed) {
    if (event == json::parse_event_t::object_start) {
      keys.emplace_back();
    } else if (event == json::parse_event_t::object_end) {
      if (!keys.empty()) keys.pop_back();
    } else if (event == json::parse_event_t::key && !keys.empty() && !duplicate) {
      auto k = parsed.get<std::string>();
      if (std::find(keys.back().begin(), keys.back().end(), k) != keys.back().end()) {
        duplicate = std::move(k);
      } else {
        keys.back().push_back(std::move(k));
      }
    }
    return true;
  };
  json j;
  try {
    j = json::parse(text, check);
  } catch (const json::exception& e) {
    throw Refusal{code::kBadJson, std::string("not valid JSON: ") + e.what()};
  }
  if (duplicate) {
    throw Refusal{code::kBadMessage,
                  "message: the key \"" + duplicate->substr(0, 64) + "\" appears twice in one object"};
  }
  if (!j.is_object()) throw Refusal{code::kBadMessage, "message: not a JSON object"};
  return j;
}

Envelope read_envelope(ObjectReader& r, std::optional<std::int64_t>& id_out) {
  Envelope e;
  if (r.has("id")) {
    e.id = r.integer("id", 0, (std::int64_t{1} << 53));
    id_out = e.id;
  }
  if (!r.has("v")) refuse("message.v", "missing (protocol version, must be 1)");
  const json& v = r.get("v");
  if (!v.is_number_integer()) refuse("message.v", "not an integer");
  if (v.get<std::int64_t>() != kProtocolVersion) {
    throw Refusal{code::kUnsupportedVersion,
                  "message.v: protocol version " + v.dump() + " is not supported (this server speaks 1)"};
  }
  if (!r.has("type")) refuse("message.type", "missing");
  e.type = r.string("type");
  return e;
}

void skip_envelope(ObjectReader& body) {
  for (const char* key : {"v", "id", "type"}) body.skip(key);
}

double point_number(const json& v, const std::string& path, double lo, double hi) {
  if (!v.is_number()) refuse(path, "not a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) refuse(path, "not a finite number");
  if (d < lo || d > hi) {
    std::ostringstream os;
    os << "out of range: " << d << " not in [" << lo << ", " << hi << "]";
    refuse(path, os.str());
  }
  return d;
}

}  // namespace vlic::protocol::internal
