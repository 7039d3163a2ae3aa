#!/usr/bin/env bash
# Installs the dependencies, builds (Release, into build/) and runs the unit, gl,
# integration, reliability, numerics and web labels there, then scripts/sanitize.sh: the
# unit, integration and numerics labels again under ASan and UBSan, and the fuzz label (the
# libFuzzer targets, built in that same clang tree).
# Usage: [VLIC_WERROR=ON] [VLIC_SANITIZE=OFF] scripts/test.sh [ctest arguments...]
#   ctest arguments go to both ctest runs, after -j"$(nproc)" (-R NAME, -L unit, ...); a
#   label filter that matches none of the sanitizer run's labels (-L gl) skips that run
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
# The sanitizer tree runs the unit, integration, numerics and fuzz labels only: a label
# filter (-L/--label-regex) that none of them matches (say -L gl) would build it for no test.
sanitized_labels_wanted() {
  local prev="" arg re
  for arg in "$@"; do
    re=""
    case "$prev" in -L | --label-regex) re="$arg" ;; esac
    case "$arg" in --label-regex=*) re="${arg#--label-regex=}" ;; esac
    if [ -n "$re" ]; then
      local hit=no label
      for label in unit integration numerics fuzz; do
        if [[ $label =~ $re ]]; then hit=yes; fi
      done
      [ "$hit" = yes ] || return 1
    fi
    prev="$arg"
  done
  return 0
}
if [ "${VLIC_SANITIZE:-ON}" != OFF ]; then
  if sanitized_labels_wanted "$@"; then
    scripts/sanitize.sh "$@"
  else
    echo "test.sh: no sanitizer run: the label filter matches none of unit, integration, numerics, fuzz"
  fi
fi
