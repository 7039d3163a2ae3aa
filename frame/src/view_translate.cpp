#include "vlic/frame/view_translate.h"

#include "vlic/renderer/renderer.h"

#include <glm/geometric.hpp>

#include <algorithm>

namespace vlic::frame {

void check_renderable(const renderer::ViewState& v, const protocol::SceneInfo& si, int max_image_size) {
  renderer::check_view(v, {max_image_size});
  flow::Placement pl;
  pl.origin = {si.origin[0], si.origin[1], si.origin[2]};
  pl.spacing = {si.spacing[0], si.spacing[1], si.spacing[2]};
  renderer::check_camera_for_volume(v, pl, flow::Dims{si.dims[0], si.dims[1], si.dims[2]});
}

void apply_camera(renderer::Camera& cam, const protocol::CameraCmd& c) {
  auto v = [](const protocol::Vec3& a) { return glm::dvec3(a[0], a[1], a[2]); };
  if (c.eye) cam.eye = v(*c.eye);
  if (c.target) cam.target = v(*c.target);
  if (c.up) cam.up = v(*c.up);
  if (c.fov_deg) cam.fov_deg = *c.fov_deg;
  if (c.orthographic) {
    cam.projection = *c.orthographic ? renderer::Projection::kOrthographic : renderer::Projection::kPerspective;
  }
  if (c.ortho_height) cam.ortho_height = *c.ortho_height;
}

void apply_camera_fit(renderer::Camera& cam, const protocol::CameraCmd& c, const renderer::Camera& initial,
                      const std::pair<glm::dvec3, glm::dvec3>& box, double aspect) {
  if (c.fit == protocol::CameraFit::kScene) cam = initial;
  apply_camera(cam, c);
  if (c.fit == protocol::CameraFit::kBox) cam = renderer::frame_box(box.first, box.second, cam, aspect);
}

protocol::CameraState camera_state(const renderer::Camera& c) {
  auto a = [](const glm::dvec3& v) { return protocol::Vec3{v.x, v.y, v.z}; };
  return {a(c.eye),      a(c.target), a(c.up), c.fov_deg, c.projection == renderer::Projection::kOrthographic,
          c.ortho_height};
}

std::pair<glm::dvec3, glm::dvec3> scene_box(const protocol::SceneInfo& si) {
  const glm::dvec3 lo(si.origin[0], si.origin[1], si.origin[2]);
  const glm::dvec3 extent(si.dims[0] * si.spacing[0], si.dims[1] * si.spacing[1], si.dims[2] * si.spacing[2]);
  return {lo, lo + extent};
}

protocol::TransferFunctionCmd transfer_function_points(const renderer::TransferFunction& tf) {
  protocol::TransferFunctionCmd c;
  for (const auto& p : tf.color) c.color.push_back({p.x, {p.rgb.r, p.rgb.g, p.rgb.b}});
  for (const auto& p : tf.alpha) c.alpha.push_back({p.x, p.alpha});
  return c;
}

void apply_render_settings(renderer::ViewState& v, const protocol::RenderCmd& r) {
  if (r.method) {
    v.method = *r.method == protocol::RenderMethod::kSlicing ? renderer::RenderMethod::kSlicing
                                                             : renderer::RenderMethod::kRayCasting;
  }
  if (r.spacing) v.slice_spacing_voxels = static_cast<float>(*r.spacing);
  if (r.background) v.background = glm::vec3(glm::dvec3((*r.background)[0], (*r.background)[1], (*r.background)[2]));
}

void apply_render(renderer::ViewState& v, const protocol::RenderCmd& r) {
  apply_render_settings(v, r);
  v.width = r.width;
  v.height = r.height;
}

renderer::Lut transfer_function_lut(const protocol::TransferFunctionCmd& c, std::span<const std::uint64_t> histogram,
                                    bool show_zero) {
  renderer::TransferFunction tf;
  if (c.preset) {
    renderer::TfPreset p{};
    if (!renderer::parse_preset(*c.preset, p)) throw ViewError("unknown preset \"" + *c.preset + "\"");
    tf = renderer::preset_transfer_function(p, histogram);
  } else {
    for (const auto& q : c.color) tf.color.push_back({q.x, {q.rgb[0], q.rgb[1], q.rgb[2]}});
    for (const auto& q : c.alpha) tf.alpha.push_back({q.x, q.alpha});
  }
  tf.show_outside = show_zero;
  return renderer::make_lut(tf);
}

void apply_clip_planes(renderer::ViewState& v, const protocol::ClipPlaneCmd& c) {
  v.clip_planes.clear();
  for (const auto& p : c.planes) {
    v.clip_planes.push_back({glm::dvec3(p.normal[0], p.normal[1], p.normal[2]), p.offset});
  }
}

int scalar_slot(const char* what, const std::string& field, std::span<const SceneScalar> scalars) {
  for (std::size_t k = 0; k < scalars.size(); ++k) {
    if (scalars[k].name == field) return static_cast<int>(k);
  }
  std::string offered;
  for (const SceneScalar& s : scalars) offered += (offered.empty() ? "\"" : ", \"") + s.name + "\"";
  throw ViewError(std::string(what) + ".field: this scene offers " +
                  (offered.empty() ? std::string("no scalar field") : offered) + ", not \"" + field + "\"");
}

std::optional<renderer::ViewState::AuxRange> aux_range(const protocol::VoiCmd& c,
                                                       std::span<const SceneScalar> scalars) {
  if (!c.enabled) return std::nullopt;
  const int slot = scalar_slot("voi", c.field, scalars);
  const AuxScale& s = scalars[static_cast<std::size_t>(slot)].scale;
  if (c.max < s.lo || c.min > s.hi) return renderer::ViewState::AuxRange{1.0f, 0.0f, slot};  // lo > hi: nothing
  auto norm = [&](double x) {
    const double t = s.hi > s.lo ? std::clamp((x - s.lo) / (s.hi - s.lo), 0.0, 1.0) : (x > s.lo ? 1.0 : 0.0);
    return static_cast<float>(s.undefined_zero ? (1.0 + 254.0 * t) / 255.0 : t);
  };
  return renderer::ViewState::AuxRange{norm(c.min), norm(c.max), slot};
}

void apply_fusion(renderer::ViewState& v, const protocol::FusionCmd& c, std::span<const SceneScalar> scalars) {
  if (!c.enabled) {
    v.fusion_lut.reset();
    v.fusion_aux = 0;
    return;
  }
  const int slot = scalar_slot("fusion", c.field, scalars);
  const SceneScalar& s = scalars[static_cast<std::size_t>(slot)];
  v.fusion_lut = transfer_function_lut(c.transfer_function, s.histogram, /*show_zero=*/!s.scale.undefined_zero);
  v.fusion_aux = slot;
}

std::optional<renderer::ArrowPlane> arrow_plane(const protocol::VectorPlaneCmd& c,
                                                const std::vector<renderer::ClipPlane>& clips) {
  if (!c.enabled) return std::nullopt;
  renderer::ArrowPlane a;
  a.point = glm::dvec3(c.point[0], c.point[1], c.point[2]);
  a.normal = glm::dvec3(c.normal[0], c.normal[1], c.normal[2]);
  if (c.attach) {
    if (*c.attach >= static_cast<int>(clips.size())) {
      throw ViewError("vector_plane.attach: clip plane " + std::to_string(*c.attach) +
                      " does not exist (the view has " + std::to_string(clips.size()) + ")");
    }
    const renderer::ClipPlane& p = clips[static_cast<std::size_t>(*c.attach)];
    a.normal = p.normal;
    a.point = p.normal * (p.offset / glm::dot(p.normal, p.normal));
  }
  a.stride = c.stride;
  a.min_length = c.min_length;
  a.max_length = c.max_length;
  a.phase = c.phase;
  a.speed_max = c.speed_max;
  renderer::check_arrow_plane(a);
  return a;
}

void apply_arrow_animation(std::optional<renderer::ArrowPlane>& arrows,
                           const std::optional<protocol::AnimationCmd>& anim) {
  if (!anim || anim->mode != protocol::AnimationMode::kArrows) return;
  if (!arrows) {
    throw ViewError(
        "animation: mode \"arrows\" animates the arrow plot's length, and the view has none (enable "
        "vector_plane first)");
  }
  if (anim->period < 2) throw ViewError("animation.period: " + std::to_string(anim->period) + ", must be at least 2");
  arrows->phase = static_cast<double>(anim->frame % anim->period) / (anim->period - 1);
}

namespace {
// The time volume of message `name` (clip_geometry, time_geometry): surfaces
// [volume, volume + width], or with `join_box` the box behind surface `volume` (width 1).
// Its place is checked against the scene's (a volume of width w takes places 0 .. K - w;
// joined with the box, 0 .. K) even where an animation frame moves it: frame k takes place
// k cyclically. Throws ViewError naming the field.
ClipVolumeKey time_volume(const char* name, int volume, int width, bool join_box, const TimeInfo& t,
                          std::optional<int> frame) {
  if (width > t.volumes) {
    throw ViewError(std::string(name) + ".width: " + std::to_string(width) + " surfaces, the scene has " +
                    std::to_string(t.volumes));
  }
  const int places = join_box ? t.volumes + 1 : t.volumes - width + 1;
  if (volume >= places) {
    throw ViewError(join_box
                        ? std::string(name) + ".volume: surface " + std::to_string(volume) + " passes the last (" +
                              std::to_string(t.volumes) + ")"
                        : std::string(name) + ".volume: " + std::to_string(volume) + " + width " +
                              std::to_string(width) + " passes the last surface (" + std::to_string(t.volumes) + ")");
  }
  return ClipVolumeKey{frame ? *frame % places : volume, width, join_box};
}
}  // namespace

namespace {

// The method and side of a clip_geometry.
renderer::ViewState::GeometryClip geometry_clip(const protocol::ClipGeometryCmd& c) {
  renderer::ViewState::GeometryClip g;
  g.method = c.method == protocol::ClipMethod::kStencil ? renderer::ViewState::GeometryClipMethod::kStencil
                                                        : renderer::ViewState::GeometryClipMethod::kTexture;
  g.keep_inside = c.keep_inside;
  return g;
}

// Sets the view's geometry clip; true for the stencil method, which (`for_frame`) needs
// slicing.
bool set_geometry_clip(renderer::ViewState& v, const renderer::ViewState::GeometryClip& g, bool for_frame) {
  v.geometry_clip = g;
  if (g.method != renderer::ViewState::GeometryClipMethod::kStencil) return false;
  if (for_frame && v.method != renderer::RenderMethod::kSlicing) {
    throw ViewError(
        "clip_geometry.method: stencil clipping works per slice; render with method "
        "\"slicing\", or use \"texture\"");
  }
  return true;
}

}  // namespace

std::optional<ClipVolumeKey> apply_time(renderer::ViewState& v, const std::optional<protocol::AnimationCmd>& anim,
                                        const std::optional<protocol::ClipGeometryCmd>& clip, const TimeInfo& t,
                                        bool for_frame) {
  v.subset_animation.reset();
  v.geometry_clip.reset();
  // The time animations; "arrows" needs no time surfaces (apply_arrow_animation).
  const bool animating =
      anim && (anim->mode == protocol::AnimationMode::kLut || anim->mode == protocol::AnimationMode::kClip);
  // A clip solid is apply_mesh_clip's.
  const bool clipping =
      (clip && clip->enabled && clip->mesh.empty()) || (animating && anim->mode == protocol::AnimationMode::kClip);
  if (!animating && !clipping) return std::nullopt;
  if (t.volumes <= 0) {
    throw ViewError(std::string(animating ? "animation" : "clip_geometry") +
                    ": this scene has no time surfaces (its scene file has no time_surfaces section)");
  }
  if (animating && anim->mode == protocol::AnimationMode::kLut) {
    const renderer::Lut table = renderer::make_animation_table(
        v.lut, t.bits, anim->opacity_style ? renderer::AnimationStyle::kOpacity : renderer::AnimationStyle::kColour);
    v.subset_animation =
        renderer::ViewState::SubsetAnimation{renderer::animation_table(table, t.bits, anim->frame), t.bits};
  }
  if (!clipping) return std::nullopt;
  const protocol::ClipGeometryCmd c = clip && clip->enabled && clip->mesh.empty() ? *clip : protocol::ClipGeometryCmd{};
  // One surface joined with the box is a mesh for the stencil method only.
  if (c.join_box && c.method != protocol::ClipMethod::kStencil) {
    throw ViewError(
        "clip_geometry.join: \"box\" is a mesh for the stencil method; the texture "
        "method tests the arrival time between two surfaces (join \"surfaces\")");
  }
  const bool moving = animating && anim->mode == protocol::AnimationMode::kClip;
  const ClipVolumeKey key = time_volume("clip_geometry", c.volume, c.width, c.join_box, t,
                                        moving ? std::optional<int>(anim->frame) : std::nullopt);
  renderer::ViewState::GeometryClip g = geometry_clip(c);
  g.tau_lo = key.first * t.dt;
  g.tau_hi = (key.first + c.width) * t.dt;
  if (!set_geometry_clip(v, g, for_frame)) return std::nullopt;
  return key;
}

std::optional<int> apply_mesh_clip(renderer::ViewState& v, const std::optional<protocol::AnimationCmd>& anim,
                                   const std::optional<protocol::ClipGeometryCmd>& clip,
                                   std::span<const protocol::MeshInfo> meshes, bool for_frame) {
  if (!clip || !clip->enabled || clip->mesh.empty()) return std::nullopt;
  if (anim && anim->mode == protocol::AnimationMode::kClip) {
    throw ViewError("animation: mode \"clip\" moves a time volume, and clip_geometry names the mesh \"" + clip->mesh +
                    "\"");
  }
  const int index = mesh_index("clip_geometry.mesh", clip->mesh, meshes);
  const int slot = solid_slot(meshes, index);
  if (slot < 0) {
    throw ViewError("clip_geometry.mesh: \"" + clip->mesh +
                    "\" is context geometry; a scene marks its clip solids with \"clip\": true");
  }
  renderer::ViewState::GeometryClip g = geometry_clip(*clip);
  g.solid = slot;
  if (!set_geometry_clip(v, g, for_frame)) return std::nullopt;
  return index;
}

int mesh_index(const char* what, const std::string& name, std::span<const protocol::MeshInfo> meshes) {
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    if (meshes[i].name == name) return static_cast<int>(i);
  }
  std::string names;
  for (const auto& m : meshes) names += (names.empty() ? "" : ", ") + m.name;
  throw ViewError(std::string(what) + ": this scene has no mesh \"" + name + "\" (" +
                  (names.empty() ? std::string("it has none") : "it has " + names) + ")");
}

int solid_slot(std::span<const protocol::MeshInfo> meshes, int index) {
  if (index < 0 || static_cast<std::size_t>(index) >= meshes.size() || !meshes[static_cast<std::size_t>(index)].clip) {
    return -1;
  }
  return static_cast<int>(std::count_if(meshes.begin(), meshes.begin() + index, [](const auto& m) { return m.clip; }));
}

std::vector<protocol::MeshCmd> initial_meshes(std::span<const protocol::MeshInfo> meshes) {
  std::vector<protocol::MeshCmd> out;
  for (const auto& m : meshes) out.push_back({m.name, m.show, m.color, 1.0});
  return out;
}

void apply_mesh(std::vector<protocol::MeshCmd>& state, const protocol::MeshCmd& c,
                std::span<const protocol::MeshInfo> meshes) {
  const auto index = static_cast<std::size_t>(mesh_index("mesh.name", c.name, meshes));
  if (state.size() != meshes.size()) state = initial_meshes(meshes);
  protocol::MeshCmd& m = state[index];
  m.enabled = c.enabled;
  if (c.color) m.color = c.color;
  if (c.opacity) m.opacity = c.opacity;
}

void check_meshes_with_clip(std::span<const MeshDraw> draws, bool stencil) {
  if (!stencil) return;
  for (const MeshDraw& d : draws) {
    if (d.opacity < 1.0f) {
      throw ViewError(
          "mesh.opacity: translucent meshes and stencil clipping do not go together (both order the slices' "
          "drawing); use clip_geometry's texture method, or opacity 1");
    }
  }
}

std::vector<MeshDraw> mesh_draws(std::span<const protocol::MeshCmd> state) {
  std::vector<MeshDraw> out;
  for (std::size_t i = 0; i < state.size(); ++i) {
    const protocol::MeshCmd& m = state[i];
    if (!m.enabled) continue;
    const std::array<double, 3> c = m.color.value_or(std::array<double, 3>{0.8, 0.75, 0.7});
    out.push_back({static_cast<int>(i),
                   {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])},
                   static_cast<float>(m.opacity.value_or(1.0))});
  }
  return out;
}

std::array<float, 3> time_hue(int k, int volumes) {
  // Hue from 240 degrees (blue) down to 0 (red), HSV with S = V = 1.
  const double f = volumes > 0 ? std::clamp(static_cast<double>(k) / volumes, 0.0, 1.0) : 0.0;
  const double h = 4.0 * (1.0 - f);  // sextant position, [0, 4]
  const int sextant = std::min(3, static_cast<int>(h));
  const auto x = static_cast<float>(h - sextant);
  switch (sextant) {
    case 0:
      return {1.0f, x, 0.0f};  // red to yellow
    case 1:
      return {1.0f - x, 1.0f, 0.0f};  // yellow to green
    case 2:
      return {0.0f, 1.0f, x};  // green to cyan
    default:
      return {0.0f, 1.0f - x, 1.0f};  // cyan to blue
  }
}

std::optional<TimeGeometryKey> apply_time_geometry(const std::optional<protocol::AnimationCmd>& anim,
                                                   const std::optional<protocol::TimeGeometryCmd>& g, const TimeInfo& t,
                                                   const std::function<long(int)>& triangles_of) {
  const bool animating = anim && anim->mode == protocol::AnimationMode::kSurfaces;
  if (!animating && !(g && g->enabled)) return std::nullopt;
  const char* what = animating ? "animation" : "time_geometry";
  if (t.volumes <= 0) {
    throw ViewError(std::string(what) +
                    ": this scene has no time surfaces (its scene file has no time_surfaces section)");
  }
  const protocol::TimeGeometryCmd c = g && g->enabled ? *g : protocol::TimeGeometryCmd{};
  // The list is checked while an animation overrides it too: it shows once the animation ends.
  for (std::size_t i = 0; i < c.surfaces.size(); ++i) {
    if (c.surfaces[i] > t.volumes) {
      throw ViewError("time_geometry.surfaces[" + std::to_string(i) + "]: surface " + std::to_string(c.surfaces[i]) +
                      " passes the last (" + std::to_string(t.volumes) + ")");
    }
  }
  TimeGeometryKey key;
  if (c.color)
    key.color = std::array<float, 3>{static_cast<float>((*c.color)[0]), static_cast<float>((*c.color)[1]),
                                     static_cast<float>((*c.color)[2])};
  key.opacity = static_cast<float>(c.opacity);
  if (c.show_volume) {
    key.volume = time_volume("time_geometry", c.volume, c.width, c.join_box, t,
                             animating ? std::optional<int>(anim->frame) : std::nullopt);
    return key;
  }
  if (animating) {
    key.surfaces = {anim->frame % (t.volumes + 1)};
  } else if (c.surfaces.empty()) {
    for (int k = 0; k <= t.volumes; ++k) key.surfaces.push_back(k);
  } else {
    key.surfaces = c.surfaces;
  }
  long triangles = 0;
  for (const int k : key.surfaces) triangles += triangles_of(k);
  if (triangles > kMaxTimeGeometryTriangles) {
    throw ViewError(std::string(what) + ": the surfaces have " + std::to_string(triangles) + " triangles, more than " +
                    std::to_string(kMaxTimeGeometryTriangles) + " to draw at once; show fewer");
  }
  return key;
}

}  // namespace vlic::frame
