// Slicing (paper §3): view-aligned slices through the 3D texture, blended back to front;
// with stencil clipping (paper §7), each slice drawn where a closed mesh's parity says.
#include "vlic/renderer/renderer.h"

#include "gl_util.h"
#include "vlic/renderer/internal/frame.h"
#include "vlic/renderer/internal/slab_bins.h"
#include "vlic/renderer/slice_geometry.h"

#include <glm/geometric.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace vlic::renderer {

namespace {
// `indices` into `buffer` (made on first use), grown to fit: the per-frame slab indices.
void stream_indices(GlBuffer& buffer, std::size_t& capacity, const std::vector<std::uint32_t>& indices) {
  const std::size_t bytes = std::max<std::size_t>(4, indices.size() * sizeof(std::uint32_t));
  if (!buffer) buffer = GlBuffer::create();
  if (bytes > capacity) {
    glNamedBufferData(buffer.id(), static_cast<GLsizeiptr>(bytes), nullptr, GL_STREAM_DRAW);
    capacity = bytes;
  }
  if (!indices.empty()) {
    glNamedBufferSubData(buffer.id(), 0, static_cast<GLsizeiptr>(indices.size() * sizeof(std::uint32_t)),
                         indices.data());
  }
}
}  // namespace

// What the slices of one frame are drawn with (draw_slices sets it up once).
struct VolumeRenderer::SlicePass {
  const GlProgram& program;
  const ViewState& view;
  const FrameMatrices& m;
  const std::vector<SliceSpan>& spans;  // back to front, each slice's triangles in the vertex buffer
  glm::dvec3 forward;                   // the view direction, unit length
  glm::mat4 mvp;
  double voxel;  // the smallest voxel side
  bool depth;    // slices behind an opaque surface are hidden
  GLuint vao;    // the slices' vertex array

  // The slice program's state, again after a stencil pass changed it: the program and its
  // clip distances, the depth test (slices never write depth), blending, the slices' vertices.
  void resume() const {
    glUseProgram(program.id());
    for (std::size_t i = 0; i < view.clip_planes.size(); ++i) glEnable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
    if (depth) {
      glEnable(GL_DEPTH_TEST);
      glDepthFunc(GL_LESS);
    } else {
      glDisable(GL_DEPTH_TEST);
    }
    glDepthMask(GL_FALSE);
    glEnable(GL_BLEND);
    glBindVertexArray(vao);
  }
};

void VolumeRenderer::draw_slices(const GpuVolume& vol, const ViewState& view, const FrameMatrices& m,
                                 const VoxelBox* box, bool depth, const GpuMesh* clip_mesh,
                                 std::span<const GpuMesh* const> translucent) {
  const glm::dvec3 lo = vol.placement.origin;
  const glm::dvec3 size = glm::dvec3(vol.dims.vec()) * vol.placement.spacing;
  // Slices fill only the occupied part of the box when skipping applies.
  glm::dvec3 slo = box ? lo + glm::dvec3(box->lo) * vol.placement.spacing : lo;
  glm::dvec3 shi = box ? lo + glm::dvec3(box->hi) * vol.placement.spacing : lo + size;
  const bool stencil = clip_mesh != nullptr;
  const bool keep_inside = stencil && view.geometry_clip->keep_inside;
  if (keep_inside) {
    // Nothing outside the clip mesh's bounds is kept: slice only their part of the box.
    slo = glm::max(slo, clip_mesh->lo);
    shi = glm::min(shi, clip_mesh->hi);
    if (!(slo.x < shi.x && slo.y < shi.y && slo.z < shi.z)) return;  // (render() refuses translucent meshes here)
  }
  const double voxel = std::min({vol.placement.spacing.x, vol.placement.spacing.y, vol.placement.spacing.z});
  const glm::dvec3 forward = glm::normalize(view.camera.target - view.camera.eye);
  std::vector<SliceSpan> spans;
  const std::vector<glm::vec3> tris =
      build_slices(slo, shi, view.camera.eye, forward, voxel * view.slice_spacing_voxels, m.near_dist, &spans);
  stats_.slices = static_cast<int>(spans.size());
  if (tris.empty() && translucent.empty()) return;
  const std::size_t bytes = tris.size() * sizeof(glm::vec3);
  if (bytes > 0 && bytes > vbo_capacity_) {
    glNamedBufferData(vbo_.id(), static_cast<GLsizeiptr>(bytes), nullptr, GL_STREAM_DRAW);
    vbo_capacity_ = bytes;
  }
  if (bytes > 0) glNamedBufferSubData(vbo_.id(), 0, static_cast<GLsizeiptr>(bytes), tris.data());

  const bool clip = !view.clip_planes.empty();
  // Off-axis opacity correction for perspective views whose widest ray, in the image's
  // corner, has k = 1 / cos(theta) above 1 + 1e-3: scaling a ray's optical depth by k moves
  // its composited colour by at most 2 / e (k - 1) of full scale, so below that the
  // correction changes no pixel by half a level and the frame runs the plain shader.
  const double tan_y = std::tan(glm::radians(view.camera.fov_deg) * 0.5);
  const double tan_x = tan_y * view.width / view.height;
  const bool offaxis =
      view.camera.projection == Projection::kPerspective && std::sqrt(1.0 + tan_x * tan_x + tan_y * tan_y) > 1.0 + 1e-3;
  Variant variant = frame_variant(RenderMethod::kSlicing, vol, view);
  variant.offaxis = offaxis;
  const SlicePass pass{program(variant), view, m, spans, forward, glm::mat4(m.projection * m.view), voxel, depth,
                       vao_.id()};
  pass.resume();
  const GlProgram& p = pass.program;
  glUniformMatrix4fv(loc(p, "u_mvp"), 1, GL_FALSE, glm::value_ptr(pass.mvp));
  set3(p, "u_box_min", lo);
  set3(p, "u_box_size", size);
  set_classify_uniforms(p, view);
  set_animation(p, vol, view);
  if (clip) set_clip_planes(p, view.clip_planes);
  if (offaxis) {
    set3(p, "u_eye_pos", view.camera.eye);
    set3(p, "u_view_dir", forward);
  }
  // Back to front over premultiplied colour; destination alpha stays 1 (opaque frame).
  glBlendFuncSeparate(GL_ONE, GL_ONE_MINUS_SRC_ALPHA, GL_ZERO, GL_ONE);
  if (clip_mesh) {
    draw_stencilled_slices(pass, *clip_mesh, keep_inside);
  } else if (!translucent.empty()) {
    draw_translucent_slices(pass, translucent);
  } else {
    glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(tris.size()));
  }
  glBindVertexArray(0);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  glDepthMask(GL_TRUE);
  for (int i = 0; i < kMaxClipPlanes; ++i) glDisable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
}

void VolumeRenderer::draw_stencilled_slices(const SlicePass& pass, const GpuMesh& mesh, bool keep_inside) {
  // Westermann's frame-buffer locking, per slice: the parity of the closed mesh's
  // surfaces beyond the slice (odd inside) is in the stencil, and the slice is drawn where
  // it says. The parity is kept up incrementally: back to front, each slice adds (INVERT)
  // only the mesh between it and the previous slice, so the mesh is rasterised once per
  // frame in all, not once per slice, and the stencil is never cleared in between (the
  // two clip distances of neighbouring slabs are exact negatives: no surface is counted
  // twice or missed). Slices outside the mesh's depth range need no pass.
  const glm::ivec4 r = screen_rect(pass.m, mesh.lo, mesh.hi, pass.view.width, pass.view.height);
  double dmin = INFINITY, dmax = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const glm::dvec3 c((i & 1) ? mesh.hi.x : mesh.lo.x, (i & 2) ? mesh.hi.y : mesh.lo.y,
                       (i & 4) ? mesh.hi.z : mesh.lo.z);
    const double t = glm::dot(pass.forward, c - pass.view.camera.eye);
    dmin = std::min(dmin, t);
    dmax = std::max(dmax, t);
  }
  const double base = glm::dot(pass.forward, pass.view.camera.eye);
  glUseProgram(stencil_program_.id());
  glUniformMatrix4fv(loc(stencil_program_, "u_mvp"), 1, GL_FALSE, glm::value_ptr(pass.mvp));
  set3(stencil_program_, "u_forward", pass.forward);
  const GLint slice_loc = loc(stencil_program_, "u_plane");
  const GLint prev_loc = loc(stencil_program_, "u_prev");
  float prev = 3.0e38f;  // the first slab reaches to infinity
  // The triangles of each slab between the planes of consecutive slices in the mesh's
  // depth range (planes descend, back to front): one index range per slice, so a slice
  // processes only the triangles that reach into its slab (the clip distances cut them
  // exactly). Meshes without a CPU copy draw whole per slice.
  std::vector<float> planes;
  for (const SliceSpan& sp : pass.spans) {
    if (sp.depth >= dmin && sp.depth <= dmax) planes.push_back(static_cast<float>(base + sp.depth));
  }
  const bool binned = !mesh.cpu_indices.empty() && !planes.empty();
  const SlabBins bins = binned ? upload_slab_bins(pass, mesh, planes) : SlabBins{};
  std::size_t slab = 0;
  glEnable(GL_STENCIL_TEST);
  glScissor(r.x, r.y, r.z - r.x, r.w - r.y);
  stats_.stencil_triangles = mesh.index_count / 3;
  std::size_t i = 0;
  while (i < pass.spans.size()) {
    const SliceSpan& sp = pass.spans[i];
    if (sp.depth < dmin || sp.depth > dmax) {
      // Entirely outside the mesh: all of it kept (exterior) or none (interior). Draw the
      // run of such slices in one call.
      std::size_t j = i;
      while (j < pass.spans.size() && (pass.spans[j].depth < dmin || pass.spans[j].depth > dmax)) ++j;
      if (!keep_inside) {
        glDisable(GL_STENCIL_TEST);
        glDisable(GL_SCISSOR_TEST);
        pass.resume();
        const int last = pass.spans[j - 1].first + pass.spans[j - 1].count;
        glDrawArrays(GL_TRIANGLES, sp.first, last - sp.first);
        glEnable(GL_STENCIL_TEST);
      }
      i = j;
      continue;
    }
    ++stats_.stencil_slices;
    // 1. the mesh between this slice and the previous one, into the stencil only.
    const auto plane = static_cast<float>(base + sp.depth);
    glUseProgram(stencil_program_.id());
    for (int c = 0; c < kMaxClipPlanes; ++c) glDisable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(c));
    glUniform1f(slice_loc, plane);
    glUniform1f(prev_loc, prev);
    prev = plane;
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
    glStencilFunc(GL_ALWAYS, 0, 1);
    glStencilOp(GL_KEEP, GL_KEEP, GL_INVERT);
    glStencilMask(1);
    glBindVertexArray(mesh.vao.id());
    if (binned) {
      const GLsizei count = static_cast<GLsizei>(3 * (bins.first[slab + 1] - bins.first[slab]));
      if (count > 0) {
        glDrawElements(GL_TRIANGLES, count, GL_UNSIGNED_INT,
                       reinterpret_cast<const void*>(static_cast<std::uintptr_t>(3 * bins.first[slab]) * 4));
      }
    } else {
      glDrawElements(GL_TRIANGLES, mesh.index_count, GL_UNSIGNED_INT, nullptr);
    }
    ++slab;
    // 2. the slice where the stencil says (outside the mesh's rectangle it is 0).
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glStencilMask(0);
    glStencilFunc(GL_EQUAL, keep_inside ? 1 : 0, 1);
    if (keep_inside) glEnable(GL_SCISSOR_TEST);
    pass.resume();
    glDrawArrays(GL_TRIANGLES, sp.first, sp.count);
    ++i;
  }
  glDisable(GL_STENCIL_TEST);
  glDisable(GL_SCISSOR_TEST);
  glStencilMask(0xFF);
  if (binned) glVertexArrayElementBuffer(mesh.vao.id(), mesh.indices.id());
}

void VolumeRenderer::draw_translucent_slices(const SlicePass& pass, std::span<const GpuMesh* const> translucent) {
  // Back to front, slab k of the triangles (between slice k and the one behind it) goes
  // before slice k, and what lies in front of the last slice after it: each translucent
  // fragment is blended over everything behind it and under everything in front, to the
  // slab (the stencil pass's per-fragment cut, so that no fragment is in two slabs or in
  // none). Runs of slices with no triangle between them are drawn in one call.
  const double base = glm::dot(pass.forward, pass.view.camera.eye);
  std::vector<float> planes;
  planes.reserve(pass.spans.size() + 1);
  for (const SliceSpan& sp : pass.spans) planes.push_back(static_cast<float>(base + sp.depth));
  planes.push_back(-kNoSlabDepth);  // the front slab: up to the eye
  // Every mesh's slabs, one after the other in one index buffer.
  std::vector<SlabBins> bins;
  std::vector<std::uint32_t> all;
  std::vector<std::size_t> offset;  // of each mesh's indices in `all`
  for (const GpuMesh* mesh : translucent) {
    bins.push_back(bin_into_slabs(mesh->cpu_positions, mesh->cpu_indices, glm::vec3(pass.forward), planes,
                                  static_cast<float>(1e-3 * pass.voxel * pass.view.slice_spacing_voxels)));
    offset.push_back(all.size());
    all.insert(all.end(), bins.back().indices.begin(), bins.back().indices.end());
  }
  // Within a slab, the meshes go back to front by their boxes' centres.
  std::vector<std::size_t> order(translucent.size());
  std::vector<double> centre(translucent.size());
  for (std::size_t j = 0; j < order.size(); ++j) {
    order[j] = j;
    centre[j] = glm::dot(pass.forward, 0.5 * (translucent[j]->lo + translucent[j]->hi));
  }
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) { return centre[x] > centre[y]; });
  stream_indices(translucent_indices_, translucent_capacity_, all);
  for (const GpuMesh* mesh : translucent) glVertexArrayElementBuffer(mesh->vao.id(), translucent_indices_.id());
  auto has_slab = [&](std::size_t k) {
    for (const SlabBins& b : bins) {
      if (b.first[k + 1] > b.first[k]) return true;
    }
    return false;
  };
  // Slab k: between planes[k] and planes[k - 1] (the first reaching to infinity).
  // The mesh program's uniforms of the frame, once: a slab changes only u_slab.
  glUseProgram(mesh_program_.id());
  set_mesh_view_uniforms(mesh_program_, pass.view, pass.mvp);
  pass.resume();
  auto draw_slab = [&](std::size_t k) {
    glUseProgram(mesh_program_.id());
    glUniform2f(loc(mesh_program_, "u_slab"), planes[k], k == 0 ? kNoSlabDepth : planes[k - 1]);
    for (std::size_t i = 0; i < pass.view.clip_planes.size(); ++i) glEnable(GL_CLIP_DISTANCE0 + static_cast<GLenum>(i));
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_FALSE);
    glEnable(GL_BLEND);
    for (const std::size_t j : order) {
      const SlabBins& b = bins[j];
      const GLsizei count = static_cast<GLsizei>(3 * (b.first[k + 1] - b.first[k]));
      if (count == 0) continue;
      set_mesh_uniforms(mesh_program_, *translucent[j], pass.view);
      glBindVertexArray(translucent[j]->vao.id());
      glDrawElements(GL_TRIANGLES, count, GL_UNSIGNED_INT,
                     reinterpret_cast<const void*>((offset[j] + 3 * std::size_t{b.first[k]}) * 4));
    }
    ++stats_.translucent_slabs;
    pass.resume();
  };
  std::size_t i = 0;
  while (i < pass.spans.size()) {
    if (has_slab(i)) draw_slab(i);
    // Slice i, with the following slices that have no triangle in front of them.
    std::size_t j = i + 1;
    while (j < pass.spans.size() && !has_slab(j)) ++j;
    const int last = pass.spans[j - 1].first + pass.spans[j - 1].count;
    glDrawArrays(GL_TRIANGLES, pass.spans[i].first, last - pass.spans[i].first);
    i = j;
  }
  if (has_slab(pass.spans.size())) draw_slab(pass.spans.size());
  for (const GpuMesh* mesh : translucent) glVertexArrayElementBuffer(mesh->vao.id(), mesh->indices.id());
}

SlabBins VolumeRenderer::upload_slab_bins(const SlicePass& pass, const GpuMesh& mesh,
                                          const std::vector<float>& planes) {
  // Triangles widened by a thousandth of the slice spacing (bin_into_slabs says why).
  SlabBins bins = bin_into_slabs(mesh.cpu_positions, mesh.cpu_indices, glm::vec3(pass.forward), planes,
                                 static_cast<float>(1e-3 * pass.voxel * pass.view.slice_spacing_voxels));
  stream_indices(slab_indices_, slab_capacity_, bins.indices);
  // The mesh draws from the slabs' indices until draw_stencilled_slices puts its own back.
  glVertexArrayElementBuffer(mesh.vao.id(), slab_indices_.id());
  return bins;
}

}  // namespace vlic::renderer
