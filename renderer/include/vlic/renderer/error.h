// The renderer's one error type: what GL, EGL or a view the renderer cannot draw refuses,
// with the reason (and, for a view, the field at fault) in what().
#pragma once

#include <stdexcept>

namespace vlic::renderer {

class RendererError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace vlic::renderer
