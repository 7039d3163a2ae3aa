// JSON codec of Protocol v1: pure functions, no sockets. Decoding validates everything
// and enforces the limits before building anything large.
#pragma once

#include "vlic/protocol/messages.h"

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace vlic::protocol {

struct Limits {
  std::size_t max_message_bytes = 64 * 1024;  // text message size, bytes
  int max_depth = 8;                          // JSON nesting depth
  int max_image_size = 4096;                  // width and height, pixels
  // A string field, bytes (in replies, the entries of `fields` and the scalar's and
  // presets' names are not checked).
  std::size_t max_string_bytes = 4096;
  std::size_t max_points = 256;  // control points per transfer-function list
};

/// Why a message was refused: an error code, and the JSON path and reason in `message`
/// (`"camera.eye[2]: not a finite number"`). `id` is the request's id when it was read.
struct DecodeError {
  std::string code;
  std::string message;
  std::optional<std::int64_t> id;
  friend bool operator==(const DecodeError&, const DecodeError&) = default;
};

template <class T>
using Decoded = std::variant<T, DecodeError>;

/// Decodes a client request.
[[nodiscard]] Decoded<Request> decode_request(std::string_view text, const Limits& limits = {});
/// The wire name of a request ("camera", "render", ...).
[[nodiscard]] const char* request_type(const RequestBody& b);

/// Encodes a client request (used by clients and tests).
[[nodiscard]] std::string encode_request(const Request& r);

/// Decodes a server reply (used by clients). Fields it does not know are ignored, not refused.
[[nodiscard]] Decoded<Reply> decode_reply(std::string_view text, const Limits& limits = {});
/// Encodes a server reply.
[[nodiscard]] std::string encode_reply(const Reply& r);

/// A binary frame: 4-byte little-endian header length, UTF-8 JSON header, image bytes.
[[nodiscard]] std::vector<std::uint8_t> encode_frame(const FrameHeader& h, std::span<const std::uint8_t> image);

struct Frame {
  FrameHeader header;
  std::span<const std::uint8_t> image;  // points into the decoded buffer
};

/// Decodes a binary frame; the image span points into `bytes`.
[[nodiscard]] Decoded<Frame> decode_frame(std::span<const std::uint8_t> bytes, const Limits& limits = {});

/// A view file (`vlic-server render --view VIEW.json`): the view state the protocol
/// carries, as one object whose keys are message types and whose values are those
/// messages' fields, e.g. {"camera": {"eye": [...], ...}, "render": {"width": 640, ...}}.
struct ViewDoc {
  std::optional<CameraCmd> camera;
  RenderCmd render;
  std::optional<TransferFunctionCmd> transfer_function;
  std::optional<LutShiftCmd> lut_shift;
  std::optional<ClipPlaneCmd> clip_plane;
  std::optional<VectorPlaneCmd> vector_plane;
  std::optional<VoiCmd> voi;
  std::optional<FusionCmd> fusion;
  std::optional<SurfaceCmd> surface;
  std::optional<ClipGeometryCmd> clip_geometry;
  std::optional<AnimationCmd> animation;
  std::optional<TimeGeometryCmd> time_geometry;
  // "meshes": {"NAME": {mesh message fields but the name}, ...}: at most kMaxMeshes, in
  // the order of their names (the JSON object is read sorted).
  std::vector<MeshCmd> meshes;
  friend bool operator==(const ViewDoc&, const ViewDoc&) = default;
};

/// Decodes a view file with exactly the validation of the corresponding messages (error
/// paths like "camera.eye[2]: not a finite number").
[[nodiscard]] Decoded<ViewDoc> decode_view(std::string_view text, const Limits& limits = {});

/// Largest JSON nesting depth in `text`, counting brackets outside strings; linear, no
/// allocation. Used to refuse deep messages before parsing them.
[[nodiscard]] int json_depth(std::string_view text);

}  // namespace vlic::protocol
