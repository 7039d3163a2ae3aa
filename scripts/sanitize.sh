#!/usr/bin/env bash
# Builds vlic with clang under AddressSanitizer and UndefinedBehaviorSanitizer
# (VLIC_WITH_SANITIZERS) in build-asan/, with the libFuzzer targets beside it, and runs the
# unit, integration, numerics and fuzz labels there: the libraries, the tests and the real
# vlic-server and vlic that the integration tests start, then every fuzz target for 30 s
# (fuzz_smoke). A report of either sanitizer fails its test. scripts/test.sh runs it after
# the Release tests (.ci/run through it).
# Usage: [VLIC_WERROR=ON] scripts/sanitize.sh [ctest arguments...]
#   (always within -L 'unit|integration|numerics|fuzz', after -j"$(nproc)")
# -O0 with line tables, but -O1 for the flow module (VLIC_FLOW_FLAGS), where the tests
# spend their time. Clang rather than GCC: one instrumented build serves the tests and the
# fuzz targets (a separate -O1 fuzz tree took 184-242 s more), and it builds faster, on 2
# cores in 311 s where GCC took 462-520 s at -O0 and 841 s at -O1. Clang builds the flow
# module's portable eight-lane loops (its AVX2 path is GCC's), so these tests cover the
# path that the Release build's do not. The benchmarks, the gl
# tests (Mesa's JIT code is not instrumented, and they run in the Release build) and the
# reliability suite (its floods measure a fast server) are left out.
set -euo pipefail
cd "$(dirname "$0")/.."

build=build-asan
if ! command -v clang++ >/dev/null; then
  echo "sanitize: no clang++ on PATH (scripts/install-deps.sh installs Debian's clang)" >&2
  exit 1
fi
# A folder configured with another compiler (GCC, before) cannot switch: start it again.
if [ -f "$build/CMakeCache.txt" ] && ! grep -q '^CMAKE_CXX_COMPILER:[A-Z]*=.*clang++' "$build/CMakeCache.txt"; then
  echo "sanitize: $build was configured with another compiler; configuring it again with clang"
  rm -rf "$build"
fi
start=$(date +%s)
generator=()
[ -f "$build/CMakeCache.txt" ] || generator=(-G Ninja)
CC=clang CXX=clang++ cmake "${generator[@]}" -S . -B "$build" -DCMAKE_BUILD_TYPE=Release \
  "-DCMAKE_CXX_FLAGS_RELEASE=-O0 -gline-tables-only" -DVLIC_FLOW_FLAGS=-O1 -DVLIC_WITH_SANITIZERS=ON \
  -DVLIC_SANITIZER_FUZZ=ON -DVLIC_BUILD_BENCH=OFF "-DVLIC_WERROR=${VLIC_WERROR:-OFF}" >/dev/null
cmake --build "$build" -j"$(nproc)" --target unit_flow unit_scene unit_protocol unit_renderer unit_cli unit_frame unit_server \
  numerics_flow integration_server vlic-server vlic fuzz_targets
echo "sanitize: built in $(($(date +%s) - start)) s ($build)"
# Every ASan report, and every UBSan one (built with -fno-sanitize-recover), ends its
# process with a failure. A 32 MB quarantine (256 MB by default) keeps freed frames from
# counting as the growth that the server's memory test bounds. Leak checking is off: every
# process that made an EGL context (the server, `vlic-server render`) exits with 112
# bytes in 2 allocations reported from Mesa's code, unloaded by then, so that no
# suppression can name it; the unit programs had no leak when it was on. fuzz_smoke sets
# its own (tests/fuzz/CMakeLists.txt), with leak checking.
export ASAN_OPTIONS="${ASAN_OPTIONS:-quarantine_size_mb=32:detect_leaks=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"
cd "$build"
# Only the labels built here; arguments narrow them further (-R NAME, -j2, ...).
ctest --output-on-failure -j"$(nproc)" -L 'unit|integration|numerics|fuzz' "$@"
