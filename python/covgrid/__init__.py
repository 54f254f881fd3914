"""covgrid: coverage control for mobile sensing networks on a density grid.

A thin Python layer over the Rust library (the extension module ``covgrid._covgrid``):

- ``Scenario.from_toml(path)``, ``Scenario.from_str(text)``, ``Scenario(dict)``,
  ``scenario.to_toml()``, ``scenario.replace({"vehicles.count": 64})``;
- ``Simulation(scenario, backend="auto", threads=None)`` with ``step()``, ``run()``,
  ``evaluate()``, ``positions``, ``owners()``, ``density()``, ``neighbors()``, ``save()``,
  ``render_frame()``;
- ``run(scenario_or_path, out=None, backend="auto")``, which mirrors ``covgrid run``, and
  ``sweep(path, out=None, jobs=None, threads=None, shard=None)``, which mirrors
  ``covgrid sweep``;
- ``ScenarioError`` (a ``ValueError``) and ``NoAdapterError`` (a ``RuntimeError``).
"""

import os as _os
import tempfile as _tempfile

# As the CLI does: Mesa's drivers probe for a Wayland display when wgpu starts and print
# "XDG_RUNTIME_DIR is invalid or not set" where it is unset (any headless machine).
_os.environ.setdefault("XDG_RUNTIME_DIR", _tempfile.gettempdir())

from ._covgrid import (  # noqa: E402
    Evaluation,
    NoAdapterError,
    Run,
    Scenario,
    ScenarioError,
    Simulation,
    __version__,
    bench,
    bench_scenario,
    run,
    sweep,
)

__all__ = [
    "Evaluation",
    "NoAdapterError",
    "Run",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "__version__",
    "bench",
    "bench_scenario",
    "run",
    "sweep",
]
