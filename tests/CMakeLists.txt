find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

# vlic_test(NAME LABEL [PER_SUITE] [SERIAL] [TIMEOUT S] SOURCES... LIBS ...): a test program and
# one ctest test per gtest case (`ctest -N` lists them; a failure names its case), each in
# a process of its own, labelled LABEL; a case that exits 77 (no EGL display for the gl
# cases) is reported as skipped. The cases are listed when ctest runs (PRE_TEST), so that
# building never runs a test program.
#
# PER_SUITE: one ctest test per gtest suite (`Suite.*`) instead, for suites whose fixture
# starts a real server once for all its cases: one process per case would start it again
# for each (about 10 s a case, a fivefold cost measured on 2 cores). The suites are read
# from the TEST(…) and TEST_F(…) lines of the sources, again whenever a source changes,
# and the output still names each case. One more test, NAME.others, runs every case of a
# suite not read here (a TEST_P, say), so that none is left out unseen; with none it runs
# nothing and passes.
#
# SERIAL: its tests run alone under ctest -j (RUN_SERIAL), for suites with wall-clock bounds.
function(vlic_test name label)
  cmake_parse_arguments(T "PER_SUITE;SERIAL" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  set(serial OFF)
  if(T_SERIAL)
    set(serial ON)
  endif()
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest vlic_warnings vlic_sanitize)
  if(NOT T_PER_SUITE)
    gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                         PROPERTIES LABELS ${label} SKIP_RETURN_CODE 77 TIMEOUT ${T_TIMEOUT} RUN_SERIAL ${serial})
    return()
  endif()
  set(suites "")
  foreach(src IN LISTS T_SOURCES)
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${src})
    file(STRINGS ${src} lines REGEX "^TEST(_F)?\\([A-Za-z0-9_]+,")
    foreach(line IN LISTS lines)
      if(line MATCHES "^TEST(_F)?\\(([A-Za-z0-9_]+),")
        list(APPEND suites ${CMAKE_MATCH_2})
      endif()
    endforeach()
  endforeach()
  list(REMOVE_DUPLICATES suites)
  if(NOT suites)
    message(FATAL_ERROR "vlic_test(${name} PER_SUITE): no TEST or TEST_F suite found in ${T_SOURCES}")
  endif()
  set(listed "")
  foreach(suite IN LISTS suites)
    add_test(NAME ${suite}.* COMMAND ${name} --gtest_filter=${suite}.*)
    set_tests_properties(${suite}.* PROPERTIES LABELS ${label} SKIP_RETURN_CODE 77 TIMEOUT ${T_TIMEOUT}
                                               RUN_SERIAL ${serial})
    string(APPEND listed ":${suite}.*")
  endforeach()
  string(SUBSTRING "${listed}" 1 -1 listed)
  add_test(NAME ${name}.others COMMAND ${name} --gtest_filter=-${listed})
  set_tests_properties(${name}.others PROPERTIES LABELS ${label} SKIP_RETURN_CODE 77 TIMEOUT ${T_TIMEOUT}
                                               RUN_SERIAL ${serial})
endfunction()

vlic_test(unit_flow unit SOURCES unit/flow_test.cpp unit/noise_test.cpp unit/time_surface_test.cpp unit/subset_test.cpp unit/solid_test.cpp unit/main.cpp
          LIBS vlic::flow)
vlic_test(unit_scene unit SOURCES unit/scene_test.cpp unit/surface_test.cpp unit/time_scene_test.cpp unit/manifest_test.cpp
          unit/vdb_containment_test.cpp unit/mesh_file_test.cpp unit/main.cpp
          LIBS vlic::scene nlohmann_json::nlohmann_json OpenVDB::openvdb)
target_compile_definitions(unit_scene PRIVATE VLIC_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/unit/data"
                           VLIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
vlic_test(unit_protocol unit SOURCES unit/protocol_test.cpp unit/main.cpp LIBS vlic::protocol)
vlic_test(unit_renderer unit SOURCES unit/renderer_test.cpp unit/arrow_plot_test.cpp unit/slab_bins_test.cpp unit/main.cpp
          LIBS vlic::renderer)
# vlic bench's figures: a header of the thin client, no library of its own.
vlic_test(unit_cli unit SOURCES unit/bench_stats_test.cpp unit/main.cpp)
target_include_directories(unit_cli PRIVATE ${PROJECT_SOURCE_DIR}/client-cli/src)
vlic_test(unit_server unit SOURCES unit/server_test.cpp unit/session_test.cpp unit/main.cpp
          LIBS vlic::server vlic::frame PkgConfig::OIIO ZLIB::ZLIB spdlog::spdlog nlohmann_json::nlohmann_json)

vlic_test(unit_frame unit SOURCES unit/view_doc_test.cpp unit/time_geometry_test.cpp unit/mesh_view_test.cpp unit/main.cpp LIBS vlic::frame)

vlic_test(gl_render gl TIMEOUT 600 SOURCES gl/render_test.cpp gl/method_test.cpp gl/golden_test.cpp gl/animation_test.cpp
          gl/service_test.cpp gl/mesh_clip_test.cpp gl/main.cpp
          LIBS vlic::renderer vlic::scene vlic::frame PkgConfig::OIIO OpenVDB::openvdb)
target_compile_definitions(gl_render PRIVATE
  VLIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VLIC_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden"
  VLIC_GOLDEN_OUT="${CMAKE_BINARY_DIR}/golden-out")

# The real server's fixture and raw client (integration/server_fixture.h), compiled once for
# the two programs that start one.
add_library(vlic_itest_fixture OBJECT integration/server_fixture.cpp)
target_link_libraries(vlic_itest_fixture PUBLIC vlic::protocol Boost::headers PkgConfig::OIIO GTest::gtest
                      PRIVATE vlic_warnings vlic_sanitize)
target_compile_definitions(vlic_itest_fixture PRIVATE
  VLIC_SERVER_BIN="$<TARGET_FILE:vlic-server>"
  VLIC_CLI_BIN="$<TARGET_FILE:vlic>")

vlic_test(integration_server integration PER_SUITE TIMEOUT 300
          SOURCES integration/server_cli_test.cpp integration/sessions_test.cpp integration/scenes_test.cpp
                  unit/main.cpp
          LIBS vlic_itest_fixture Threads::Threads OpenVDB::openvdb)
target_compile_definitions(integration_server PRIVATE
  VLIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VLIC_SERVER_BIN="$<TARGET_FILE:vlic-server>"
  VLIC_CLI_BIN="$<TARGET_FILE:vlic>")
add_dependencies(integration_server vlic-server vlic)

# The threat matrix of docs/reliability.md: floods, hostile input, faults, against the real
# server (the load rows' figures come from bench/reliability_bench, not from tests).
# Its floods and faults check wall-clock bounds (a slow-loris client cut within 9 s): alone.
vlic_test(reliability_server reliability PER_SUITE SERIAL TIMEOUT 300
          SOURCES reliability/flood_test.cpp reliability/threat_test.cpp unit/main.cpp
          LIBS vlic_itest_fixture Threads::Threads OpenVDB::openvdb)
target_include_directories(reliability_server PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/integration)
target_compile_definitions(reliability_server PRIVATE
  VLIC_SERVER_BIN="$<TARGET_FILE:vlic-server>"
  VLIC_CLI_BIN="$<TARGET_FILE:vlic>")
add_dependencies(reliability_server vlic-server vlic)

vlic_test(numerics_flow numerics TIMEOUT 600 SOURCES numerics/flow_numerics_test.cpp unit/main.cpp
          LIBS vlic::flow vlic::scene TBB::tbb)

# The web viewer in Debian's Chromium against a real server (tests/web; npm packages from
# scripts/web-deps.sh). Node's own test runner; the tests share one server and browser. It
# runs alone under ctest -j (scripts/test.sh), since it reports latencies.
find_program(VLIC_NODE node)
if(NOT VLIC_NODE)
  set(VLIC_NODE node)  # the test then fails saying so: scripts/install-deps.sh installs it
endif()
add_test(NAME web_viewer
         COMMAND ${VLIC_NODE} --test --test-concurrency=1 ${CMAKE_CURRENT_SOURCE_DIR}/web/viewer.test.mjs)
set_tests_properties(web_viewer PROPERTIES LABELS web TIMEOUT 600 RUN_SERIAL ON WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  ENVIRONMENT "VLIC_SERVER_BIN=$<TARGET_FILE:vlic-server>;VLIC_WEB_OUT=${CMAKE_BINARY_DIR}/web-test-out")

# The libFuzzer targets and their fuzz_smoke test, in a sanitizer build with clang
# (scripts/sanitize.sh).
if(VLIC_FUZZ_TARGETS)
  add_subdirectory(fuzz)
endif()
