#!/usr/bin/env bash
# Double-buffered batches: what a timed iteration moves and how many batches overlap,
# k = 1 and 8, 1,000 and 10,000 vehicles at 1024² (this branch's release binary).
set -u
out=$1
bin=${2:-target/release/covgrid}
export WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
: > "$out"
for n in 1000 10000; do
  for k in 1 8; do
    args=(bench --backend gpu --allow-software --resolution 1024 --vehicles $n --iterations 16 --warmup 8 --batch $k --json)
    echo "{\"binary\": \"$(git rev-parse --short HEAD)\", \"k\": $k, \"vehicles\": $n, \"load\": \"$(cut -d' ' -f1-3 /proc/loadavg)\", \"date\": \"$(date -u +%FT%TZ)\"}" >> "$out"
    "$bin" "${args[@]}" >> "$out" 2>/dev/null || echo "{\"error\": \"k = $k, $n vehicles failed\"}" >> "$out"
  done
done
