vlic_module(frame
  src/view_translate.cpp
  src/loaded_scene.cpp
  src/aux_volume.cpp
  src/time_geometry.cpp
  src/image_encode.cpp
  src/png_write.cpp
  src/gpu_scenes.cpp
  src/render_service.cpp
  src/view_doc.cpp
  src/render_pool.cpp)
target_link_libraries(vlic_frame
  PUBLIC vlic::protocol vlic::scene vlic::renderer
  PRIVATE PkgConfig::OIIO spdlog::spdlog Threads::Threads ZLIB::ZLIB TBB::tbb)
