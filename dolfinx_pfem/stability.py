"""``dolfinx-pfem study stability``: where each scheme fails, over a grid of fixed time steps and mesh sizes.

Four schemes (:data:`SCHEMES`: Impl-Ex and implicit Newton with backward Euler, Impl-Ex with Newmark–Bossak at
α_B = 0 and −0.3) run three small problems (:data:`PROBLEMS`: a column collapse, a small silo filled, settled
and opened, the lab mill at 95 % of critical speed) at fixed Δt (`[time] adaptive = false`) over
:data:`TIME_STEPS` (7 levels over three decades) on three meshes each. Every run is a process of its own (one
BLAS thread, a wall-time limit) and is classified (`classify`):

- ``accurate``: it completes and its headline lies within 5 % of the problem's reference on the same mesh (the
  Impl-Ex backward-Euler run at the smallest Δt);
- ``inaccurate``: it completes, further off;
- ``failed: <reason>``: NaN, an inverted element, the Newton iteration or the linear solver failing (the step
  check's diagnosis, exit status 1), energy growth (a completed run whose largest speed exceeds
  :data:`SPEED_GROWTH` times the reference's), a contact blow-up (a penetration beyond :data:`PENETRATION_LIMIT`
  of the cell size), or the time limit (a hang).

Output in DIR (default ``results/study-stability``): each run's directory, ``stability.csv`` (one row per run:
class, reason, headline, deviation, wall and CPU seconds), ``stability.json`` and ``stability_<problem>.png``
(one panel per scheme: Δt across, mesh size up, the class as the marker).
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.run_processes import Ended, Job, execute, read_run, sweep_directory

#: Fixed time steps, s: 3e-4 × 10^(k/2), k = 0 … 6.
TIME_STEPS = tuple(3e-4 * 10.0 ** (k / 2) for k in range(7))
#: Within this relative deviation of the reference a completed run is accurate.
ACCURACY = 0.05
#: A completed run whose largest speed exceeds the reference's by this factor has gained energy.
SPEED_GROWTH = 3.0
#: A penetration of a tool deeper than this share of the problem's fine cell size is a contact blow-up.
PENETRATION_LIMIT = 0.5
#: Wall-time limit of one run, s.
TIME_LIMIT_S = 900.0
QUIET = ["output.fields=false", "output.figures=false", "time.adaptive=false"]
#: Keys the map sets itself: `--set` may not name them.
CONTROLLED = ("time.dt", "time.max_dt", "time.min_dt", "time.adaptive", "mesh.size", "mesh.fine_size",
              "solver.scheme", "solver.integrator", "solver.bossak_alpha")


@dataclass(frozen=True)
class Problem:
    """One problem of the map: its base case and settings, the (size, fine_size) of its meshes, and its headline."""

    name: str
    base: str
    settings: tuple
    meshes: tuple              # ((size, fine_size), ...) coarse to fine
    headline: str              # summary key compared with the reference
    description: str


PROBLEMS = {p.name: p for p in (
    Problem("column", "column", ("column.width=0.1", "column.height=0.1", "column.floor_friction=0.5",
                                 "time.end=0.3", "output.every=0.05"),
            ((0.02, 0.02), (0.014, 0.014), (0.01, 0.01)), "runout_m",
            "a 0.1 m square sand column collapsing on a rough floor, 0.3 s: runout"),
    Problem("silo", "silo-quick", ("silo.diameter=1.0", "silo.fill_height=1.0", "silo.outlet_diameter=0.24",
                                   "silo.outlet_edge_radius=0.01", "silo.fill_time=0.15",
                                   "silo.outlet_open_time=0.3", "time.end=0.6", "output.every=0.05"),
            ((0.14, 0.056), (0.1, 0.04), (0.07, 0.028)), "discharged_volume_m3",
            "a 1 m silo filled, settled and opened (0.3 s of discharge): volume out"),
    Problem("mill", "mill", ("mill.speed_fraction=0.95", "mill.ramp_time=0.1", "mill.revolutions=0.25",
                             "output.every=0.02"),
            ((0.012, 0.012), (0.008, 0.008), (0.0056, 0.0056)), "mean_torque_nm",
            "the lab mill at 95 % of critical speed, a quarter revolution after the ramp: mean torque"),
)}

SCHEMES = {
    "implex": ('solver.scheme="implex"', 'solver.integrator="backward_euler"'),
    "implicit": ('solver.scheme="implicit"', 'solver.integrator="backward_euler"'),
    "newmark-0": ('solver.scheme="implex"', 'solver.integrator="newmark"', "solver.bossak_alpha=0.0"),
    "newmark-0.3": ('solver.scheme="implex"', 'solver.integrator="newmark"', "solver.bossak_alpha=-0.3"),
}
REFERENCE_SCHEME = "implex"


@dataclass(frozen=True)
class Run:
    problem: str
    scheme: str
    mesh: int                  # index into the problem's meshes, 0 coarsest
    dt: float

    @property
    def label(self) -> str:
        return f"{self.problem}/{self.scheme}/h{self.mesh}/dt-{self.dt:.3g}"


def runs_of(problems: Sequence[str], schemes: Sequence[str], time_steps: Sequence[float],
            meshes: Sequence[int] | None = None) -> list[Run]:
    """The grid, checked (ConfigError naming the bad problem, scheme, Δt or mesh)."""
    for name in problems:
        if name not in PROBLEMS:
            raise ConfigError(f"stability problem {name!r}: choose from {', '.join(PROBLEMS)}")
    for name in schemes:
        if name not in SCHEMES:
            raise ConfigError(f"stability scheme {name!r}: choose from {', '.join(SCHEMES)}")
    for dt in time_steps:
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"--values: a time step must be > 0 s, got {dt!r}")
    chosen = list(meshes) if meshes is not None else [0, 1, 2]
    if any(m not in (0, 1, 2) for m in chosen):
        raise ConfigError(f"stability meshes {chosen}: the levels are 0, 1 and 2 (coarse to fine)")
    return [Run(p, s, m, dt) for p in problems for s in schemes for m in chosen for dt in sorted(time_steps)]


def case_overrides(run: Run, extra: Sequence[str] = ()) -> list[str]:
    """The run's `--set` list: the problem's settings, mesh, scheme and fixed Δt, then the user's `extra`."""
    problem = PROBLEMS[run.problem]
    size, fine = problem.meshes[run.mesh]
    step = [f"time.dt={run.dt!r}", f"time.max_dt={run.dt!r}", f"time.min_dt={min(run.dt, 1e-6)!r}"]
    if run.problem == "mill":
        step.append(f"mill.step_angle={1e6!r}")          # Δt is the fixed one, not the step angle's
    return [*problem.settings, f"mesh.size={size!r}", f"mesh.fine_size={fine!r}", *SCHEMES[run.scheme], *step,
            *QUIET, *extra]


def validate_all(runs: list[Run], extra: Sequence[str] = ()) -> None:
    """Load and check every run's case before anything runs (ConfigError naming the run)."""
    from dolfinx_pfem.config import load_case

    for item in extra:
        if item.split("=", 1)[0].strip() in CONTROLLED:
            raise ConfigError(f"--set {item!r}: study stability sets {item.split('=', 1)[0].strip()} itself")
    for run in runs:
        try:
            load_case(PROBLEMS[run.problem].base, case_overrides(run, extra))
        except ConfigError as exc:
            raise ConfigError(f"study stability, run {run.label}: {exc}") from None


# ------------------------------------------------------------------------------------------------ classifying
#: Words of a run's diagnosis and the failure they name, first match wins.
FAILURE_WORDS = (("NaN", "NaN"), ("invert", "inverted element"), ("Newton", "Newton iteration failed"),
                 ("linear solver", "linear solver failed"), ("penetrat", "contact blow-up"))


#: The time of the failed step in a diagnosis ("step at t = 0.25 s failed ...").
STEP_TIME = re.compile(r"step at t = ([0-9.eE+-]+) s")


def failure_reason(message: str) -> str:
    """The failure class of a run's diagnosis (its summary's ``stopped_because`` or its console's error line)."""
    for word, reason in FAILURE_WORDS:
        if word.lower() in message.lower():
            return reason
    return f"other: {message.strip()[:120]}"


def _penetration_share(problem: Problem, run: Run, summary: dict) -> float:
    if "floor_penetration_over_size" in summary:
        return float(summary["floor_penetration_over_size"] or 0.0)
    return float(summary.get("max_penetration_m") or 0.0) / problem.meshes[run.mesh][1]


def classify(run: Run, ended: Ended, summary: dict | None, error: str, reference: dict | None,
             is_reference: bool = False) -> dict:
    """The run's row: class ("reference", "accurate", "inaccurate", "completed" without a reference, "failed"),
    reason, headline and its deviation from the `reference` summary."""
    problem = PROBLEMS[run.problem]
    row = {"problem": run.problem, "scheme": run.scheme, "mesh_size_m": problem.meshes[run.mesh][0],
           "fine_size_m": problem.meshes[run.mesh][1], "dt_s": run.dt, "wall_s": ended.wall_s,
           "cpu_s": ended.cpu_s, "peak_memory_mb": ended.peak_memory_mb,
           "headline": problem.headline, "value": None, "deviation": None, "reason": ""}
    if ended.returncode is None:
        return {**row, "class": "failed", "reason": "time limit (a hang, or far too slow)"}
    if ended.returncode != 0 or summary is None:
        message = (summary or {}).get("stopped_because") or error or f"exit status {ended.returncode}"
        reached = STEP_TIME.search(message)
        return {**row, "class": "failed", "reason": failure_reason(message), "message": message,
                "time_reached_s": float(reached.group(1)) if reached else (summary or {}).get("time_s")}
    row["value"] = summary.get(problem.headline)
    if is_reference:
        return {**row, "class": "reference", "deviation": 0.0}
    if _penetration_share(problem, run, summary) > PENETRATION_LIMIT:
        return {**row, "class": "failed", "reason": "contact blow-up"}
    if reference is None or reference.get(problem.headline) in (None, 0.0) or row["value"] is None:
        return {**row, "class": "completed", "reason": "no reference to compare with"}
    if summary.get("max_velocity_m_s", 0.0) > SPEED_GROWTH * reference.get("max_velocity_m_s", math.inf):
        return {**row, "class": "failed", "reason": "energy growth"}
    deviation = (row["value"] - reference[problem.headline]) / abs(reference[problem.headline])
    return {**row, "deviation": deviation, "class": "accurate" if abs(deviation) <= ACCURACY else "inaccurate"}


def reference_run(run: Run, time_steps: Sequence[float]) -> Run:
    """The run `run` is compared with: Impl-Ex, backward Euler, the smallest Δt, the same problem and mesh."""
    return Run(run.problem, REFERENCE_SCHEME, run.mesh, min(time_steps))


def table(runs: list[Run], ended: dict[str, Ended], outdir: Path) -> list[dict]:
    """Every run's row (`classify`), in the order of `runs`."""
    time_steps = sorted({run.dt for run in runs})
    read = {run.label: read_run(outdir / run.label) for run in runs}
    rows = []
    for run in runs:
        reference = reference_run(run, time_steps)
        ref_summary, _ = read.get(reference.label, (None, ""))
        if ended.get(reference.label) is None or ended[reference.label].returncode != 0:
            ref_summary = None
        summary, error = read[run.label]
        rows.append({"run": run.label, **classify(run, ended[run.label], summary, error, ref_summary,
                                                  is_reference=run == reference)})
    return rows


COLUMNS = ("run", "problem", "scheme", "mesh_size_m", "fine_size_m", "dt_s", "class", "reason", "headline", "value",
           "deviation", "time_reached_s", "wall_s", "cpu_s", "peak_memory_mb", "message")


def write_outputs(outdir: Path, rows: list[dict], draw_figures: bool = True) -> list[str]:
    """stability.csv, stability.json and one figure per problem; returns the figures' names."""
    with (outdir / "stability.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({key: "" if row.get(key) is None else row[key] for key in COLUMNS})
    record = {"time_steps_s": sorted({row["dt_s"] for row in rows}), "accuracy": ACCURACY,
              "speed_growth": SPEED_GROWTH, "penetration_limit": PENETRATION_LIMIT, "runs": rows}
    (outdir / "stability.json").write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    if not draw_figures:
        return []
    from dolfinx_pfem.stability_figures import draw_map

    return [draw_map(outdir / f"stability_{problem}.png", problem, [r for r in rows if r["problem"] == problem])
            for problem in dict.fromkeys(row["problem"] for row in rows)]


def run_map(outdir: Path | None = None, problems: Sequence[str] = tuple(PROBLEMS), schemes: Sequence[str] =
            tuple(SCHEMES), time_steps: Sequence[float] = TIME_STEPS, meshes: Sequence[int] | None = None,
            jobs: int = 2, extra: Sequence[str] = (), echo: bool = True, time_limit: float = TIME_LIMIT_S) -> dict:
    """The whole map (`dolfinx-pfem study stability`): every case checked first, then the runs, the table and
    the figures. The reference runs are added to the grid when its schemes leave them out."""
    runs = runs_of(problems, schemes, time_steps, meshes)
    for run in list(runs):
        reference = reference_run(run, time_steps)
        if reference not in runs:
            runs.append(reference)
    validate_all(runs, extra)
    outdir = sweep_directory(Path(outdir) if outdir is not None else Path("results") / "study-stability",
                             [run.label for run in runs], "study stability", jobs, echo)
    ended = execute([Job(run.label, PROBLEMS[run.problem].base, tuple(case_overrides(run, extra))) for run in runs],
                    outdir, jobs, echo, time_limit)
    rows = table(runs, ended, outdir)
    figures = write_outputs(outdir, rows)
    return {"outdir": outdir, "table": outdir / "stability.csv", "figures": figures, "rows": rows}
