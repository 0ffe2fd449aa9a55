"""`dolfinx-pfem study stability`: the grid and its checks, the classification of a run, and points on both sides
of a stability boundary on a small mesh, serially and under ``mpirun -n 2``.

The boundaries (measured with ``dolfinx-pfem study stability``; docs/accuracy.md): the column, the silo and the
mill on their coarsest meshes hold with Impl-Ex and backward Euler at a fixed Δt where the undamped trapezoidal
Newmark (α_B = 0) fails, its release ringing inverting an element. A run that must fail there fails cleanly:
exit status 1, one diagnosis line, what it wrote kept, no traceback, no hang (a time limit).
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dolfinx_pfem import stability
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.run_processes import Ended

pytestmark = pytest.mark.serial
ROOT = Path(__file__).resolve().parents[1]


def test_default_grid_is_four_schemes_three_problems_seven_steps_over_three_decades_three_meshes():
    runs = stability.runs_of(tuple(stability.PROBLEMS), tuple(stability.SCHEMES), stability.TIME_STEPS)
    assert len(runs) == 4 * 3 * 7 * 3
    steps = sorted(stability.TIME_STEPS)
    assert steps[-1] / steps[0] == pytest.approx(1000.0)
    stability.validate_all(runs)          # every case of the map loads and passes its checks


@pytest.mark.parametrize("call, named", [
    (lambda: stability.runs_of(["tower"], ["implex"], [1e-3]), "stability problem 'tower'"),
    (lambda: stability.runs_of(["column"], ["leapfrog"], [1e-3]), "stability scheme 'leapfrog'"),
    (lambda: stability.runs_of(["column"], ["implex"], [-1e-3]), "a time step must be > 0 s, got -0.001"),
    (lambda: stability.validate_all(stability.runs_of(["column"], ["implex"], [1e-3]), ["time.dt=1e-4"]),
     "--set 'time.dt=1e-4': study stability sets time.dt itself"),
])
def test_bad_grid_is_refused_naming_the_value(call, named):
    with pytest.raises(ConfigError) as caught:
        call()
    assert named in str(caught.value)


@pytest.mark.parametrize("message, reason", [
    ("step at t = 0.25 s failed with dt = 0.01 s: an element would invert; no smaller step is allowed",
     "inverted element"),
    ("step at t = 0.1 s failed with dt = 0.01 s: NaN or Inf in the solution", "NaN"),
    ("Newton did not converge in 25 iterations", "Newton iteration failed"),
    ("linear solver failed (KSP reason -11)", "linear solver failed"),
    ("disk out of space", "other: disk out of space"),
])
def test_failure_reasons(message, reason):
    assert stability.failure_reason(message) == reason


def _ended(code=0):
    return Ended(code, 1.0, 1.0, 100.0)


def test_classification_of_completed_runs():
    run = stability.Run("silo", "implicit", 1, 1e-3)
    reference = {"discharged_volume_m3": 1.0, "max_velocity_m_s": 2.0, "max_penetration_m": 0.0}
    within = {"discharged_volume_m3": 1.049, "max_velocity_m_s": 2.0, "max_penetration_m": 0.0}
    assert stability.classify(run, _ended(), within, "", reference)["class"] == "accurate"
    off = {**within, "discharged_volume_m3": 0.94}
    row = stability.classify(run, _ended(), off, "", reference)
    assert row["class"] == "inaccurate" and row["deviation"] == pytest.approx(-0.06)
    fast = {**within, "max_velocity_m_s": 6.1}
    assert stability.classify(run, _ended(), fast, "", reference)["reason"] == "energy growth"
    deep = {**within, "max_penetration_m": 0.6 * stability.PROBLEMS["silo"].meshes[1][1]}
    assert stability.classify(run, _ended(), deep, "", reference)["reason"] == "contact blow-up"
    hung = stability.classify(run, Ended(None, 900.0, 900.0, 100.0), None, "", reference)
    assert hung["class"] == "failed" and hung["reason"].startswith("time limit")


def _run(run: stability.Run, out: Path, ranks: int = 1):
    command = [sys.executable, "-m", "dolfinx_pfem", "run", stability.PROBLEMS[run.problem].base, "--out", str(out)]
    for item in stability.case_overrides(run):
        command += ["--set", item]
    if ranks > 1:
        if shutil.which("mpirun") is None:
            pytest.skip("no mpirun")
        command = ["mpirun", "-n", str(ranks), *command]
    # The test process is an MPI singleton: its own OMPI_/PMIX_ variables would make a child mpirun join its job.
    env = {key: value for key, value in os.environ.items() if not key.startswith(("OMPI_", "PMIX_", "ORTE_"))}
    env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=str(ROOT))
    return subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)


#: (problem, fixed Δt s, the scheme that holds, the scheme that fails there, the failure), on each problem's
#: coarsest mesh; measured on all three meshes of the map.
BOUNDARIES = [
    ("column", 1e-3, "implex", "newmark-0", "inverted element"),
    ("silo", 3e-3, "implex", "newmark-0", "inverted element"),
    ("mill", 9.5e-4, "implex", "newmark-0", "inverted element"),
]


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("problem, dt, holding, failing, reason", BOUNDARIES)
def test_undamped_newmark_fails_cleanly_where_implex_holds(tmp_path, ranks, problem, dt, holding, failing, reason):
    holds = _run(stability.Run(problem, holding, 0, dt), tmp_path / "holds", ranks)
    assert holds.returncode == 0, holds.stderr[-2000:]
    summary = json.loads((tmp_path / "holds" / "summary.json").read_text())
    assert not str(summary.get("stopped_because", "")).startswith("failed")
    fails = _run(stability.Run(problem, failing, 0, dt), tmp_path / "fails", ranks)
    assert fails.returncode == 1, fails.stderr[-2000:]
    assert "Traceback" not in fails.stderr
    # Each rank says it, and under mpirun two ranks' lines can share one line of the captured stream.
    errors = {part.strip().splitlines()[0] for part in fails.stderr.split("error: ")[1:]}
    assert len(errors) == 1
    error = errors.pop()
    assert stability.failure_reason(error) == reason
    assert (tmp_path / "fails" / "timeseries.csv").is_file()      # what the run wrote before it failed is kept
    kept = json.loads((tmp_path / "fails" / "summary.json").read_text())    # and its summary so far
    assert kept["stopped_because"] == f"failed: {error}" and kept["time_s"] > 0.0


def test_a_run_past_its_time_limit_is_killed_and_reported(tmp_path):
    """The built-in column takes about 15 s: with a 3 s limit it is killed, with its process group, and its
    exit status is None (the map's "time limit")."""
    from dolfinx_pfem.run_processes import Job, execute

    started = time.perf_counter()
    ended = execute([Job("slow", "column", ("output.fields=false", "output.figures=false"))], tmp_path, 1,
                    echo=False, time_limit=3.0)
    assert ended["slow"].returncode is None
    assert 3.0 <= ended["slow"].wall_s < 8.0 and time.perf_counter() - started < 10.0
    assert not (tmp_path / "slow" / "summary.json").exists()
