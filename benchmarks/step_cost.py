"""Cost of one updated-Lagrangian step against node count: assembly, linear solve, material update, rest.

The scene is an axisymmetric cylinder of cohesionless material (1 m radius, 2 m high, on a no-slip
floor, free sides; ρ 2300 kg/m³, κ 60 MPa, G 7 MPa, b1 = 0.3, b2 = 0, τ_R = 2e-7 s) released
stress-free under gravity: it slumps, and most cells are on the yield surface. For each
node count and scheme (Impl-Ex: one linear solve per step; implicit: Newton on the return map) the
script takes `--warmup` untimed steps (JIT compilation, MUMPS symbolic analysis) and then times
`--steps` steps of Δt = 1 ms. With `--laws drucker_prager mu_i` the Impl-Ex step also runs the μ(I) law with
the same static cone (μs = b1/√2, μ2 − μs = 0.26, I0 = 0.279, iron-ore pellets d = 12 mm, ρs = 3833 kg/m³),
local or (`mu_i_nonlocal`) with the fluidity of A = 0.48, the laws alternating at each node count so their
ratios come from one run. "Python side" is everything but assembly and the linear solve: the
material update, state updates and checks, and whatever the phase timers do not cover. Each row also has
the process's CPU seconds per step (`time.process_time`), less disturbed than wall time when other jobs share
the machine.

    python3 benchmarks/step_cost.py                      # 1k-50k nodes, both schemes (~3 min)
    python3 benchmarks/step_cost.py --nodes 1000 6000    # a subset
    python3 benchmarks/step_cost.py --schemes implex --laws drucker_prager mu_i mu_i_nonlocal --nodes 3000 12000 \
        --out benchmarks/results/step_cost_laws.json     # μ(I) against Drucker–Prager

Writes `benchmarks/results/step_cost.json` and `step_cost.png`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from record import write_record

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.mu_i import MuI
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.time_control import TimeControl, advance

RESULTS = Path(__file__).resolve().parent / "results"
RADIUS, HEIGHT = 1.0, 2.0
NODES_PER_INVERSE_SIZE2 = 2.383   # gmsh on the 1 m × 2 m rectangle: nodes ≈ 2.383 / size² (6,266 at 0.0195 m)
PHASES = ("assemble", "solve", "material", "other", "untimed")


def flow_law(law: str) -> mat.Hypoelastic:
    """The benchmark material: Drucker–Prager (b1 = 0.3) or μ(I) with the same static cone."""
    elastic = dict(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0)
    if law in ("mu_i", "mu_i_nonlocal"):
        return MuI(**elastic, mu_static=0.3 / np.sqrt(2.0), mu_dynamic=0.3 / np.sqrt(2.0) + 0.26,
                   inertial_number_ref=0.279, grain_diameter=0.012, grain_density=3833.0,
                   nonlocal_amplitude=0.48 if law == "mu_i_nonlocal" else 0.0)
    return mat.DruckerPrager(**elastic, friction=0.3, cohesion=0.0, relaxation_time=2e-7)


def column(nodes: int, scheme: str, law: str = "drucker_prager") -> MixedStep:
    """The benchmark cylinder with about `nodes` nodes (its right side, marked WALL, is left free)."""
    size = float(np.sqrt(NODES_PER_INVERSE_SIZE2 / nodes))
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.rectangle(RADIUS, HEIGHT, size, comm=MPI.COMM_WORLD))
    model = flow_law(law)
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    return MixedStep(bundle.mesh, bundle.facet_tags, "axisymmetric", model, 2300.0, 9.81, supports, scheme=scheme)


def measure(nodes: int, scheme: str, steps: int, warmup: int, dt: float = 1e-3, law: str = "drucker_prager") -> dict:
    """Per-step seconds by phase after `warmup` steps; a failed step is retried with half Δt (as in a run)."""
    comm = MPI.COMM_WORLD
    step = column(nodes, scheme, law)
    control = TimeControl(dt=dt, min_dt=dt / 64, max_dt=dt)
    time_now = 0.0
    for _ in range(warmup):
        time_now += advance(step, dt, control, time_now)
    step.timings.__init__()
    comm.Barrier()
    start, cpu_start = time.perf_counter(), time.process_time()
    simulated = 0.0
    while step.timings.steps < steps:
        taken = advance(step, dt, control, time_now)
        time_now += taken
        simulated += taken
    cpu = time.process_time() - cpu_start
    comm.Barrier()
    wall = time.perf_counter() - start
    t = step.timings
    per_step = {"assemble": t.assemble / steps, "solve": t.solve / steps, "material": t.material / steps,
                "other": t.other / steps}
    per_step["untimed"] = max(wall / steps - sum(per_step.values()), 0.0)
    total = wall / steps
    index_map = step.msh.geometry.index_map()
    result = {
        "scheme": scheme,
        "law": law,
        "nodes": comm.allreduce(index_map.size_local, op=MPI.SUM),
        "cells": comm.allreduce(step.num_owned_cells, op=MPI.SUM),
        "dofs": step.W.dofmap.index_map.size_global * step.W.dofmap.index_map_bs,
        "steps": steps,
        "simulated_s": simulated,
        "linear_solves_per_step": t.iterations / steps,
        "seconds_per_step": total,
        "cpu_seconds_per_step": comm.allreduce(cpu, op=MPI.MAX) / steps,
        "phase_seconds_per_step": per_step,
        "python_share": (total - per_step["assemble"] - per_step["solve"]) / total,
    }
    step.destroy()
    return result


def chart(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {"assemble": "C0", "solve": "C1", "material": "C2", "other": "C3", "untimed": "C7"}
    styles = {("implex", "drucker_prager"): "-", ("implicit", "drucker_prager"): "--", ("implex", "mu_i"): ":",
              ("implex", "mu_i_nonlocal"): "-."}
    for (scheme, law), style in styles.items():
        rows = sorted((r for r in results if r["scheme"] == scheme and r.get("law", "drucker_prager") == law),
                      key=lambda r: r["nodes"])
        if not rows:
            continue
        name = {"drucker_prager": scheme, "mu_i": f"{scheme}, μ(I)", "mu_i_nonlocal": f"{scheme}, nonlocal μ(I)"}[law]
        nodes = [r["nodes"] for r in rows]
        left.loglog(nodes, [r["seconds_per_step"] for r in rows], "k" + style, marker="o", label=f"{name}: total")
        for phase in ("assemble", "solve", "material"):
            left.loglog(nodes, [r["phase_seconds_per_step"][phase] for r in rows], style, color=colours[phase],
                        marker=".", label=f"{name}: {phase}")
        right.semilogx(nodes, [100 * r["python_share"] for r in rows], "k" + style, marker="o", label=name)
    left.set_xlabel("nodes")
    left.set_ylabel("wall time per step (s)")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7, ncol=2)
    right.axhline(20, color="C3", lw=1, label="target (issue #3)")
    right.axvline(6000, color="0.6", lw=0.8, ls=":")
    right.set_xlabel("nodes")
    right.set_ylabel("Python side: all but assembly and solve (%)")
    right.set_ylim(0, max(35, 5 + max(100 * r["python_share"] for r in results)))
    right.grid(True, which="both", alpha=0.3)
    right.legend(fontsize=8)
    fig.suptitle("dolfinx-pfem step cost, slumping axisymmetric cylinder, MUMPS LU, "
                 f"{MPI.COMM_WORLD.size} process(es)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[1000, 3000, 6000, 12000, 25000, 50000])
    parser.add_argument("--schemes", nargs="+", default=["implex", "implicit"], choices=["implex", "implicit"])
    parser.add_argument("--laws", nargs="+", default=["drucker_prager"],
                        choices=["drucker_prager", "mu_i", "mu_i_nonlocal"],
                        help="flow laws (μ(I), local or nonlocal with A = 0.48, runs with the Impl-Ex scheme only)")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS / "step_cost.json")
    args = parser.parse_args(argv)
    comm = MPI.COMM_WORLD
    results = []
    runs = [(scheme, law) for scheme in args.schemes for law in args.laws
            if scheme == "implex" or law == "drucker_prager"]
    for nodes in args.nodes:
        for scheme, law in runs:
            row = measure(nodes, scheme, args.steps, args.warmup, law=law)
            results.append(row)
            if comm.rank == 0:
                phases = " ".join(f"{p} {1e3 * row['phase_seconds_per_step'][p]:.1f}" for p in PHASES)
                print(f"{row['nodes']:6d} nodes {scheme:8s} {law:14s} {1e3 * row['seconds_per_step']:8.1f} ms/step "
                      f"(CPU {1e3 * row['cpu_seconds_per_step']:.1f}) "
                      f"({phases} ms; {row['linear_solves_per_step']:.2f} solves/step) "
                      f"python {100 * row['python_share']:.1f} %", flush=True)
    if write_record(args.out, results, comm):
        chart(results, args.out.with_suffix(".png"))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
