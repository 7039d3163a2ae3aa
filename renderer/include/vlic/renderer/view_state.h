// The renderer's plain view state: what one frame needs. The server translates protocol
// messages into these structs; the renderer never sees the protocol.
#pragma once

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

namespace vlic::renderer {

enum class Projection : std::uint8_t { kPerspective, kOrthographic };

struct Camera {
  glm::dvec3 eye{2.2, 1.6, 2.6};     // world units
  glm::dvec3 target{0.5, 0.5, 0.5};  // world units, != eye
  glm::dvec3 up{0.0, 1.0, 0.0};      // not parallel to target - eye
  double fov_deg = 30.0;             // perspective: vertical field of view, degrees, (0, 180)
  Projection projection = Projection::kPerspective;
  double ortho_height = 1.0;  // orthographic: visible height, world units, > 0
  friend bool operator==(const Camera&, const Camera&) = default;
};

/// The ray through the point (nx, ny) of normalised device coordinates ([-1, 1], y up):
/// from the eye for a perspective camera, from the eye plane along the view direction for
/// an orthographic one. `dir` is unit length; depth along the view direction is measured
/// from the eye plane in both cases.
struct CameraRay {
  glm::dvec3 origin;
  glm::dvec3 dir;
};
[[nodiscard]] CameraRay camera_ray(const Camera& cam, double aspect, double nx, double ny);

/// A camera that frames the box [lo, hi] in a view of `aspect` (width / height): `like`'s
/// view direction (eye - target; the default camera's where that is zero or not finite),
/// up, projection and field of view, aimed at the box's centre from the distance at which
/// the box's bounding sphere just fits the narrower of the vertical and horizontal fields
/// of view (orthographic: the sphere's diameter fits the narrower side, the eye 3 radii
/// from the centre). So the whole box is in view from any direction. `up` is replaced by
/// the axis least along the view direction where it is parallel to it. Throws nothing; a
/// degenerate box gets a bounding sphere of radius 1e-9.
[[nodiscard]] Camera frame_box(const glm::dvec3& lo, const glm::dvec3& hi, const Camera& like, double aspect = 1.0);

/// 256-entry RGBA lookup table, straight (not premultiplied) alpha. Alpha is the opacity
/// of one voxel-length of material; the renderer corrects it for its sample distance.
using Lut = std::array<glm::u8vec4, 256>;

/// The default table: luminance ramp over the middle of the 8-bit range (48..208) with a
/// fairly high opacity rising along it from 0.20 to 0.35 per voxel length (the paper's
/// "opaque" setting, §4 Fig. 3 left), slightly tinted; entry 0 (outside the volume of
/// interest) is transparent.
[[nodiscard]] Lut default_lut();

/// `lut` with entries 1..255 rotated cyclically by `shift` (entry i shows what entry
/// i - shift held, modulo 255); entry 0, "outside the volume of interest", stays put.
/// The colour-table animation of paper §6 shifts the table one step per frame.
[[nodiscard]] Lut shift_lut(const Lut& lut, int shift);

/// How the GL renderer samples the volume.
enum class RenderMethod : std::uint8_t {
  kSlicing,     ///< view-aligned 3D-texture slices, back to front (paper §3)
  kRayCasting,  ///< one ray per pixel, front to back, early ray termination
};
[[nodiscard]] const char* to_string(RenderMethod m);

/// A clip plane in world space: points with dot(normal, x) >= offset are kept. Flip both
/// signs to keep the other side. `normal` need not be unit length but must not be zero.
struct ClipPlane {
  glm::dvec3 normal{0.0, 0.0, 1.0};
  double offset = 0.0;
  friend bool operator==(const ClipPlane&, const ClipPlane&) = default;
};
inline constexpr int kMaxClipPlanes = 6;

/// How many aux volumes a GpuVolume holds: the slots of AuxRange::aux and
/// ViewState::fusion_aux.
inline constexpr int kMaxAuxVolumes = 8;
/// Clip solids a volume holds beside it (GpuVolume::solids; texture clipping by a mesh).
inline constexpr int kMaxSolids = 4;

struct ViewState {
  Camera camera;
  int width = 640;                            // pixels, [1, max_image_size]
  int height = 400;                           // pixels, [1, max_image_size]
  glm::vec3 background{0.08f, 0.08f, 0.10f};  // linear RGB in [0, 1]
  /// Ray casting by default: with early termination it was faster than slicing on every
  /// row of docs/performance.md on llvmpipe (1.1x sparse to 9x dense), for the same
  /// picture within the errors of docs/error-vs-runtime.md.
  RenderMethod method = RenderMethod::kRayCasting;
  /// Distance between slices (slicing) or samples along a ray (ray casting), in units of
  /// the smallest voxel side, [0.05, 8].
  float slice_spacing_voxels = 1.0f;
  Lut lut = default_lut();
  int lut_shift = 0;  // see shift_lut; any integer
  /// Arrow plots (meshes uploaded with anchors, VolumeRenderer::upload_arrows) drawn at this
  /// fraction of the length they were built with, each scaled about its start: the arrows'
  /// length animation (paper §5) without a new mesh per frame. (0, 1].
  double arrow_length_scale = 1.0;
  std::vector<ClipPlane> clip_planes;  // at most kMaxClipPlanes
  /// Skip regions the transfer function makes fully transparent (min/max bricks). Exact:
  /// only regions that contribute nothing are skipped.
  bool empty_space_skipping = true;
  /// Volume of interest at render time (paper §5): only samples whose value in aux
  /// volume `aux` (GpuVolume::aux's slot; the server's are a scene's scalar grids and the
  /// speed) lies in [lo, hi] are drawn, values normalised to [0, 1]; lo > hi draws
  /// nothing. Needs that aux volume.
  struct AuxRange {
    float lo = 0.0f;
    float hi = 1.0f;
    int aux = 0;  // [0, kMaxAuxVolumes)
    friend bool operator==(const AuxRange&, const AuxRange&) = default;
  };
  std::optional<AuxRange> aux_range;
  /// Fusion (paper §4, §8): aux volume `fusion_aux` classified by its own table and
  /// composited with the LIC per sample (the LIC's colour in front: c = c_lic + (1 -
  /// a_lic) c_aux). Outside the LIC's volume of interest only the aux volume shows. Needs
  /// that aux volume; it may be another than aux_range's (paper §8, Fig. 15: anatomy
  /// fused, cut by flow speed).
  std::optional<Lut> fusion_lut;
  int fusion_aux = 0;  // [0, kMaxAuxVolumes)
  /// Colour-table animation (paper §6, Fig. 7): voxels with a subset (the volume's subset
  /// texture, see VolumeRenderer::upload_subsets) are classified through `table`, split into
  /// 2^bits segments of 2^(8 - bits) entries; subset s uses segment (s - 1) mod 2^bits, the
  /// LIC value picks the entry within it, interpolated only inside the segment, and the
  /// subset is the nearest voxel's, so that no colour bleeds into a neighbouring subset.
  /// Frame k is the table rotated by k segments (animation_table). Voxels without a subset
  /// use `lut`.
  struct SubsetAnimation {
    Lut table{};
    int bits = 3;  // [1, 5]: the table texture has 2^5 segment rows and the base table
    friend bool operator==(const SubsetAnimation&, const SubsetAnimation&) = default;
  };
  std::optional<SubsetAnimation> subset_animation;
  /// Clipping by a closed time volume (paper §7). kStencil: the closed mesh given to
  /// render() goes into the stencil buffer slab by slab, the part between each slice in
  /// its depth range and the previous one (Westermann's frame-buffer locking; slicing
  /// only). kTexture: the arrival-time texture (upload_arrival) is tested
  /// per sample against the window [tau_lo, tau_hi] (both methods; cost independent of any
  /// mesh). `keep_inside` false keeps the exterior instead. `solid` >= 0: clipping by a
  /// closed mesh instead of a time volume (paper §5, §7: a user's clip solid); kStencil
  /// draws the mesh given to render(), kTexture tests the volume's solid `solid`
  /// (VolumeRenderer::upload_solid: its sample at least 1/2 is inside) and ignores the
  /// time window.
  enum class GeometryClipMethod : std::uint8_t { kStencil, kTexture };
  struct GeometryClip {
    GeometryClipMethod method = GeometryClipMethod::kTexture;
    bool keep_inside = true;
    double tau_lo = 0.0;  // texture: the kept arrival times, in the arrival volume's time unit
    double tau_hi = 0.0;
    int solid = -1;  // -1: a time volume; else [0, kMaxSolids)
    friend bool operator==(const GeometryClip&, const GeometryClip&) = default;
  };
  std::optional<GeometryClip> geometry_clip;
};

/// Frame `frame` of a colour-table animation: `table` (2^bits segments) rotated cyclically
/// by `frame` whole segments, so that what segment j showed at frame 0 is shown by segment
/// j + frame (the colours move downstream, one subset per frame).
[[nodiscard]] Lut animation_table(const Lut& table, int bits, int frame);

/// The paper's two tables (Fig. 7): kColour gives every segment its own hue over a
/// luminance ramp with `base`'s opacity; kOpacity (the LA table) keeps `base`'s colours and
/// shifts an opacity pulse through the subsets: the first segment at `base`'s opacity, the
/// last two (the subsets just behind it, upstream) at 1/2 and 1/4 of it, the rest hidden,
/// so that subsets appear in turn and fade out behind the front (one trail segment when
/// there are only two).
enum class AnimationStyle : std::uint8_t { kColour, kOpacity };
[[nodiscard]] Lut make_animation_table(const Lut& base, int bits, AnimationStyle style);

/// A CPU image, RGBA8, rows top to bottom.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgba;  // width * height * 4 bytes
  friend bool operator==(const Image&, const Image&) = default;
};

}  // namespace vlic::renderer
