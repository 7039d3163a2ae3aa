# Benchmarks: programs that measure and print Markdown; bench/run.sh writes the figures
# into docs/performance.md. Never timed tests.
add_executable(vlic-bench-render render_bench.cpp)
target_link_libraries(vlic-bench-render PRIVATE vlic::renderer vlic::scene vlic::frame
                      CLI11::CLI11 vlic_warnings)

add_executable(vlic-bench-error error_bench.cpp)
target_link_libraries(vlic-bench-error PRIVATE vlic::flow vlic::scene vlic::frame vlic::renderer OpenVDB::openvdb TBB::tbb CLI11::CLI11
                      vlic_warnings)

add_executable(vlic-bench-lic lic_bench.cpp)
target_link_libraries(vlic-bench-lic PRIVATE vlic::flow vlic::scene TBB::tbb CLI11::CLI11 vlic_warnings)

add_executable(vlic-bench-anim anim_bench.cpp)
target_link_libraries(vlic-bench-anim PRIVATE vlic::renderer vlic::scene vlic::frame CLI11::CLI11 vlic_warnings)

# The memory a voxel and load_scene to first frame of cached scenes, extras at the load or lazy.
add_executable(vlic-bench-load load_bench.cpp)
target_link_libraries(vlic-bench-load PRIVATE vlic::frame vlic::scene vlic::renderer spdlog::spdlog CLI11::CLI11
                      vlic_warnings)

# The bake by slabs against the whole bake: vlic-server bake processes of its own.
add_executable(vlic-bench-slabs slab_bench.cpp)
target_link_libraries(vlic-bench-slabs PRIVATE nlohmann_json::nlohmann_json spdlog::spdlog CLI11::CLI11 vlic_warnings)

# Writes docs/reliability.md whole: it starts vlic-server processes of its own (--server).
add_executable(vlic-bench-reliability reliability_bench.cpp)
target_link_libraries(vlic-bench-reliability PRIVATE vlic::protocol vlic::scene Boost::headers Threads::Threads
                      OpenVDB::openvdb nlohmann_json::nlohmann_json CLI11::CLI11 vlic_warnings)
