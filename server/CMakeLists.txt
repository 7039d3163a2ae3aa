vlic_module(server
  src/token.cpp
  src/server.cpp
  src/metrics.cpp
  src/scene_registry.cpp
  src/session.cpp)
target_link_libraries(vlic_server
  PUBLIC vlic::frame vlic::protocol vlic::scene
  PRIVATE vlic::client_web Boost::headers spdlog::spdlog Threads::Threads)

add_executable(vlic-server app/main.cpp)
target_link_libraries(vlic-server PRIVATE vlic::server vlic::frame vlic::scene vlic::renderer vlic::protocol spdlog::spdlog
                      CLI11::CLI11 vlic_warnings vlic_sanitize)
