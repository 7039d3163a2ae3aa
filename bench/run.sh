#!/usr/bin/env bash
# Builds and runs the benchmarks beside the bare reference programs of
# shared/reference-bench (same run, same machine), and rewrites docs/performance.md.
# Usage: bench/run.sh  (from anywhere; needs a configured build/ or runs scripts/install-deps.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" --target vlic-bench-render

ref_dir=""
for d in ../shared/reference-bench shared/reference-bench; do
  [ -f "$d/volbench.cpp" ] && ref_dir="$d" && break
done
volbench_arg=()
if [ -n "$ref_dir" ]; then
  mkdir -p build/reference-bench
  g++ -O2 -std=c++17 "$ref_dir/volbench.cpp" -o build/reference-bench/volbench -lEGL -lOpenGL
  volbench_arg=(--volbench "$(pwd)/build/reference-bench/volbench")
fi

export LP_NUM_THREADS="${LP_NUM_THREADS:-$(nproc)}"
out=docs/performance.md
{
  echo "# Performance"
  echo
  echo "Written by \`bench/run.sh\` on $(date -u +%Y-%m-%d). Figures are medians measured in one"
  echo "run on the machine named below; compare ratios, not absolute times, across machines."
  echo
  # volbench writes scratch files into its working directory: keep them in build/.
  mkdir -p build/reference-bench
  (cd build/reference-bench && ../bin/vlic-bench-render --scene ../../scenes/cavity.json \
      --cache ../bundles "${volbench_arg[@]}")
} > "$out.tmp"
mv "$out.tmp" "$out"
echo "wrote $out"
