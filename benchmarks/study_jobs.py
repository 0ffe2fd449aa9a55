"""`dolfinx-pfem study silo-friction` one run after the other against `--jobs 2`: wall time of the whole study.

Runs the study twice, one after the other, with the same values and overrides: first serially (in one process,
as `study` runs by default), then with `--jobs 2` (two runs at once, each a process of its own). Both with one
BLAS/OpenMP thread (`OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1`, as the README asks of parallel work). The
study's four default values b1 = 0.70, 0.85, 1.00, 1.15 on its base case `silo-study`, but reduced: each run
stops after `--discharge-volume` (default 1 m³, `--set silo.discharge_volume=1.0`) of the case's 5 m³, so the
two studies take ~9 min together instead of ~35. The tables of the two must be the same but for the wall-clock
column (one process is deterministic to the last digit); the ratio is --jobs 2's wall time over the serial one.

    .venv/bin/python benchmarks/study_jobs.py                        # ~9 min on two free cores
    .venv/bin/python benchmarks/study_jobs.py --discharge-volume 5   # the study's own 5 m³ (~35 min)

Writes `benchmarks/results/study_jobs.json` (the record of `record.write_record`), with each study's CPU time,
the cores it used on average (CPU over wall time) and the load average before and after it: the cores are
shared, and other work on them moves both times.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
STUDY = "silo-friction"
CLOCK = ("wall_time_s", "wall_time_per_simulated_s")


def _children_cpu_s() -> float:
    """CPU seconds (user + system) of the finished processes started from here, theirs included."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_study(outdir: Path, overrides: list[str], jobs: int) -> dict:
    """Run the study into `outdir` (its console into `outdir`.log); its wall time, load and table."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]))
    command = [sys.executable, "-m", "dolfinx_pfem", "study", STUDY, "--out", str(outdir),
               *[arg for item in overrides for arg in ("--set", item)], *(["--jobs", str(jobs)] if jobs > 1 else [])]
    shutil.rmtree(outdir, ignore_errors=True)
    load_before, cpu_before = os.getloadavg(), _children_cpu_s()
    start = time.perf_counter()
    with open(outdir.with_suffix(".log"), "w") as log:
        done = subprocess.run(command, env=env, stdout=log, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - start
    cpu = _children_cpu_s() - cpu_before
    with open(outdir / f"{STUDY}.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {"jobs": jobs, "command": " ".join(command[1:]), "exit_status": done.returncode, "wall_time_s": wall,
            "cpu_time_s": cpu, "cores_used": cpu / wall, "load_average_before": load_before, "load_average_after": os.getloadavg(),
            "run_wall_times_s": [float(row["wall_time_s"]) for row in rows], "status": [row["status"] for row in rows],
            "table": [{k: v for k, v in row.items() if k not in CLOCK} for row in rows]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--discharge-volume", type=float, default=1.0, help="[silo] discharge_volume of each run, m³")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once in the second study")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/study_jobs"), help="where the studies write")
    parser.add_argument("--out", type=Path, default=RESULTS / "study_jobs.json")
    args = parser.parse_args()
    overrides = [f"silo.discharge_volume={args.discharge_volume!r}"]
    args.workdir.mkdir(parents=True, exist_ok=True)
    serial = run_study(args.workdir / "serial", overrides, 1)
    print(f"serial: {serial['wall_time_s']:.1f} s, {serial['cores_used']:.2f} cores (exit {serial['exit_status']})",
          flush=True)
    jobs = run_study(args.workdir / f"jobs{args.jobs}", overrides, args.jobs)
    print(f"--jobs {args.jobs}: {jobs['wall_time_s']:.1f} s, {jobs['cores_used']:.2f} cores "
          f"(exit {jobs['exit_status']})", flush=True)
    same = serial.pop("table") == jobs.pop("table")
    ratio = jobs["wall_time_s"] / serial["wall_time_s"]
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from record import write_record

    write_record(args.out, [{"study": STUDY, "overrides": overrides, "serial": serial, "jobs": jobs,
                             "jobs_over_serial": ratio, "same_table_but_wall_time": same}])
    print(f"--jobs {args.jobs} / serial = {ratio:.2f} (target <= 0.6); the same table but for wall time: {same}")
    return 0 if same and serial["exit_status"] == jobs["exit_status"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
