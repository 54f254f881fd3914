"""Plot `covgrid bench --json` results: time per iteration against vehicle count, one line
per grid size. Usage: python3 docs/perf/plot.py docs/perf/cpu-2core.jsonl docs/images/performance-cpu.png
"MACHINE, DATE" (the title names the machine; needs matplotlib)."""
import json
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
by_res = defaultdict(list)
for r in rows:
    by_res[r["resolution"]].append((r["vehicles"], r["ms_per_iteration_median"], r["ns_per_cell"]))

fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
for res in sorted(by_res):
    pts = sorted(by_res[res])
    n = [p[0] for p in pts]
    a.plot(n, [p[1] for p in pts], "o-", label=f"{res}²")
    b.plot(n, [p[2] for p in pts], "o-", label=f"{res}²")
for ax, label in [(a, "ms per iteration (median)"), (b, "ns per cell")]:
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("vehicles")
    ax.set_ylabel(label)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(title="grid")
fig.suptitle(rows[0]["adapter"] + " — " + (sys.argv[3] if len(sys.argv) > 3 else ""))
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=80)
