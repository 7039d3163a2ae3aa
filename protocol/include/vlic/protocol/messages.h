// Protocol v1 messages as plain structs (see docs/protocol.md). No sockets, no GL.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace vlic::protocol {

inline constexpr int kProtocolVersion = 1;

using Vec3 = std::array<double, 3>;

enum class ImageFormat { kPng, kJpeg };
[[nodiscard]] const char* to_string(ImageFormat f);

// ---- client -> server -------------------------------------------------------------------

struct Hello {
  std::string token;   // the server's access token (32 hex digits unless a token file sets it)
  std::string client;  // free-form client name, for logs, <= 64 bytes
  int protocol = kProtocolVersion;
  friend bool operator==(const Hello&, const Hello&) = default;
};

/// "fit": the server places the camera itself. kBox: after the message's other fields,
/// target at the box's centre and the eye along the view direction at the distance where
/// the box fills the view. kScene: first back to the scene's initial camera, then the
/// message's other fields.
enum class CameraFit { kNone, kBox, kScene };

/// Camera change: fields that are absent keep the session's current value (the scene's
/// initial view until changed).
struct CameraCmd {
  std::optional<Vec3> eye;
  std::optional<Vec3> target;
  std::optional<Vec3> up;
  std::optional<double> fov_deg;       // (0, 180)
  std::optional<bool> orthographic;    // "projection": "orthographic" or "perspective"
  std::optional<double> ortho_height;  // visible height of an orthographic view, world units, > 0
  CameraFit fit = CameraFit::kNone;    // "fit": "box" or "scene"
  friend bool operator==(const CameraCmd&, const CameraCmd&) = default;
};

enum class RenderMethod { kSlicing, kRayCasting };
[[nodiscard]] const char* to_string(RenderMethod m);

/// Renders the session's current view. `method` and `spacing`, when present, also stay
/// in the session's view for later frames.
struct RenderCmd {
  int width = 640;   // [1, Limits::max_image_size]
  int height = 400;  // [1, Limits::max_image_size]
  ImageFormat format = ImageFormat::kPng;
  int quality = 90;  // JPEG quality, [1, 100]
  std::optional<RenderMethod> method;
  std::optional<double> spacing;  // slice / sample distance, voxels, [0.05, 8]
  // Interactive frames: rendered at width / reduction x height / reduction (at least 1).
  // After the server's still delay without a newer render request from the session, it
  // sends the still frame by itself: the session's latest view at full size (PNG, or JPEG
  // of quality at least 95), its header marked "still" and carrying this request's id.
  int reduction = 1;               // [1, 8]
  std::optional<Vec3> background;  // linear RGB, each in [0, 1]; lasts like method and spacing
  friend bool operator==(const RenderCmd&, const RenderCmd&) = default;
};

/// Transfer function: a preset placed from the scene's histogram ("opaque",
/// "semi-transparent"), or piecewise-linear control points over the 8-bit intensity.
struct ColorPoint {
  double x = 0;                 // [0, 255], sorted
  std::array<double, 3> rgb{};  // [0, 1]
  friend bool operator==(const ColorPoint&, const ColorPoint&) = default;
};
struct AlphaPoint {
  double x = 0;      // [0, 255], sorted
  double alpha = 0;  // opacity of one voxel length, [0, 1]
  friend bool operator==(const AlphaPoint&, const AlphaPoint&) = default;
};
struct TransferFunctionCmd {
  std::optional<std::string> preset;  // or both point lists
  std::vector<ColorPoint> color;      // 1..256 points
  std::vector<AlphaPoint> alpha;      // 1..256 points
  friend bool operator==(const TransferFunctionCmd&, const TransferFunctionCmd&) = default;
};

/// Rotates the table's entries 1..255 by `shift` (paper §6 colour-table animation).
struct LutShiftCmd {
  int shift = 0;  // [-1e6, 1e6]
  friend bool operator==(const LutShiftCmd&, const LutShiftCmd&) = default;
};

/// Replaces the session's clip planes (an empty list removes them). Each keeps the
/// points x with dot(normal, x) >= offset, world units.
struct ClipPlaneDesc {
  Vec3 normal{0, 0, 1};  // not zero
  double offset = 0;
  friend bool operator==(const ClipPlaneDesc&, const ClipPlaneDesc&) = default;
};
inline constexpr int kMaxClipPlanes = 6;
struct ClipPlaneCmd {
  std::vector<ClipPlaneDesc> planes;  // at most kMaxClipPlanes
  friend bool operator==(const ClipPlaneCmd&, const ClipPlaneCmd&) = default;
};

/// Asks for the session's scene description (answered with SceneInfo).
struct SceneInfoCmd {
  friend bool operator==(const SceneInfoCmd&, const SceneInfoCmd&) = default;
};

/// Arrow plot on a plane (paper §5, Fig. 14): arrows at the grid positions the plane
/// passes through, along the field's own vectors, coloured by speed; `phase` animates the
/// length linearly within [min_length, max_length]. `enabled: false` removes it.
/// `attach`: put the plane on the session's clip plane with this index instead of `point`
/// and `normal`.
struct VectorPlaneCmd {
  bool enabled = true;
  Vec3 point{0.5, 0.5, 0.5};
  Vec3 normal{0, 0, 1};       // not zero
  std::optional<int> attach;  // [0, kMaxClipPlanes)
  int stride = 4;             // [1, 64]
  double min_length = 1.0;    // voxels, (0, 64]
  double max_length = 4.0;    // voxels, [min_length, 64]
  double phase = 1.0;         // [0, 1]
  double speed_max = 0.0;     // colour scale; 0: the fastest arrow on the plane
  friend bool operator==(const VectorPlaneCmd&, const VectorPlaneCmd&) = default;
};

/// Volume of interest at render time (paper §5): only where `field` (a scalar the scene
/// offers, see SceneInfo::fields; "speed" by default) lies in [min, max], in the field's own
/// units, is anything drawn. `enabled: false` removes it.
struct VoiCmd {
  bool enabled = true;
  std::string field = "speed";
  double min = 0.0;
  double max = 1e300;  // >= min
  friend bool operator==(const VoiCmd&, const VoiCmd&) = default;
};

/// Fusion (paper §4, §8): a scalar the scene offers (`field`, "speed" by default; it may
/// differ from the voi's) classified by its own transfer function and composited with the
/// LIC per sample.
/// `enabled: false` removes it.
struct FusionCmd {
  bool enabled = true;
  std::string field = "speed";
  TransferFunctionCmd transfer_function;  // preset or points, as in transfer_function
  friend bool operator==(const FusionCmd&, const FusionCmd&) = default;
};

/// The scene's opaque surface (the wall of its volume of interest, or an obstacle where
/// the flow is zero; SceneInfo::fields lists "surface" when there is one), drawn with the
/// volume by depth (paper §8, Fig. 15).
struct SurfaceCmd {
  bool enabled = true;
  std::array<double, 3> color{0.8, 0.75, 0.7};  // linear RGB, [0, 1]
  friend bool operator==(const SurfaceCmd&, const SurfaceCmd&) = default;
};

/// Clipping by a closed time volume (paper §7) of a scene with time surfaces
/// (SceneInfo::time_volumes > 0): the region the time surfaces sweep between surface
/// `volume` and surface `volume + width`. "stencil" draws the closed mesh into the stencil
/// buffer per slice (slicing only), "texture" tests the arrival time per sample (both
/// methods). With `mesh`, a clip solid of the scene (SceneInfo::meshes with `clip`) in
/// place of a time volume, in any scene: "stencil" draws that mesh, "texture" tests its
/// solid, a signed-distance volume on the LIC's grid; `volume`, `width` and `join` are
/// then not given. `enabled: false` removes it.
enum class ClipMethod { kStencil, kTexture };
[[nodiscard]] const char* to_string(ClipMethod m);
struct ClipGeometryCmd {
  bool enabled = true;
  ClipMethod method = ClipMethod::kTexture;
  bool keep_inside = true;  // "keep": "inside" or "outside"
  int volume = 0;           // first surface, [0, time_volumes)
  int width = 1;            // surfaces spanned, [1, time_volumes]
  // "join": "surfaces" (default: the volume between two surfaces) or "box": the part of the
  // box behind surface `volume` ([0, time_volumes]), closed by the box's faces (paper
  // Fig. 8; stencil only, width 1).
  bool join_box = false;
  std::string mesh;  // "mesh": a clip solid's name; empty: a time volume
  friend bool operator==(const ClipGeometryCmd&, const ClipGeometryCmd&) = default;
};

/// A mesh file of the scene (SceneInfo::meshes) shown as context geometry with the volume
/// (paper §8: the wheel casing), lit, composited by depth, cut by the clip planes like the
/// surface. A session starts with each mesh as the scene shows it (MeshInfo::show,
/// color); absent `color` and `opacity` keep the session's. `opacity` below 1 makes it
/// translucent. `enabled` is true unless given: a mesh message shows the mesh, and
/// `enabled: false` hides it.
inline constexpr int kMaxMeshes = 8;
struct MeshCmd {
  std::string name;  // one of SceneInfo::meshes
  bool enabled = true;
  std::optional<std::array<double, 3>> color;  // linear RGB, [0, 1]
  std::optional<double> opacity;               // (0, 1]
  friend bool operator==(const MeshCmd&, const MeshCmd&) = default;
};

/// Time surfaces shown as geometry (paper Figs. 5 and 8) in a scene with time surfaces
/// (SceneInfo::time_volumes > 0), shaded like the surface and composited with the volume
/// by depth. "show" "surfaces" draws the surfaces `surfaces` (each in [0, time_volumes],
/// 0 the seed; empty: every one), "volume" the closed time volume between surface `volume`
/// and surface `volume + width` (join "box": the part of the box behind surface `volume`),
/// the same mesh that clip_geometry's stencil method clips by. In `color`, or, without one,
/// each surface in the hue of its time (blue at the seed to red at the last; a volume in
/// its first surface's). `opacity` below 1 makes it translucent. Cut by the clip planes
/// like the surface. `enabled: false` removes it.
inline constexpr int kMaxTimeGeometrySurfaces = 1025;  // every surface of the largest bake
struct TimeGeometryCmd {
  bool enabled = true;
  bool show_volume = false;   // "show": "surfaces" (default) or "volume"
  std::vector<int> surfaces;  // "surfaces", each [0, 1024], at most kMaxTimeGeometrySurfaces, no repeats
  int volume = 0;             // "volume": first surface, [0, 1024]
  int width = 1;              // surfaces spanned, [1, 1024]; 1 with join "box"
  bool join_box = false;      // "join": "surfaces" (default) or "box"
  std::optional<std::array<double, 3>> color;  // linear RGB, [0, 1]; none: by time
  double opacity = 1.0;                        // (0, 1]
  friend bool operator==(const TimeGeometryCmd&, const TimeGeometryCmd&) = default;
};

/// Animation frame (paper §6, §7) of a scene with time surfaces. "lut": the subsets'
/// colour table shifted by `frame` subsets ("style" "colour": every subset its own hue;
/// "opacity": one subset at full opacity, the two behind it at 1/2 and 1/4, the rest
/// hidden). "clip": clip_geometry's volume becomes `frame` modulo the places it can take
/// (time_volumes - width + 1; time_volumes + 1 with join "box"), with the method, side
/// and width of the session's clip_geometry when one is enabled (else texture, inside,
/// width 1). "arrows" (any scene, paper §5): the arrow plot's phase becomes
/// (frame mod period) / (period - 1), so that the arrows grow from the vector_plane's
/// min_length to its max_length over `period` frames and start again; the server scales
/// the arrows it built once, and needs an enabled vector_plane. "surfaces": time_geometry
/// steps through the time surfaces, surface `frame` modulo time_volumes + 1 (with "show"
/// "volume", the volume as "clip" moves it), with the colour, opacity and width of the
/// session's time_geometry when one is enabled (else each surface in its hue, opaque).
/// "off" ends the animation.
enum class AnimationMode { kOff, kLut, kClip, kArrows, kSurfaces };
[[nodiscard]] const char* to_string(AnimationMode m);
struct AnimationCmd {
  AnimationMode mode = AnimationMode::kLut;
  int frame = 0;               // [0, 1e6]
  bool opacity_style = false;  // "style": "colour" (default) or "opacity"
  int period = 16;             // "arrows": frames of one growth, [2, 1000]
  friend bool operator==(const AnimationCmd&, const AnimationCmd&) = default;
};

/// Asks for the session's and the server's figures (answered with Stats).
struct StatsCmd {
  friend bool operator==(const StatsCmd&, const StatsCmd&) = default;
};

/// Ends the session: answered with Bye, then the server closes the connection normally.
struct ByeCmd {
  friend bool operator==(const ByeCmd&, const ByeCmd&) = default;
};

/// Asks for the scenes of the server's scenes directory (answered with SceneList).
struct SceneListCmd {
  friend bool operator==(const SceneListCmd&, const SceneListCmd&) = default;
};

/// Switches the session to the scene `name` (one of SceneList's names; never a path).
/// A scene that is not baked yet is baked first, and the session gets Progress messages
/// with this request's id meanwhile. Answered with the new scene's SceneInfo; the session's
/// view starts again from the scene's own (camera, table and every option reset).
struct LoadSceneCmd {
  std::string name;  // [A-Za-z0-9_-]{1,64}
  friend bool operator==(const LoadSceneCmd&, const LoadSceneCmd&) = default;
};

using RequestBody = std::variant<Hello, CameraCmd, RenderCmd, SceneInfoCmd, TransferFunctionCmd, LutShiftCmd,
                                 ClipPlaneCmd, VectorPlaneCmd, VoiCmd, FusionCmd, SurfaceCmd, ClipGeometryCmd,
                                 AnimationCmd, StatsCmd, ByeCmd, SceneListCmd, LoadSceneCmd, TimeGeometryCmd, MeshCmd>;

struct Request {
  std::int64_t id = 0;  // echoed in the reply, >= 0
  RequestBody body;
  friend bool operator==(const Request&, const Request&) = default;
};

// ---- server -> client -------------------------------------------------------------------

struct Welcome {
  int protocol = kProtocolVersion;
  std::string server;  // server name and version
  std::string scene;   // scene the session views
  friend bool operator==(const Welcome&, const Welcome&) = default;
};

/// A whole camera, as the server states it (scene_info, and the reply to camera).
struct CameraState {
  Vec3 eye{};
  Vec3 target{};
  Vec3 up{};
  double fov_deg = 30.0;
  bool orthographic = false;  // "projection"
  double ortho_height = 1.0;
  friend bool operator==(const CameraState&, const CameraState&) = default;
};

struct Ok {
  std::optional<CameraState> camera;  // the reply to camera: the session's camera after it
  friend bool operator==(const Ok&, const Ok&) = default;
};

/// A preset's points as placed for one scene.
struct NamedTransferFunction {
  std::string name;
  TransferFunctionCmd points;  // color and alpha
  friend bool operator==(const NamedTransferFunction&, const NamedTransferFunction&) = default;
};

/// A scalar a scene offers to the voi and fusion messages: its name (a field of
/// SceneInfo::fields), the range of its values, in its own units, that its 8-bit volume
/// spans, and that volume's 256 bins (bin 0: undefined voxels of a scalar grid; the
/// speed's lowest values), for a client's table over it.
struct ScalarInfo {
  std::string name;
  double min = 0.0;
  double max = 0.0;
  std::vector<std::uint64_t> histogram;  // empty in SceneInfo::scalar
  friend bool operator==(const ScalarInfo&, const ScalarInfo&) = default;
};

/// A mesh file a scene names (MeshCmd, clip_geometry's "mesh"): its triangles as welded,
/// whether it is closed (every edge between two triangles, consistently oriented), whether
/// it is a clip solid (the scene's "clip": closed, with a solid volume), how a session
/// starts showing it, and its box in world units.
struct MeshInfo {
  std::string name;
  std::int64_t triangles = 0;
  bool closed = false;
  bool clip = false;
  bool show = true;
  std::array<double, 3> color{0.8, 0.75, 0.7};
  Vec3 lo{};
  Vec3 hi{};
  friend bool operator==(const MeshInfo&, const MeshInfo&) = default;
};

/// Host memory a loaded scene holds, one part (SceneInfo::host_memory); or GPU memory
/// (Stats::gpu_memory).
struct MemoryPart {
  std::string part;  // "lic_float", "lic8", "mask", "time", "field", "scalars", "surface", "meshes", "solids"
  std::uint64_t bytes = 0;
  friend bool operator==(const MemoryPart&, const MemoryPart&) = default;
};

/// One scene's memory by part, host or GPU (/metrics).
struct SceneMemory {
  std::string scene;
  std::vector<MemoryPart> parts;
  friend bool operator==(const SceneMemory&, const SceneMemory&) = default;
};

/// The scene a session views: what a client needs to place a camera and to draw the
/// transfer-function editor's histogram (paper §4, Fig. 3).
struct SceneInfo {
  std::string name;
  std::array<int, 3> dims{};  // voxels
  Vec3 origin{};              // world position of the box's low corner
  Vec3 spacing{};             // world units per voxel
  // Volumes available: "lic"; "voi" with a volume of interest; "subsets" and
  // "arrival_time" with time surfaces; the scalars' names; "surface" when there is one.
  std::vector<std::string> fields;
  int time_volumes = 0;                  // time surfaces after the seed (0: the scene has none)
  std::vector<std::uint64_t> histogram;  // 256 bins of the 8-bit LIC (bin 0: outside the VOI)
  // Every scalar voi and fusion can each pick: the scene's scalar grids, then "speed";
  // `scalar` is the first of them without its histogram (for clients of one scalar).
  std::vector<ScalarInfo> scalars;
  std::optional<ScalarInfo> scalar;
  std::vector<MeshInfo> meshes;  // at most kMaxMeshes, in the scene file's order
  // The server's memory for the scene, by part (the parts it holds, in the order above);
  // shared by every session that views it.
  std::vector<MemoryPart> host_memory;
  // The camera a session starts with: the scene file's view, or one framing the box.
  std::optional<CameraState> camera;
  // The table a session starts with, as points (a client's editor starts from them), and
  // the presets' points placed from this scene's histogram.
  std::optional<TransferFunctionCmd> transfer_function;
  std::vector<NamedTransferFunction> presets;
  friend bool operator==(const SceneInfo&, const SceneInfo&) = default;
};

/// Figures of the session, of its last frame and of the server.
struct Stats {
  std::uint64_t session_frames = 0;  // frames sent to this session
  std::uint64_t session_bytes = 0;   // their bytes, headers included
  double last_render_ms = 0.0;       // the session's last frame
  double last_encode_ms = 0.0;
  int last_slices = 0;                  // slicing: slices drawn
  double last_occupied_fraction = 1.0;  // bricks the tables, aux range and time window left visible
  int last_stencil_slices = 0;          // stencil clipping: slices with a stencil pass
  int last_clip_triangles = 0;          // stencil clipping: the closed mesh's triangles
  std::uint64_t server_frames = 0;      // frames sent to every session
  std::uint64_t sessions_open = 0;
  double server_render_ms_mean = 0.0;
  // The session's scene on the GPU that drew its last frame, by part (its textures, as
  // renderer::gpu_bytes names them, and "meshes"); empty before a frame.
  std::vector<MemoryPart> gpu_memory;
  friend bool operator==(const Stats&, const Stats&) = default;
};

/// The answer to bye; the server closes the session after it (and sends it unasked to
/// every authenticated session when it shuts down, and to one silent for its idle timeout).
struct Bye {
  std::string reason;  // "client" (the client asked), "shutdown" or "idle"
  friend bool operator==(const Bye&, const Bye&) = default;
};

/// The scenes a server offers.
struct SceneEntry {
  std::string name;
  bool baked = false;   // its bundle is in the cache: loading needs no bake
  bool loaded = false;  // in the server's memory: loading is instant
  friend bool operator==(const SceneEntry&, const SceneEntry&) = default;
};
struct SceneList {
  // Sorted by name; the session's own scene comes first when the directory lists none of
  // its name.
  std::vector<SceneEntry> scenes;
  std::string current;  // the scene this session views
  friend bool operator==(const SceneList&, const SceneList&) = default;
};

/// Progress of a load_scene's bake: any number before its reply, same id.
struct Progress {
  std::string stage;      // the bake stage ("field", "noise", "lic", ...)
  double fraction = 0.0;  // of that stage, [0, 1]
  friend bool operator==(const Progress&, const Progress&) = default;
};

/// Error codes (docs/protocol.md lists each with its meaning).
namespace code {
inline constexpr const char* kBadJson = "bad_json";
inline constexpr const char* kBadMessage = "bad_message";
inline constexpr const char* kUnknownType = "unknown_type";
inline constexpr const char* kTooLarge = "too_large";
inline constexpr const char* kTooDeep = "too_deep";
inline constexpr const char* kUnsupportedVersion = "unsupported_version";
inline constexpr const char* kNotAuthenticated = "not_authenticated";
inline constexpr const char* kBadToken = "bad_token";
inline constexpr const char* kBadView = "bad_view";
inline constexpr const char* kRenderFailed = "render_failed";
inline constexpr const char* kSuperseded = "superseded";
inline constexpr const char* kBusy = "busy";
inline constexpr const char* kRateLimited = "rate_limited";
inline constexpr const char* kUnknownScene = "unknown_scene";
inline constexpr const char* kBakeFailed = "bake_failed";
inline constexpr const char* kTooManySessions = "too_many_sessions";
inline constexpr const char* kInternal = "internal";
}  // namespace code

struct ErrorReply {
  std::string code;
  std::string message;
  friend bool operator==(const ErrorReply&, const ErrorReply&) = default;
};

using ReplyBody = std::variant<Welcome, Ok, ErrorReply, SceneInfo, Stats, Bye, SceneList, Progress>;

struct Reply {
  std::optional<std::int64_t> id;  // absent when the request's id could not be read
  ReplyBody body;
  friend bool operator==(const Reply&, const Reply&) = default;
};

// ---- frames -----------------------------------------------------------------------------

struct FrameHeader {
  std::int64_t id = 0;    // id of the render request
  std::uint64_t seq = 0;  // per-session frame counter, from 1
  ImageFormat format = ImageFormat::kPng;
  int width = 0;
  int height = 0;
  double render_ms = 0.0;
  double encode_ms = 0.0;
  bool still = false;  // the still frame that follows interactive (reduced) frames
  friend bool operator==(const FrameHeader&, const FrameHeader&) = default;
};

}  // namespace vlic::protocol
