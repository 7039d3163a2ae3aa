// Fields that more than one message carries, private to protocol/: read by the request,
// reply and frame decoders and written by their encoders.
#pragma once

#include "json_reader.h"

#include <string>

namespace vlic::protocol::internal {

/// "png", or "jpeg" (or "jpg").
ImageFormat parse_format(const std::string& s, const std::string& path);
/// The fields of a transfer function (a preset, or color and alpha points) from `body`;
/// `name` starts the paths of its refusals.
TransferFunctionCmd read_transfer_function(ObjectReader& body, const std::string& name);
/// Writes read_transfer_function's fields into `j`.
void write_transfer_function(json& j, const TransferFunctionCmd& b);
json vec_json(const Vec3& v);

}  // namespace vlic::protocol::internal
