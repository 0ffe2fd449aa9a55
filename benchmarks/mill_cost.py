"""Lab mill: wall time per simulated second at each speed and with rods, and where a step's time goes.

Reads the runs of the two mill studies (each run's `summary.json`: wall time, simulated time, steps, the step
phases summed over every mesh of the run and the remeshes' phases), or runs the studies first with `--run`:

    OPENBLAS_NUM_THREADS=1 .venv/bin/dolfinx-pfem study mill-speed --out results/study-mill-speed   # ~25 min
    OPENBLAS_NUM_THREADS=1 .venv/bin/dolfinx-pfem study mill-rods --out results/study-mill-rods     # ~40 min
    python3 benchmarks/mill_cost.py                       # reads results/study-mill-{speed,rods}
    python3 benchmarks/mill_cost.py --run                 # runs both studies first
    python3 benchmarks/mill_cost.py --update --rods-study results/new-rods   # re-read one study, keep the rest

Per run: speed, rods, nodes, steps, mean Δt, wall time per simulated second, milliseconds per step by phase
(assembly, linear solve, material update, rods' coupled solve, other step work, remeshing amortised per step,
output and the rest), the remesh count, and the run's accuracy figures (traction vs energy torque, volume
drift) beside them. Writes `benchmarks/results/mill_cost.json` and `mill_cost.png`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
PHASES = (("assemble", "assemble_s"), ("solve", "solve_s"), ("material", "material_s"), ("rods", "rods_s"),
          ("other step work", "other_s"))


def run_row(summary: dict) -> dict:
    """Cost figures of one run from its summary."""
    step, remesh = summary["timings"]["step"], summary["timings"]["remesh"]
    steps = max(int(summary["steps"]), 1)
    per_step = {name: 1e3 * step.get(key, 0.0) / steps for name, key in PHASES}
    per_step["remesh"] = 1e3 * remesh.get("total_s", 0.0) / steps
    accounted = sum(per_step.values())
    per_step["output and rest"] = max(1e3 * summary["wall_time_s"] / steps - accounted, 0.0)
    return {
        "speed_fraction": summary["speed_fraction"], "rods": summary.get("rods", 0), "nodes": summary["nodes"],
        "steps": summary["steps"], "simulated_s": summary["time_s"], "mean_dt_s": summary["time_s"] / steps,
        "wall_time_s": summary["wall_time_s"],
        "wall_time_per_simulated_s": summary["wall_time_s"] / summary["time_s"],
        "ms_per_step": per_step, "remeshes": summary["remeshes"],
        "energy_vs_tractions_rel": summary["energy_vs_tractions_rel"],
        "volume_drift_rel": summary.get("volume_drift_rel"), "mean_power_w": summary["mean_power_w"],
    }


def collect(directories: list[Path]) -> list[dict]:
    rows = []
    for directory in directories:
        for path in sorted(directory.glob("*/summary.json")):
            summary = json.loads(path.read_text())
            rows.append({"run": f"{directory.name}/{path.parent.name}", **run_row(summary)})
    return rows


def chart(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    labels = [f"{100 * r['speed_fraction']:.0f} %" + (f"\n{r['rods']} rods" if r["rods"] else "") for r in rows]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    left.bar(labels, [r["wall_time_per_simulated_s"] / 60.0 for r in rows], color="tab:blue")
    left.set_ylabel("wall time per simulated second (min)")
    left.set_title("cost of a simulated second")
    bottom = np.zeros(len(rows))
    for phase in rows[0]["ms_per_step"]:
        values = np.array([r["ms_per_step"][phase] for r in rows])
        right.bar(labels, values, bottom=bottom, label=phase)
        bottom += values
    right.set_ylabel("ms per step")
    right.set_title("one step, by phase (remeshing amortised)")
    right.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed-study", type=Path, default=REPO / "results" / "study-mill-speed")
    parser.add_argument("--rods-study", type=Path, default=REPO / "results" / "study-mill-rods")
    parser.add_argument("--run", action="store_true", help="run both studies first")
    parser.add_argument("--update", action="store_true",
                        help="keep the existing record's rows whose run (speed-35pct, rods, ...) is not read now "
                             "(their directories may be gone); each row names its study directory and run")
    args = parser.parse_args(argv)
    if args.run:
        for name, out in (("mill-speed", args.speed_study), ("mill-rods", args.rods_study)):
            subprocess.run([str(REPO / ".venv" / "bin" / "dolfinx-pfem"), "study", name, "--out", str(out)],
                           check=True)
    rows = collect([d for d in (args.speed_study, args.rods_study) if d.is_dir()])
    if not rows:
        print(f"no mill runs under {args.speed_study} or {args.rods_study} (use --run)", file=sys.stderr)
        return 2
    if args.update and (RESULTS / "mill_cost.json").exists():
        fresh = {r["run"].rpartition("/")[2]: r for r in rows}
        old = json.loads((RESULTS / "mill_cost.json").read_text())["results"]
        rows = [fresh.pop(r["run"].rpartition("/")[2], r) for r in old] + list(fresh.values())
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from record import write_record

    write_record(RESULTS / "mill_cost.json", rows)
    chart(rows, RESULTS / "mill_cost.png")
    for r in rows:
        print(f"{r['run']}: {r['nodes']} nodes, {r['steps']} steps, {r['wall_time_per_simulated_s'] / 60:.2f} min "
              f"per simulated s, " + ", ".join(f"{k} {v:.1f}" for k, v in r["ms_per_step"].items()) + " ms/step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
