#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and runs every test label
# (unit, gl, integration, numerics, web). Usage: scripts/test.sh [ctest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh
scripts/web-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
cd build
ctest --output-on-failure "$@"
