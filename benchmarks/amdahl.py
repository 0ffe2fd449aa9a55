"""Amdahl estimate of the speed-up on 8, 32 and 128 ranks for a 1M-node mesh, from measured one-process costs.

Reads `results/remesh_cost.json` (a PFEM remesh by phase, 1k-98k nodes, the "flow" case) and
`results/step_cost.json` (an Impl-Ex step by phase, 1k-49k nodes), fits each phase's cost to a power of the
node count over the largest four sizes, and extrapolates to `--nodes`. The remesh's gather, geometric remesh
(Delaunay, classification, insertion, smoothing), transfer and mesh distribution run on rank 0 (the new mesh's
cells start there): they are the serial part, amortised over `--remesh-every` steps. Everything else (the step,
building the new step, loading the state) is taken as perfectly parallel, so the estimate is an upper bound:
MUMPS' solve scales worse (1.11x on 2 ranks at 6k nodes, `results/parallel_cost.json`).

    .venv/bin/python benchmarks/amdahl.py            # prints the table; writes results/amdahl.json

No simulation is run: it reads the two records.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SERIAL_REMESH = ("gather", "remesh", "transfer", "distribute")
PARALLEL_REMESH = ("build", "load")
STEP = ("assemble", "solve", "material", "other")
FIT_POINTS = 4


def power_law(nodes: np.ndarray, seconds: np.ndarray, at: float) -> tuple[float, float]:
    """(seconds at `at` nodes, exponent) of a least-squares fit seconds = c·nodes^k over the given points."""
    exponent, log_c = np.polyfit(np.log(nodes), np.log(seconds), 1)
    return float(np.exp(log_c) * at**exponent), float(exponent)


def extrapolate(rows: list[dict], phases: tuple, key: str, at: float) -> dict:
    rows = sorted(rows, key=lambda r: r["nodes"])[-FIT_POINTS:]
    nodes = np.array([r["nodes"] for r in rows], dtype=float)
    return {p: power_law(nodes, np.array([max(r[key][p], 1e-9) for r in rows]), at) for p in phases}


def estimate(nodes: float, remesh_every: int, ranks: list[int]) -> dict:
    remesh_rows = [r for r in json.loads((RESULTS / "remesh_cost.json").read_text())["results"] if r["case"] == "flow"]
    step_rows = [r for r in json.loads((RESULTS / "step_cost.json").read_text())["results"]
                 if r["scheme"] == "implex" and r.get("law", "drucker_prager") == "drucker_prager"]
    remesh = extrapolate(remesh_rows, SERIAL_REMESH + PARALLEL_REMESH, "phase_s", nodes)
    step = extrapolate(step_rows, STEP, "phase_seconds_per_step", nodes)
    serial = sum(remesh[p][0] for p in SERIAL_REMESH) / remesh_every
    parallel = sum(step[p][0] for p in STEP) + sum(remesh[p][0] for p in PARALLEL_REMESH) / remesh_every
    share = serial / (serial + parallel)
    return {"nodes": nodes, "remesh_every": remesh_every, "serial_share": share,
            "serial_s_per_step": serial, "parallel_s_per_step": parallel,
            "phases_s_and_exponent": {"remesh": remesh, "step": step},
            "speed_up": {str(p): 1.0 / (share + (1.0 - share) / p) for p in ranks}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=float, default=1e6)
    parser.add_argument("--remesh-every", type=int, default=5)
    parser.add_argument("--ranks", type=int, nargs="+", default=[8, 32, 128])
    parser.add_argument("--out", type=Path, default=RESULTS / "amdahl.json")
    args = parser.parse_args(argv)
    result = estimate(args.nodes, args.remesh_every, args.ranks)
    for group, phases in result["phases_s_and_exponent"].items():
        print(group + ": " + ", ".join(f"{p} {s:.2f} s (N^{k:.2f})" for p, (s, k) in phases.items()))
    print(f"{args.nodes:.0f} nodes, a remesh every {args.remesh_every} steps: serial {result['serial_s_per_step']:.2f} s "
          f"+ parallel {result['parallel_s_per_step']:.2f} s per step, serial share {100 * result['serial_share']:.1f} %")
    print("Amdahl speed-up: " + ", ".join(f"{p} ranks {s:.1f}x" for p, s in result["speed_up"].items()))
    record = {"command": " ".join(["python3", *sys.argv]), "inputs": ["remesh_cost.json", "step_cost.json"],
              "results": [result]}
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
