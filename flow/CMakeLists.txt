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
  src/subset.cpp
  src/solid.cpp)
target_link_libraries(vlic_flow PUBLIC glm::glm PRIVATE TBB::tbb)
# The numerical kernels, where the tests spend their time, may be optimised more than the rest.
separate_arguments(vlic_flow_flags UNIX_COMMAND "${VLIC_FLOW_FLAGS}")
target_compile_options(vlic_flow PRIVATE ${vlic_flow_flags})
