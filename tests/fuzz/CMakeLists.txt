# libFuzzer targets for everything that parses untrusted bytes; scripts/fuzz.sh builds and
# runs them (seeds: corpus/<target>/, dictionaries: <target>.dict). Only configured with
# VLIC_BUILD_FUZZ=ON, whose vlic_sanitize instruments the libraries; that tree holds nothing
# else, so building all of it builds the targets.

# vlic_fuzz(NAME LIBS...): bin/NAME from NAME.cpp. A new target is one line here, its seeds
# in corpus/NAME/ and, optionally, NAME.dict; scripts/fuzz.sh runs every fuzz_*.cpp.
function(vlic_fuzz name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} vlic_warnings vlic_sanitize)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endfunction()

vlic_fuzz(fuzz_request vlic::protocol)
vlic_fuzz(fuzz_reply vlic::protocol)
vlic_fuzz(fuzz_frame vlic::protocol)
vlic_fuzz(fuzz_view vlic::protocol)
vlic_fuzz(fuzz_scene vlic::scene)
# The manifest's header is private to scene/ (scene/include/vlic/scene/internal).
vlic_fuzz(fuzz_manifest vlic::scene nlohmann_json::nlohmann_json)

# An OpenVDB file, read through the child-process check (the internal header too).
vlic_fuzz(fuzz_vdb vlic::scene OpenVDB::openvdb)
