#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz) with clang under ASan and UBSan, in a build
# folder of their own, and runs each for a bounded time on a copy of its committed seeds
# (tests/fuzz/corpus/NAME/ is only read). Prints one line per target: executions, seconds,
# crashes. A crash's input is left in BUILD/fuzz-out/NAME/ (crash-*, leak-*, timeout-*, oom-*).
#
# Usage: scripts/fuzz.sh [--seconds N] [--runs N] [--target NAME]... [--summary FILE]
#                        [--build-dir DIR] [--prebuilt] [--jobs N] [--workers N] [--parallel N]
#   --seconds N     time per target (default 60)
#   --runs N        also stop a target after N executions, split evenly over its workers
#                   (whichever of the two comes first; default no count)
#   --target NAME   run only NAME (repeatable; default every tests/fuzz/fuzz_*.cpp)
#   --summary FILE  also write the figures as JSON (docs/reliability.md is written from it)
#   --build-dir DIR the fuzz build folder (default build-fuzz)
#   --prebuilt      run the targets already built in DIR/bin instead of configuring and
#                   building the fuzz tree: the sanitizer build of scripts/sanitize.sh
#                   (at -O0, so fewer executions a second), whose fuzz_smoke test does so
#   --jobs N        build jobs (default nproc)
#   --workers N     fuzzing processes per target at once, sharing its corpus (default 1);
#                   executions are summed over them
#   --parallel N    targets fuzzed at once (default 1); their lines still print in order
# Exit status: 0 no crash; 1 a crash or a failed build or run (or, with --prebuilt, no
# configured tree); 2 bad usage; 77 (ctest's skip) when clang or libFuzzer's runtime is
# missing for the build (never with --prebuilt, whose targets carry libFuzzer). A crash is
# never 77, although that is libFuzzer's own exit status for one.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=60
summary=""
build=build-fuzz
jobs="$(nproc)"
workers=1
parallel=1
runs=""
prebuilt=0
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --target) targets+=("$2"); shift 2 ;;
    --summary) summary="$2"; shift 2 ;;
    --build-dir) build="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --prebuilt) prebuilt=1; shift ;;
    --workers) workers="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --parallel) parallel="$2"; shift 2 ;;
    -h | --help) sed -n '2,/^set /{/^#/p}' "$0"; exit 0 ;;
    *) echo "fuzz: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$seconds" in '' | *[!0-9]*) echo "fuzz: --seconds needs a whole number" >&2; exit 2 ;; esac
case "$workers" in '' | 0 | *[!0-9]*) echo "fuzz: --workers needs a whole number above 0" >&2; exit 2 ;; esac
case "$parallel" in '' | *[!0-9]*) echo "fuzz: --parallel needs a whole number above 0" >&2; exit 2 ;; esac
case "$runs" in '' ) ;; *[!0-9]*) echo "fuzz: --runs needs a whole number above 0" >&2; exit 2 ;; esac
# Decimal, whatever leading zeros (bash would read 010 as octal, and JSON refuses it).
seconds=$((10#$seconds))
workers=$((10#$workers))
parallel=$((10#$parallel))
[ "$workers" -gt 0 ] || { echo "fuzz: --workers needs a whole number above 0" >&2; exit 2; }
[ "$parallel" -gt 0 ] || { echo "fuzz: --parallel needs a whole number above 0" >&2; exit 2; }
if [ -n "$runs" ]; then
  runs=$((10#$runs))
  [ "$runs" -gt 0 ] || { echo "fuzz: --runs needs a whole number above 0" >&2; exit 2; }
fi

# The compiler named in the summary: the one that configured a prebuilt tree, else clang++.
compiler=clang++
if [ "$prebuilt" -eq 1 ]; then
  # The targets carry libFuzzer already: only the tree must be there.
  if [ ! -f "$build/CMakeCache.txt" ]; then
    echo "fuzz: --prebuilt: $build is not a configured build folder (scripts/sanitize.sh makes build-asan)" >&2
    exit 1
  fi
  compiler=$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$build/CMakeCache.txt")
else
  if ! command -v clang >/dev/null || ! command -v clang++ >/dev/null; then
    echo "fuzz: SKIP: no clang/clang++ on PATH (scripts/install-deps.sh installs Debian's clang)"
    exit 77
  fi
  runtime="$(clang++ -print-resource-dir)/lib/linux/libclang_rt.fuzzer-$(uname -m).a"
  if [ ! -f "$runtime" ]; then
    echo "fuzz: SKIP: no libFuzzer runtime at $runtime (scripts/install-deps.sh installs libclang-rt-14-dev)"
    exit 77
  fi
fi

if [ "$prebuilt" -eq 1 ]; then
  echo "fuzz: the targets built in $build/bin"
else
  # -O1 with line tables: fast enough to fuzz, stack traces with lines, and assert() kept
  # (no NDEBUG).
  build_start=$(date +%s)
  mkdir -p "$build"
  CC=clang CXX=clang++ cmake -S . -B "$build" -DVLIC_BUILD_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -gline-tables-only" >"$build/fuzz-configure.log" 2>&1 || {
    tail -n 40 "$build/fuzz-configure.log" >&2
    echo "fuzz: configure failed (all of it in $build/fuzz-configure.log)" >&2
    exit 1
  }
  cmake --build "$build" -j"$jobs" >"$build/fuzz-build.log" 2>&1 || {
    tail -n 40 "$build/fuzz-build.log" >&2
    echo "fuzz: build failed (all of it in $build/fuzz-build.log)" >&2
    exit 1
  }
  echo "fuzz: configured and built in $(($(date +%s) - build_start)) s ($build, -j$jobs)"
fi

if [ ${#targets[@]} -eq 0 ]; then
  for f in tests/fuzz/fuzz_*.cpp; do targets+=("$(basename "$f" .cpp)"); done
fi

# Inputs above these are not tried: the message limit is 64 KiB, but every limit that a
# fuzzer can reach (a 4096-byte string, 256 points) lies below 8 KiB, and big inputs only
# slow it down. A baked manifest with its histogram is about 6 KiB.
max_len_of() {
  case "$1" in
    fuzz_scene | fuzz_manifest) echo 16384 ;;
    fuzz_vdb) echo 32768 ;;  # the seeds, 6^3 grids, are 10-20 KiB (an internal node's tables)
    *) echo 8192 ;;
  esac
}

export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"
# Fuzzes target $1 and leaves in its output folder: `line` (its line of figures), `row`
# (its JSON row), `rc` (0, or the exit status of a failed run) and `err` (why it failed).
fuzz_one() {
  local t="$1"
  local bin="$build/bin/$t"
  local out="$build/fuzz-out/$t"
  rm -rf "$out"
  mkdir -p "$out/corpus"
  if [ ! -x "$bin" ]; then
    echo "fuzz: $t: no such target ($bin)" >"$out/err"
    echo 1 >"$out/rc"
    return
  fi
  if [ -d "tests/fuzz/corpus/$t" ]; then cp -R "tests/fuzz/corpus/$t/." "$out/corpus/"; fi
  local args=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len="$(max_len_of "$t")"
        -print_final_stats=1 -artifact_prefix="$out/")
  if [ -f "tests/fuzz/$t.dict" ]; then args+=(-dict="tests/fuzz/$t.dict"); fi
  if [ -n "$runs" ]; then args+=(-runs=$(((runs + workers - 1) / workers))); fi
  local asan_options="${ASAN_OPTIONS:-}" start rc=0 pids=() w log p wrc elapsed execs rss units artifacts crashes rate
  local names
  if [ "$t" = fuzz_vdb ] || [ "$t" = fuzz_mesh ]; then
    # OpenVDB's (and Assimp's) errors happen in the reader's child, where they are contained: libFuzzer
    # must not take the child's huge malloc for this process's (its malloc limit is the
    # RSS limit otherwise), and each contained report is not worth a symbolizer run.
    # A hung child is the reader's own deadline's to end (60 s and 1 s per 20 MB): only a
    # run past that is this process's timeout.
    args+=(-malloc_limit_mb=1000000 -timeout=75)
    # ASan maps terabytes of shadow, so the child's address-space limit cannot bind in the
    # child (vlic-reader, an ASan program too, which inherits these options):
    # max_allocation_size_mb stands in for it.
    asan_options="${ASAN_OPTIONS:-symbolize=0:max_allocation_size_mb=512}"
  fi
  start=$(date +%s.%N)
  for w in $(seq 1 "$workers"); do
    log="$out/log"
    [ "$workers" -gt 1 ] && log="$out/log.$w"
    ASAN_OPTIONS="$asan_options" "$bin" "${args[@]}" "$out/corpus" >"$log" 2>&1 &
    pids+=($!)
  done
  for p in "${pids[@]}"; do
    wrc=0
    wait "$p" || wrc=$?
    [ "$wrc" -ne 0 ] && rc=$wrc
  done
  [ "$workers" -gt 1 ] && cat "$out"/log.* >"$out/log"
  elapsed=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  # Summed over the workers (each prints its own final stats).
  execs=$(awk '/^stat::number_of_executed_units:/ { n += $2 } END { print n + 0 }' "$out/log")
  rss=$(awk '/^stat::peak_rss_mb:/ { if ($2 > n) n = $2 } END { print n + 0 }' "$out/log")
  units=$(find "$out/corpus" -type f | wc -l)
  artifacts=$(find "$out" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
              -o -name 'oom-*' \) -printf '%f\n' | sort)
  crashes=$(printf '%s' "$artifacts" | grep -c . || true)
  rate=$(awk -v n="$execs" -v s="$elapsed" 'BEGIN { printf "%d", (s > 0 ? n / s : 0) }')
  printf 'fuzz: %-14s %10d executions in %6s s (%d/s), %d crashes, %d corpus units, %d MB peak\n' \
    "$t" "$execs" "$elapsed" "$rate" "$crashes" "$units" "$rss" >"$out/line"
  if [ "$rc" -ne 0 ]; then
    {
      echo "fuzz: $t: FAILED (exit status $rc): $out/log, input: ${artifacts:-none saved}"
      grep -m 1 -E 'ERROR: |runtime error|fuzz property failed|deadly signal' "$out/log" || true
    } >"$out/err"
  fi
  names=$(printf '%s' "$artifacts" | awk 'NF { printf "%s\"%s\"", (n++ ? ", " : ""), $0 }')
  echo "    {\"target\": \"$t\", \"executions\": $execs, \"seconds\": $elapsed, \"exec_per_s\": $rate, \
\"crashes\": $crashes, \"exit_status\": $rc, \"corpus_units\": $units, \"peak_rss_mb\": $rss, \"artifacts\": [$names]}" \
    >"$out/row"
  echo "$rc" >"$out/rc"
}

# At most $parallel targets at once; each target's line is printed in the order given.
running=0
for t in "${targets[@]}"; do
  if [ "$running" -ge "$parallel" ]; then
    wait -n || true
    running=$((running - 1))
  fi
  fuzz_one "$t" &
  running=$((running + 1))
done
wait || true
failed=0
json_rows=()
for t in "${targets[@]}"; do
  out="$build/fuzz-out/$t"
  [ -f "$out/line" ] && cat "$out/line"
  if [ "$(cat "$out/rc" 2>/dev/null || echo 1)" -ne 0 ]; then
    failed=1
    cat "$out/err" >&2 2>/dev/null || echo "fuzz: $t: FAILED (no result)" >&2
  fi
  [ -f "$out/row" ] && json_rows+=("$(cat "$out/row")")
done

if [ -n "$summary" ]; then
  {
    echo "{"
    echo "  \"date\": \"$(date -u +%Y-%m-%dT%H:%M:%SZ)\","
    echo "  \"commit\": \"$(git rev-parse --short HEAD 2>/dev/null || echo unknown)\","
    echo "  \"clang\": \"$("$compiler" --version | head -n 1)\","
    echo "  \"cores\": $(nproc),"
    echo "  \"seconds_per_target\": $seconds,"
    echo "  \"workers_per_target\": $workers,"
    echo "  \"targets_at_once\": $parallel,"
    echo "  \"runs_per_target\": ${runs:-0},"
    echo "  \"targets\": ["
    for i in "${!json_rows[@]}"; do
      sep=","
      [ "$i" -eq $((${#json_rows[@]} - 1)) ] && sep=""
      echo "${json_rows[$i]}$sep"
    done
    echo "  ]"
    echo "}"
  } >"$summary"
  echo "fuzz: summary in $summary"
fi
exit "$failed"
