"""A coverage controller written in numpy, driving covgrid.Simulation.

Each vehicle takes a damped step toward its cell's centroid, capped at a speed limit:

    p ← p + min(k·|C − p|, v_max) · (C − p)/|C − p|

covgrid computes the Voronoi partition and the centroids; the controller only decides the
moves (`sim.step(positions)` snaps them to the lattice, checks them against the domain and
evaluates the new state). With matplotlib installed, it plots the trajectories over the
owner grid and the cost per iteration into custom_controller.png.

    python python/examples/custom_controller.py [SCENARIO] [--out FILE]
"""

import argparse
import pathlib

import numpy as np

import covgrid

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT = HERE.parents[1] / "examples" / "obstacles.toml"


def damped_step(positions, centroids, gain=0.6, max_speed=0.05):
    """Move each vehicle a fraction `gain` of the way to its centroid, at most `max_speed`."""
    delta = centroids - positions
    length = np.linalg.norm(delta, axis=1, keepdims=True)
    scale = np.minimum(gain, max_speed / np.maximum(length, 1e-300))
    return positions + scale * delta


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--out", default="custom_controller.png")
    a = ap.parse_args()

    sim = covgrid.Simulation(covgrid.Scenario.from_toml(a.scenario), backend="auto")
    costs = [sim.evaluate().total_cost]
    trajectory = [sim.positions]
    for _ in range(a.iterations):
        e = sim.evaluate()
        target = damped_step(sim.positions, e.centroid)
        # A straight step toward the centroid of a non-convex cell can end in an obstacle:
        # those vehicles stay put this iteration.
        target = np.where(sim.inside(target)[:, None], target, sim.positions)
        moved = sim.step(target)
        costs.append(sim.evaluate().total_cost)
        trajectory.append(sim.positions)
        if moved < 1e-6:
            break
    print(f"{sim.iteration} iterations on {sim.backend}: H {costs[0]:.6g} -> {costs[-1]:.6g}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    t = np.array(trajectory)
    owners = np.ma.masked_less(sim.owners(), 0)
    (x0, y0), h = sim.origin, sim.cell_size
    height, width = sim.shape
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    left.imshow(owners % 20, origin="lower", cmap="tab20", alpha=0.5,
                extent=(x0, x0 + width * h, y0, y0 + height * h))
    left.plot(t[:, :, 0], t[:, :, 1], "k-", lw=0.8)
    left.plot(t[0, :, 0], t[0, :, 1], "ko", ms=3)
    left.plot(t[-1, :, 0], t[-1, :, 1], "ro", ms=6)
    left.set_aspect("equal")
    left.set_title("trajectories over the final Voronoi cells")
    right.plot(costs)
    right.set_xlabel("iteration")
    right.set_ylabel("H")
    right.set_title("locational cost")
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"plot: {a.out}")


if __name__ == "__main__":
    main()
