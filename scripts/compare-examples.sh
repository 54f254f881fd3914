#!/usr/bin/env bash
# Runs every example on the release binaries of two commits and compares every output byte:
# each run folder's files (CSVs, scenario.toml, frames, figures, animations), summary.json
# without its timing field (`seconds`), and `covgrid check`'s output for each example.
#
#   scripts/compare-examples.sh OLD NEW            # commits, branches or tags
#   BACKENDS="cpu gpu" scripts/compare-examples.sh OLD NEW
#
# BACKENDS (default "cpu") lists the `--backend` values each example runs with. Each commit
# is checked out into target/compare/src-<sha> (a detached git worktree) and built there
# with `cargo build --release` into the repository's own target folder; its binary is kept
# as target/compare/bin-<sha>/covgrid, so a second comparison of the same commit skips the
# build. Exits 0 when everything is identical, 1 listing the differences otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

if [ $# -ne 2 ]; then
  echo "usage: $0 OLD NEW" >&2
  exit 2
fi
backends=${BACKENDS:-cpu}
work="$root/target/compare"
mkdir -p "$work"

# The release binary of commit $1, built once; prints its path.
binary() {
  local sha bin src
  sha=$(git rev-parse --verify "$1^{commit}")
  bin="$work/bin-$sha/covgrid"
  if [ ! -x "$bin" ]; then
    src="$work/src-$sha"
    [ -d "$src" ] || git worktree add --detach --quiet "$src" "$sha"
    (cd "$src" && CARGO_TARGET_DIR="$root/target" cargo build --release --quiet --bin covgrid) >&2
    mkdir -p "$(dirname "$bin")"
    cp "$root/target/release/covgrid" "$bin"
    git worktree remove --force "$src"
  fi
  echo "$bin"
}

old=$(binary "$1")
new=$(binary "$2")
out="$work/out"
rm -rf "$out"

# Runs every example with binary $1 into $out/$2.
run_all() {
  local bin=$1 tag=$2 example name backend dir
  for example in examples/*.toml; do
    name=$(basename "$example" .toml)
    mkdir -p "$out/$tag/check"
    "$bin" check "$example" >"$out/$tag/check/$name.toml"
    for backend in $backends; do
      dir="$out/$tag/$backend/$name"
      "$bin" run "$example" --out "$dir" --backend "$backend" -q >/dev/null
      # The wall time is the one field that may differ between two identical runs.
      python3 - "$dir/summary.json" <<'EOF'
import json, sys
path = sys.argv[1]
with open(path) as f:
    summary = json.load(f)
summary.pop("seconds", None)
with open(path, "w") as f:
    json.dump(summary, f, indent=1, sort_keys=True)
EOF
    done
  done
}

run_all "$old" old
run_all "$new" new

if diff -r "$out/old" "$out/new" >"$out/diff.txt"; then
  files=$(find "$out/new" -type f | wc -l)
  echo "identical: $files files from $(ls examples/*.toml | wc -l) examples, backends: $backends"
else
  cat "$out/diff.txt"
  echo "outputs differ between $1 and $2" >&2
  exit 1
fi
