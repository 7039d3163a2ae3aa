# The thin client: links the protocol only (no flow, scene or renderer).
add_executable(vlic src/main.cpp src/ws_client.cpp)
target_link_libraries(vlic PRIVATE vlic::protocol Boost::headers CLI11::CLI11 Threads::Threads
                      vlic_warnings vlic_sanitize)
