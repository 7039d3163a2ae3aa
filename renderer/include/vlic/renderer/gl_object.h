// Move-only RAII wrappers of GL object names (Magnum's GL/Buffer.h pattern), each type
// tied to the glCreate* and glDelete* of its kind. This header includes no GL header, so
// the type properties can be tested without a context.
#pragma once

#include <utility>

namespace vlic::renderer {

/// Tag for constructing a wrapper that holds no GL object (id 0) and needs no context.
struct NoCreateT {
  explicit constexpr NoCreateT() = default;
};
inline constexpr NoCreateT NoCreate{};

/// Makes one name: `kind` is the texture's target or the shader's type, unused by the others.
using GlCreator = unsigned (*)(unsigned kind);
using GlDeleter = void (*)(unsigned id);

/// Owns one GL object name. The destructor deletes it (the owning context must be
/// current on this thread) and does nothing for id 0.
template <GlCreator Create, GlDeleter Delete>
class GlObject {
 public:
  explicit GlObject(NoCreateT) noexcept {}
  /// A new object of this type's kind, owned from the start (a context must be current):
  /// `kind` is the texture's target (GL_TEXTURE_3D, ...) or the shader's type, unused by
  /// the others. Unlike a glCreate* call beside adopt(), the name cannot be made by one
  /// kind's call and deleted by another's.
  [[nodiscard]] static GlObject create(unsigned kind = 0) { return adopt(Create(kind)); }
  /// Takes ownership of an existing name.
  static GlObject adopt(unsigned id) noexcept {
    GlObject o{NoCreate};
    o.id_ = id;
    return o;
  }
  GlObject(const GlObject&) = delete;
  GlObject& operator=(const GlObject&) = delete;
  GlObject(GlObject&& o) noexcept : id_(std::exchange(o.id_, 0u)) {}
  GlObject& operator=(GlObject&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, 0u);
    }
    return *this;
  }
  ~GlObject() { reset(); }

  [[nodiscard]] unsigned id() const noexcept { return id_; }
  explicit operator bool() const noexcept { return id_ != 0; }
  /// Gives up ownership without deleting.
  [[nodiscard]] unsigned release() noexcept { return std::exchange(id_, 0u); }
  void reset() noexcept {
    if (id_ != 0) Delete(std::exchange(id_, 0u));
  }

 private:
  unsigned id_ = 0;
};

namespace gl_create {
unsigned texture(unsigned target);
unsigned buffer(unsigned);
unsigned vertex_array(unsigned);
unsigned framebuffer(unsigned);
unsigned renderbuffer(unsigned);
unsigned program(unsigned);
unsigned shader(unsigned type);
unsigned sampler(unsigned);
}  // namespace gl_create

namespace gl_delete {
void texture(unsigned id);
void buffer(unsigned id);
void vertex_array(unsigned id);
void framebuffer(unsigned id);
void renderbuffer(unsigned id);
void program(unsigned id);
void shader(unsigned id);
void sampler(unsigned id);
}  // namespace gl_delete

using GlTexture = GlObject<gl_create::texture, gl_delete::texture>;
using GlBuffer = GlObject<gl_create::buffer, gl_delete::buffer>;
using GlVertexArray = GlObject<gl_create::vertex_array, gl_delete::vertex_array>;
using GlFramebuffer = GlObject<gl_create::framebuffer, gl_delete::framebuffer>;
using GlRenderbuffer = GlObject<gl_create::renderbuffer, gl_delete::renderbuffer>;
using GlProgram = GlObject<gl_create::program, gl_delete::program>;
using GlShader = GlObject<gl_create::shader, gl_delete::shader>;
using GlSampler = GlObject<gl_create::sampler, gl_delete::sampler>;

}  // namespace vlic::renderer
