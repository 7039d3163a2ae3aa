# Interface targets carrying warning and sanitizer flags (pbrt-v4's pbrt_warnings).
add_library(vlic_warnings INTERFACE)
target_compile_options(vlic_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                       -Wno-unused-parameter -Wno-missing-field-initializers)
if(VLIC_WERROR)
  target_compile_options(vlic_warnings INTERFACE -Werror)
endif()

add_library(vlic_sanitize INTERFACE)
# Clang's UBSan reports the cast of a flag value to a node pointer in TBB's
# concurrent_hash_map (cmake/ubsan-ignore.txt says why it is benign): that one check is
# left out of that one header; ASan and the other checks still instrument it.
set(VLIC_UBSAN_IGNORE ${PROJECT_SOURCE_DIR}/cmake/ubsan-ignore.txt)
if(VLIC_FUZZ_TARGETS)
  # libFuzzer's coverage instrumentation without its main() (the fuzz targets link that,
  # tests/fuzz), plus ASan and UBSan; a UBSan report stops the run like a crash.
  target_compile_options(vlic_sanitize INTERFACE -fsanitize=fuzzer-no-link,address,undefined
                         -fno-omit-frame-pointer -fno-sanitize-recover=undefined
                         -fsanitize-ignorelist=${VLIC_UBSAN_IGNORE})
  target_link_options(vlic_sanitize INTERFACE -fsanitize=address,undefined)
elseif(VLIC_WITH_SANITIZERS)
  # A UBSan report stops the program (as an ASan one does), so that it fails its test.
  target_compile_options(vlic_sanitize INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                         -fno-sanitize-recover=undefined)
  target_link_options(vlic_sanitize INTERFACE -fsanitize=address,undefined)
endif()

# vlic_module(NAME SOURCES...): a library in folder NAME, namespace vlic::NAME, public
# headers under NAME/include/vlic/NAME.
function(vlic_module name)
  add_library(vlic_${name} ${ARGN})
  add_library(vlic::${name} ALIAS vlic_${name})
  target_include_directories(vlic_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(vlic_${name} PRIVATE vlic_warnings vlic_sanitize)
  set_target_properties(vlic_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

# vlic_embed(OUT SCRIPT COMMENT FILES...): writes the source OUT at build time by
# `cmake -P SCRIPT` with -DFILES (the list) and -DOUT, again whenever one of FILES or
# SCRIPT changes, so that an edit to an embedded file rebuilds what embeds it.
function(vlic_embed out script comment)
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${CMAKE_COMMAND} "-DFILES=${ARGN}" -DOUT=${out} -P ${script}
    DEPENDS ${ARGN} ${script}
    COMMENT "${comment}"
    VERBATIM)
endfunction()

# vlic_every_program_needs_the_reader(): every executable of the tree (but vlic-reader)
# depends on vlic-reader, which the VDB and mesh readers start from the program's own
# folder: building any one program or test builds the reader beside it.
function(vlic_every_program_needs_the_reader)
  set(dirs ${CMAKE_CURRENT_SOURCE_DIR})
  while(dirs)
    list(POP_FRONT dirs dir)
    get_property(sub DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
    list(APPEND dirs ${sub})
    get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
    foreach(t IN LISTS targets)
      get_target_property(type ${t} TYPE)
      if(type STREQUAL "EXECUTABLE" AND NOT t STREQUAL "vlic-reader")
        add_dependencies(${t} vlic-reader)
      endif()
    endforeach()
  endwhile()
endfunction()
