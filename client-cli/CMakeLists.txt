# The thin client: links the protocol only (no flow, scene or renderer); nlohmann_json
# (header-only, the protocol's own) writes `vlic bench --json`.
add_executable(vlic src/main.cpp src/ws_client.cpp src/bench.cpp)
target_link_libraries(vlic PRIVATE vlic::protocol Boost::headers CLI11::CLI11 nlohmann_json::nlohmann_json
                      Threads::Threads vlic_warnings vlic_sanitize)
