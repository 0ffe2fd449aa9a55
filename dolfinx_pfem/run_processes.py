"""Runs of a sweep as processes of their own, N at a time, each with a wall-time limit and its measured cost.

A job is ``python -m dolfinx_pfem run BASE --out DIR/<label> --set …`` with one BLAS thread, its console in
``DIR/<label>/run.log``. What it cost is read from the operating system when it ends (``os.wait4``): wall
seconds, CPU seconds (user + system) and peak resident memory. A job past its time limit is killed with its
process group and reported with exit status None. Used by `stability` and `accuracy`.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

LOG = "run.log"


@dataclass(frozen=True)
class Job:
    """One run: its label (also its directory under the sweep's), its base case and its ``--set`` overrides."""

    label: str
    base: str
    overrides: tuple


@dataclass
class Ended:
    """How a run's process ended: exit status (None: killed at the time limit), CPU seconds, peak memory (MB)."""

    returncode: int | None
    wall_s: float
    cpu_s: float
    peak_memory_mb: float


def sweep_directory(outdir: Path, labels: Sequence[str], title: str, parallel: int, echo: bool) -> Path:
    """The sweep's directory, created; ConfigError when `parallel` < 1 or it holds one of the runs already."""
    from dolfinx_pfem.errors import ConfigError

    if parallel < 1:
        raise ConfigError(f"--jobs {parallel}: give the number of runs at once, 1 or more")
    taken = [label for label in labels if (outdir / label).exists()]
    if taken:
        raise ConfigError(f"--out {str(outdir)!r}: holds the run {taken[0]} already (use a new directory)")
    outdir.mkdir(parents=True, exist_ok=True)
    if echo:
        print(f"{title}: {len(labels)} runs, {parallel} at once, into {outdir}/", flush=True)
    return outdir


def _start(job: Job, rundir: Path):
    from dolfinx_pfem.study_runs import run_environment

    rundir.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "dolfinx_pfem", "run", job.base, "--out", str(rundir)]
    for item in job.overrides:
        command += ["--set", item]
    with (rundir / LOG).open("w", encoding="utf-8") as log:
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=run_environment(),
                                start_new_session=True)


def execute(jobs: Sequence[Job], outdir: Path, parallel: int, echo: bool = True,
            time_limit: float = 900.0) -> dict[str, Ended]:
    """Run `jobs` `parallel` at a time, each into outdir/<label>; returns {label: Ended}."""
    waiting, running, ended = list(jobs), {}, {}
    try:
        while waiting or running:
            while waiting and len(running) < parallel:
                job = waiting.pop(0)
                running[job.label] = (_start(job, outdir / job.label), time.perf_counter())
            time.sleep(0.1)
            for label, (process, started) in list(running.items()):
                pid, status, usage = os.wait4(process.pid, os.WNOHANG)
                killed = pid == 0 and time.perf_counter() - started > time_limit
                if killed:
                    os.killpg(process.pid, signal.SIGKILL)
                    pid, status, usage = os.wait4(process.pid, 0)
                if pid == 0:
                    continue
                process.returncode = os.waitstatus_to_exitcode(status)
                del running[label]
                ended[label] = Ended(None if killed else process.returncode, time.perf_counter() - started,
                                     usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0)
                if echo:
                    print(f"  {label}: exit {ended[label].returncode}, {ended[label].wall_s:.1f} s", flush=True)
    finally:
        for process, _ in running.values():      # an error or Ctrl-C here: no run outlives the sweep
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return ended


def read_run(rundir: Path) -> tuple[dict | None, str]:
    """(summary.json or None, the console's last ``error:`` line or "") of a run's directory."""
    from dolfinx_pfem.study_runs import ERROR_LINE

    summary = None
    if (rundir / "summary.json").is_file():
        summary = json.loads((rundir / "summary.json").read_text(encoding="utf-8"))
    log = (rundir / LOG).read_text(encoding="utf-8", errors="replace") if (rundir / LOG).is_file() else ""
    errors = ERROR_LINE.findall(log.replace("\r", "\n"))
    return summary, errors[-1].strip() if errors else ""
