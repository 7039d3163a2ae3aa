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
