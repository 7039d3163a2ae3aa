// VolumeRenderer's set-up, programs and render target, and render(), which puts a frame
// together: the meshes, then slicing.cpp's or ray_casting.cpp's pass, then the read-back.
#include "vlic/renderer/renderer.h"

#include "gl_util.h"
#include "shaders.h"
#include "vlic/renderer/internal/frame.h"

#include <glm/gtc/type_ptr.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

namespace vlic::renderer {

namespace {

constexpr int kMaxAnimationSegments = 32;  // 2^bits, bits <= 5 (check_view)

// The animation texture: the animation table's 256 entries (its segments side by side),
// then the base table's.
std::vector<glm::vec4> animation_texture(const ClassifiedLut& anim, const ClassifiedLut& base) {
  std::vector<glm::vec4> t(anim.begin(), anim.end());
  t.insert(t.end(), base.begin(), base.end());
  return t;
}

// The animation texture of TableFetch::kTexel: rows of 256 entries, row 0 the base table,
// row r >= 1 segment r - 1 (of 2^bits, 2^(8 - bits) entries each) where entry k is the
// segment's linear interpolation at k / 255 of its span: what the filtered path's fetch at
// j * w + v * (w - 1) + 0.5 returns for v = k / 255.
std::vector<glm::vec4> animation_texel_texture(const ClassifiedLut& anim, const ClassifiedLut& base, int bits) {
  const int segments = 1 << bits, width = 256 >> bits;
  std::vector<glm::vec4> t(base.begin(), base.end());
  t.reserve(static_cast<std::size_t>(segments + 1) * 256);
  for (int j = 0; j < segments; ++j) {
    for (int k = 0; k < 256; ++k) {
      const double x = k * (width - 1) / 255.0;
      const int e = std::min(static_cast<int>(x), width - 2);  // width >= 8 (bits <= 5)
      const float f = static_cast<float>(x - e);
      const glm::vec4 a = anim[static_cast<std::size_t>(j * width + e)];
      const glm::vec4 b = anim[static_cast<std::size_t>(j * width + std::min(e + 1, width - 1))];
      t.push_back(a + f * (b - a));
    }
  }
  return t;
}

// A 1D RGBA32F table of `entries`, clamped at its ends.
GlTexture table_texture(int entries, GLint filter) {
  GlTexture t = GlTexture::create(GL_TEXTURE_1D);
  glTextureStorage1D(t.id(), 1, GL_RGBA32F, entries);
  glTextureParameteri(t.id(), GL_TEXTURE_MIN_FILTER, filter);
  glTextureParameteri(t.id(), GL_TEXTURE_MAG_FILTER, filter);
  glTextureParameteri(t.id(), GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  return t;
}
}  // namespace

VolumeRenderer::VolumeRenderer(const EglContext& ctx, const RendererOptions& opt) : opt_(opt) {
  ctx.make_current();
  texel_tables_ =
      opt.table_fetch == TableFetch::kTexel || (opt.table_fetch == TableFetch::kAuto && filtered_r8_is_quantised());
  vao_ = GlVertexArray::create();
  empty_vao_ = GlVertexArray::create();
  vbo_ = GlBuffer::create();
  glVertexArrayVertexBuffer(vao_.id(), 0, vbo_.id(), 0, sizeof(glm::vec3));
  glEnableVertexArrayAttrib(vao_.id(), 0);
  glVertexArrayAttribFormat(vao_.id(), 0, 3, GL_FLOAT, GL_FALSE, 0);
  glVertexArrayAttribBinding(vao_.id(), 0, 0);
  lut_ = table_texture(256, GL_LINEAR);
  fusion_lut_ = table_texture(256, GL_LINEAR);
  // The plain variant of each method now, so that a broken driver fails at start-up.
  (void)program({.method = RenderMethod::kSlicing});
  (void)program({.method = RenderMethod::kRayCasting});
  const std::string mesh_head = std::string("#version 450 core\n") + shader::kMeshShade;
  mesh_program_ = link(shader::kMeshVertex, mesh_head + shader::kMeshFragment);
  stencil_program_ = link(shader::kStencilVertex, shader::kStencilFragment);
  list_program_ = link(shader::kMeshVertex, mesh_head + shader::kMeshListFragment);
  anim_lut_ = table_texture(512, GL_LINEAR);
  anim_texel_lut_ = table_texture((kMaxAnimationSegments + 1) * 256, GL_NEAREST);
  glTextureParameteri(anim_texel_lut_.id(), GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  ray_sampler_ = GlSampler::create();
  const GLuint id = ray_sampler_.id();
  glSamplerParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glSamplerParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  const GLint wrap = opt.ray_volume_wrap == VolumeWrap::kClampToEdge ? GL_CLAMP_TO_EDGE : GL_MIRROR_CLAMP_TO_EDGE;
  for (GLenum axis : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R}) glSamplerParameteri(id, axis, wrap);
  check_gl("VolumeRenderer setup");
}

VolumeRenderer::~VolumeRenderer() = default;

int VolumeRenderer::Variant::key() const {
  return solid << 18 | fusion_aux_pairs << 17 | fusion_aux_masked << 16 | fusion_aux << 15 | layers << 14 |
         aux_pairs << 13 | pairs << 12 | static_cast<int>(method) << 11 | aux_masked << 10 | offaxis << 9 |
         packed << 8 | tau << 7 | anim << 6 | fusion << 5 | aux_range << 4 | masked << 3 | clip << 2 | skip << 1 |
         depth;
}

const GlProgram& VolumeRenderer::program(const Variant& v) {
  const int key = v.key();
  const auto it = programs_.find(key);
  if (it != programs_.end()) return it->second;
  // Each feature is compiled in only where a frame uses it: a frame with every option
  // off runs the plain shader.
  auto def = [](const char* name, bool on) { return std::string("#define ") + name + (on ? " 1\n" : " 0\n"); };
  const std::string head =
      std::string("#version 450 core\n") + def("VLIC_CLIP", v.clip) + def("VLIC_SKIP", v.skip) +
      def("VLIC_DEPTH", v.depth) + def("VLIC_MASKED", v.masked) + def("VLIC_AUX_RANGE", v.aux_range) +
      def("VLIC_FUSION", v.fusion) + def("VLIC_ANIM", v.anim) + def("VLIC_TAU", v.tau) + def("VLIC_SOLID", v.solid) +
      def("VLIC_PACKED", v.packed) + def("VLIC_OFFAXIS", v.offaxis) +
      def("VLIC_AUX_MASKED", v.aux_masked && (v.aux_range || v.fusion)) + def("VLIC_PAIRS", v.pairs) +
      def("VLIC_AUX_PAIRS", v.aux_pairs) + def("VLIC_LAYERS", v.layers) +
      def("VLIC_FUSION_AUX", v.fusion && v.fusion_aux) +
      def("VLIC_FUSION_AUX_MASKED", v.fusion && v.fusion_aux_masked) +
      def("VLIC_FUSION_AUX_PAIRS", v.fusion && v.fusion_aux_pairs) + def("VLIC_TEXEL_LUT", texel_tables_) +
      "#define VLIC_MAX_LAYERS " + std::to_string(kMaxTranslucentLayers) + "\n#define VLIC_MAX_WALK " +
      std::to_string(kMaxTranslucentWalk) + "\n";
  GlProgram p = v.method == RenderMethod::kSlicing
                    ? link(head + shader::kSliceVertex, head + shader::kClassify + shader::kSliceFragment)
                    : link(head + shader::kRayVertex, head + shader::kClassify + shader::kRayFragment);
  return programs_.emplace(key, std::move(p)).first->second;
}

VolumeRenderer::Variant VolumeRenderer::frame_variant(RenderMethod method, const GpuVolume& vol,
                                                      const ViewState& view) {
  const AuxUse use = aux_use(vol, view);
  const bool texture_clip = view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture;
  return {.method = method,
          .clip = !view.clip_planes.empty(),
          .masked = vol.masked,
          .aux_range = view.aux_range.has_value(),
          .fusion = view.fusion_lut.has_value(),
          .anim = view.subset_animation.has_value(),
          .tau = texture_clip && view.geometry_clip->solid < 0,
          .solid = texture_clip && view.geometry_clip->solid >= 0,
          .packed = reads_packed(vol, view),
          .aux_masked = use.first && use.first->masked,
          .fusion_aux = use.fusion != nullptr,
          .fusion_aux_masked = use.fusion && use.fusion->masked};
}

VolumeRenderer::AuxUse VolumeRenderer::aux_use(const GpuVolume& vol, const ViewState& view) {
  // render() has checked that the slots hold volumes.
  AuxUse u;
  if (view.aux_range) {
    u.first = vol.aux_at(view.aux_range->aux);
    if (view.fusion_lut && view.fusion_aux != view.aux_range->aux) u.fusion = vol.aux_at(view.fusion_aux);
  } else if (view.fusion_lut) {
    u.first = vol.aux_at(view.fusion_aux);
  }
  return u;
}

void VolumeRenderer::set_animation(const GlProgram& p, const GpuVolume& vol, const ViewState& view) {
  if (view.subset_animation) {
    if (!vol.packed) glUniform1i(loc(p, "u_subsets"), 6);
    glUniform1i(loc(p, "u_anim_lut"), 8);
    glUniform1i(loc(p, "u_anim_bits"), view.subset_animation->bits);
  }
  if (reads_packed(vol, view)) glUniform1f(loc(p, "u_steps"), static_cast<float>(vol.tau_max / vol.time_dt));
  if (view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture &&
      view.geometry_clip->solid >= 0) {
    glUniform1i(loc(p, "u_solid"), 10);
    glUniform1i(loc(p, "u_keep_inside"), view.geometry_clip->keep_inside ? 1 : 0);
  } else if (view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture) {
    const auto& g = *view.geometry_clip;
    if (!vol.packed) glUniform1i(loc(p, "u_tau"), 7);
    glUniform2f(loc(p, "u_tau_window"), static_cast<float>(g.tau_lo / vol.tau_max),
                static_cast<float>(g.tau_hi / vol.tau_max));
    glUniform1i(loc(p, "u_keep_inside"), g.keep_inside ? 1 : 0);
  }
}

void VolumeRenderer::ensure_target(int width, int height, bool half_float) {
  if (fbo_ && width == target_w_ && height == target_h_ && half_float == target_half_) return;
  // Forget the old target first, so that a failure below leaves none to reuse.
  fbo_.reset();
  color_.reset();
  target_w_ = target_h_ = 0;
  color_ = GlRenderbuffer::create();
  // Half floats for slicing: it blends hundreds of faint slices, and 8 bits per blend
  // would round each one (the error would grow as the slices get finer). The ray caster
  // composites in the shader and writes once: 8 bits lose nothing and read back faster.
  glNamedRenderbufferStorage(color_.id(), half_float ? GL_RGBA16F : GL_RGBA8, width, height);
  fbo_ = GlFramebuffer::create();
  glNamedFramebufferRenderbuffer(fbo_.id(), GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color_.id());
  // Depth of the opaque meshes: a texture, so that the ray caster can read it; with the
  // stencil of geometry clipping beside it.
  depth_.reset();
  depth_ = GlTexture::create(GL_TEXTURE_2D);
  const GLuint id = depth_.id();
  glTextureStorage2D(id, 1, GL_DEPTH32F_STENCIL8, width, height);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTextureParameteri(id, GL_DEPTH_STENCIL_TEXTURE_MODE, GL_DEPTH_COMPONENT);
  glNamedFramebufferTexture(fbo_.id(), GL_DEPTH_STENCIL_ATTACHMENT, id, 0);
  if (glCheckNamedFramebufferStatus(fbo_.id(), GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    fbo_.reset();
    color_.reset();
    depth_.reset();
    // Out of memory (a cgroup's or ulimit -v's limit) fails this request alone: say so.
    bool out_of_memory = false;
    for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) out_of_memory |= e == GL_OUT_OF_MEMORY;
    const double mib = double(width) * height * ((half_float ? 8 : 4) + 8) / (1 << 20);
    char why[96] = "";
    if (out_of_memory) std::snprintf(why, sizeof why, ": out of memory for its %.0f MiB", mib);
    throw RendererError("framebuffer incomplete at " + std::to_string(width) + "x" + std::to_string(height) + why);
  }
  target_w_ = width;
  target_h_ = height;
  target_half_ = half_float;
}

void VolumeRenderer::set_mesh_uniforms(const GlProgram& p, const GpuMesh& mesh, const ViewState& view) {
  glUniform1i(loc(p, "u_lit"), mesh.lit ? 1 : 0);
  glUniform1f(loc(p, "u_opacity"), mesh.opacity);
  // Only arrow plots have anchors to scale about; 1 leaves every vertex where it is.
  glUniform1f(loc(p, "u_length_scale"), mesh.anchors ? static_cast<float>(view.arrow_length_scale) : 1.0f);
  // Surfaces are cut by the clip planes like the volume, so that a plane opens a wall;
  // arrow plots are not (they often lie on a clip plane): their planes keep everything.
  set_clip_planes(p, mesh.clipped ? view.clip_planes : std::vector<ClipPlane>{});
}

void VolumeRenderer::draw_meshes(std::span<const GpuMesh* const> meshes, const ViewState& view,
                                 const FrameMatrices& m) {
  glUseProgram(mesh_program_.id());
  set_mesh_view_uniforms(mesh_program_, view, glm::mat4(m.projection * m.view));
  glUniform2f(loc(mesh_program_, "u_slab"), -kNoSlabDepth, kNoSlabDepth);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  for (std::size_t i = 0; i < view.clip_planes.size(); ++i) glEnable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
  for (const GpuMesh* mesh : meshes) {
    if (!mesh || mesh->index_count == 0 || mesh->opacity < 1.0f) continue;
    set_mesh_uniforms(mesh_program_, *mesh, view);
    glBindVertexArray(mesh->vao.id());
    glDrawElements(GL_TRIANGLES, mesh->index_count, GL_UNSIGNED_INT, nullptr);
  }
  for (int i = 0; i < kMaxClipPlanes; ++i) glDisable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
  glBindVertexArray(0);
  glDisable(GL_DEPTH_TEST);
}

long VolumeRenderer::list_fragments(std::span<const GpuMesh* const> translucent, const ViewState& view,
                                    const FrameMatrices& m) {
  check_gl("the opaque meshes");  // so that an error of theirs is not blamed on the lists
  const int w = view.width, h = view.height;
  if (!list_heads_ || heads_w_ != w || heads_h_ != h) {
    list_heads_.reset();
    heads_w_ = heads_h_ = 0;
    list_heads_ = GlTexture::create(GL_TEXTURE_2D);
    glTextureStorage2D(list_heads_.id(), 1, GL_R32UI, w, h);
    heads_w_ = w;
    heads_h_ = h;
  }
  if (!list_counter_) {
    list_counter_ = GlBuffer::create();
    glNamedBufferStorage(list_counter_.id(), 2 * sizeof(GLuint), nullptr, GL_DYNAMIC_STORAGE_BIT | GL_MAP_READ_BIT);
  }
  // Room for a fragment a pixel to start with; a frame with more grows it to fit, up to
  // kMaxListNodes (beyond, a frame's fragments past that many are not drawn).
  constexpr std::size_t kMaxListNodes = std::size_t{32} << 20;  // 512 MiB of 16-byte nodes
  const std::size_t pixels = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  std::size_t want = std::min(std::max(list_capacity_, pixels), kMaxListNodes);
  const GlProgram& p = list_program_;
  const glm::mat4 mvp(m.projection * m.view);
  std::size_t count = 0;  // fragments listed and dropped
  for (int attempt = 0; attempt < 2; ++attempt) {
    if (want > list_capacity_) {
      list_nodes_.reset();
      list_capacity_ = 0;
      list_nodes_ = GlBuffer::create();
      glNamedBufferStorage(list_nodes_.id(), static_cast<GLsizeiptr>(want * 16), nullptr, 0);
      check_gl("translucent fragment lists");
      list_capacity_ = want;
    }
    // The last pass's (or frame's) image and buffer accesses end before the clears.
    glMemoryBarrier(GL_TEXTURE_UPDATE_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT |
                    GL_ATOMIC_COUNTER_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
    const GLuint empty = 0xFFFFFFFFu, zero[2] = {0, 0};
    glClearTexImage(list_heads_.id(), 0, GL_RED_INTEGER, GL_UNSIGNED_INT, &empty);
    glNamedBufferSubData(list_counter_.id(), 0, sizeof zero, zero);
    glUseProgram(p.id());
    set_mesh_view_uniforms(p, view, mvp);
    glUniform1ui(loc(p, "u_capacity"), static_cast<GLuint>(std::min<std::size_t>(list_capacity_, 0xFFFFFFFEu)));
    glBindImageTexture(0, list_heads_.id(), 0, GL_FALSE, 0, GL_READ_WRITE, GL_R32UI);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, list_nodes_.id());
    glBindBufferBase(GL_ATOMIC_COUNTER_BUFFER, 0, list_counter_.id());
    // Depth-tested against the opaque meshes (before the shader runs), nothing written.
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_FALSE);
    glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
    glDisable(GL_BLEND);
    for (std::size_t i = 0; i < view.clip_planes.size(); ++i) glEnable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
    for (const GpuMesh* mesh : translucent) {
      set_mesh_uniforms(p, *mesh, view);
      glBindVertexArray(mesh->vao.id());
      glDrawElements(GL_TRIANGLES, mesh->index_count, GL_UNSIGNED_INT, nullptr);
    }
    for (int i = 0; i < kMaxClipPlanes; ++i) glDisable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_TRUE);
    glDisable(GL_DEPTH_TEST);
    glBindVertexArray(0);
    glMemoryBarrier(GL_ATOMIC_COUNTER_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT |
                    GL_BUFFER_UPDATE_BARRIER_BIT);
    GLuint counters[2] = {0, 0};  // nodes taken (a few past the capacity: not written), dropped
    glGetNamedBufferSubData(list_counter_.id(), 0, sizeof counters, counters);
    count = std::min<std::size_t>(counters[0], list_capacity_) + counters[1];
    if (count <= list_capacity_) break;
    // More fragments than nodes: those past the end were dropped. Grow (a quarter more
    // than needed, so that a slowly turning view does not grow it every frame) and draw
    // the lists again.
    if (attempt == 0) want = std::min(count + count / 4, kMaxListNodes);
    if (want <= list_capacity_) break;  // at the cap: what fits is drawn
  }
  check_gl("translucent fragment lists");
  stats_.translucent_fragments = static_cast<long>(std::min(count, list_capacity_));
  return stats_.translucent_fragments;
}

Image VolumeRenderer::render(const GpuVolume& vol, const ViewState& view, std::span<const GpuMesh* const> meshes,
                             const GpuMesh* clip_mesh) {
  check_view(view, opt_);
  if (view.subset_animation && !vol.subsets && !vol.packed) {
    throw RendererError("animation: the colour-table animation needs the volume's subsets, and this volume has none");
  }
  if (view.geometry_clip) {
    if (view.geometry_clip->method == ViewState::GeometryClipMethod::kStencil) {
      if (view.method != RenderMethod::kSlicing) {
        throw RendererError(
            "clip_geometry: stencil clipping works per slice and needs the slicing method; use the "
            "texture method with ray casting");
      }
      if (!clip_mesh || clip_mesh->index_count == 0) {
        throw RendererError("clip_geometry: stencil clipping needs a closed mesh, and none was given");
      }
    } else if (view.geometry_clip->solid >= 0) {
      if (!vol.solid_at(view.geometry_clip->solid)) {
        throw RendererError("clip_geometry: texture clipping by solid " + std::to_string(view.geometry_clip->solid) +
                            " needs the volume's solid there, and this volume has none");
      }
    } else if (!vol.arrival && !vol.packed) {
      throw RendererError("clip_geometry: texture clipping needs the volume's arrival times, and this volume has none");
    }
  }
  if (view.aux_range && !vol.aux_at(view.aux_range->aux)) {
    throw RendererError("aux_range needs the volume's aux volume " + std::to_string(view.aux_range->aux) +
                        ", and this volume has none there");
  }
  if (view.fusion_lut && !vol.aux_at(view.fusion_aux)) {
    throw RendererError("fusion needs the volume's aux volume " + std::to_string(view.fusion_aux) +
                        ", and this volume has none there");
  }
  check_sample_range(view, vol.placement, vol.dims);
  std::vector<const GpuMesh*> translucent;
  for (const GpuMesh* g : meshes) {
    if (g && g->index_count > 0 && g->opacity < 1.0f) translucent.push_back(g);
  }
  if (!translucent.empty() && view.method == RenderMethod::kSlicing && view.geometry_clip &&
      view.geometry_clip->method == ViewState::GeometryClipMethod::kStencil) {
    throw RendererError(
        "translucent meshes and stencil clipping do not go together (both cut the slices' order); use texture "
        "clipping, an opaque mesh or ray casting");
  }
  const GpuMesh* stencil_mesh =
      view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kStencil ? clip_mesh : nullptr;
  while (glGetError() != GL_NO_ERROR) {
    // An error left by an earlier failure is not this frame's.
  }
  ensure_target(view.width, view.height, view.method == RenderMethod::kSlicing);
  stats_ = {};

  // The depth range covers the volume and every mesh.
  glm::dvec3 lo = vol.placement.origin;
  glm::dvec3 hi = lo + glm::dvec3(vol.dims.vec()) * vol.placement.spacing;
  for (const GpuMesh* g : meshes) {
    if (!g || g->index_count == 0) continue;
    lo = glm::min(lo, g->lo);
    hi = glm::max(hi, g->hi);
  }
  if (stencil_mesh && stencil_mesh->index_count > 0) {
    // The stencil counts every surface beyond a slice: none may be cut by the far plane.
    lo = glm::min(lo, stencil_mesh->lo);
    hi = glm::max(hi, stencil_mesh->hi);
  }
  const FrameMatrices m = frame_matrices(view.camera, static_cast<double>(view.width) / view.height, lo, hi);

  const ClassifiedLut lut = classified_lut(view.lut, view.lut_shift, view.slice_spacing_voxels);
  glTextureSubImage1D(lut_.id(), 0, 0, 256, GL_RGBA, GL_FLOAT, lut.data());
  std::optional<ClassifiedLut> fusion;
  if (view.fusion_lut) {
    fusion = classified_lut(*view.fusion_lut, 0, view.slice_spacing_voxels);
    glTextureSubImage1D(fusion_lut_.id(), 0, 0, 256, GL_RGBA, GL_FLOAT, fusion->data());
  }
  std::optional<ClassifiedLut> occupancy_lut;
  if (view.subset_animation) {
    const ClassifiedLut anim = classified_lut(view.subset_animation->table, 0, view.slice_spacing_voxels);
    // The one of the two animation textures the shaders read.
    const std::vector<glm::vec4> t =
        texel_tables_ ? animation_texel_texture(anim, lut, view.subset_animation->bits) : animation_texture(anim, lut);
    glTextureSubImage1D(texel_tables_ ? anim_texel_lut_.id() : anim_lut_.id(), 0, 0, static_cast<GLsizei>(t.size()),
                        GL_RGBA, GL_FLOAT, t.data());
    occupancy_lut = animation_occupancy_lut(lut, anim, view.subset_animation->bits);
  }
  // Which bricks the tables leave visible (one pass over the bricks, 32768 at 256^3).
  const AuxUse use = aux_use(vol, view);
  const GpuAux* range_aux = view.aux_range ? use.first : nullptr;
  const GpuAux* fusion_aux = !view.fusion_lut ? nullptr : use.fusion ? use.fusion : use.first;
  std::vector<std::uint8_t> occ =
      brick_occupancy(vol.bricks, occupancy_lut ? *occupancy_lut : lut, range_aux ? &range_aux->bricks : nullptr,
                      view.aux_range ? &*view.aux_range : nullptr, fusion_aux ? &fusion_aux->bricks : nullptr,
                      fusion ? &*fusion : nullptr);
  if (view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture &&
      view.geometry_clip->solid >= 0) {
    // What the solid clips away is empty space too.
    const GpuVolume::GpuSolid* s = vol.solid_at(view.geometry_clip->solid);
    const std::vector<std::uint8_t> t = solid_occupancy(s->bricks, view.geometry_clip->keep_inside);
    for (std::size_t o = 0; o < occ.size(); ++o) occ[o] &= t[o];
  } else if (view.geometry_clip && view.geometry_clip->method == ViewState::GeometryClipMethod::kTexture) {
    // What the time window clips away is empty space too.
    const auto& g = *view.geometry_clip;
    const std::vector<std::uint8_t> t =
        arrival_occupancy(vol.arrival_bricks, g.tau_lo / vol.tau_max, g.tau_hi / vol.tau_max, g.keep_inside);
    for (std::size_t o = 0; o < occ.size(); ++o) occ[o] &= t[o];
  }
  const std::size_t occupied = static_cast<std::size_t>(std::count(occ.begin(), occ.end(), std::uint8_t{1}));
  stats_.occupied_fraction = occ.empty() ? 1.0 : static_cast<double>(occupied) / static_cast<double>(occ.size());
  const bool skip = view.empty_space_skipping && occupied < occ.size();
  stats_.skipped = skip;

  glBindFramebuffer(GL_FRAMEBUFFER, fbo_.id());
  glViewport(0, 0, view.width, view.height);
  glDisable(GL_DEPTH_TEST);
  glClearColor(view.background.r, view.background.g, view.background.b, 1.0f);
  glClearDepth(1.0);
  glClearStencil(0);
  glStencilMask(0xFF);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
  const bool depth = std::any_of(meshes.begin(), meshes.end(),
                                 [](const GpuMesh* g) { return g && g->index_count > 0 && g->opacity >= 1.0f; });
  if (depth) draw_meshes(meshes, view, m);
  // Ray casting composites the translucent meshes' layers; slicing draws them by slab.
  const bool rays = view.method == RenderMethod::kRayCasting;
  const bool layers = rays && !translucent.empty() && list_fragments(translucent, view, m) > 0;
  glm::ivec4 layer_rect{0};
  if (layers) {
    glm::dvec3 tlo(INFINITY), thi(-INFINITY);
    for (const GpuMesh* g : translucent) {
      tlo = glm::min(tlo, g->lo);
      thi = glm::max(thi, g->hi);
    }
    layer_rect = screen_rect(m, tlo, thi, view.width, view.height);
  }
  stats_.read_packed = reads_packed(vol, view);
  glBindTextureUnit(0, vol.packed && !stats_.read_packed ? vol.unpacked.id() : vol.texture.id());
  glBindTextureUnit(1, lut_.id());
  if (use.first) glBindTextureUnit(4, use.first->texture.id());
  if (use.fusion) glBindTextureUnit(9, use.fusion->texture.id());
  glBindTextureUnit(5, fusion_lut_.id());
  if (vol.subsets) glBindTextureUnit(6, vol.subsets.id());
  if (vol.arrival) glBindTextureUnit(7, vol.arrival.id());
  if (view.geometry_clip && view.geometry_clip->solid >= 0 && vol.solid_at(view.geometry_clip->solid)) {
    glBindTextureUnit(10, vol.solid_at(view.geometry_clip->solid)->texture.id());
  }
  glBindTextureUnit(8, texel_tables_ ? anim_texel_lut_.id() : anim_lut_.id());

  if (occupied > 0 || !view.empty_space_skipping) {
    // With skipping, both methods draw only through the occupied bricks' box.
    VoxelBox box;
    if (skip) box = occupied_box(vol.bricks, occ, vol.dims);
    const VoxelBox* within = skip ? &box : nullptr;
    if (view.method == RenderMethod::kSlicing) {
      draw_slices(vol, view, m, within, depth, stencil_mesh, translucent);
    } else {
      if (skip) {
        glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
        glTextureSubImage3D(vol.occupancy.id(), 0, 0, 0, 0, vol.bricks.dims.x, vol.bricks.dims.y, vol.bricks.dims.z,
                            GL_RED_INTEGER, GL_UNSIGNED_BYTE, occ.data());
      }
      draw_rays(vol, view, m, within, depth, layers, layers ? &layer_rect : nullptr);
    }
  } else if (!translucent.empty()) {
    // No volume to draw, but translucent meshes: an empty box's pass draws them alone.
    const VoxelBox none{};
    if (view.method == RenderMethod::kSlicing) {
      draw_slices(vol, view, m, &none, depth, stencil_mesh, translucent);
    } else if (layers) {
      draw_rays(vol, view, m, &none, depth, layers, &layer_rect);
    }
  }

  Image img;
  img.width = view.width;
  img.height = view.height;
  img.rgba.resize(static_cast<std::size_t>(view.width) * view.height * 4);
  std::vector<std::uint8_t> rows(img.rgba.size());
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, view.width, view.height, GL_RGBA, GL_UNSIGNED_BYTE, rows.data());
  check_gl("render");
  // GL's rows run bottom to top; images run top to bottom.
  const std::size_t stride = static_cast<std::size_t>(view.width) * 4;
  for (int y = 0; y < view.height; ++y) {
    std::copy_n(rows.data() + static_cast<std::size_t>(view.height - 1 - y) * stride, stride,
                img.rgba.data() + static_cast<std::size_t>(y) * stride);
  }
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  return img;
}

}  // namespace vlic::renderer
