// Move-only RAII wrappers of GL object names (Magnum's GL/Buffer.h pattern). This header
// includes no GL header, so the type properties can be tested without a context.
#pragma once

#include <utility>

namespace vlic::renderer {

/// Tag for constructing a wrapper that holds no GL object (id 0) and needs no context.
struct NoCreateT {
  explicit constexpr NoCreateT() = default;
};
inline constexpr NoCreateT NoCreate{};

using GlDeleter = void (*)(unsigned id);

/// Owns one GL object name. The destructor deletes it (the owning context must be
/// current on this thread) and does nothing for id 0.
template <GlDeleter Delete>
class GlObject {
 public:
  explicit GlObject(NoCreateT) noexcept {}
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

using GlTexture = GlObject<gl_delete::texture>;
using GlBuffer = GlObject<gl_delete::buffer>;
using GlVertexArray = GlObject<gl_delete::vertex_array>;
using GlFramebuffer = GlObject<gl_delete::framebuffer>;
using GlRenderbuffer = GlObject<gl_delete::renderbuffer>;
using GlProgram = GlObject<gl_delete::program>;
using GlShader = GlObject<gl_delete::shader>;
using GlSampler = GlObject<gl_delete::sampler>;

}  // namespace vlic::renderer
