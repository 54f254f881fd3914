#!/usr/bin/env bash
# Redraws README's pictures (docs/images/*-final.png, *-paths.png): runs paper-fig2,
# paper-fig3 and obstacles with figures at 400 px, no frames, and copies their final.png
# and paths.png. COVGRID names the binary (default: target/release/covgrid, built when
# missing).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${COVGRID:-target/release/covgrid}
if [ ! -x "$bin" ]; then
    cargo build --release --bin covgrid
fi
work=target/tmp/readme-images
rm -rf "$work"
mkdir -p "$work"
for name in paper-fig2 paper-fig3 obstacles; do
    sed -e 's/^frame_size = [0-9]*/frame_size = 400/' \
        -e 's/^frames_every = [0-9]*/frames_every = 0/' \
        -e 's/^animation = "[a-z]*"/animation = "none"/' \
        "examples/$name.toml" > "$work/$name.toml"
    grep -q '^frame_size = 400' "$work/$name.toml" || {
        echo "examples/$name.toml has no frame_size line to set" >&2
        exit 1
    }
    "$bin" run "$work/$name.toml" --out "$work/$name" -q
    cp "$work/$name/final.png" "docs/images/$name-final.png"
    cp "$work/$name/paths.png" "docs/images/$name-paths.png"
done
echo "wrote docs/images/{paper-fig2,paper-fig3,obstacles}-{final,paths}.png"
