#!/usr/bin/env bash
# Builds and runs the benchmarks beside two bare reference programs, volbench and licbench,
# when the checkout has them in shared/reference-bench or ../shared/reference-bench (they
# are not part of this repository: without them their rows are left out), in the same run
# on the same machine, and rewrites docs/performance.md,
# docs/error-vs-runtime.md and docs/reliability.md. Takes 28 to 36 minutes on 2 cores (the
# end-to-end latency section, bench/latency_bench.sh, about one of them; the browser
# viewer's, bench/web_bench.mjs, about four; the scene memory section, vlic-bench-load,
# about ten, and eleven more the first time, when it bakes its 512^3 scenes; the bake by
# slabs, vlic-bench-slabs, about three; the
# reliability bench under two).
# Usage: bench/run.sh [--quick]   (--quick: 128^3 LIC rows only)
set -euo pipefail
cd "$(dirname "$0")/.."
quick=()
[ "${1:-}" = "--quick" ] && quick=(--quick)

scripts/install-deps.sh
scripts/web-deps.sh  # the browser viewer's section drives Chromium with playwright-core
# The VTK comparison row needs Debian's VTK 9 Python and an X server for its window.
bench_pkgs=(python3-vtk9 python3-numpy xvfb xauth)
missing=()
for p in "${bench_pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo=sudo
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
    echo "bench/run.sh: could not install ${missing[*]}; the VTK rows are left out" >&2
fi
generator=()
[ -f build/CMakeCache.txt ] || generator=(-G Ninja)  # as scripts/test.sh
cmake "${generator[@]}" -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" --target vlic-bench-render vlic-bench-lic vlic-bench-error vlic-bench-anim \
  vlic-bench-reliability vlic-bench-load vlic-bench-slabs vlic vlic-server

ref_dir=""
for d in ../shared/reference-bench shared/reference-bench; do
  [ -f "$d/volbench.cpp" ] && ref_dir="$(cd "$d" && pwd)" && break
done
mkdir -p build/reference-bench
render_args=()
lic_args=()
if command -v xvfb-run >/dev/null && /usr/bin/python3 -c "import vtk, numpy" 2>/dev/null; then
  render_args+=(--vtk "$(pwd)/bench/vtk_raycast.py")
fi
if [ -n "$ref_dir" ]; then
  g++ -O2 -std=c++17 "$ref_dir/volbench.cpp" -o build/reference-bench/volbench -lEGL -lOpenGL
  g++ -O3 -march=native -std=c++20 -pthread "$ref_dir/licbench.cpp" -o build/reference-bench/licbench
  render_args+=(--volbench "$(pwd)/build/reference-bench/volbench")
  lic_args=(--licbench "$(pwd)/build/reference-bench/licbench")
else
  echo "bench/run.sh: shared/reference-bench not found; reference rows are left out" >&2
fi

export LP_NUM_THREADS="${LP_NUM_THREADS:-$(nproc)}"
# Every program of the run (vlic's, VTK, the bare references) with glibc's malloc asking
# for transparent huge pages: llvmpipe's buffers in 4 KiB pages made frame times switch
# between two speeds from run to run here (docs/design.md). vlic-server sets it itself.
case "${GLIBC_TUNABLES:-}" in
  *glibc.malloc.hugetlb=*) ;;
  "") export GLIBC_TUNABLES=glibc.malloc.hugetlb=1 ;;
  *) export GLIBC_TUNABLES="$GLIBC_TUNABLES:glibc.malloc.hugetlb=1" ;;
esac
out=docs/performance.md
{
  echo "# Performance"
  echo
  echo "Written by \`bench/run.sh\` on $(date -u +%Y-%m-%d) on this machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) hardware threads, no GPU (Mesa llvmpipe)."
  echo "Every program ran with \`GLIBC_TUNABLES=$GLIBC_TUNABLES\` (malloc in transparent huge pages; see docs/design.md)."
  echo "Figures are medians (or single runs where stated) measured in one run, beside two bare"
  echo "reference programs (\`volbench\`, a plain GL ray caster, and \`licbench\`, a plain CPU LIC; they are"
  echo "not part of this repository, and their rows are left out where a checkout lacks them) built and"
  echo "run in the same run; compare ratios, not absolute times, across machines."
  echo
  # The reference programs write scratch files into their working directory: keep them in build/.
  (cd build/reference-bench && ../bin/vlic-bench-render --scene ../../scenes/cavity.json \
      --cache ../bundles --work ../bench-render "${quick[@]}" "${render_args[@]}")
  # Five pairs a figure: single 256^3 runs on one thread here vary by 10% from run to run.
  build/bin/vlic-bench-lic --repeat 5 "${quick[@]}" "${lic_args[@]}"
  echo
  build/bin/vlic-bench-anim --cache build/bundles "${quick[@]}"
  echo
  # vlic-server and vlic bench over loopback (a few minutes; the same scene bundle).
  bench/latency_bench.sh build
  echo
  # The web viewer in Chromium against the same scene bundle (about three minutes).
  node bench/web_bench.mjs --build build
  echo
  # Cached scenes' memory and load time, extras at the load or lazy (its first run bakes
  # the plain and animated cavity at 256^3 and 512^3 into build/bundles).
  load_sizes=(--sizes 256,512)
  [ ${#quick[@]} -gt 0 ] && load_sizes=(--sizes 256)
  build/bin/vlic-bench-load --cache build/bundles "${load_sizes[@]}"
  echo
  # The bake by slabs against the whole bake at 256^3, side by side (about three minutes);
  # its large rows (--big 512,1024, the 1024^3 direct bake alone about half an hour) are
  # run by hand.
  build/bin/vlic-bench-slabs --sizes 256
} > "$out.tmp"
mv "$out.tmp" "$out"
echo "wrote $out"
build/bin/vlic-bench-error --out docs
# The threat matrix's load and fault figures against servers of its own (under two
# minutes), written whole into docs/reliability.md; with the fuzz figures of every
# build-fuzz/summary*.json that scripts/fuzz.sh --summary has written (one a run).
fuzz_summary=()
for f in build-fuzz/summary*.json; do
  [ -f "$f" ] && fuzz_summary+=(--fuzz-summary "$f")
done
build/bin/vlic-bench-reliability "${quick[@]}" "${fuzz_summary[@]}" --out docs/reliability.md
