#!/usr/bin/env bash
# End-to-end frame latency over loopback: starts vlic-server on the 128^3 cavity scene, runs
# `vlic bench --json` for the orbit and still sequences with 1 and 8 clients, and prints
# the "End-to-end latency" section of docs/performance.md (Markdown) on stdout; progress
# goes to stderr. bench/run.sh appends it to the page. Needs only bash, grep, sed and awk.
# Usage: bench/latency_bench.sh [BUILD_DIR]   (default build; bin/vlic and bin/vlic-server
# built there, the bundle cache in BUILD_DIR/bundles; a first run bakes the scene there)
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
frames=60   # measured frames per client
warmup=3    # frames per client before measuring
size=640x400
# The issue's reference: ParaView 5.11 pvserver, one still remote frame on this machine.
pv_fast_ms=87
pv_slow_ms=104

for b in vlic vlic-server; do
  [ -x "$build/bin/$b" ] || { echo "latency_bench.sh: $build/bin/$b is not built" >&2; exit 1; }
done
export LP_NUM_THREADS="${LP_NUM_THREADS:-$(nproc)}"

load_start="$(cut -d' ' -f1 /proc/loadavg)"  # other work on the machine skews every row
tmp="$(mktemp -d)"
server_pid=""
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT

"$build/bin/vlic-server" --cache "$build/bundles" serve --scene cavity --scenes scenes \
  --listen 127.0.0.1:0 --token-file "$tmp/token" >"$tmp/server.out" 2>"$tmp/server.log" &
server_pid=$!

# The port is printed once the server listens (after loading, or baking, the scene).
port=""
for _ in $(seq 1 6000); do
  port="$(sed -n 's|^vlic-server: listening on http://127\.0\.0\.1:\([0-9][0-9]*\) .*|\1|p' "$tmp/server.out")"
  [ -n "$port" ] && break
  if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "latency_bench.sh: vlic-server exited before listening:" >&2
    cat "$tmp/server.log" >&2
    exit 1
  fi
  sleep 0.1
done
[ -n "$port" ] || { echo "latency_bench.sh: vlic-server did not listen within 10 minutes" >&2; exit 1; }
echo "latency_bench.sh: vlic-server listening on port $port" >&2

# jget JSON KEY: the value of KEY in the flat one-line object `vlic bench --json` prints.
jget() { printf '%s\n' "$1" | grep -o "\"$2\":[^,}]*" | head -n 1 | cut -d: -f2- | tr -d '"'; }

rows=""
declare -A result
# measure NAME SEQUENCE FORMAT CLIENTS: one `vlic bench` run; its JSON in result[NAME].
measure() {
  echo "latency_bench.sh: $2 $3, $4 client(s)" >&2
  local json
  json="$("$build/bin/vlic" bench --url "ws://127.0.0.1:$port/ws" --token-file "$tmp/token" --json \
    --sequence "$2" --format "$3" --clients "$4" --size "$size" --method raycast --frames "$frames" --warmup "$warmup")"
  result[$1]="$json"
  rows+="$(awk -v seq="$2" -v fmt="$3" -v c="$4" \
    -v fps="$(jget "$json" fps)" -v pc="$(jget "$json" fps_per_client_mean)" \
    -v l50="$(jget "$json" latency_p50_ms)" -v l95="$(jget "$json" latency_p95_ms)" \
    -v l99="$(jget "$json" latency_p99_ms)" -v r50="$(jget "$json" render_p50_ms)" \
    -v e50="$(jget "$json" encode_p50_ms)" -v o50="$(jget "$json" overhead_p50_ms)" \
    -v bytes="$(jget "$json" bytes_mean)" \
    'BEGIN { printf "| %s | %s | %d | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.0f |\n",
                    seq, toupper(fmt), c, fps, pc, l50, l95, l99, r50, e50, o50, bytes }')"$'\n'
}
measure orbit_jpeg_1 orbit jpeg 1
measure orbit_jpeg_8 orbit jpeg 8
measure orbit_png_1 orbit png 1
measure orbit_png_8 orbit png 8
measure still_png_1 still png 1

# Stop the server as an operator would, and insist on a clean exit (30 s at the most).
kill -TERM "$server_pid"
( sleep 30; kill -KILL "$server_pid" 2>/dev/null ) >/dev/null 2>&1 &
watchdog=$!
server_rc=0
wait "$server_pid" || server_rc=$?
kill "$watchdog" 2>/dev/null || true
wait "$watchdog" 2>/dev/null || true
server_pid=""
if [ "$server_rc" -ne 0 ]; then
  echo "latency_bench.sh: vlic-server exited with status $server_rc after SIGTERM:" >&2
  tail -n 20 "$tmp/server.log" >&2
  exit 1
fi

gl="$(sed -n 's/.*GL vendor "[^"]*", renderer "\([^"]*\)".*/\1/p' "$tmp/server.log" | head -n 1)"
scene_res="$(sed -n 's/.*"resolution": *\[\([0-9]*\), *\([0-9]*\), *\([0-9]*\)\].*/\1×\2×\3/p' scenes/cavity.json)"

# The aims, decided from the numbers above.
holds() { awk -v a="$1" -v b="$2" "BEGIN { exit !(a $3 b) }"; }
jpeg="${result[orbit_jpeg_1]}"
jpeg_beyond="$(jget "$jpeg" beyond_render_p50_ms)"
jpeg_beyond_1="$(awk -v x="$jpeg_beyond" 'BEGIN { printf "%.1f", x }')"
if holds "$jpeg_beyond" 3 '<='; then jpeg_verdict="**met**"; else jpeg_verdict="**not met**"; fi
still="${result[still_png_1]}"
still_ms="$(jget "$still" latency_p50_ms)"
still_p50="$(awk -v s="$still_ms" 'BEGIN { printf "%.1f", s }')"
still_worst="$(awk -v l="$(jget "$still" worst_latency_ms)" -v r="$(jget "$still" worst_latency_render_ms)" \
  -v e="$(jget "$still" worst_latency_encode_ms)" 'BEGIN { printf "%.1f ms: render %.1f ms, encode %.1f ms", l, r, e }')"
ratio() { awk -v s="$still_ms" -v p="$1" "BEGIN { printf \"$2\", p / s }"; }
still_fast="$(ratio "$pv_fast_ms" %.2f)"
still_slow="$(ratio "$pv_slow_ms" %.2f)"
if holds "$(ratio "$pv_fast_ms" %.9f)" 3 '>='; then
  still_verdict="**met** against ParaView's fastest frame (and so its slowest)"
elif holds "$(ratio "$pv_slow_ms" %.9f)" 3 '>='; then
  still_verdict="**met only against ParaView's slowest frame**, not its fastest"
else
  still_verdict="**not met**"
fi
png_over=0
png_frames=0
png_each=""
for k in orbit_png_1 orbit_png_8; do
  over_k="$(jget "${result[$k]}" frames_encode_over_render)"
  png_over=$((png_over + over_k))
  png_frames=$((png_frames + $(jget "${result[$k]}" frames)))
  png_each+="$(awk -v c="$(jget "${result[$k]}" clients)" -v o="$over_k" -v n="$(jget "${result[$k]}" frames)" \
    -v e="$(jget "${result[$k]}" worst_encode_ms)" -v r="$(jget "${result[$k]}" worst_encode_render_ms)" \
    'BEGIN { printf "%s%d client%s: %d of %d, the worst frame encoded in %.1f ms and rendered in %.1f ms", (c == 1 ? "" : "; "), c, (c == 1 ? "" : "s"), o, n, e, r }')"
done
png1="${result[orbit_png_1]}"
png_share="$(awk -v e="$(jget "$png1" encode_p50_ms)" -v l="$(jget "$png1" latency_p50_ms)" \
  'BEGIN { printf "%.0f", 100 * e / l }')"
if [ "$png_over" -eq 0 ]; then png_verdict="**met**"; else png_verdict="**not met**"; fi
# scaling FORMAT: 8 clients against 1, all-client rate and p50 latency.
scaling() {
  local one="${result[orbit_${1}_1]}" eight="${result[orbit_${1}_8]}"
  awk -v f1="$(jget "$one" fps)" -v f8="$(jget "$eight" fps)" \
    -v l1="$(jget "$one" latency_p50_ms)" -v l8="$(jget "$eight" latency_p50_ms)" \
    'BEGIN { printf "%.2f× the frames/s over all clients, %.1f× the p50 latency", f8 / f1, l8 / l1 }'
}

cat <<EOF
## End-to-end latency (\`bench/latency_bench.sh\`, \`vlic bench\`)

\`vlic-server serve --scene cavity\` (${scene_res} LIC, \`scenes/cavity.json\`) and \`vlic bench\` on this machine ($(nproc) hardware threads; GL: ${gl:-unknown}), over loopback, one run (1-minute load average ${load_start} as it began). ${size}, ray casting (the server's default method), the default transfer function, JPEG quality 90, PNG at the server's default zlib level (1) with the "up" filter, RGB for opaque frames; per client ${warmup} warm-up frames, then ${frames} measured frames. *orbit*: one \`camera\` and one \`render\` a frame, the camera circling the box centre; *still*: the scene's own view rendered again and again. Latency: from sending \`render\` to the frame message received and decoded (header parsed, image bytes in hand; the thin client does not decode pixels), on the client's steady clock; render and encode from the frame headers; overhead = latency − render − encode per frame (waiting behind other clients' frames, WebSocket transfer, the client's own work). Percentiles are nearest-rank over all frames of all clients; fps (all) counts every client's frames over the measured window. The server has one render thread (one per EGL device with \`--egl-devices\`) and one encoder thread beside it (PNG: zlib in 4 strips at once): with 8 clients each waits for the others' frames (overhead), and the rate over all clients is bounded by the two cores the render and the encoding share.

| sequence | format | clients | fps (all) | fps per client (mean) | latency p50 ms | p95 ms | p99 ms | render p50 ms | encode p50 ms | overhead p50 ms | bytes/frame |
|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|
${rows}
8 clients against 1 (orbit): JPEG $(scaling jpeg); PNG $(scaling png).

Reference (issue): ParaView 5.11 \`pvserver\`, one still remote frame on this machine: ${pv_fast_ms}–${pv_slow_ms} ms at 128³ (640×400, llvmpipe).

Aims, decided by \`bench/latency_bench.sh\` from the rows above:
- JPEG p50 latency within 3 ms of the render time alone (orbit, 1 client): latency − render per frame, p50 ${jpeg_beyond_1} ms — ${jpeg_verdict}.
- Still frames end to end at ≥ 3× ParaView's rate (still PNG, 1 client): p50 ${still_p50} ms (the slowest frame ${still_worst}); ${still_fast}× the rate of ParaView's ${pv_fast_ms} ms frames and ${still_slow}× that of its ${pv_slow_ms} ms frames — ${still_verdict}.
- PNG encoding never dominating an interactive frame (encode longer than render): ${png_over} of ${png_frames} PNG orbit frames (${png_each}); with 1 client encoding is ${png_share}% of the p50 latency — ${png_verdict}.
EOF
