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
                                 const VoxelBox* box, bool depth, const GpuMesh* clip_mesh) {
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
    if (!(slo.x < shi.x && slo.y < shi.y && slo.z < shi.z)) return;
  }
  const double voxel = std::min({vol.placement.spacing.x, vol.placement.spacing.y, vol.placement.spacing.z});
  const glm::dvec3 forward = glm::normalize(view.camera.target - view.camera.eye);
  std::vector<SliceSpan> spans;
  const std::vector<glm::vec3> tris =
      build_slices(slo, shi, view.camera.eye, forward, voxel * view.slice_spacing_voxels, m.near_dist, &spans);
  stats_.slices = static_cast<int>(spans.size());
  if (tris.empty()) return;
  const std::size_t bytes = tris.size() * sizeof(glm::vec3);
  if (bytes > vbo_capacity_) {
    glNamedBufferData(vbo_.id(), static_cast<GLsizeiptr>(bytes), nullptr, GL_STREAM_DRAW);
    vbo_capacity_ = bytes;
  }
  glNamedBufferSubData(vbo_.id(), 0, static_cast<GLsizeiptr>(bytes), tris.data());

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

SlabBins VolumeRenderer::upload_slab_bins(const SlicePass& pass, const GpuMesh& mesh,
                                          const std::vector<float>& planes) {
  // Triangles widened by a thousandth of the slice spacing (bin_into_slabs says why).
  SlabBins bins = bin_into_slabs(mesh.cpu_positions, mesh.cpu_indices, glm::vec3(pass.forward), planes,
                                 static_cast<float>(1e-3 * pass.voxel * pass.view.slice_spacing_voxels));
  const std::vector<std::uint32_t>& slabs = bins.indices;
  const std::size_t slab_bytes = std::max<std::size_t>(4, slabs.size() * sizeof(std::uint32_t));
  if (!slab_indices_) slab_indices_ = GlBuffer::create();
  if (slab_bytes > slab_capacity_) {
    glNamedBufferData(slab_indices_.id(), static_cast<GLsizeiptr>(slab_bytes), nullptr, GL_STREAM_DRAW);
    slab_capacity_ = slab_bytes;
  }
  if (!slabs.empty()) {
    glNamedBufferSubData(slab_indices_.id(), 0, static_cast<GLsizeiptr>(slabs.size() * sizeof(std::uint32_t)),
                         slabs.data());
  }
  // The mesh draws from the slabs' indices until draw_stencilled_slices puts its own back.
  glVertexArrayElementBuffer(mesh.vao.id(), slab_indices_.id());
  return bins;
}

}  // namespace vlic::renderer
