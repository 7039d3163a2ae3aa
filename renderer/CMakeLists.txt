# The GLSL (renderer/shaders/*.glsl), embedded at build time: an edit to a shader rebuilds
# the renderer, and the library needs no file beside it at run time.
file(GLOB shader_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/shaders/*.glsl)
list(SORT shader_files)
set(shader_source ${CMAKE_CURRENT_BINARY_DIR}/shaders.cpp)
vlic_embed(${shader_source} ${PROJECT_SOURCE_DIR}/cmake/EmbedShaders.cmake
           "Embedding the renderer's shaders (${CMAKE_CURRENT_SOURCE_DIR}/shaders)" ${shader_files})

vlic_module(renderer
  src/gl_object.cpp
  src/malloc_pages.cpp
  src/egl_context.cpp
  src/view_state.cpp
  src/transfer_function.cpp
  src/classify.cpp
  src/cpu_reference.cpp
  src/slice_geometry.cpp
  src/slab_bins.cpp
  src/arrow_plot.cpp
  src/frame.cpp
  src/gl_util.cpp
  src/filter_probe.cpp
  src/upload.cpp
  src/slicing.cpp
  src/ray_casting.cpp
  src/renderer.cpp
  ${shader_source})
# src/: the private headers, for the generated shader source too.
target_include_directories(vlic_renderer PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(vlic_renderer PUBLIC vlic::flow glm::glm PRIVATE OpenGL::EGL OpenGL::OpenGL TBB::tbb meshoptimizer::meshoptimizer)
