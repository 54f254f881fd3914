"""Shared fixtures: the repository, scratch folders under target/tmp, the CLI binary."""

import os
import pathlib
import shutil
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"


@pytest.fixture
def scratch(request):
    """An empty folder under target/tmp/pytest named after the test."""
    path = REPO / "target" / "tmp" / "pytest" / request.node.name
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


@pytest.fixture(scope="session")
def cli():
    """Runs the covgrid binary (COVGRID_BIN, else target/debug/covgrid, which `cargo test`
    builds); fails when there is none, since the comparisons with the CLI are the point."""
    binary = pathlib.Path(os.environ.get("COVGRID_BIN", REPO / "target" / "debug" / "covgrid"))
    if not binary.is_file():
        pytest.fail(f"no covgrid binary at {binary}: run `cargo build` or set COVGRID_BIN")

    def run(*args):
        done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done

    return run


def unit_square(resolution, positions=None, count=None, extra=""):
    """A unit-square scenario as TOML text."""
    vehicles = (
        f"positions = {[list(map(float, p)) for p in positions]}"
        if positions is not None
        else f"count = {count}\nseed = 3"
    )
    return (
        'name = "square"\n'
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n"
        f"[grid]\nresolution = {resolution}\n"
        f"[vehicles]\n{vehicles}\n{extra}"
    )
