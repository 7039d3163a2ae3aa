// The GL helpers that slicing, ray casting, the meshes and the uploads share: programs
// from source, the error check, uniforms by name.
#pragma once

#include "vlic/renderer/gl_object.h"
#include "vlic/renderer/internal/gl.h"
#include "vlic/renderer/view_state.h"

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include <string>
#include <vector>

namespace vlic::renderer {

/// The shader of `type` compiled from `src`; throws RendererError with the compiler's log.
[[nodiscard]] GlShader compile(GLenum type, const std::string& src);
/// The program of vertex shader `vs` and fragment shader `fs`; throws RendererError with
/// the compiler's or the linker's log.
[[nodiscard]] GlProgram link(const std::string& vs, const std::string& fs);
/// Throws RendererError naming `where` and the error where glGetError() has one.
void check_gl(const char* where);

[[nodiscard]] GLint loc(const GlProgram& p, const char* name);
void set3(const GlProgram& p, const char* name, const glm::dvec3& v);
/// What classify.glsl reads alike in both methods: the units of the volume (0), its table
/// (1), the aux volume (4) and the fusion table (5), and the aux range. The animation and
/// the time window are VolumeRenderer::set_animation's.
void set_classify_uniforms(const GlProgram& p, const ViewState& view);
/// What the mesh programs (mesh_shade.glsl's users) read alike for every mesh of a frame:
/// u_mvp, u_eye and u_forward (the view direction, which slicing's slabs cut along).
void set_mesh_view_uniforms(const GlProgram& p, const ViewState& view, const glm::mat4& mvp);
/// u_clip: `planes` with unit normals, the unused ones keeping everything; u_clip_count
/// where the program has it.
void set_clip_planes(const GlProgram& p, const std::vector<ClipPlane>& planes);

}  // namespace vlic::renderer
