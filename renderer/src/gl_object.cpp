#include "vlic/renderer/gl_object.h"

#include "vlic/renderer/internal/gl.h"

namespace vlic::renderer {

namespace {
// One name of a kind that glCreate* makes without a target.
template <void (*Create)(GLsizei, GLuint*)>
unsigned create_one() {
  GLuint id = 0;
  Create(1, &id);
  return id;
}
}  // namespace

namespace gl_create {
unsigned texture(unsigned target) {
  GLuint id = 0;
  glCreateTextures(target, 1, &id);
  return id;
}
unsigned buffer(unsigned) {
  return create_one<glCreateBuffers>();
}
unsigned vertex_array(unsigned) {
  return create_one<glCreateVertexArrays>();
}
unsigned framebuffer(unsigned) {
  return create_one<glCreateFramebuffers>();
}
unsigned renderbuffer(unsigned) {
  return create_one<glCreateRenderbuffers>();
}
unsigned program(unsigned) {
  return glCreateProgram();
}
unsigned shader(unsigned type) {
  return glCreateShader(type);
}
unsigned sampler(unsigned) {
  return create_one<glCreateSamplers>();
}
}  // namespace gl_create

namespace gl_delete {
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
}  // namespace gl_delete

}  // namespace vlic::renderer
