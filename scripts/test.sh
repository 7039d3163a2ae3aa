#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and runs every test label
# (unit, gl, integration, reliability, numerics, web, fuzz).
# Usage: [VLIC_WERROR=ON] scripts/test.sh [ctest arguments...]   (after -j"$(nproc)")
#   VLIC_WERROR=ON  compiler warnings are errors (CI sets it; .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh
scripts/web-deps.sh
# Ninja for a new build folder (it overlaps the compiling of one target with the linking of
# the one before); a folder configured earlier keeps its generator.
generator=()
[ -f build/CMakeCache.txt ] || generator=(-G Ninja)
cmake "${generator[@]}" -S . -B build -DCMAKE_BUILD_TYPE=Release "-DVLIC_WERROR=${VLIC_WERROR:-OFF}"
cmake --build build -j"$(nproc)"
cd build
# A test per core; fuzz_smoke and web_viewer run alone (RUN_SERIAL, tests/CMakeLists.txt).
ctest --output-on-failure -j"$(nproc)" "$@"
