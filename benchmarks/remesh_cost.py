"""Cost of one PFEM remesh against node count, by phase, and amortised per step.

The scene: a plane-strain cohesionless column (1 m × 2 m, b1 = 0.3, no-slip floor) collapsing under
gravity. Two cases per node count: "flow", a remesh after each 10 steps of Δt = 1 ms of the collapse
(the PFEM's ordinary work: nodes have moved up to about one element size); and "disturbed", the
worst case, a remesh after the interior nodes were moved by a prescribed pseudo-random displacement of
up to 0.3 h (a function of position, so every rank agrees): ~20 % of the nodes are removed and
re-inserted and ~15 % smoothed. One
remesh = gather the state to rank 0, geometric remesh (its own split: sink, coarsening, removal,
insertion, triangulation, classification, smoothing, output), transfer of nodal and cell data,
distribution of the new mesh (`create_mesh`), building the step (spaces, forms bound to the code compiled
for the first mesh, matrix, KSP), and
loading the state. The amortised cost per step at remesh_every = N is step + remesh / N, with the
step cost measured on the same mesh (Impl-Ex).

    python3 benchmarks/remesh_cost.py                        # 1k-100k nodes (~5 min)
    python3 benchmarks/remesh_cost.py --nodes 1000 6000

Writes `benchmarks/results/remesh_cost.json` and `remesh_cost.png`.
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
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.remesh import RemeshOptions
from dolfinx_pfem.pfem import PfemDomain, RemeshSettings
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep

RESULTS = Path(__file__).resolve().parent / "results"
WIDTH, HEIGHT = 1.0, 2.0
NODES_PER_INVERSE_SIZE2 = 2.383     # gmsh on the 1 m × 2 m rectangle: nodes ≈ 2.383 / size²
PHASES = ("gather", "remesh", "transfer", "distribute", "build", "load")
EVERY = (1, 5, 20)


def builder():
    """`build(bundle) -> MixedStep` with one `FormCompiler` for all its remeshes, as the scenes build their steps."""
    model = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=0.3,
                              cohesion=0.0, relaxation_time=2e-7)
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    forms = FormCompiler()

    def build(bundle) -> MixedStep:
        return MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", model, 2000.0, 9.81, supports, forms=forms)
    return build


def steps(domain: PfemDomain, count: int, dt: float = 1e-3) -> float:
    """Take `count` Impl-Ex steps; returns the wall seconds per step."""
    start = time.perf_counter()
    for _ in range(count):
        check = domain.step.solve(dt)
        if not check.ok:
            raise RuntimeError(check.reason)
        domain.step.commit()
    return (time.perf_counter() - start) / count


def disturb(x: np.ndarray, size: float, amplitude: float = 0.3) -> None:
    """Move the nodes at least 0.1 h inside the rectangle by up to `amplitude`·h, a deterministic function of position."""
    inside = ((x[:, 0] > 0.1 * size) & (x[:, 0] < WIDTH - 0.1 * size) & (x[:, 1] > 0.1 * size)
              & (x[:, 1] < HEIGHT - 0.1 * size))
    phase = 2.0 * np.pi * (x[:, 0] * 7.31 + x[:, 1] * 3.17) / size
    x[inside, 0] += amplitude * size * np.sin(phase[inside])
    x[inside, 1] += amplitude * size * np.cos(1.7 * phase[inside])


def measure(nodes: int, repeats: int, case: str) -> dict:
    comm = MPI.COMM_WORLD
    size = float(np.sqrt(NODES_PER_INVERSE_SIZE2 / nodes))
    domain = PfemDomain(comm, initial.rectangle(WIDTH, HEIGHT, size, comm=comm), builder(),
                        RemeshSettings(target_size=size, every=0, options=RemeshOptions(min_quality=0.0)))
    steps(domain, 3)                                   # JIT, symbolic factorisation
    step_seconds = steps(domain, 3)
    samples = []
    for _ in range(repeats):
        if case == "flow":
            steps(domain, 10)
        else:
            disturb(domain.step.msh.geometry.x, size)
        domain.remesh()
        phases = dict(domain.timings[-1])
        phases["geometric"] = dict(domain.reports[-1].timings)
        samples.append(phases)
    best = min(samples, key=lambda p: p["total"])
    report = domain.reports[-1]
    result = {
        "case": case,
        "nodes": comm.allreduce(domain.step.msh.geometry.index_map().size_local, op=MPI.SUM),
        "target_size_m": size,
        "remesh_s": best["total"],
        "phase_s": {p: best.get(p, 0.0) for p in PHASES},
        "geometric_phase_s": best["geometric"],
        "all_totals_s": [p["total"] for p in samples],
        "step_s": step_seconds,
        "amortised_step_s": {str(n): step_seconds + best["total"] / n for n in EVERY},
        "last_report": {k: report.as_dict()[k] for k in ("inserted", "removed", "smoothed", "relative_volume_change",
                                                         "quality")},
    }
    domain.step.destroy()
    return result


def chart(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    flow = [r for r in results if r["case"] == "flow"]
    disturbed = [r for r in results if r["case"] == "disturbed"]
    nodes = [r["nodes"] for r in flow]
    left.loglog(nodes, [r["remesh_s"] for r in flow], "k-o", label="remesh total (flow)")
    left.loglog([r["nodes"] for r in disturbed], [r["remesh_s"] for r in disturbed], "k--s",
                label="remesh total (disturbed, worst case)")
    for i, phase in enumerate(PHASES):
        left.loglog(nodes, [max(r["phase_s"][phase], 1e-6) for r in flow], "-", marker=".", color=f"C{i}",
                    label=f"{phase} (flow)")
    left.plot([6000], [0.15], "r*", ms=10, label="target: 0.15 s at 6k nodes")
    left.set_xlabel("nodes")
    left.set_ylabel("wall time (s)")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7, loc="lower right")
    for n in EVERY:
        right.loglog(nodes, [r["amortised_step_s"][str(n)] for r in flow], "-o", label=f"remesh_every = {n}")
    right.loglog(nodes, [r["step_s"] for r in flow], "k--", label="step alone (Impl-Ex)")
    right.set_xlabel("nodes")
    right.set_ylabel("wall time per step, remesh amortised (s)")
    right.grid(True, which="both", alpha=0.3)
    right.legend(fontsize=8)
    fig.suptitle(f"dolfinx-pfem remesh cost, collapsing plane-strain column, {MPI.COMM_WORLD.size} process(es)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[1000, 3000, 6000, 12000, 25000, 50000, 100000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=["flow", "disturbed"], choices=["flow", "disturbed"])
    parser.add_argument("--out", type=Path, default=RESULTS / "remesh_cost.json")
    args = parser.parse_args(argv)
    comm = MPI.COMM_WORLD
    results = []
    for nodes in args.nodes:
        for case in args.cases:
            row = measure(nodes, args.repeats, case)
            results.append(row)
            if comm.rank == 0:
                phases = " ".join(f"{p} {1e3 * row['phase_s'][p]:.0f}" for p in PHASES)
                changed = row["last_report"]
                print(f"{row['nodes']:7d} nodes {case:9s}: remesh {1e3 * row['remesh_s']:6.0f} ms ({phases} ms; "
                      f"+{changed['inserted']} −{changed['removed']} ~{changed['smoothed']} nodes); "
                      f"step {1e3 * row['step_s']:.0f} ms", flush=True)
    if write_record(args.out, results, comm):
        chart(results, args.out.with_suffix(".png"))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
