vlic_module(renderer
  src/gl_object.cpp
  src/egl_context.cpp
  src/view_state.cpp
  src/transfer_function.cpp
  src/classify.cpp
  src/cpu_reference.cpp
  src/slice_geometry.cpp
  src/arrow_plot.cpp
  src/renderer.cpp)
target_link_libraries(vlic_renderer PUBLIC vlic::flow glm::glm PRIVATE OpenGL::EGL OpenGL::OpenGL TBB::tbb meshoptimizer::meshoptimizer)
