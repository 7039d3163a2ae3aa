// Protocol messages into the renderer's plain view state: the one place that translates.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/protocol/messages.h"
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/renderer/view_state.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <compare>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace vlic::frame {

/// A view that the scene or the protocol's rules refuse: a field, clip plane, preset or
/// time volume that is not there. The server answers it as bad_view; the renderer's own
/// checks (renderer::check_view, make_lut) throw renderer::RendererError instead.
class ViewError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Throws renderer::RendererError when `v` cannot be rendered (renderer::check_view, sizes
/// up to `max_image_size` a side) or its camera cannot resolve the volume of the scene
/// `si` (renderer::check_camera_for_volume): a view that would fail every frame.
void check_renderable(const renderer::ViewState& v, const protocol::SceneInfo& si, int max_image_size);

/// Merges a camera command into `cam`: present fields replace, absent ones stay.
void apply_camera(renderer::Camera& cam, const protocol::CameraCmd& c);

/// A camera command with its "fit": kScene starts from `initial`, the other fields apply,
/// then kBox frames `box` (world units) for a view of `aspect` (renderer::frame_box).
void apply_camera_fit(renderer::Camera& cam, const protocol::CameraCmd& c, const renderer::Camera& initial,
                      const std::pair<glm::dvec3, glm::dvec3>& box, double aspect);

/// A renderer camera as the protocol states it.
[[nodiscard]] protocol::CameraState camera_state(const renderer::Camera& c);

/// The box a scene's info names: [origin, origin + dims * spacing], world units.
[[nodiscard]] std::pair<glm::dvec3, glm::dvec3> scene_box(const protocol::SceneInfo& si);

/// A transfer function's points as the protocol carries them.
[[nodiscard]] protocol::TransferFunctionCmd transfer_function_points(const renderer::TransferFunction& tf);

/// The settings of a render request that stay in the view: method, spacing and background.
void apply_render_settings(renderer::ViewState& v, const protocol::RenderCmd& r);

/// Applies a render request's size (and its lasting settings) to a view.
void apply_render(renderer::ViewState& v, const protocol::RenderCmd& r);

/// The table of a transfer-function command; a preset is placed from `histogram` (the
/// scene's 8-bit histogram). Entry 0 is transparent ("outside the volume of interest")
/// unless `show_zero` (fusion: 0 is a value like any other). Throws
/// ViewError for an unknown preset and renderer::RendererError for invalid points.
[[nodiscard]] renderer::Lut transfer_function_lut(const protocol::TransferFunctionCmd& c,
                                                  std::span<const std::uint64_t> histogram, bool show_zero = false);

void apply_clip_planes(renderer::ViewState& v, const protocol::ClipPlaneCmd& c);

/// How the bytes of an aux volume map to its values: [lo, hi] linearly onto 0..255 (the
/// speed), or with `undefined_zero` onto 1..255, byte 0 meaning undefined (a scalar grid).
struct AuxScale {
  double lo = 0.0;
  double hi = 0.0;
  bool undefined_zero = false;
  friend bool operator==(const AuxScale&, const AuxScale&) = default;
};

/// A scalar a scene offers to the voi and fusion messages (LoadedScene::scalars): its
/// name, how its 8-bit volume's bytes map to its values and their 256 bins (fusion
/// presets, clients' editors); the volume itself is among the scene's extras. Its index
/// among the scene's scalars is its aux slot on the GPU (renderer::GpuVolume::aux).
struct SceneScalar {
  std::string name;
  AuxScale scale;
  std::vector<std::uint64_t> histogram;
  friend bool operator==(const SceneScalar&, const SceneScalar&) = default;
};

/// The index of `field` among `scalars`. Throws ViewError naming `what` and the fields
/// the scene offers when it has no such one.
[[nodiscard]] int scalar_slot(const char* what, const std::string& field, std::span<const SceneScalar> scalars);

/// The render-time volume of interest of a voi command over the scalar it names, in that
/// scalar's units (AuxRange::aux its slot); a range that misses [lo, hi] of its scale
/// keeps nothing. With undefined_zero, undefined voxels (byte 0) are outside every range;
/// on the speed's scale byte 0 is speed 0 (where non-finite vectors went), inside a range
/// from lo. Throws ViewError when the scene has no such field.
[[nodiscard]] std::optional<renderer::ViewState::AuxRange> aux_range(const protocol::VoiCmd& c,
                                                                     std::span<const SceneScalar> scalars);

/// Sets the view's fusion table and its slot from a fusion command (a preset is placed
/// from the named scalar's histogram), or removes fusion. Byte 0 shows like any other
/// value, unless it means undefined. Throws ViewError when the scene has no such field.
void apply_fusion(renderer::ViewState& v, const protocol::FusionCmd& c, std::span<const SceneScalar> scalars);

/// The arrow plane of a vector_plane command against the view's clip planes (`attach`
/// puts it on one of them), or none when disabled. Throws ViewError when `attach` names a
/// clip plane the view does not have, renderer::RendererError when the plane is invalid.
[[nodiscard]] std::optional<renderer::ArrowPlane> arrow_plane(const protocol::VectorPlaneCmd& c,
                                                              const std::vector<renderer::ClipPlane>& clips);

/// Animation mode "arrows": frame k sets the arrow plot's phase to
/// (k mod period) / (period - 1), a sawtooth from min_length to max_length. Other modes,
/// and none, leave `arrows` as it is. Throws ViewError when the mode is "arrows" and the
/// view has no arrow plot.
void apply_arrow_animation(std::optional<renderer::ArrowPlane>& arrows,
                           const std::optional<protocol::AnimationCmd>& anim);

/// A scene mesh drawn as context geometry: its index among SceneInfo::meshes, colour and
/// opacity.
struct MeshDraw {
  int mesh = 0;
  std::array<float, 3> color{};
  float opacity = 1.0f;
  friend bool operator==(const MeshDraw&, const MeshDraw&) = default;
};

/// The index of mesh `name` among `meshes`. Throws ViewError naming `what` and the meshes
/// the scene has when there is none of that name.
[[nodiscard]] int mesh_index(const char* what, const std::string& name, std::span<const protocol::MeshInfo> meshes);

/// The solid slot of mesh `index` (how many clip meshes come before it), or -1 when it is
/// not a clip mesh.
[[nodiscard]] int solid_slot(std::span<const protocol::MeshInfo> meshes, int index);

/// The mesh state a session starts with: one mesh message per scene mesh, enabled where
/// the scene shows it, in its colour, opaque.
[[nodiscard]] std::vector<protocol::MeshCmd> initial_meshes(std::span<const protocol::MeshInfo> meshes);

/// Applies a mesh message to a session's mesh state (from initial_meshes): its present
/// fields replace the named mesh's. Throws ViewError when the scene has no such mesh.
void apply_mesh(std::vector<protocol::MeshCmd>& state, const protocol::MeshCmd& c,
                std::span<const protocol::MeshInfo> meshes);

/// The meshes a mesh state draws: the enabled ones, in the scene's order.
[[nodiscard]] std::vector<MeshDraw> mesh_draws(std::span<const protocol::MeshCmd> state);

/// Throws ViewError when a translucent mesh of `draws` meets stencil clipping (`stencil`):
/// the renderer draws neither then.
void check_meshes_with_clip(std::span<const MeshDraw> draws, bool stencil);

/// What a scene offers for animation (its baked time surfaces).
struct TimeInfo {
  int volumes = 0;  // time surfaces after the seed; 0: the scene has none
  double dt = 0.0;  // time between two surfaces
  int bits = 3;     // subset index bits of the colour-table animation
};

/// The time volume stencil clipping draws: surfaces [first, first + width], or (box) the
/// part of the box behind surface `first`.
struct ClipVolumeKey {
  int first = 0;
  int width = 1;
  bool box = false;
  friend bool operator==(const ClipVolumeKey&, const ClipVolumeKey&) = default;
  friend auto operator<=>(const ClipVolumeKey&, const ClipVolumeKey&) = default;
};

/// What time_geometry draws: the surfaces `surfaces` (in their order), or the closed time
/// volume `volume`; in `color`, or each surface in its time's hue (time_hue); with opacity
/// `opacity`.
struct TimeGeometryKey {
  std::vector<int> surfaces;            // show "surfaces"; empty with a volume
  std::optional<ClipVolumeKey> volume;  // show "volume"
  std::optional<std::array<float, 3>> color;
  float opacity = 1.0f;
  friend bool operator==(const TimeGeometryKey&, const TimeGeometryKey&) = default;
  friend auto operator<=>(const TimeGeometryKey&, const TimeGeometryKey&) = default;
};

/// The hue of time surface k of `volumes` + 1 (0 the seed): blue at the seed through
/// cyan, green and yellow to red at the last; linear RGB, full saturation and value.
[[nodiscard]] std::array<float, 3> time_hue(int k, int volumes);

/// Draws at most this many triangles as time geometry in one frame.
inline constexpr long kMaxTimeGeometryTriangles = 8L << 20;

/// What a session's time_geometry and animation state draw, if anything: with animation
/// mode "surfaces" the surface (or volume) of the animation's frame, with the other
/// settings of `g` when it is enabled (else every surface in its hue, opaque). Throws
/// ViewError naming the field when the scene has no time surfaces, a surface or volume is
/// out of range, or the surfaces have more than kMaxTimeGeometryTriangles triangles
/// (`triangles_of(k)`: surface k's count; unused for volumes).
[[nodiscard]] std::optional<TimeGeometryKey> apply_time_geometry(const std::optional<protocol::AnimationCmd>& anim,
                                                                 const std::optional<protocol::TimeGeometryCmd>& g,
                                                                 const TimeInfo& t,
                                                                 const std::function<long(int)>& triangles_of);

/// Applies a session's animation and clip_geometry state to `v` (whose `lut` is the base
/// of the colour-table animation; mode "arrows" is apply_arrow_animation's). Returns the closed volume stencil clipping
/// needs, if any. Throws ViewError naming the field when the scene has no time surfaces, a volume is out of range or
/// join "box" comes without the stencil method, and
/// (`for_frame`) when stencil clipping meets a method other than slicing: the method may
/// still change before the frame.
[[nodiscard]] std::optional<ClipVolumeKey> apply_time(renderer::ViewState& v,
                                                      const std::optional<protocol::AnimationCmd>& anim,
                                                      const std::optional<protocol::ClipGeometryCmd>& clip,
                                                      const TimeInfo& t, bool for_frame = true);

/// Clipping by a clip solid: for a clip_geometry naming a mesh (apply_time leaves those
/// alone; call this after it), sets `v.geometry_clip` (GeometryClip::solid its solid slot)
/// and returns the mesh's index where the stencil method draws it. Throws ViewError when
/// the scene has no such mesh, the mesh is not a clip solid, the animation moves the clip
/// (mode "clip": time volumes only) or (`for_frame`) the stencil method meets another
/// method than slicing.
[[nodiscard]] std::optional<int> apply_mesh_clip(renderer::ViewState& v,
                                                 const std::optional<protocol::AnimationCmd>& anim,
                                                 const std::optional<protocol::ClipGeometryCmd>& clip,
                                                 std::span<const protocol::MeshInfo> meshes, bool for_frame = true);

}  // namespace vlic::frame
