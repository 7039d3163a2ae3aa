// Ray casting: one fragment a pixel marches front to back, with early ray termination
// and empty-space skipping by bricks.
#include "vlic/renderer/renderer.h"

#include "gl_util.h"
#include "vlic/renderer/internal/frame.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::renderer {

void VolumeRenderer::draw_rays(const GpuVolume& vol, const ViewState& view, const FrameMatrices& m, const VoxelBox* box,
                               bool depth, bool layers, const glm::ivec4* extra) {
  const bool skip = box != nullptr;
  const glm::dvec3 lo = vol.placement.origin;
  const glm::dvec3 size = glm::dvec3(vol.dims.vec()) * vol.placement.spacing;
  const double voxel = std::min({vol.placement.spacing.x, vol.placement.spacing.y, vol.placement.spacing.z});
  const double step = voxel * view.slice_spacing_voxels;
  const Camera& c = view.camera;
  const glm::dvec3 forward = glm::normalize(c.target - c.eye);
  const glm::dvec3 right = glm::normalize(glm::cross(forward, c.up));
  const glm::dvec3 up = glm::cross(right, forward);
  const bool ortho = c.projection == Projection::kOrthographic;
  const double ty = ortho ? 0.5 * c.ortho_height : std::tan(glm::radians(c.fov_deg) * 0.5);
  const double tx = ty * view.width / view.height;

  Variant variant = frame_variant(RenderMethod::kRayCasting, vol, view);
  const bool clip = variant.clip;
  const bool pairs = !variant.packed && vol.ray_pairs;
  const AuxUse use = aux_use(vol, view);
  const bool aux_pairs = use.first && !use.first->masked && use.first->pairs;
  const bool fusion_aux_pairs = use.fusion && !use.fusion->masked && use.fusion->pairs;
  variant.skip = skip;
  variant.depth = depth;
  variant.pairs = pairs;
  variant.aux_pairs = aux_pairs;
  variant.fusion_aux_pairs = fusion_aux_pairs;
  variant.layers = layers;
  const GlProgram& p = program(variant);
  glUseProgram(p.id());
  stats_.read_pairs = pairs;
  stats_.read_aux_pairs = aux_pairs;
  if (pairs) glBindTextureUnit(0, vol.ray_pairs.id());
  if (aux_pairs) glBindTextureUnit(4, use.first->pairs.id());
  if (fusion_aux_pairs) glBindTextureUnit(9, use.fusion->pairs.id());
  if (pairs || aux_pairs || fusion_aux_pairs) glUniform1f(loc(p, "u_layers"), static_cast<float>(vol.dims.z));
  set3(p, "u_eye", c.eye);
  set3(p, "u_forward", forward);
  set3(p, "u_right", right * tx);
  set3(p, "u_up", up * ty);
  glUniform1i(loc(p, "u_ortho"), ortho ? 1 : 0);
  glUniform1f(loc(p, "u_near"), static_cast<float>(m.near_dist));
  glUniform2f(loc(p, "u_viewport"), static_cast<float>(view.width), static_cast<float>(view.height));
  set3(p, "u_box_min", lo);
  set3(p, "u_box_size", size);
  // With skipping, rays run only through the occupied bricks' box (with its one-voxel
  // margin): every sample outside it lies in an empty brick and adds exactly nothing, so
  // the image is the same, and pixels whose rays miss it are not shaded at all.
  const glm::dvec3 ray_lo = box ? lo + glm::dvec3(box->lo) * vol.placement.spacing : lo;
  const glm::dvec3 ray_hi = box ? lo + glm::dvec3(box->hi) * vol.placement.spacing : lo + size;
  set3(p, "u_ray_lo", ray_lo);
  set3(p, "u_ray_hi", ray_hi);
  glUniform1f(loc(p, "u_step"), static_cast<float>(step));
  // The longest ray through the box, plus margin: a bound on the loop, never reached.
  glUniform1i(loc(p, "u_max_steps"), static_cast<GLint>(std::ceil(glm::length(size) / step)) + 4);
  set_classify_uniforms(p, view);
  set_animation(p, vol, view);
  if (clip) set_clip_planes(p, view.clip_planes);
  if (skip) {
    glUniform1i(loc(p, "u_occupancy"), 2);
    set3(p, "u_brick_world", vol.placement.spacing * static_cast<double>(vol.bricks.brick));
    glUniform3i(loc(p, "u_bricks"), vol.bricks.dims.x, vol.bricks.dims.y, vol.bricks.dims.z);
    glBindTextureUnit(2, vol.occupancy.id());
  }
  if (depth) {
    // Read the meshes' depth as a texture: detach it from the target for this pass.
    glNamedFramebufferTexture(fbo_.id(), GL_DEPTH_STENCIL_ATTACHMENT, 0, 0);
    glUniform1i(loc(p, "u_depth"), 3);
    glBindTextureUnit(3, depth_.id());
  }
  if (depth || layers) {
    glUniform2f(loc(p, "u_near_far"), static_cast<float>(m.near_dist), static_cast<float>(m.far_dist));
    glUniform1i(loc(p, "u_depth_ortho"), ortho ? 1 : 0);
  }
  if (layers) {
    // The fragment lists list_fragments() left bound: image unit 0, storage buffer 0.
    glBindImageTexture(0, list_heads_.id(), 0, GL_FALSE, 0, GL_READ_ONLY, GL_R32UI);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, list_nodes_.id());
  }
  // Rays start only on the pixels the ray box covers: the screen rectangle of its corners
  // (all in front of the eye; otherwise every pixel). A pixel outside it would find no
  // intersection after its ray setup.
  // Pixels with translucent layers need a ray too (extra), wherever the box lies.
  glm::ivec4 rect = screen_rect(m, ray_lo, ray_hi, view.width, view.height);
  if (extra) {
    const bool none = rect.z <= rect.x || rect.w <= rect.y;
    rect = none ? *extra
                : glm::ivec4(std::min(rect.x, extra->x), std::min(rect.y, extra->y), std::max(rect.z, extra->z),
                             std::max(rect.w, extra->w));
  }
  glEnable(GL_SCISSOR_TEST);
  glScissor(rect.x, rect.y, rect.z - rect.x, rect.w - rect.y);
  glEnable(GL_BLEND);
  glBlendFuncSeparate(GL_ONE, GL_ONE_MINUS_SRC_ALPHA, GL_ZERO, GL_ONE);
  // The trilinear volumes (LIC or packed, aux volumes, arrival times) through ray_sampler_: with
  // mirror-clamp-to-edge, llvmpipe filters them in float rather than in 8-bit fixed point,
  // about 10% off a sparse frame (RendererOptions::ray_volume_wrap, docs/design.md). The
  // subset texture (unit 6) keeps its nearest filter; clip solids (unit 10) filter too.
  constexpr GLuint kLinearUnits[] = {0, 4, 7, 9, 10};
  for (const GLuint u : kLinearUnits) glBindSampler(u, ray_sampler_.id());
  glBindVertexArray(empty_vao_.id());
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glBindVertexArray(0);
  for (const GLuint u : kLinearUnits) glBindSampler(u, 0);
  glDisable(GL_BLEND);
  glDisable(GL_SCISSOR_TEST);
  if (layers) {
    glBindImageTexture(0, 0, 0, GL_FALSE, 0, GL_READ_ONLY, GL_R32UI);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, 0);
  }
  if (depth) {
    glBindTextureUnit(3, 0);
    glNamedFramebufferTexture(fbo_.id(), GL_DEPTH_STENCIL_ATTACHMENT, depth_.id(), 0);
  }
}

}  // namespace vlic::renderer
