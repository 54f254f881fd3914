"""Type hints for covgrid (the extension module covgrid._covgrid)."""

import os
from typing import Any, Literal, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

BackendName = Literal["auto", "cpu", "gpu"]
PathLike = Union[str, os.PathLike[str]]

class ScenarioError(ValueError):
    """A scenario that does not parse or validate; None where unknown."""

    file: Optional[str]
    field: Optional[str]
    line: Optional[int]
    column: Optional[int]

class NoAdapterError(RuntimeError):
    """backend="gpu" found no GPU adapter."""

class Scenario:
    def __init__(self, table: Mapping[str, Any]) -> None: ...
    @staticmethod
    def from_toml(path: PathLike) -> "Scenario": ...
    @staticmethod
    def from_str(text: str, path: Optional[PathLike] = None) -> "Scenario": ...
    def to_toml(self) -> str: ...
    def to_dict(self) -> dict[str, Any]: ...
    def replace(self, changes: Mapping[str, Any]) -> "Scenario": ...
    @property
    def name(self) -> str: ...
    @property
    def vehicles(self) -> int: ...
    @property
    def path(self) -> str: ...
    @property
    def positions(self) -> npt.NDArray[np.float64]: ...

class Evaluation:
    mass: npt.NDArray[np.float64]
    centroid: npt.NDArray[np.float64]
    cost: npt.NDArray[np.float64]
    gradient: npt.NDArray[np.float64]
    cells: npt.NDArray[np.uint32]
    total_cost: float

class Run:
    cost: npt.NDArray[np.float64]
    max_step: npt.NDArray[np.float64]
    trajectory: npt.NDArray[np.float64]
    iterations: int
    evaluations: int
    converged: bool
    stopped: Literal["tolerance", "iterations", "lattice", "interrupted"]
    final_cost: float
    out: Optional[str]

class Simulation:
    def __init__(
        self,
        scenario: Union[Scenario, PathLike],
        backend: BackendName = "auto",
        threads: Optional[int] = None,
        record: bool = True,
    ) -> None: ...
    def step(self, positions: Optional[npt.ArrayLike] = None) -> float: ...
    def run(self, iterations: Optional[int] = None) -> Run: ...
    def evaluate(self) -> Evaluation: ...
    @property
    def positions(self) -> npt.NDArray[np.float64]: ...
    @positions.setter
    def positions(self, value: npt.ArrayLike) -> None: ...
    def owners(self) -> npt.NDArray[np.int32]: ...
    def inside(self, points: npt.ArrayLike) -> npt.NDArray[np.bool_]: ...
    def density(self) -> npt.NDArray[np.float32]: ...
    def neighbors(self) -> list[list[int]]: ...
    def save(self, out_dir: PathLike) -> None: ...
    def render_frame(self, path: PathLike, size: Optional[int] = None) -> None: ...
    @property
    def iteration(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def backend(self) -> str: ...
    @property
    def notice(self) -> Optional[str]: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def cell_size(self) -> float: ...
    @property
    def origin(self) -> tuple[float, float]: ...
    @property
    def cells_inside(self) -> int: ...
    def __len__(self) -> int: ...

def run(
    scenario: Optional[Union[Scenario, PathLike]] = None,
    out: Optional[PathLike] = None,
    backend: BackendName = "auto",
    threads: Optional[int] = None,
) -> Run: ...

def sweep(
    sweep: PathLike,
    out: Optional[PathLike] = None,
    jobs: Optional[int] = None,
    threads: Optional[int] = None,
    shard: Optional[str] = None,
    backend: BackendName = "auto",
) -> dict[str, Any]: ...

def bench(
    resolution: int = 1024,
    vehicles: int = 1000,
    iterations: int = 20,
    warmup: int = 3,
    backend: BackendName = "cpu",
) -> dict[str, Any]: ...
def bench_scenario(resolution: int, vehicles: int) -> Scenario: ...
