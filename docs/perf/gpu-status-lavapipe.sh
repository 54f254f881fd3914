#!/usr/bin/env bash
# Bytes moved per iteration, before (main's 540f6d5) and after (this branch), k = 1 and 8.
set -u
out=$1
export WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=/tmp
: > "$out"
for n in 1000 10000; do
  for run in "before 1" "before 8" "after 1" "after 8"; do
    set -- $run
    bin=/work/bin/covgrid-before-s9; [ "$1" = after ] && bin=/work/wt/status/target/release/covgrid
    args=(bench --backend gpu --allow-software --resolution 1024 --vehicles $n --iterations 8 --warmup 1 --json)
    args+=(--batch $2)
    echo "{\"binary\": \"$1\", \"k\": $2, \"vehicles\": $n, \"load\": \"$(cut -d' ' -f1-3 /proc/loadavg)\", \"date\": \"$(date -u +%FT%TZ)\"}" >> "$out"
    "$bin" "${args[@]}" >> "$out" 2>/dev/null || echo "{\"error\": \"$1 $2 $n failed\"}" >> "$out"
  done
done
