"""covgrid from Python: closed forms, exact agreement with the CLI, the owner grid against a
numpy brute force, errors, dtypes and shapes, threads."""

import csv
import json
import os
import pathlib
import subprocess
import sys
import threading

import numpy as np
import pytest

import covgrid
from conftest import EXAMPLES, REPO, unit_square

UNIT = 65536  # lattice points per cell side


def cpu(text_or_scenario, **kwargs):
    s = (
        covgrid.Scenario.from_str(text_or_scenario)
        if isinstance(text_or_scenario, str)
        else text_or_scenario
    )
    return covgrid.Simulation(s, backend="cpu", **kwargs)


# --- closed forms (shared REFERENCE.md) ---------------------------------------------------


@pytest.mark.parametrize("k, resolution", [(2, 64), (3, 63)])
def test_kxk_centres_are_a_fixed_point_with_the_discrete_closed_form(k, resolution):
    # Unit square, k×k vehicles at the centres of a k×k split: H_disc = (1/(6n))(1 − k²/R²).
    n = k * k
    centres = [((2 * i + 1) / (2 * k), (2 * j + 1) / (2 * k)) for j in range(k) for i in range(k)]
    sim = cpu(unit_square(resolution, centres, extra="[control]\ntolerance = 0.0\n"))
    exact = (1 - k * k / resolution**2) / (6 * n)
    e = sim.evaluate()
    assert abs(e.total_cost - exact) <= 1e-12 * exact, (e.total_cost, exact)
    np.testing.assert_array_equal(e.centroid, sim.positions)
    start = sim.positions
    np.testing.assert_array_equal(start, snapped(sim, np.array(centres)))
    assert sim.step() == 0.0
    np.testing.assert_array_equal(sim.positions, start)


def test_lloyd_from_a_random_start_reaches_one_twenty_fourth_for_four_vehicles():
    # n = 4: the quarter centres are the only minimum, H = 1/24 (discrete: (1/24)(1 − 4/R²)).
    sim = cpu(unit_square(64, count=4, extra="[control]\niterations = 500\n"))
    r = sim.run()
    assert r.converged
    exact = (1 - 4 / 64**2) / 24
    assert abs(r.final_cost - exact) <= 1e-6 * exact, (r.final_cost, exact)
    assert abs(r.final_cost - 1 / 24) < 1e-3
    # Lloyd never raises H (up to discretization).
    assert np.all(np.diff(r.cost) <= 1e-12)


# --- the same numbers as the CLI ----------------------------------------------------------


def read_trajectory(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    k = max(int(r["iteration"]) for r in rows) + 1
    n = max(int(r["vehicle"]) for r in rows) + 1
    t = np.zeros((k, n, 2))
    for r in rows:
        t[int(r["iteration"]), int(r["vehicle"])] = (float(r["x"]), float(r["y"]))
    return t


def read_costs(path):
    with open(path) as f:
        return np.array([float(r["cost"]) for r in csv.DictReader(f)])


def same_summary(a, b):
    keys = ["scenario", "grid", "law", "iterations", "evaluations", "converged", "stopped",
            "final_cost", "vehicles"]
    return {k: a[k] for k in keys} == {k: b[k] for k in keys}


@pytest.mark.parametrize("example", ["paper-fig2", "time-varying", "formation"])
def test_python_runs_give_the_cli_numbers_bit_for_bit(example, scratch, cli):
    path = EXAMPLES / f"{example}.toml"
    cli("run", path, "--out", scratch / "cli", "--backend", "cpu", "-q")
    expected = json.loads((scratch / "cli" / "summary.json").read_text())
    trajectory = (scratch / "cli" / "trajectory.csv").read_bytes()
    costs = (scratch / "cli" / "cost.csv").read_bytes()

    # covgrid.run mirrors `covgrid run`: the same files, byte for byte.
    r = covgrid.run(path, out=scratch / "py", backend="cpu")
    got = json.loads((scratch / "py" / "summary.json").read_text())
    assert same_summary(got, expected)
    assert (scratch / "py" / "trajectory.csv").read_bytes() == trajectory
    assert (scratch / "py" / "cost.csv").read_bytes() == costs
    assert r.iterations == expected["iterations"] and r.stopped == expected["stopped"]

    # Simulation.run: its arrays are the CSVs' values, evaluate() the summary's.
    sim = covgrid.Simulation(path, backend="cpu")
    run = sim.run()
    np.testing.assert_array_equal(run.trajectory, read_trajectory(scratch / "cli" / "trajectory.csv"))
    np.testing.assert_array_equal(run.cost, read_costs(scratch / "cli" / "cost.csv"))
    assert run.converged == expected["converged"]
    e = sim.evaluate()
    vehicles = expected["vehicles"]
    np.testing.assert_array_equal(e.mass, [v["mass"] for v in vehicles])
    np.testing.assert_array_equal(e.cost, [v["cost"] for v in vehicles])
    np.testing.assert_array_equal(e.centroid, [v["centroid"] for v in vehicles])
    np.testing.assert_array_equal(sim.positions, [v["position"] for v in vehicles])
    assert e.total_cost == expected["final_cost"]
    assert sim.neighbors() == [v["neighbors"] for v in vehicles]

    # save() writes the same files from the recorded states.
    sim.save(scratch / "saved")
    assert (scratch / "saved" / "trajectory.csv").read_bytes() == trajectory
    assert (scratch / "saved" / "cost.csv").read_bytes() == costs
    assert same_summary(json.loads((scratch / "saved" / "summary.json").read_text()), expected)
    assert (scratch / "saved" / "paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_summary_comparison_sees_a_changed_value(scratch, cli):
    # Negative test of same_summary: one vehicle's mass off by one ulp is a difference.
    path = EXAMPLES / "paper-fig2.toml"
    cli("run", path, "--out", scratch, "--backend", "cpu", "-q")
    a = json.loads((scratch / "summary.json").read_text())
    b = json.loads((scratch / "summary.json").read_text())
    assert same_summary(a, b)
    b["vehicles"][3]["mass"] = float(np.nextafter(b["vehicles"][3]["mass"], 1.0))
    assert not same_summary(a, b)


@pytest.mark.parametrize("law", ["lloyd", "relaxed-lloyd", "gradient"])
def test_step_by_step_equals_run(law):
    text = unit_square(
        128, count=12,
        extra=f'[control]\nlaw = "{law}"\ndt = 0.05\niterations = 30\ntolerance = 0.0\nmax_speed = 0.04\n',
    )
    stepped = cpu(text)
    states = [stepped.positions]
    for _ in range(30):
        stepped.step()
        states.append(stepped.positions)
    run = cpu(text).run()
    np.testing.assert_array_equal(run.trajectory, np.array(states))
    assert stepped.iteration == 30


def snapped(sim, p):
    """Positions snapped to the lattice as covgrid snaps them (origin + round(l)·unit)."""
    origin = np.array(sim.origin)
    unit = sim.cell_size / UNIT
    return origin + np.floor((p - origin) / unit + 0.5) * unit


def test_a_python_gradient_step_equals_the_gradient_law():
    text = unit_square(96, count=7, extra='[control]\nlaw = "gradient"\ndt = 0.2\n')
    sim = cpu(text)
    for _ in range(5):
        e = sim.evaluate()
        expected = snapped(sim, sim.positions - 0.2 * e.gradient)
        sim.step()
        np.testing.assert_array_equal(sim.positions, expected)
        # The squared cost's gradient is 2 M (p − C) (seed eq. 8).
    e = sim.evaluate()
    np.testing.assert_allclose(
        e.gradient, 2 * e.mass[:, None] * (sim.positions - e.centroid), rtol=1e-9, atol=1e-12
    )


def test_a_user_controller_step_moves_to_the_given_positions():
    sim = cpu(unit_square(64, count=5))
    target = sim.positions * 0.9 + 0.05
    step = sim.step(target)
    np.testing.assert_array_equal(sim.positions, snapped(sim, target))
    assert sim.iteration == 1 and step > 0


# --- the owner grid against a brute force -------------------------------------------------


def lattice(sim, p):
    origin = np.array(sim.origin)
    return np.floor((np.asarray(p) - origin) / (sim.cell_size / UNIT) + 0.5).astype(np.int64)


def inside(polygon, x, y):
    """Even-odd rule on lattice points, as the rasterizer decides it (exact integers)."""
    result = np.zeros(x.shape, dtype=bool)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        straddles = (a[1] > y) != (b[1] > y)
        t = (x - a[0]) * (b[1] - a[1]) - (y - a[1]) * (b[0] - a[0])
        assert not np.any(straddles & (t == 0)), "a cell centre lies on an edge"
        result ^= straddles & ((t < 0) if b[1] > a[1] else (t > 0))
    return result


def brute_force_owners(sim, boundary, obstacles):
    h, w = sim.shape
    cx = (np.arange(w, dtype=np.int64) * UNIT + UNIT // 2)[None, :].repeat(h, 0)
    cy = (np.arange(h, dtype=np.int64) * UNIT + UNIT // 2)[:, None].repeat(w, 1)
    mask = inside(lattice(sim, boundary), cx, cy)
    for o in obstacles:
        mask &= ~inside(lattice(sim, o), cx, cy)
    p = lattice(sim, sim.positions)
    d2 = (cx[..., None] - p[:, 0]) ** 2 + (cy[..., None] - p[:, 1]) ** 2
    owners = np.argmin(d2, axis=-1).astype(np.int32)  # ties to the lowest index
    owners[~mask] = -1
    return owners


def random_domain(rng):
    """A star-shaped, non-convex polygon (random radii around the centre) and an obstacle."""
    angles = np.sort(rng.uniform(0, 2 * np.pi, 11))
    radii = rng.uniform(0.25, 0.5, 11)
    boundary = np.c_[0.5 + radii * np.cos(angles), 0.5 + radii * np.sin(angles)]
    obstacle = np.array([[0.45, 0.45], [0.55, 0.47], [0.5, 0.56]])
    return boundary, [obstacle]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_owners_equal_a_numpy_brute_force_on_a_random_non_convex_domain(seed):
    rng = np.random.default_rng(seed)
    boundary, obstacles = random_domain(rng)
    table = {
        "name": "star",
        "domain": {"boundary": boundary.tolist(), "obstacles": [o.tolist() for o in obstacles]},
        "grid": {"resolution": 80},
        "vehicles": {"count": 23, "seed": seed},
    }
    sim = covgrid.Simulation(covgrid.Scenario(table), backend="cpu")
    for _ in range(3):
        owners = sim.owners()
        expected = brute_force_owners(sim, boundary, obstacles)
        assert np.count_nonzero(expected >= 0) == sim.cells_inside
        np.testing.assert_array_equal(owners, expected)
        # Mass and cell counts follow from the owners: uniform φ, h² per cell.
        e = sim.evaluate()
        counts = np.bincount(owners[owners >= 0], minlength=len(sim))
        np.testing.assert_array_equal(e.cells, counts)
        np.testing.assert_allclose(e.mass, counts * sim.cell_size**2, rtol=1e-12)
        sim.step()


def test_the_brute_force_comparison_sees_one_wrong_owner():
    rng = np.random.default_rng(1)
    boundary, obstacles = random_domain(rng)
    table = {"domain": {"boundary": boundary.tolist(), "obstacles": [o.tolist() for o in obstacles]},
             "grid": {"resolution": 80}, "vehicles": {"count": 23, "seed": 1}}
    sim = covgrid.Simulation(covgrid.Scenario(table), backend="cpu")
    owners = sim.owners()
    j, i = np.argwhere(owners >= 0)[100]
    owners[j, i] = (owners[j, i] + 1) % len(sim)
    assert not np.array_equal(owners, brute_force_owners(sim, boundary, obstacles))


def test_neighbors_and_density_follow_from_the_grids():
    text = unit_square(
        64, count=9,
        extra='[density]\nkind = "gaussian"\ncomponents = [{ center = [0.3, 0.6], sigma = 0.2, weight = 2.0 }]\n',
    )
    sim = cpu(text)
    owners = sim.owners()
    pairs = set()
    for a, b in [(owners[:, :-1], owners[:, 1:]), (owners[:-1, :], owners[1:, :])]:
        m = (a >= 0) & (b >= 0) & (a != b)
        pairs |= set(zip(a[m].tolist(), b[m].tolist())) | set(zip(b[m].tolist(), a[m].tolist()))
    expected = [sorted(j for (i, j) in pairs if i == v) for v in range(len(sim))]
    assert sim.neighbors() == expected
    phi = sim.density().astype(np.float64)
    mass = np.bincount(owners[owners >= 0], weights=phi[owners >= 0], minlength=9)
    np.testing.assert_allclose(sim.evaluate().mass, mass * sim.cell_size**2, rtol=1e-6)


# --- positions, errors, dtypes ------------------------------------------------------------


def test_positions_outside_the_domain_are_refused_with_the_vehicle_named():
    sim = covgrid.Simulation(EXAMPLES / "obstacles.toml", backend="cpu")
    before = sim.positions
    bad = before.copy()
    bad[2] = (-5.0, 0.5)
    with pytest.raises(ValueError, match=r"vehicle 2 at \(-5, 0\.5\) is outside the domain"):
        sim.positions = bad
    bad = before.copy()
    bad[1] = np.mean(sim.scenario.to_dict()["domain"]["obstacles"][0], axis=0)
    with pytest.raises(ValueError, match=r"vehicle 1 at .* is inside obstacle 0"):
        sim.positions = bad
    with pytest.raises(ValueError, match=r"vehicle 0 .* not finite"):
        sim.step(np.full_like(before, np.nan))
    with pytest.raises(ValueError, match=r"shape"):
        sim.positions = before[:-1]
    np.testing.assert_array_equal(sim.positions, before)
    assert sim.iteration == 0
    assert sim.inside(np.array([(-5.0, 0.5), bad[1], before[0]])).tolist() == [False, False, True]
    # A valid move is snapped and evaluated at once.
    moved = before + 1e-7
    sim.positions = moved
    np.testing.assert_array_equal(sim.positions, snapped(sim, moved))
    np.testing.assert_array_equal(sim.evaluate().centroid[:, 0] > -1e9, True)


def test_scenario_errors_carry_the_file_field_line_and_column(scratch):
    path = scratch / "bad.toml"
    path.write_text(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n"
        "[vehicles]\npositions = [[0.5, 0.5], [2.0, 0.5]]\n"
    )
    with pytest.raises(covgrid.ScenarioError) as info:
        covgrid.Scenario.from_toml(path)
    e = info.value
    assert isinstance(e, ValueError)
    assert (e.file, e.field, e.line, e.column) == (str(path), "vehicles.positions[1]", 4, 26)
    assert "vehicle 1 at (2, 0.5) is outside the domain" in str(e)

    with pytest.raises(covgrid.ScenarioError) as info:
        covgrid.Scenario.from_str("[domain]\nboundary = 3\n")
    e = info.value
    assert (e.file, e.field, e.line, e.column) == ("inline.toml", "domain.boundary", 2, 12)

    text = unit_square(32, count=2, extra="[grid2]\nx = 1\n")
    with pytest.raises(covgrid.ScenarioError) as info:
        covgrid.Scenario.from_str(text)
    assert info.value.line == text.splitlines().index("[grid2]") + 1
    assert info.value.field == "grid2" and "unknown field" in str(info.value)

    # From a dict, the field is named; the generated text's lines are not.
    with pytest.raises(covgrid.ScenarioError) as info:
        covgrid.Scenario({"domain": {"boundary": [[0, 0], [1, 0], [1, 1], [0, 1]]},
                          "vehicles": {"count": 0}})
    assert info.value.field == "vehicles.count" and info.value.line is None

    with pytest.raises(FileNotFoundError):
        covgrid.Scenario.from_toml(scratch / "missing.toml")


def test_no_adapter_is_a_runtime_error():
    code = (
        "import covgrid\n"
        "s = covgrid.Scenario.from_str('''" + unit_square(16, count=2) + "''')\n"
        "try:\n    covgrid.Simulation(s, backend='gpu')\n"
        "except covgrid.NoAdapterError as e:\n    assert isinstance(e, RuntimeError); print('no adapter:', e)\n"
    )
    env = dict(os.environ, WGPU_ADAPTER_NAME="no-such-adapter-anywhere")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "no adapter: no GPU adapter" in done.stdout


def test_dtypes_and_shapes(scratch):
    sim = covgrid.Simulation(EXAMPLES / "obstacles.toml", backend="cpu")
    n, (h, w) = len(sim), sim.shape
    e = sim.evaluate()
    for array, dtype, shape in [
        (sim.positions, np.float64, (n, 2)),
        (e.mass, np.float64, (n,)),
        (e.centroid, np.float64, (n, 2)),
        (e.cost, np.float64, (n,)),
        (e.gradient, np.float64, (n, 2)),
        (e.cells, np.uint32, (n,)),
        (sim.owners(), np.int32, (h, w)),
        (sim.density(), np.float32, (h, w)),
    ]:
        assert array.dtype == dtype and array.shape == shape
    assert isinstance(e.total_cost, float)
    r = sim.run(4)
    assert r.trajectory.shape == (r.iterations + 1, n, 2) and r.trajectory.dtype == np.float64
    assert r.cost.shape == (r.iterations + 1,) and r.max_step.shape == (r.iterations + 1,)
    assert sim.iteration == r.iterations and sim.time == pytest.approx(r.iterations * 0.1)
    sim.render_frame(scratch / "frame.png", size=200)
    assert (scratch / "frame.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scenarios_from_dicts_text_and_replacements_agree():
    text = unit_square(48, count=6)
    a = covgrid.Scenario.from_str(text)
    b = covgrid.Scenario(a.to_dict())
    c = covgrid.Scenario.from_str(a.to_toml())
    assert a.to_toml() == b.to_toml() == c.to_toml()
    d = a.replace({"vehicles.count": 10, "grid.resolution": 40, "control.law": "gradient"})
    assert d.vehicles == 10 and d.to_dict()["grid"]["resolution"] == 40
    assert d.to_dict()["control"]["law"] == "gradient"
    e = d.replace({"vehicles.positions": [[0.25, 0.25], [0.75, 0.75]]})
    assert e.vehicles == 2 and "count" not in e.to_dict()["vehicles"]
    np.testing.assert_array_equal(e.positions, [[0.25, 0.25], [0.75, 0.75]])
    with pytest.raises(covgrid.ScenarioError) as info:
        a.replace({"grid.resolution": 0})
    assert info.value.field == "grid.resolution"


def test_replace_takes_field_paths_with_indices_as_sweep_axes_do():
    density = (
        '[density]\nkind = "gaussian"\n'
        "components = [{ center = [0.3, 0.3], sigma = 0.2, weight = 1.0 },"
        " { center = [0.7, 0.7], sigma = 0.3, weight = 2.0 }]\n"
    )
    points = [[0.125, 0.125], [0.5, 0.5], [0.875, 0.25]]  # on the lattice
    a = covgrid.Scenario.from_str(unit_square(32, positions=points, extra=density))
    b = a.replace({"density.components[1].sigma": 0.125, "vehicles.positions[2][1]": 0.75})
    components = b.to_dict()["density"]["components"]
    assert [c["sigma"] for c in components] == [0.2, 0.125]
    assert [c["weight"] for c in components] == [1.0, 2.0]
    np.testing.assert_array_equal(b.positions, [[0.125, 0.125], [0.5, 0.5], [0.875, 0.75]])
    # The same scenario as one written with those values.
    edited = points[:2] + [[0.875, 0.75]]
    c = covgrid.Scenario.from_str(
        unit_square(32, positions=edited, extra=density.replace("sigma = 0.3", "sigma = 0.125"))
    )
    assert b.to_toml() == c.to_toml()
    # A whole element, and the array itself, still replace.
    d = b.replace({"vehicles.positions[0]": [0.25, 0.5]})
    np.testing.assert_array_equal(d.positions[0], [0.25, 0.5])
    # The replaced value is validated with the loader's field path.
    with pytest.raises(covgrid.ScenarioError) as info:
        a.replace({"density.components[0].sigma": -1.0})
    assert info.value.field == "density.components[0].sigma"


@pytest.mark.parametrize(
    "key, message",
    [
        ("vehicles.positions[3]", "vehicles.positions[3]: index 3 is out of range: "
         "vehicles.positions has 3 elements in the scenario"),
        ("vehicles.positions[0][2]", "index 2 is out of range: vehicles.positions[0] has 2"),
        ("grid.resolution[0]", "grid.resolution is an integer in the scenario, not an array"),
        ("grid.resolution.x", "grid.resolution is an integer in the scenario, not a table"),
        ("vehicles.positions.0", "vehicles.positions is an array in the scenario, not a table: "
         "its element is vehicles.positions[0]"),
        ("formation.pairs[0]", "formation.pairs is not in the scenario: an index needs its array"),
    ],
)
def test_replace_refuses_a_field_path_that_does_not_fit_the_scenario(key, message):
    a = covgrid.Scenario.from_str(unit_square(32, positions=[[0.1, 0.1], [0.5, 0.5], [0.9, 0.2]]))
    with pytest.raises(ValueError) as info:
        a.replace({key: 0.5})
    assert not isinstance(info.value, covgrid.ScenarioError)
    assert str(info.value).startswith(f"replace: {key!r}: ".replace("'", '"'))
    assert message in str(info.value)


@pytest.mark.parametrize("key", ["", "a..b", "vehicles.", "vehicles.positions[]",
                                 "vehicles.positions[-1]", "vehicles.positions[0]x", "[0]"])
def test_replace_refuses_a_key_that_is_not_a_field_path(key):
    a = covgrid.Scenario.from_str(unit_square(32, count=3))
    with pytest.raises(ValueError, match="is not a field path") as info:
        a.replace({key: 1})
    assert not isinstance(info.value, covgrid.ScenarioError)


# --- threads ------------------------------------------------------------------------------


def test_two_simulations_step_in_two_threads_at_once():
    text = unit_square(256, count=40, extra="[control]\ntolerance = 0.0\n")
    expected = cpu(text).run(25).trajectory
    sims = [cpu(text, threads=1), cpu(text, threads=1)]
    results = [None, None]

    def work(k):
        states = [sims[k].positions]
        for _ in range(25):
            sims[k].step()
            states.append(sims[k].positions)
        results[k] = np.array(states)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r, expected)


def test_the_gil_is_released_while_a_simulation_runs():
    # A long run in one thread; this thread then steps another simulation. Holding the GIL,
    # the run would keep this thread waiting until it ended.
    long = cpu(unit_square(256, count=40, extra="[control]\ntolerance = 0.0\n"))
    short = cpu(unit_square(32, count=3))
    started = threading.Event()

    def work():
        started.set()
        long.run(3000)

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    for _ in range(3):
        short.step()
    alive = t.is_alive()
    t.join()
    assert alive, "the short steps waited for the long run"


# --- GPU ----------------------------------------------------------------------------------


def test_the_gpu_backend_gives_the_cpu_numbers():
    s = covgrid.Scenario.from_toml(EXAMPLES / "obstacles.toml")
    try:
        gpu = covgrid.Simulation(s, backend="gpu")
    except covgrid.NoAdapterError as e:
        if os.environ.get("COVGRID_REQUIRE_GPU") == "1":
            raise
        pytest.skip(f"no GPU adapter: {e}")
    cpu_sim = covgrid.Simulation(s, backend="cpu")
    # The same owners exactly; the CPU's fast path adds f64 runs where the GPU adds f32 cells
    # in fixed point, so sums agree to rounding and trajectories to a few lattice units.
    np.testing.assert_array_equal(gpu.owners(), cpu_sim.owners())
    a, b = gpu.evaluate(), cpu_sim.evaluate()
    np.testing.assert_allclose(a.mass, b.mass, rtol=1e-6)
    np.testing.assert_allclose(a.centroid, b.centroid, rtol=0, atol=1e-6)
    ra, rb = gpu.run(10), cpu_sim.run(10)
    np.testing.assert_allclose(ra.trajectory, rb.trajectory, rtol=0, atol=1e-5)


# --- Ctrl-C ---------------------------------------------------------------------------------


def test_ctrl_c_ends_a_run_with_its_outputs_and_raises_keyboard_interrupt(scratch):
    # In a child process that sends itself SIGINT while covgrid.run is in a run far longer
    # than the delay; the run ends at the end of an iteration with its files written.
    code = f"""
import json, os, pathlib, signal, threading, covgrid
s = covgrid.bench_scenario(128, 20).replace({{"control.iterations": 1000000}})
threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
try:
    covgrid.run(s, out={str(scratch)!r}, backend="cpu")
except KeyboardInterrupt:
    summary = json.loads(pathlib.Path({str(scratch)!r}, "summary.json").read_text())
    print("interrupted", summary["stopped"], 0 < summary["iterations"] < 1000000)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["interrupted", "interrupted", "True"]


def test_the_custom_controller_example_lowers_the_cost(scratch):
    example = REPO / "python" / "examples" / "custom_controller.py"
    done = subprocess.run(
        [sys.executable, str(example), "--iterations", "15", "--out", str(scratch / "plot.png")],
        capture_output=True, text=True, cwd=scratch,
    )
    assert done.returncode == 0, done.stderr
    first, last = done.stdout.split("H ")[1].split()[0], done.stdout.split("-> ")[1].split()[0]
    assert float(last) < float(first)


SWEEP = """
combine = "product"
[base]
name = "tiny"
[base.domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[base.grid]
resolution = 32
[base.vehicles]
count = 3
[base.control]
iterations = 4
[base.output]
frame_size = 64
[axes]
"vehicles.count" = [2, 3]
"vehicles.seed" = [1, 2]
"""


def without_seconds(path):
    rows = list(csv.DictReader(path.open()))
    for r in rows:
        r.pop("seconds")
    return rows


def test_sweep_gives_the_cli_results_table(scratch, cli):
    sweep = scratch / "tiny.toml"
    sweep.write_text(SWEEP)
    cli("sweep", sweep, "--out", scratch / "cli", "--jobs", "2", "--backend", "cpu", "-q")
    report = covgrid.sweep(sweep, out=scratch / "py", jobs=1, backend="cpu")
    assert (report["total"], report["ran"], report["skipped"], report["missing"]) == (4, 4, 0, [])
    got = without_seconds(pathlib.Path(report["results"]))
    expected = without_seconds(scratch / "cli" / "results.csv")
    assert len(got) == 4 and got == expected
    # Run again: everything is finished already, nothing runs.
    again = covgrid.sweep(sweep, out=scratch / "py", backend="cpu")
    assert (again["ran"], again["skipped"]) == (0, 4)
    with pytest.raises(ValueError, match="shard"):
        covgrid.sweep(sweep, out=scratch / "py", shard="3/2")
