"""A study's runs as processes of their own: N at once on this machine (``dolfinx-pfem study NAME --jobs N``), or
written down as shell commands for another launcher (``--plan DIR``: ``xargs -P``, a SLURM job array) and
assembled once they have finished (``--collect DIR``).

A run is ``python -m dolfinx_pfem run DIR/<run>/case.toml --out DIR/<run>`` (``resume DIR/<run>`` for a run that
``--reuse`` continues from its checkpoint): one process with one BLAS/OpenMP thread, its console in
``DIR/<run>/run.log``. What a run came to is read from its directory (`outcome`), and the table, record and
figures are `studies`' own (`studies.study_row`, `write_table`, `finish_study`), so ``--jobs`` and ``--collect``
write the serial study's ``<name>.csv`` row for row.

The study itself is one process: the three options are refused under ``mpirun`` with several ranks. Under
``mpirun -n 1`` the runs get the environment without the launcher's ``OMPI_``/``PMIX_``/``PMI_`` variables (a
process that saw them would try to join the launcher's job, and fail in ``MPI_Init``).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

from dolfinx_pfem.checkpoint import NAME as CHECKPOINT
from dolfinx_pfem.config import load_case
from dolfinx_pfem.errors import ConfigError, Interrupted
from dolfinx_pfem.studies import (echo_row, echo_start, finish_study, get_study, plan, prepare_study, study_directory,
                                  study_row, write_table)

LOG = "run.log"                    # a run's console (stdout and stderr)
PLAN = "plan.json"                 # what --plan planned: the study, its base case, overrides and runs
COMMANDS = "commands.txt"          # one shell command per run, in the plan's order
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
LAUNCHER_VARIABLES = ("OMPI_", "PMIX_", "PMI_")
LAUNCHED = ("OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE")
POLL_S = 0.2                       # how often the running processes are looked at
ERROR_LINE = re.compile(r"^error: (.*)$", re.MULTILINE)


def run_command(rundir: Path, resume: bool = False) -> list[str]:
    """The command of the run in `rundir` (its case.toml written): run it, or continue it from its checkpoint."""
    start = [sys.executable, "-m", "dolfinx_pfem"]
    if resume:
        return [*start, "resume", str(rundir)]
    return [*start, "run", str(rundir / "case.toml"), "--out", str(rundir)]


def run_environment() -> dict:
    """This process's environment for a run: one BLAS/OpenMP thread; without the MPI launcher's variables when
    this process was started by one."""
    env = dict(os.environ)
    if any(name in env for name in LAUNCHED):
        env = {name: value for name, value in env.items() if not name.startswith(LAUNCHER_VARIABLES)}
    return {**env, **ONE_THREAD}


def outcome(rundir: Path, returncode: int | None = None) -> tuple[dict | None, str]:
    """(summary or None, status) of the run in `rundir`, from its files and, when known, its exit status:
    "ok" (summary.json, no checkpoint); "stopped: <why>" (summary.json beside a checkpoint: a signal stopped it);
    "failed: <its error line>" (run.log's last ``error:`` line, or the exit status or signal that ended it); "not
    finished: …" (running, or killed); "not run" (no run.log)."""
    written = rundir / "summary.json"
    checkpoint, log = (rundir / CHECKPOINT).is_file(), rundir / LOG
    if written.is_file():
        try:
            summary = json.loads(written.read_text(encoding="utf-8"))
        except ValueError:
            return None, "not finished: summary.json is not JSON (being written, or cut off)"
        if not checkpoint:
            return summary, "ok"
        return None, f"stopped: {summary.get('stopped_because') or 'by a signal'}"
    errors = ERROR_LINE.findall(log.read_text(encoding="utf-8", errors="replace").replace("\r", "\n")) \
        if log.is_file() else []
    if errors:
        return None, f"failed: {errors[-1].strip()}"
    if returncode and returncode < 0:
        return None, f"failed: killed by {signal.Signals(-returncode).name} (see {log})"
    if returncode:
        return None, f"failed: exit status {returncode} (see {log})"
    if checkpoint:
        return None, f"not finished: a checkpoint, no summary.json (`dolfinx-pfem resume {rundir}` continues it)"
    if log.is_file():
        return None, "not finished: no summary.json (still running, or killed)"
    return None, f"not run: no {LOG}"


def _one_process(option: str):
    """``MPI.COMM_WORLD`` of this process; ConfigError naming `option` under mpirun with several ranks."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    if comm.size > 1:
        raise ConfigError(f"{option}: the study starts its runs as processes of their own, so it is one process "
                          f"itself: run it without mpirun (here {comm.size} ranks)")
    return comm


def _table(study, runs, ended: dict, outdir: Path):
    """(rows, figure inputs, failures) of the runs in `ended` ({label: (summary, status)}), in the study's order."""
    rows, results, failed = [], [], []
    for label, value, case in runs:
        if label in ended:
            summary, status = ended[label]
            rows.append(study_row(study, value, case, summary, outdir / label, status))
            results.append((label, value, case, summary, outdir / label))
            if not status.startswith("ok"):
                failed.append(f"{label}: {status.removeprefix('failed: ')}")
    return rows, results, failed


# --------------------------------------------------------------------------------------
# --jobs N
# --------------------------------------------------------------------------------------
class _StopSignals:
    """SIGTERM and SIGINT to the study while its runs go, in the order they came (`_run_processes` passes each on
    to the running runs; the first one stops them at their next remesh with a checkpoint, a second at once). The
    runs are in sessions of their own, so a Ctrl-C on the terminal reaches them through the study only, once. On
    an error here the runs still going are ended: no run outlives the study."""

    def __init__(self, running: dict):
        self.running, self.numbers, self.previous = running, [], {}

    def _receive(self, number, frame):
        self.numbers.append(number)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = {n: signal.signal(n, self._receive) for n in (signal.SIGTERM, signal.SIGINT)}
        return self

    def __exit__(self, *exc):
        for number, handler in self.previous.items():
            signal.signal(number, handler)
        for process in self.running.values():
            process.terminate()
            process.wait()
        return False


def _start(rundir: Path, resume: bool) -> subprocess.Popen:
    with open(rundir / LOG, "w", encoding="utf-8") as log:
        return subprocess.Popen(run_command(rundir, resume), stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, env=run_environment(), start_new_session=True)


def _run_processes(todo: list, jobs: int, started, ended) -> int:
    """Run `todo` ([(label, rundir, resume)]) `jobs` at a time, calling ``started(label)`` and
    ``ended(label, returncode)``; after a stop signal no run starts. Returns the first stop signal's number, 0
    when none came."""
    waiting, running, passed = list(todo), {}, 0
    with _StopSignals(running) as signals:
        while running or (waiting and not signals.numbers):
            while waiting and len(running) < jobs and not signals.numbers:
                label, rundir, resume = waiting.pop(0)
                started(label)
                running[label] = _start(rundir, resume)
            time.sleep(POLL_S)
            for number in signals.numbers[passed:]:
                passed += 1
                for process in running.values():
                    process.send_signal(number)
            for label, process in list(running.items()):
                if process.poll() is not None:
                    del running[label]
                    ended(label, process.returncode)
    return signals.numbers[0] if signals.numbers else 0


def run_jobs(name: str, base: str | None, outdir: Path | None, overrides: Sequence[str] = (),
             values: Sequence[float] | None = None, jobs: int = 2, echo: bool = True, reuse: bool = False) -> dict:
    """`studies.run_study` with `jobs` runs at once, each a process of its own: the same directories, table,
    record and figures, the same result and errors; `errors.Interrupted` when a signal stopped the study."""
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: give the number of runs at once, 1 or more")
    study, runs = plan(name, base, overrides, values)
    outdir = study_directory(study, outdir)
    comm = _one_process(f"--jobs {jobs}")
    _, done, stopped = prepare_study(comm, runs, outdir, reuse)
    ended = {label: (summary, "ok") for label, summary in done.items()}
    numbered = {label: (number, value) for number, (label, value, _) in enumerate(runs, start=1)}

    def started(label: str) -> None:
        if echo:
            number, value = numbered[label]
            echo_start(study, number, len(runs), value, outdir / label)

    def ended_now(label: str, returncode: int) -> None:
        ended[label] = outcome(outdir / label, returncode)
        rows, _, _ = _table(study, runs, ended, outdir)
        write_table(outdir / f"{study.name}.csv", rows)   # after every run: a long study keeps its rows
        if echo:
            order = [other for other, _, _ in runs if other in ended]
            echo_row(label, rows[order.index(label)])

    if echo:
        for label in done:
            print(f"  {label}: reused {outdir / label}/summary.json", flush=True)
    todo = [(label, outdir / label, label in stopped) for label, _, _ in runs if label not in done]
    received = _run_processes(todo, jobs, started, ended_now)
    if received:
        unfinished = [label for label, _, _ in runs if not ended.get(label, (None, ""))[1].startswith("ok")]
        raise Interrupted(f"study {study.name}: signal {signal.Signals(received).name}, passed on to the runs "
                          f"(each stops at its next remesh, with a checkpoint); not finished: {', '.join(unfinished)}",
                          received)
    rows, results, failed = _table(study, runs, ended, outdir)
    write_table(outdir / f"{study.name}.csv", rows)
    return finish_study(comm, study, base, overrides, rows, results, outdir, failed, len(runs))


# --------------------------------------------------------------------------------------
# --plan DIR, --collect DIR
# --------------------------------------------------------------------------------------
def shell_command(rundir: Path) -> str:
    """The run's line of commands.txt: one thread, the run's console into its run.log."""
    threads = " ".join(f"{name}={value}" for name, value in ONE_THREAD.items())
    return f"{threads} {shlex.join(run_command(rundir))} > {shlex.quote(str(rundir / LOG))} 2>&1"


def write_plan(name: str, plandir: Path, base: str | None = None, overrides: Sequence[str] = (),
               values: Sequence[float] | None = None) -> dict:
    """Every case validated, then in `plandir` each run's directory with its case.toml, commands.txt (one line per
    run, absolute paths) and plan.json; runs nothing. Returns {"commands": path, "runs": count}."""
    study, runs = plan(name, base, overrides, values)
    plandir = study_directory(study, plandir, "--plan")
    comm = _one_process(f"--plan {str(plandir)!r}")
    taken = [label for label, _, _ in runs if (plandir / label).exists()] + \
        ([PLAN] if (plandir / PLAN).exists() else [])
    if taken:
        raise ConfigError(f"--plan {str(plandir)!r}: holds {taken[0]} already (plan into a new directory)")
    prepare_study(comm, runs, plandir, reuse=False, option="--plan")
    root = plandir.resolve()
    (plandir / COMMANDS).write_text("".join(shell_command(root / label) + "\n" for label, _, _ in runs),
                                    encoding="utf-8")
    (plandir / PLAN).write_text(json.dumps(
        {"study": study.name, "base": base or study.base, "overrides": list(overrides),
         "runs": [{"label": label, "value": value} for label, value, _ in runs], "commands": COMMANDS},
        indent=2) + "\n", encoding="utf-8")
    return {"commands": plandir / COMMANDS, "runs": len(runs)}


def _read_plan(name: str, plandir: Path) -> dict:
    """plan.json of `plandir`, planned for study `name`; ConfigError otherwise."""
    path = plandir / PLAN
    if not path.is_file():
        raise ConfigError(f"--collect {str(plandir)!r}: no {PLAN} there (write a plan with --plan DIR first)")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        planned, runs = record["study"], [(run["label"], float(run["value"])) for run in record["runs"]]
        base, overrides = str(record["base"]), [str(item) for item in record["overrides"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--collect {str(plandir)!r}: {PLAN} is not a plan ({exc!r})") from None
    if planned != name:
        raise ConfigError(f"--collect {str(plandir)!r}: planned for study {planned!r}, not {name!r}")
    return {"base": base, "overrides": overrides, "runs": runs}


def collect(name: str, plandir: Path, echo: bool = True) -> dict:
    """The study planned in `plandir` from its runs' directories: the table, record and figures of `run_study`;
    SimulationError (after writing them) when a run failed or has not finished, with its status in the table."""
    plandir = Path(plandir)
    comm = _one_process(f"--collect {str(plandir)!r}")
    study, record = get_study(name), _read_plan(name, plandir)
    runs, ended = [], {}
    for label, value in record["runs"]:
        if not (plandir / label / "case.toml").is_file():
            raise ConfigError(f"--collect {str(plandir)!r}: {label}/case.toml is missing (not the plan's directory)")
        runs.append((label, value, load_case(plandir / label / "case.toml")))
        ended[label] = outcome(plandir / label)
    rows, results, failed = _table(study, runs, ended, plandir)
    if echo:
        for (label, _, _), row in zip(runs, rows):
            echo_row(label, row)
    write_table(plandir / f"{study.name}.csv", rows)
    return finish_study(comm, study, record["base"], record["overrides"], rows, results, plandir, failed,
                        len(runs), what="failed or have not finished")
