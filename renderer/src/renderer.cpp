#include "vlic/renderer/renderer.h"

#include "vlic/renderer/internal/gl.h"
#include "vlic/renderer/slice_geometry.h"

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <string>

namespace vlic::renderer {

namespace {

constexpr const char* kVertexShader = R"(#version 450 core
layout(location = 0) in vec3 a_pos;
uniform mat4 u_mvp;
uniform vec3 u_box_min;
uniform vec3 u_box_size;
out vec3 v_tex;
void main() {
  v_tex = (a_pos - u_box_min) / u_box_size;
  gl_Position = u_mvp * vec4(a_pos, 1.0);
}
)";

// Post-classification: trilinear sample, then the LUT (entry centres at (i + 0.5) / 256).
// The LUT arrives opacity-corrected for the slice distance and premultiplied (see
// classified_lut), so that interpolating between entries blends premultiplied colours
// and the shader does no per-fragment pow().
constexpr const char* kFragmentShader = R"(#version 450 core
in vec3 v_tex;
uniform sampler3D u_volume;
uniform sampler1D u_lut;
out vec4 frag;
void main() {
  float s = texture(u_volume, v_tex).r;
  frag = texture(u_lut, (s * 255.0 + 0.5) / 256.0);
}
)";

// The LUT's alpha is per voxel length; alpha' = 1 - (1 - alpha)^(spacing / voxel) is the
// opacity of one slice distance. Colours are premultiplied by alpha'. Kept in float: at
// fine slice spacings alpha' is small, and 8 bits would leave a handful of colour levels.
std::array<glm::vec4, 256> classified_lut(const Lut& lut, double spacing_voxels) {
  std::array<glm::vec4, 256> out{};
  for (int i = 0; i < 256; ++i) {
    const double a = lut[i].a / 255.0;
    const double ac = std::clamp(1.0 - std::pow(1.0 - a, spacing_voxels), 0.0, 1.0);
    out[i] = glm::vec4(glm::dvec4(lut[i].r / 255.0 * ac, lut[i].g / 255.0 * ac,
                                  lut[i].b / 255.0 * ac, ac));
  }
  return out;
}

GlShader compile(GLenum type, const char* src) {
  GlShader s = GlShader::adopt(glCreateShader(type));
  glShaderSource(s.id(), 1, &src, nullptr);
  glCompileShader(s.id());
  GLint ok = 0;
  glGetShaderiv(s.id(), GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetShaderInfoLog(s.id(), sizeof log, nullptr, log);
    throw RendererError(std::string("shader compilation failed: ") + log);
  }
  return s;
}

GlProgram link(const char* vs, const char* fs) {
  const GlShader v = compile(GL_VERTEX_SHADER, vs);
  const GlShader f = compile(GL_FRAGMENT_SHADER, fs);
  GlProgram p = GlProgram::adopt(glCreateProgram());
  glAttachShader(p.id(), v.id());
  glAttachShader(p.id(), f.id());
  glLinkProgram(p.id());
  GLint ok = 0;
  glGetProgramiv(p.id(), GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetProgramInfoLog(p.id(), sizeof log, nullptr, log);
    throw RendererError(std::string("program link failed: ") + log);
  }
  return p;
}

void check_gl(const char* where) {
  const GLenum e = glGetError();
  if (e != GL_NO_ERROR) {
    char hex[16];
    std::snprintf(hex, sizeof hex, "0x%04x", e);
    throw RendererError(std::string("GL error ") + hex + " in " + where);
  }
}

bool finite3(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

}  // namespace

void check_view(const ViewState& view, const RendererOptions& opt) {
  auto size = [&](int v, const char* name) {
    if (v < 1 || v > opt.max_image_size) {
      throw RendererError(std::string(name) + " is " + std::to_string(v) + ", must be in [1, " +
                          std::to_string(opt.max_image_size) + "]");
    }
  };
  size(view.width, "width");
  size(view.height, "height");
  const Camera& c = view.camera;
  if (!finite3(c.eye) || !finite3(c.target) || !finite3(c.up)) {
    throw RendererError("camera: eye, target and up must be finite");
  }
  if (!(c.fov_deg > 0.0 && c.fov_deg < 180.0)) throw RendererError("camera.fov_deg must be in (0, 180)");
  const glm::dvec3 f = c.target - c.eye;
  if (!(glm::length(f) > 0.0)) throw RendererError("camera: eye and target coincide");
  if (!(glm::length(glm::cross(glm::normalize(f), c.up)) > 1e-9 * glm::length(c.up))) {
    throw RendererError("camera: up is parallel to the view direction or zero");
  }
  if (!(view.slice_spacing_voxels >= 0.05f && view.slice_spacing_voxels <= 8.0f)) {
    throw RendererError("slice_spacing_voxels must be in [0.05, 8]");
  }
}

FrameMatrices frame_matrices(const Camera& cam, double aspect, const glm::dvec3& lo,
                             const glm::dvec3& hi) {
  const glm::dvec3 f = glm::normalize(cam.target - cam.eye);
  double dmin = INFINITY, dmax = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const glm::dvec3 c((i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z);
    const double t = glm::dot(f, c - cam.eye);
    dmin = std::min(dmin, t);
    dmax = std::max(dmax, t);
  }
  FrameMatrices m;
  m.far_dist = std::max(dmax * 1.01, 1e-6);
  // Near plane just in front of the box, or a small fraction of far when the eye is in
  // (or beside) it: a ratio of 1e-4 keeps depth precision ample for 24-bit depth.
  m.near_dist = std::max(dmin * 0.99, m.far_dist * 1e-4);
  m.view = glm::lookAt(cam.eye, cam.target, cam.up);
  m.projection = glm::perspective(glm::radians(cam.fov_deg), aspect, m.near_dist, m.far_dist);
  return m;
}

SliceRenderer::SliceRenderer(const EglContext& ctx, const RendererOptions& opt) : opt_(opt) {
  ctx.make_current();
  program_ = link(kVertexShader, kFragmentShader);
  GLuint id = 0;
  glCreateVertexArrays(1, &id);
  vao_ = GlVertexArray::adopt(id);
  glCreateBuffers(1, &id);
  vbo_ = GlBuffer::adopt(id);
  glVertexArrayVertexBuffer(vao_.id(), 0, vbo_.id(), 0, sizeof(glm::vec3));
  glEnableVertexArrayAttrib(vao_.id(), 0);
  glVertexArrayAttribFormat(vao_.id(), 0, 3, GL_FLOAT, GL_FALSE, 0);
  glVertexArrayAttribBinding(vao_.id(), 0, 0);
  glCreateTextures(GL_TEXTURE_1D, 1, &id);
  lut_ = GlTexture::adopt(id);
  glTextureStorage1D(lut_.id(), 1, GL_RGBA32F, 256);
  glTextureParameteri(lut_.id(), GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(lut_.id(), GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTextureParameteri(lut_.id(), GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  check_gl("SliceRenderer setup");
}

SliceRenderer::~SliceRenderer() = default;

GpuVolume SliceRenderer::upload(const flow::ByteVolume& vol, const flow::Placement& placement) {
  GLint max3d = 0;
  glGetIntegerv(GL_MAX_3D_TEXTURE_SIZE, &max3d);
  const flow::Dims d = vol.dims();
  if (d.x > max3d || d.y > max3d || d.z > max3d) {
    throw RendererError("volume of " + std::to_string(d.x) + "x" + std::to_string(d.y) + "x" +
                        std::to_string(d.z) + " voxels exceeds this GL's 3D texture limit of " +
                        std::to_string(max3d) + " per axis");
  }
  GpuVolume g;
  g.dims = vol.dims();
  g.placement = placement;
  GLuint id = 0;
  glCreateTextures(GL_TEXTURE_3D, 1, &id);
  g.texture = GlTexture::adopt(id);
  glTextureStorage3D(id, 1, GL_R8, g.dims.x, g.dims.y, g.dims.z);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(id, 0, 0, 0, 0, g.dims.x, g.dims.y, g.dims.z, GL_RED, GL_UNSIGNED_BYTE,
                      vol.data());
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  for (GLenum w : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R}) {
    glTextureParameteri(id, w, GL_CLAMP_TO_EDGE);
  }
  check_gl("volume upload");
  return g;
}

void SliceRenderer::ensure_target(int width, int height) {
  if (fbo_ && width == target_w_ && height == target_h_) return;
  // Forget the old target first, so that a failure below leaves none to reuse.
  fbo_.reset();
  color_.reset();
  target_w_ = target_h_ = 0;
  GLuint id = 0;
  glCreateRenderbuffers(1, &id);
  color_ = GlRenderbuffer::adopt(id);
  glNamedRenderbufferStorage(color_.id(), GL_RGBA8, width, height);
  glCreateFramebuffers(1, &id);
  fbo_ = GlFramebuffer::adopt(id);
  glNamedFramebufferRenderbuffer(fbo_.id(), GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color_.id());
  if (glCheckNamedFramebufferStatus(fbo_.id(), GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    fbo_.reset();
    color_.reset();
    while (glGetError() != GL_NO_ERROR) {
    }
    throw RendererError("framebuffer incomplete at " + std::to_string(width) + "x" +
                        std::to_string(height));
  }
  target_w_ = width;
  target_h_ = height;
}

Image SliceRenderer::render(const GpuVolume& vol, const ViewState& view) {
  check_view(view, opt_);
  while (glGetError() != GL_NO_ERROR) {
    // An error left by an earlier failure is not this frame's.
  }
  ensure_target(view.width, view.height);

  const glm::dvec3 lo = vol.placement.origin;
  const glm::dvec3 size = glm::dvec3(vol.dims.vec()) * vol.placement.spacing;
  const glm::dvec3 hi = lo + size;
  const FrameMatrices m =
      frame_matrices(view.camera, static_cast<double>(view.width) / view.height, lo, hi);
  const double voxel = std::min({vol.placement.spacing.x, vol.placement.spacing.y,
                                 vol.placement.spacing.z});
  const double spacing = voxel * view.slice_spacing_voxels;
  const glm::dvec3 forward = glm::normalize(view.camera.target - view.camera.eye);
  const std::vector<glm::vec3> tris =
      build_slices(lo, hi, view.camera.eye, forward, spacing, m.near_dist);

  glBindFramebuffer(GL_FRAMEBUFFER, fbo_.id());
  glViewport(0, 0, view.width, view.height);
  glDisable(GL_DEPTH_TEST);
  glClearColor(view.background.r, view.background.g, view.background.b, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT);

  if (!tris.empty()) {
    const std::size_t bytes = tris.size() * sizeof(glm::vec3);
    if (bytes > vbo_capacity_) {
      glNamedBufferData(vbo_.id(), static_cast<GLsizeiptr>(bytes), nullptr, GL_STREAM_DRAW);
      vbo_capacity_ = bytes;
    }
    glNamedBufferSubData(vbo_.id(), 0, static_cast<GLsizeiptr>(bytes), tris.data());
    const auto lut = classified_lut(view.lut, view.slice_spacing_voxels);
    glTextureSubImage1D(lut_.id(), 0, 0, 256, GL_RGBA, GL_FLOAT, lut.data());

    glUseProgram(program_.id());
    const glm::mat4 mvp(m.projection * m.view);
    glUniformMatrix4fv(glGetUniformLocation(program_.id(), "u_mvp"), 1, GL_FALSE,
                       glm::value_ptr(mvp));
    glUniform3f(glGetUniformLocation(program_.id(), "u_box_min"), static_cast<float>(lo.x),
                static_cast<float>(lo.y), static_cast<float>(lo.z));
    glUniform3f(glGetUniformLocation(program_.id(), "u_box_size"), static_cast<float>(size.x),
                static_cast<float>(size.y), static_cast<float>(size.z));
    glUniform1i(glGetUniformLocation(program_.id(), "u_volume"), 0);
    glUniform1i(glGetUniformLocation(program_.id(), "u_lut"), 1);
    glBindTextureUnit(0, vol.texture.id());
    glBindTextureUnit(1, lut_.id());
    glEnable(GL_BLEND);
    // Back to front over premultiplied colour; destination alpha stays 1 (opaque frame).
    glBlendFuncSeparate(GL_ONE, GL_ONE_MINUS_SRC_ALPHA, GL_ZERO, GL_ONE);
    glBindVertexArray(vao_.id());
    glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(tris.size()));
    glBindVertexArray(0);
    glDisable(GL_BLEND);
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
