"""The paper's reference silo on one and on two MPI ranks: time per step by phase, and the speed-up.

Runs `dolfinx-pfem run silo` (the reference case, ~6,300 nodes) to `--end` (default 2 s: the 0.5 s behind the
closed gate and 1.5 s of discharge, the opening transient included) once in one process and once under
`mpirun -n 2`, one after the other, with `output.every = 0.25` as the reference run and no figures. Per run:
steps, remeshes, wall time, ms per step by phase (assemble, solve, material, other step work, remesh), the
discharged volume and the volume change; then the ratio one rank / two ranks per phase. Remeshing runs on
rank 0 (gather, remesh, distribute) and every rank builds its new step, so it does not speed up; the
distributed assembly and solve do.

    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
      .venv/bin/python benchmarks/parallel_cost.py                      # both runs (~7 min on two free cores)
    .venv/bin/python benchmarks/parallel_cost.py --reuse --workdir W    # re-read finished runs in W

Writes `benchmarks/results/parallel_cost.json` and `parallel_cost.png`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
PHASES = ("assemble", "solve", "material", "other")
RANKS = (1, 2)


def command(ranks: int, outdir: Path, end: float) -> list[str]:
    cli = str(REPO / ".venv" / "bin" / "dolfinx-pfem")
    run = [cli, "run", "silo", "--out", str(outdir), "--set", f"time.end={end}", "--set", "output.every=0.25",
           "--set", "output.figures=false"]
    return run if ranks == 1 else ["mpirun", "-n", str(ranks), *run]


def read_run(outdir: Path, ranks: int) -> dict:
    summary = json.loads((outdir / "summary.json").read_text())
    step, remesh = summary["timings"]["step"], summary["timings"]["remesh"]
    steps = step["steps"]
    per_step = {phase: 1e3 * step[f"{phase}_s"] / steps for phase in PHASES}
    per_step["remesh"] = 1e3 * remesh["total_s"] / steps
    per_step["rest"] = 1e3 * summary["wall_time_s"] / steps - sum(per_step.values())
    return {"mpi_processes": ranks, "dir": str(outdir), "time_s": summary["time_s"], "steps": steps,
            "remeshes": summary["remeshes"], "nodes": summary["nodes"], "wall_time_s": summary["wall_time_s"],
            "ms_per_step": 1e3 * summary["wall_time_s"] / steps, "phase_ms_per_step": per_step,
            "discharged_volume_m3": summary["discharged_volume_m3"], "volume_change_rel": summary["volume_change_rel"]}


def chart(runs: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phases = (*PHASES, "remesh", "rest")
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    for k, run in enumerate(runs):
        left = 0.0
        for j, phase in enumerate(phases):
            width = run["phase_ms_per_step"][phase]
            ax.barh(k, width, left=left, color=f"C{j}", label=phase if k == 0 else None)
            left += width
    ax.set_yticks(range(len(runs)), [f"{run['mpi_processes']} rank(s)" for run in runs])
    ax.set_xlabel("wall time per step, ms")
    ax.set_title("reference silo (~6,300 nodes) to t = %.1f s" % runs[0]["time_s"])
    ax.set_ylim(-0.5, len(runs) - 0.5)
    ax.legend(ncol=6, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--end", type=float, default=2.0, help="[time] end of both runs, s")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/parallel_cost"), help="where the runs write")
    parser.add_argument("--reuse", action="store_true", help="read finished runs in --workdir, do not rerun")
    parser.add_argument("--out", type=Path, default=RESULTS / "parallel_cost.json")
    args = parser.parse_args()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    runs = []
    for ranks in RANKS:
        outdir = args.workdir / f"np{ranks}"
        if not args.reuse:
            outdir.mkdir(parents=True, exist_ok=True)
            with open(outdir.parent / f"np{ranks}.log", "w") as log:
                done = subprocess.run(command(ranks, outdir, args.end), env=env, stdout=log, stderr=log)
            if done.returncode != 0:
                print(f"parallel_cost: the {ranks}-rank run failed (exit {done.returncode}), see {outdir}.log")
                return 1
        runs.append(read_run(outdir, ranks))
    one = runs[0]
    for run in runs[1:]:
        run["speed_up"] = {"per_step": one["ms_per_step"] / run["ms_per_step"],
                           **{phase: one["phase_ms_per_step"][phase] / run["phase_ms_per_step"][phase]
                              for phase in (*PHASES, "remesh")}}
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from record import write_record

    write_record(args.out, [{"case": "silo", "end_s": args.end, "runs": runs}])
    chart(runs, args.out.with_suffix(".png"))
    for run in runs:
        phases = " / ".join(f"{run['phase_ms_per_step'][p]:.1f}" for p in (*PHASES, "remesh", "rest"))
        print(f"{run['mpi_processes']} rank(s): {run['steps']} steps, {run['ms_per_step']:.1f} ms/step "
              f"(assemble / solve / material / other / remesh / rest {phases}), "
              f"{run['discharged_volume_m3']:.4f} m³ out" + (f", speed-up {run['speed_up']['per_step']:.2f}×"
                                                            if "speed_up" in run else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
