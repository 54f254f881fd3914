#!/usr/bin/env bash
# The GPU check: on a machine with a GPU and no network, `covgrid info`, the GPU-backend
# tests and `covgrid bench --backend gpu --json` at the issue's sizes, every result one
# JSON line in one file, within a time budget (default 280 s all told).
#
#   scripts/gpu-check.sh pack [DIR]          # here, with cargo: build and gather DIR
#                                            # (default target/gpu-check)
#   scripts/gpu-check.sh run [DIR] [OUT]     # there: run from DIR, append to OUT
#                                            # (default DIR/gpu-check.jsonl)
#
# `pack` builds the release binary and the GPU test executables (`cargo test --no-run`),
# copies them into DIR with this script, and, when apt-get can reach its lists, downloads
# the Vulkan loader (`libvulkan1`) into DIR/debs for machines that lack it.
# `run` unpacks DIR/debs into DIR/root (dpkg -x, not into /) and puts its libraries on
# LD_LIBRARY_PATH when `ldconfig -p` shows no libvulkan, points VK_DRIVER_FILES at the
# NVIDIA ICD when one is installed under /usr/local/nvidia and none is set, and runs with
# WGPU_BACKEND=vulkan and COVGRID_REQUIRE_GPU=1 (a missing adapter fails the tests).
#
# Environment: COVGRID_CHECK_SCALE=k divides every resolution by k and every vehicle count
# by k² (vehicles per cell kept; default 1; the end-to-end test on lavapipe uses 16), COVGRID_CHECK_BUDGET=s the
# seconds all told (default 280), COVGRID_CHECK_ALLOW_SOFTWARE=1 passes --allow-software
# to the benchmarks (needed on lavapipe). Each step runs under `timeout` with what is left
# of the budget; steps that no longer fit are written as {"check":"skipped",...}.
# Exit status: 0 when every step passed, 1 otherwise (the file says which).
set -u

mode=${1:-}
case "$mode" in
pack)
    set -e
    root=$(cd "$(dirname "$0")/.." && pwd)
    dir=${2:-$root/target/gpu-check}
    mkdir -p "$dir/bin" "$dir/tests"
    cd "$root"
    if [ "${COVGRID_CHECK_DEBUG:-0}" = 1 ]; then
        cargo build --bin covgrid
        cp target/debug/covgrid "$dir/bin/"
    else
        cargo build --release --bin covgrid
        cp target/release/covgrid "$dir/bin/"
    fi
    for t in backends_agree gpu_errors gpu_upload gpu_update gpu_buckets gpuresident gpubatch gpu_status; do
        # The test's own artifact (a rebuilt binary's may come after it).
        exe=$(cargo test --no-run --test "$t" --message-format=json 2>/dev/null |
            grep '"kind":\["test"\]' | grep "\"name\":\"$t\"" |
            sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -1)
        [ -n "$exe" ] || { echo "gpu-check: no executable for test $t" >&2; exit 1; }
        cp "$exe" "$dir/tests/$t"
    done
    # Debug information makes the executables ~190 MB each; the check needs none.
    if command -v strip >/dev/null; then
        strip "$dir"/bin/* "$dir"/tests/*
    fi
    cp scripts/gpu-check.sh "$dir/"
    mkdir -p "$dir/debs"
    if (cd "$dir/debs" && timeout 120 apt-get download libvulkan1 >/dev/null 2>&1); then
        echo "gpu-check: Vulkan loader packed in $dir/debs"
    else
        echo "gpu-check: could not download libvulkan1; the target machine must have it" >&2
    fi
    echo "gpu-check: packed $dir"
    exit 0
    ;;
run) ;;
*)
    echo "usage: $0 pack [DIR] | run [DIR] [OUT]" >&2
    exit 2
    ;;
esac

dir=${2:-$(cd "$(dirname "$0")" && pwd)}
dir=$(cd "$dir" && pwd)
out=${3:-$dir/gpu-check.jsonl}
scale=${COVGRID_CHECK_SCALE:-1}
budget=${COVGRID_CHECK_BUDGET:-280}
case "$scale" in '' | *[!0-9]* | 0) echo "COVGRID_CHECK_SCALE must be a positive integer" >&2; exit 2 ;; esac
case "$budget" in '' | *[!0-9]* | 0) echo "COVGRID_CHECK_BUDGET must be a positive integer" >&2; exit 2 ;; esac
covgrid=$dir/bin/covgrid
[ -x "$covgrid" ] || { echo "gpu-check: no $covgrid (run '$0 pack' first)" >&2; exit 2; }
start=$(date +%s)
failed=0

# The Vulkan loader and the NVIDIA driver entry.
if ! ldconfig -p 2>/dev/null | grep -q libvulkan; then
    for f in "$dir"/debs/*.deb; do
        [ -e "$f" ] && dpkg -x "$f" "$dir/root"
    done
    libs=$(find "$dir/root" -name 'libvulkan.so*' -printf '%h\n' 2>/dev/null | sort -u | tr '\n' ':')
    export LD_LIBRARY_PATH="${libs}${LD_LIBRARY_PATH:-}"
fi
nvidia_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$nvidia_icd" ]; then
    export VK_DRIVER_FILES=$nvidia_icd
fi
export WGPU_BACKEND=${WGPU_BACKEND:-vulkan} COVGRID_REQUIRE_GPU=1

# A JSON string of stdin (backslashes, quotes, control characters escaped).
json_string() {
    printf '"'
    sed -e 's/\\/\\\\/g' -e 's/"/\\"/g' -e 's/\t/\\t/g' -e 's/\r//g' | tr -d '\000-\010\013-\037' |
        awk 'NR > 1 { printf "\\n" } { printf "%s", $0 }'
    printf '"'
}

left() { echo $((budget - ($(date +%s) - start))); }

# step NAME SECONDS_WANTED COMMAND...: runs it with what is left, records one JSON line.
# A command whose stdout is one JSON object (the benchmarks) has it embedded as "result".
step() {
    local name=$1 want=$2
    shift 2
    local t
    t=$(left)
    if [ "$t" -lt "$want" ]; then
        printf '{"check":"skipped","name":%s,"seconds_left":%s}\n' \
            "$(printf %s "$name" | json_string)" "$t" >>"$out"
        failed=1
        return
    fi
    local so se rc t0
    so=$(mktemp) se=$(mktemp)
    t0=$(date +%s)
    timeout "$t" "$@" >"$so" 2>"$se"
    rc=$?
    [ "$rc" -eq 0 ] || failed=1
    local result
    if [ "$rc" -eq 0 ] && [ "$(wc -l <"$so")" -eq 1 ] && head -c1 "$so" | grep -q '{'; then
        result=$(cat "$so")
    else
        result=$(tail -c 4000 "$so" | json_string)
    fi
    printf '{"check":%s,"rc":%s,"seconds":%s,"result":%s,"stderr":%s}\n' \
        "$(printf %s "$name" | json_string)" "$rc" "$(($(date +%s) - t0))" "$result" \
        "$(grep -v 'XDG_RUNTIME_DIR' "$se" | tail -c 2000 | json_string)" >>"$out"
    rm -f "$so" "$se"
    echo "gpu-check: $name: exit $rc" >&2
}

allow=()
[ "${COVGRID_CHECK_ALLOW_SOFTWARE:-0}" = 1 ] && allow=(--allow-software)
bench() { # resolution vehicles [iterations]
    local r=$(($1 / scale)) n=$(($2 / scale / scale))
    [ "$r" -ge 16 ] || r=16
    [ "$n" -ge 1 ] || n=1
    step "bench ${r}x${r} ${n}" 10 "$covgrid" bench --backend gpu --json "${allow[@]}" \
        --resolution "$r" --vehicles "$n" --iterations "${3:-20}" --warmup 3
}

printf '{"check":"start","date":%s,"scale":%s,"budget_s":%s,"host":%s,"vk_driver_files":%s}\n' \
    "$(date -u +%FT%TZ | json_string)" "$scale" "$budget" "$(uname -nm | json_string)" \
    "$(printf %s "${VK_DRIVER_FILES:-}" | json_string)" >>"$out"
step "info" 5 "$covgrid" info
# A test that runs the CLI finds it through COVGRID_BIN (its build path is not here).
export COVGRID_BIN=$covgrid
for t in "$dir"/tests/*; do
    [ -x "$t" ] && step "test $(basename "$t")" 30 "$t" --test-threads 1
done
for r in 1024 2048; do
    for n in 16 1000 10000 100000; do
        bench "$r" "$n"
    done
done
bench 4096 1000000 5
# The same iteration with the update on the CPU (one of the sizes above), to compare.
r=$((1024 / scale < 16 ? 16 : 1024 / scale)) n=$((10000 / scale / scale < 1 ? 1 : 10000 / scale / scale))
step "bench ${r}x${r} ${n} update on the CPU" 10 env COVGRID_DEVICE_UPDATE=0 "$covgrid" bench \
    --backend gpu --json "${allow[@]}" --resolution "$r" --vehicles "$n" --iterations 20 --warmup 3
# The device update with one iteration per submission and with eight (the default), at
# the same size: round trips and bytes per iteration, and the time per iteration.
for k in 1 8; do
    step "bench ${r}x${r} ${n} batch ${k}" 10 "$covgrid" bench --backend gpu --json "${allow[@]}" \
        --resolution "$r" --vehicles "$n" --iterations 24 --warmup 8 --batch "$k"
done
# One moving-Gaussian case: a time-varying density re-evaluated every iteration.
moving=$(mktemp -d)
cat >"$moving/moving.toml" <<EOF
name = "moving"
[domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[grid]
resolution = $((1024 / scale < 16 ? 16 : 1024 / scale))
[density]
kind = "gaussian"
components = [{ center = [0.3, 0.3], sigma = 0.1, weight = 1.0, velocity = [0.2, 0.1] }]
[vehicles]
count = $((10000 / scale / scale < 1 ? 1 : 10000 / scale / scale))
seed = 1
[control]
law = "gradient"
iterations = 50
tolerance = 0.0
EOF
step "run moving-gaussian" 20 "$covgrid" run "$moving/moving.toml" --backend gpu -q --out "$moving/out"
[ -f "$moving/out/summary.json" ] &&
    printf '{"check":"moving-gaussian summary","result":%s}\n' \
        "$(grep -E '^  "(backend|iterations|evaluations|final_cost|seconds)"' "$moving/out/summary.json" | json_string)" >>"$out"
rm -rf "$moving"
printf '{"check":"end","seconds":%s,"failed":%s}\n' "$(($(date +%s) - start))" "$failed" >>"$out"
echo "gpu-check: results in $out" >&2
exit "$failed"
