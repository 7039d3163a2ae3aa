#!/usr/bin/env bash
# Checks that every tracked C++ file is formatted as the checked-in .clang-format says
# (Debian's clang-format 14, which scripts/install-deps.sh installs). Prints the files that
# differ and how to fix them; exit status 0 when none does, 1 otherwise, 2 without
# clang-format. CI runs it (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v clang-format >/dev/null; then
  echo "check-format: no clang-format on PATH (scripts/install-deps.sh installs Debian's clang-format)" >&2
  exit 2
fi
mapfile -t files < <(git ls-files '*.cpp' '*.h')
bad=()
for f in "${files[@]}"; do
  if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then bad+=("$f"); fi
done
if [ ${#bad[@]} -gt 0 ]; then
  printf 'check-format: %s is not formatted\n' "${bad[@]}" >&2
  echo "check-format: ${#bad[@]} of ${#files[@]} files differ from .clang-format ($(clang-format --version | head -n 1));" \
       "fix them with: clang-format -i FILE..." >&2
  exit 1
fi
echo "check-format: all ${#files[@]} C++ files match .clang-format"
