"""Building the step after a remesh: forms compiled once per run against `dolfinx.fem.form` at every remesh.

Each case is run twice in one process, serially: first with every form and space of every rebuild made by
`dolfinx.fem.form` / `dolfinx.fem.FunctionSpace` (what the code did before `compiled_forms`: the UFL signature
derived and the JIT cache on disk searched for each form), then with the run's `FormCompiler` (the forms bound
to the code compiled for the first mesh). Both runs must give the same results to the last digit
(`same_results.differences`); the record gives the build phase per remesh, the remesh and the whole run.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/rebuild_cost.py        # ~3 min on this machine

Cases: silo-quick to t = 1.5 s (799 nodes) and the paper's silo to t = 0.3 s (6,292 nodes), no fields or
figures. Writes `benchmarks/results/rebuild_cost.json` and `rebuild_cost.png`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from dolfinx import fem
from mpi4py import MPI

from record import write_record
from same_results import differences

from dolfinx_pfem import scenes
from dolfinx_pfem.scenes import common as scene_common
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.config import load_case

RESULTS = Path(__file__).resolve().parent / "results"
QUIET = ["output.fields=false", "output.figures=false"]
CASES = {"silo-quick": ["time.end=1.5"], "silo": ["time.end=0.3"]}


class FemFormEveryTime(FormCompiler):
    """The path before `compiled_forms`: `dolfinx.fem.form` and `dolfinx.fem.FunctionSpace` at every call."""

    def form(self, slot, form):
        return fem.form(form)

    def space(self, msh, element):
        return fem.FunctionSpace(msh, element)


def measure(name: str, binding: str, outdir: Path) -> dict:
    compiler = FemFormEveryTime if binding == "fem.form" else FormCompiler
    scene_common.FormCompiler = compiler
    case = load_case(name, CASES[name] + QUIET)
    outdir.mkdir(parents=True)
    start = time.perf_counter()
    summary = scenes.run(case, outdir)
    wall = time.perf_counter() - start
    remesh = summary["timings"]["remesh"]
    count = max(remesh["remeshes"], 1)
    return {"case": name, "binding": binding, "nodes": summary.get("nodes"), "remeshes": remesh["remeshes"],
            "steps": summary["timings"]["step"]["steps"], "build_ms_per_remesh": 1e3 * remesh["build_s"] / count,
            "remesh_ms": 1e3 * remesh["total_s"] / count, "run_wall_s": wall}


def chart(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    names = list(CASES)
    for k, binding in enumerate(("fem.form", "compiled once")):
        rows = [next(r for r in results if r["case"] == n and r["binding"] == binding) for n in names]
        ax.bar([i + 0.38 * k for i in range(len(names))], [r["build_ms_per_remesh"] for r in rows], 0.36,
               label=f"build per remesh, {binding}")
    ax.set_xticks([i + 0.19 for i in range(len(names))],
                  [f"{n} ({next(r['nodes'] for r in results if r['case'] == n)} nodes)" for n in names])
    ax.set_ylabel("ms per remesh")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Building the step after a remesh (one process)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=RESULTS / "rebuild_cost.json")
    args = parser.parse_args(argv)
    if MPI.COMM_WORLD.size != 1:
        print("rebuild_cost.py is serial: the two bindings are compared to the last digit", file=sys.stderr)
        return 2
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for name in CASES:
            dirs = {b: Path(scratch) / f"{name}-{b.replace(' ', '_')}" for b in ("fem.form", "compiled once")}
            for binding, outdir in dirs.items():
                row = measure(name, binding, outdir)
                results.append(row)
                print(f"{name:10s} {binding:13s}: build {row['build_ms_per_remesh']:5.1f} ms per remesh, remesh "
                      f"{row['remesh_ms']:5.1f} ms, run {row['run_wall_s']:5.1f} s", flush=True)
            changed = differences(dirs["fem.form"], dirs["compiled once"])
            results[-1]["differences_from_fem_form"] = changed
            print(f"{name}: {'identical results' if not changed else changed}")
    write_record(args.out, results)
    chart(results, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
