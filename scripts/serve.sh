#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and serves the default scene
# on 127.0.0.1:8765. Extra arguments go to `vlic-server serve`
# (e.g. --scene NAME, --listen HOST:PORT, --token-file FILE).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" --target vlic-server vlic
exec build/bin/vlic-server serve "$@"
