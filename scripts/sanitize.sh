#!/usr/bin/env bash
# Builds vlic with AddressSanitizer and UndefinedBehaviorSanitizer (VLIC_WITH_SANITIZERS)
# in build-asan/ and runs the unit, integration and numerics labels there: the libraries,
# the tests and the real vlic-server and vlic that the integration tests start. A report
# of either sanitizer fails its test. .ci/run runs it after scripts/test.sh.
# Usage: [VLIC_WERROR=ON] scripts/sanitize.sh [ctest arguments...]
#   (always within -L 'unit|integration|numerics', after -j"$(nproc)")
# -O0 with line tables, but -O1 for the flow module (VLIC_FLOW_FLAGS), where the tests
# spend their time. Measured on 2 cores: all at -O0 with Ninja it built in 527 s against
# 841 s at -O1 with Make (GCC's instrumented optimiser is what costs), but ran the tests
# one at a time in 247 s against 134 s; as it is now, three fresh CI runs built in
# 462-520 s and tested, a test per core, in 116-134 s. The benchmarks, the gl tests (Mesa's JIT code is not instrumented, and they run
# in the Release build) and the reliability suite (its floods measure a fast server) are
# left out.
set -euo pipefail
cd "$(dirname "$0")/.."

build=build-asan
start=$(date +%s)
generator=()
[ -f "$build/CMakeCache.txt" ] || generator=(-G Ninja)
cmake "${generator[@]}" -S . -B "$build" -DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O0 -g1" \
  -DVLIC_FLOW_FLAGS=-O1 -DVLIC_WITH_SANITIZERS=ON -DVLIC_BUILD_BENCH=OFF "-DVLIC_WERROR=${VLIC_WERROR:-OFF}" >/dev/null
cmake --build "$build" -j"$(nproc)" --target unit_flow unit_scene unit_protocol unit_renderer unit_cli unit_frame unit_server \
  numerics_flow integration_server vlic-server vlic
echo "sanitize: built in $(($(date +%s) - start)) s ($build)"
# Every ASan report, and every UBSan one (built with -fno-sanitize-recover), ends its
# process with a failure. A 32 MB quarantine (256 MB by default) keeps freed frames from
# counting as the growth that the server's memory test bounds. Leak checking is off: every
# process that made an EGL context (the server, `vlic-server render`) exits with 112
# bytes in 2 allocations reported from Mesa's code, unloaded by then, so that no
# suppression can name it; the unit programs had no leak when it was on.
export ASAN_OPTIONS="${ASAN_OPTIONS:-quarantine_size_mb=32:detect_leaks=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"
cd "$build"
# Only the labels built here; arguments narrow them further (-R NAME, -j2, ...).
ctest --output-on-failure -j"$(nproc)" -L 'unit|integration|numerics' "$@"
