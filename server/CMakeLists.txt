find_package(ZLIB REQUIRED)

vlic_module(server
  src/image_encode.cpp
  src/token.cpp
  src/render_service.cpp
  src/server.cpp
  src/metrics.cpp
  src/aux_volume.cpp
  src/scene_registry.cpp
  src/session.cpp
  src/render_pool.cpp
  src/png_write.cpp)
target_link_libraries(vlic_server
  PUBLIC vlic::protocol vlic::scene vlic::renderer
  PRIVATE vlic::client_web Boost::headers PkgConfig::OIIO spdlog::spdlog Threads::Threads ZLIB::ZLIB TBB::tbb)

add_executable(vlic-server app/main.cpp)
target_link_libraries(vlic-server PRIVATE vlic::server vlic::scene vlic::renderer vlic::protocol spdlog::spdlog CLI11::CLI11
                      vlic_warnings vlic_sanitize)
