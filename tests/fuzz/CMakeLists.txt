# libFuzzer targets for everything that parses untrusted bytes; scripts/fuzz.sh runs them
# (seeds: corpus/<target>/, dictionaries: <target>.dict). Configured in two clang trees,
# whose vlic_sanitize instruments the libraries for libFuzzer's coverage as well as ASan and
# UBSan: the fuzz tree (VLIC_BUILD_FUZZ=ON, scripts/fuzz.sh's own, at -O1, holding nothing
# else, so building all of it builds the targets) and the sanitizer build
# (scripts/sanitize.sh), where the fuzz_smoke test below runs them.
# vlic_fuzz(NAME LIBS...): bin/NAME from NAME.cpp. A new target is one line here, its seeds
# in corpus/NAME/ and, optionally, NAME.dict; scripts/fuzz.sh runs every fuzz_*.cpp. The
# target fuzz_targets builds them all.
add_custom_target(fuzz_targets)
function(vlic_fuzz name)
  add_executable(${name} ${name}.cpp)
  add_dependencies(fuzz_targets ${name})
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
# A mesh file (OBJ, PLY, STL), read through the contained Assimp import.
vlic_fuzz(fuzz_mesh vlic::scene)

# Every target for 30 s, two at once (one a core of CI's two), on the binaries built here
# (--prebuilt); it runs alone under ctest -j, as the fuzzing keeps both cores busy. Leak
# checking stays on for the fuzzers: the empty ASAN_OPTIONS replaces scripts/sanitize.sh's,
# which turn it off for the processes that make an EGL context.
if(NOT VLIC_BUILD_FUZZ)
  add_test(NAME fuzz_smoke
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh --prebuilt --build-dir ${CMAKE_BINARY_DIR} --seconds 30
                   --parallel 2 --summary ${CMAKE_BINARY_DIR}/fuzz-out/summary.json
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(fuzz_smoke PROPERTIES LABELS fuzz TIMEOUT 1200 RUN_SERIAL ON ENVIRONMENT "ASAN_OPTIONS=")
endif()
