#include "gl_util.h"

#include "vlic/renderer/error.h"

#include <glm/geometric.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/vec4.hpp>

#include <cstdio>

namespace vlic::renderer {

namespace {
// Throws RendererError saying `what` and the info log where the shader's or program's
// `status` (compile or link) is not set.
void check_status(GLuint id, GLenum status, void (*get)(GLuint, GLenum, GLint*),
                  void (*get_log)(GLuint, GLsizei, GLsizei*, GLchar*), const char* what) {
  GLint ok = 0;
  get(id, status, &ok);
  if (!ok) {
    char log[2048];
    get_log(id, sizeof log, nullptr, log);
    throw RendererError(std::string(what) + log);
  }
}
}  // namespace

GlShader compile(GLenum type, const std::string& src) {
  GlShader s = GlShader::create(type);
  const char* p = src.c_str();
  glShaderSource(s.id(), 1, &p, nullptr);
  glCompileShader(s.id());
  check_status(s.id(), GL_COMPILE_STATUS, glGetShaderiv, glGetShaderInfoLog, "shader compilation failed: ");
  return s;
}

GlProgram link(const std::string& vs, const std::string& fs) {
  const GlShader v = compile(GL_VERTEX_SHADER, vs);
  const GlShader f = compile(GL_FRAGMENT_SHADER, fs);
  GlProgram p = GlProgram::create();
  glAttachShader(p.id(), v.id());
  glAttachShader(p.id(), f.id());
  glLinkProgram(p.id());
  check_status(p.id(), GL_LINK_STATUS, glGetProgramiv, glGetProgramInfoLog, "program link failed: ");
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

GLint loc(const GlProgram& p, const char* name) {
  return glGetUniformLocation(p.id(), name);
}
void set3(const GlProgram& p, const char* name, const glm::dvec3& v) {
  glUniform3f(loc(p, name), static_cast<float>(v.x), static_cast<float>(v.y), static_cast<float>(v.z));
}

void set_classify_uniforms(const GlProgram& p, const ViewState& view) {
  glUniform1i(loc(p, "u_volume"), 0);
  glUniform1i(loc(p, "u_lut"), 1);
  if (!view.aux_range && !view.fusion_lut) return;
  glUniform1i(loc(p, "u_aux"), 4);
  if (view.aux_range) glUniform2f(loc(p, "u_aux_range"), view.aux_range->lo, view.aux_range->hi);
  if (view.fusion_lut) glUniform1i(loc(p, "u_fusion_lut"), 5);
  // Fusion's own aux volume, where the variant reads another slot than aux_range's
  // (elsewhere the location is -1 and GL ignores the call).
  if (view.fusion_lut) glUniform1i(loc(p, "u_fusion_aux"), 9);
}

void set_mesh_view_uniforms(const GlProgram& p, const ViewState& view, const glm::mat4& mvp) {
  glUniformMatrix4fv(loc(p, "u_mvp"), 1, GL_FALSE, glm::value_ptr(mvp));
  set3(p, "u_eye", view.camera.eye);
  set3(p, "u_forward", glm::normalize(view.camera.target - view.camera.eye));
}

void set_clip_planes(const GlProgram& p, const std::vector<ClipPlane>& planes) {
  // Unit normals: the distances the shaders compute are then in world units.
  glm::vec4 u[kMaxClipPlanes];
  for (int i = 0; i < kMaxClipPlanes; ++i) u[i] = glm::vec4(0.0f, 0.0f, 0.0f, -1.0f);  // keeps all
  for (std::size_t i = 0; i < planes.size(); ++i) {
    const double len = glm::length(planes[i].normal);
    u[i] = glm::vec4(glm::dvec4(planes[i].normal / len, planes[i].offset / len));
  }
  glUniform4fv(loc(p, "u_clip"), kMaxClipPlanes, glm::value_ptr(u[0]));
  const GLint count = loc(p, "u_clip_count");
  if (count >= 0) glUniform1i(count, static_cast<GLint>(planes.size()));
}

}  // namespace vlic::renderer
