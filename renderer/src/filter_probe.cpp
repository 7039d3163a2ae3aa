#include "vlic/renderer/renderer.h"

#include "gl_util.h"
#include "shaders.h"

#include <cmath>
#include <cstdint>
#include <string>

namespace vlic::renderer {

bool filtered_r8_is_quantised() {
  const GlTexture tex = GlTexture::create(GL_TEXTURE_3D);
  const GLuint id = tex.id();
  const std::uint8_t texels[2] = {0, 255};
  glTextureStorage3D(id, 1, GL_R8, 2, 1, 1);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(id, 0, 0, 0, 0, 2, 1, 1, GL_RED, GL_UNSIGNED_BYTE, texels);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  for (GLenum w : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R})
    glTextureParameteri(id, w, GL_CLAMP_TO_EDGE);
  const GlRenderbuffer rb = GlRenderbuffer::create();
  glNamedRenderbufferStorage(rb.id(), GL_RGBA32F, 4, 1);
  const GlFramebuffer fb = GlFramebuffer::create();
  glNamedFramebufferRenderbuffer(fb.id(), GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, rb.id());
  const GlVertexArray vao = GlVertexArray::create();
  const GlProgram p = link(std::string("#version 450 core\n") + shader::kRayVertex, shader::kQuantProbeFragment);
  glBindFramebuffer(GL_FRAMEBUFFER, fb.id());
  glViewport(0, 0, 4, 1);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  glUseProgram(p.id());
  glBindTextureUnit(0, tex.id());
  glUniform1i(glGetUniformLocation(p.id(), "u_tex"), 0);
  glBindVertexArray(vao.id());
  glDrawArrays(GL_TRIANGLES, 0, 3);
  float px[16] = {};
  glReadPixels(0, 0, 4, 1, GL_RGBA, GL_FLOAT, px);
  glBindVertexArray(0);
  glUseProgram(0);
  glBindTextureUnit(0, 0);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  check_gl("filter probe");
  for (int i = 0; i < 4; ++i) {
    const float v = px[4 * i] * 255.0f;
    if (!(std::abs(v - std::round(v)) < 1e-3f)) return false;
  }
  return true;
}

}  // namespace vlic::renderer
