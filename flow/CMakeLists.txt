vlic_module(flow
  src/volume.cpp
  src/field.cpp
  src/streamline.cpp
  src/lanes.cpp
  src/noise.cpp
  src/lic.cpp
  src/quantize.cpp
  src/voi.cpp
  src/seed_mesh.cpp
  src/time_surface.cpp
  src/subset.cpp)
target_link_libraries(vlic_flow PUBLIC glm::glm PRIVATE TBB::tbb)
