vlic_module(scene
  src/scene_desc.cpp
  src/bake.cpp
  src/bundle_io.cpp
  src/field_vdb.cpp
  src/vdb_io.cpp
  src/contained.cpp
  src/mesh_file.cpp
  src/file_read.cpp
  src/surface.cpp
  src/time_data.cpp
  src/time_volume.cpp)
target_link_libraries(vlic_scene PUBLIC vlic::flow PRIVATE OpenVDB::openvdb nlohmann_json::nlohmann_json TBB::tbb
                      meshoptimizer::meshoptimizer assimp::assimp)

# The contained parser (internal/contained.h): every program that reads a VDB or mesh file
# starts it from its own folder, so every executable depends on it (the root CMakeLists).
add_executable(vlic-reader app/reader.cpp)
target_link_libraries(vlic-reader PRIVATE vlic::scene vlic_warnings vlic_sanitize)
