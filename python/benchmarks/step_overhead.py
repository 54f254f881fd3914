"""Stepping from Python against `covgrid bench` (the issue's requirement: at most 5% more).

Both run in this process on the same build of the library: `covgrid.bench()` is the loop
`covgrid bench` times (evaluate, then Lloyd's update, per iteration), and the Python side
steps a `Simulation` of the same scenario (`covgrid.bench_scenario`) with `sim.step()`,
timing each call from Python. Rounds alternate between the two so that load on a shared
machine falls on both alike; the medians over all rounds are compared.

    python python/benchmarks/step_overhead.py [--resolution 1024] [--vehicles 1000]
        [--iterations 20] [--rounds 5] [--backend cpu] [--cli target/release/covgrid]

With --cli, the CLI's own `covgrid bench --json` is timed too (a separate process and
build: only comparable when it is a release build).
"""

import argparse
import json
import statistics
import subprocess
import time

import covgrid


def python_steps(resolution, vehicles, iterations, warmup, backend):
    sim = covgrid.Simulation(
        covgrid.bench_scenario(resolution, vehicles), backend=backend, record=False
    )
    times = []
    for k in range(warmup + iterations):
        start = time.perf_counter()
        sim.step()
        ms = (time.perf_counter() - start) * 1e3
        if k >= warmup:
            times.append(ms)
    return times, sim.backend


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--backend", default="cpu", choices=["cpu", "gpu", "auto"])
    ap.add_argument("--cli", help="a covgrid binary to time with `covgrid bench --json` too")
    a = ap.parse_args()

    bench, steps, cli = [], [], []
    for _ in range(a.rounds):
        r = covgrid.bench(a.resolution, a.vehicles, a.iterations, a.warmup, a.backend)
        bench.append(r["ms_per_iteration_median"])
        times, name = python_steps(a.resolution, a.vehicles, a.iterations, a.warmup, a.backend)
        steps.append(statistics.median(times))
        if a.cli:
            out = subprocess.run(
                [a.cli, "bench", "--resolution", str(a.resolution), "--vehicles",
                 str(a.vehicles), "--iterations", str(a.iterations), "--warmup",
                 str(a.warmup), "--backend", a.backend, "--json"],
                capture_output=True, text=True, check=True,
            ).stdout
            cli.append(json.loads(out)["ms_per_iteration_median"])

    b, s = statistics.median(bench), statistics.median(steps)
    ratios = [y / x for x, y in zip(bench, steps)]
    print(f"{a.resolution}x{a.resolution} cells, {a.vehicles} vehicles, {name}, "
          f"{a.rounds} rounds of {a.iterations} iterations")
    for label, values in [("covgrid bench loop", bench), ("Python sim.step() ", steps)]:
        print(f"  {label}: median {statistics.median(values):.3f} ms per iteration, "
              f"best round {min(values):.3f}  (rounds: "
              + ", ".join(f"{x:.3f}" for x in values) + ")")
    if cli:
        print(f"  covgrid bench (CLI): median {statistics.median(cli):.3f} ms per iteration, "
              f"best round {min(cli):.3f}")
    print(f"  Python / bench: medians {s / b:.3f}, best rounds {min(steps) / min(bench):.3f}, "
          f"median of the rounds' ratios {statistics.median(ratios):.3f}")

if __name__ == "__main__":
    main()
