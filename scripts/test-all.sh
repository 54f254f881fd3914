#!/usr/bin/env bash
# The test command: the Rust suite (`cargo test`), then the Python package: a venv under
# target/.venv-test with maturin, numpy and pytest from the registry, one release build of
# the extension (a wheel in target/wheels) installed into it, and its pytest suite, which
# compares against the CLI binary that `cargo test` built. Runs both halves and fails when
# either fails. `cargo test` runs the GPU stages on the native 64-bit path where the
# adapter has it; the cross-backend suite then runs again on the emulated path
# (COVGRID_GPU_INT64=0).
set -uo pipefail
cd "$(dirname "$0")/.."

status=0
cargo test || status=1
COVGRID_GPU_INT64=0 cargo test --test backends_agree --test gpu_errors || status=1

venv=target/.venv-test
python=${PYTHON:-python3}
{
  if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
  fi &&
    "$venv/bin/python" -m pip install -q --disable-pip-version-check maturin numpy pytest &&
    rm -f target/wheels/covgrid-*.whl &&
    "$venv/bin/maturin" build --release --quiet -m python/Cargo.toml -o target/wheels &&
    "$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps \
      target/wheels/covgrid-*.whl
} || { echo "test-all: building the Python package failed" >&2; exit 1; }

# -rs prints a `SKIPPED` line per skipped test (CI refuses skips when the GPU is required).
COVGRID_BIN=${COVGRID_BIN:-target/debug/covgrid} "$venv/bin/pytest" -rs python/tests || status=1
exit $status
