#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and runs every test label
# (unit, gl, integration, reliability, numerics, web, fuzz).
# Usage: [VLIC_WERROR=ON] scripts/test.sh [ctest arguments...]
#   VLIC_WERROR=ON  compiler warnings are errors (CI sets it; .ci/run)
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh
scripts/web-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "-DVLIC_WERROR=${VLIC_WERROR:-OFF}"
cmake --build build -j"$(nproc)"
cd build
ctest --output-on-failure "$@"
