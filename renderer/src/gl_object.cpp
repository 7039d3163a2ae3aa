#include "vlic/renderer/gl_object.h"

#include "vlic/renderer/internal/gl.h"

namespace vlic::renderer::gl_delete {
void texture(unsigned id) {
  glDeleteTextures(1, &id);
}
void buffer(unsigned id) {
  glDeleteBuffers(1, &id);
}
void vertex_array(unsigned id) {
  glDeleteVertexArrays(1, &id);
}
void framebuffer(unsigned id) {
  glDeleteFramebuffers(1, &id);
}
void renderbuffer(unsigned id) {
  glDeleteRenderbuffers(1, &id);
}
void program(unsigned id) {
  glDeleteProgram(id);
}
void shader(unsigned id) {
  glDeleteShader(id);
}
void sampler(unsigned id) {
  glDeleteSamplers(1, &id);
}
}  // namespace vlic::renderer::gl_delete
