#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and runs the unit, gl,
# integration, reliability, numerics and web labels there, then scripts/sanitize.sh: the
# unit, integration and numerics labels again under ASan and UBSan, and the fuzz label (the
# libFuzzer targets, built in that same clang tree).
# Usage: [VLIC_WERROR=ON] [VLIC_SANITIZE=OFF] scripts/test.sh [ctest arguments...]
#   ctest arguments go to both ctest runs, after -j"$(nproc)" (-R NAME, -L unit, ...)
#   VLIC_WERROR=ON    compiler warnings are errors (CI sets it; .ci/run)
#   VLIC_SANITIZE=OFF the Release build and its tests only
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
# A test per core; web_viewer and the reliability suites run alone (RUN_SERIAL,
# tests/CMakeLists.txt).
(cd build && ctest --output-on-failure -j"$(nproc)" "$@")
if [ "${VLIC_SANITIZE:-ON}" != OFF ]; then
  scripts/sanitize.sh "$@"
fi
