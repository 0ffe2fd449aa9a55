"""Which direct solver for the step's linear system, by node count: MUMPS against PETSc's own LU and SuperLU.

The step of `step_cost.py` (the slumping axisymmetric cylinder, Impl-Ex, Drucker–Prager b1 = 0.3), one
process. For each node count every solver takes the same `--warmup` untimed steps and `--steps` timed steps of
Δt = 1 ms from the same start, the solvers alternating within a node count so their ratios come from one run.
Recorded: the solve's wall and CPU seconds per step, and the largest difference of the final velocity from
MUMPS' relative to its largest value (the answers must agree to round-off).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/solver_choice.py                 # ~6 min
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/solver_choice.py --nodes 1000 6000

Writes `benchmarks/results/solver_choice.json` and `solver_choice.png`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from record import write_record
from step_cost import HEIGHT, NODES_PER_INVERSE_SIZE2, RADIUS, flow_law

from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.solver import MixedStep

RESULTS = Path(__file__).resolve().parent / "results"
LU = {"ksp_type": "preonly", "pc_type": "lu"}
SOLVERS = {
    "mumps": {**LU, "pc_factor_mat_solver_type": "mumps"},
    "petsc_nd": {**LU, "pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": "nd"},
    "superlu": {**LU, "pc_factor_mat_solver_type": "superlu"},
}


def cylinder(nodes: int, options: dict) -> MixedStep:
    size = float(np.sqrt(NODES_PER_INVERSE_SIZE2 / nodes))
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.rectangle(RADIUS, HEIGHT, size, comm=MPI.COMM_WORLD))
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    return MixedStep(bundle.mesh, bundle.facet_tags, "axisymmetric", flow_law("drucker_prager"), 2300.0, 9.81,
                     supports, petsc_options=options)


def measure(nodes: int, solver: str, steps: int, warmup: int, dt: float = 1e-3) -> tuple[dict, np.ndarray | None]:
    """The solver's row, and the velocity after the steps (None, and the reason in the row, if a solve failed)."""
    step = cylinder(nodes, SOLVERS[solver])
    cpu_start, start = time.process_time(), time.perf_counter()
    for k in range(warmup + steps):
        if k == warmup:
            step.timings.__init__()
            cpu_start, start = time.process_time(), time.perf_counter()
        check = step.solve(dt)
        if not check.ok:
            step.destroy()
            return {"solver": solver, "nodes": nodes, "failed": check.reason}, None
        step.commit()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    velocity = step.nodal_velocity().copy()
    row = {"solver": solver, "nodes": step.node_count(), "steps": steps, "solve_s_per_step": step.timings.solve / steps,
           "assemble_s_per_step": step.timings.assemble / steps, "step_s": wall / steps, "cpu_s_per_step": cpu / steps}
    step.destroy()
    return row, velocity


def chart(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for solver in SOLVERS:
        rows = sorted((r for r in results if r["solver"] == solver and "failed" not in r), key=lambda r: r["nodes"])
        ax.loglog([r["nodes"] for r in rows], [r["solve_s_per_step"] for r in rows], "-o", label=f"{solver}: solve")
    mumps = sorted((r for r in results if r["solver"] == "mumps" and "failed" not in r), key=lambda r: r["nodes"])
    ax.loglog([r["nodes"] for r in mumps], [r["assemble_s_per_step"] for r in mumps], "k:", label="assembly")
    ax.set_xlabel("nodes")
    ax.set_ylabel("wall seconds per step")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Direct solvers for the step's u-p system, one process", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[800, 1000, 2000, 3000, 6000, 12000, 25000])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS / "solver_choice.json")
    args = parser.parse_args(argv)
    if MPI.COMM_WORLD.size != 1:
        print("solver_choice.py is serial (PETSc's own LU and SuperLU are)", file=sys.stderr)
        return 2
    results = []
    for nodes in args.nodes:
        reference = None
        for solver in SOLVERS:
            row, velocity = measure(nodes, solver, args.steps, args.warmup)
            results.append(row)
            if velocity is None:
                print(f"{nodes:6d} nodes {solver:9s}: failed ({row['failed']})", flush=True)
                continue
            if reference is None:
                reference = velocity
            row["velocity_difference_rel"] = float(np.abs(velocity - reference).max() / np.abs(reference).max())
            print(f"{row['nodes']:6d} nodes {solver:9s}: solve {1e3 * row['solve_s_per_step']:7.1f} ms/step, "
                  f"step {1e3 * row['step_s']:7.1f} ms, velocity vs MUMPS {row['velocity_difference_rel']:.1e}",
                  flush=True)
    write_record(args.out, results)
    chart(results, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
