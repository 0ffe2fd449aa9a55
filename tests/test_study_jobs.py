"""`dolfinx-pfem study NAME --jobs N | --plan DIR | --collect DIR`: a study's runs as processes of their own.

The tiny silo-hydrostatic of test_studies.py (two bulk moduli, a 1 m silo at rest at 0.3 s, ~4 s a run) is run
three ways: in this process, with `--jobs 2`, and planned with `--plan`, its commands.txt run by `xargs -P 2` and
collected with `--collect`. One process is deterministic to the last digit, so the three tables are the same
text but for the wall-clock column. The rest uses stand-in runs (a line of Python as the run's command): a failed
run's row, a signal passed on to the runs, and the statuses `--collect` reads from unfinished runs. Bad options
exit 2 naming the option. All serial: the study starts its runs itself, so it refuses mpirun (checked under
`mpirun -n 2` by the one test that is not serial).
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from mpi4py import MPI

from dolfinx_pfem import cli, study_figures, study_runs
from dolfinx_pfem.errors import Interrupted, SimulationError
from test_studies import TINY, _sets

STUDY = ["study", "silo-hydrostatic", "--case", "silo-quick", "--values", "60e6,600e6", *_sets(TINY)]
LABELS = ["kappa-60MPa", "kappa-600MPa"]
CLOCK = ("wall_time_s", "wall_time_per_simulated_s")     # what may differ between two runs of the same case


def _table(path):
    """The study's table without its wall-clock columns."""
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if k not in CLOCK} for row in csv.DictReader(handle)]


def _rows(path):
    """The rows of the study's record without their wall-clock values."""
    return [{k: v for k, v in row.items() if k not in CLOCK} for row in json.loads(path.read_text())["rows"]]


@pytest.fixture(scope="module")
def serial_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "study"
    assert cli.main([*STUDY, "--out", str(out)]) == 0
    return out


@pytest.mark.serial
def test_jobs_write_the_serial_table(serial_study, tmp_path, capsys):
    out = tmp_path / "jobs"
    assert cli.main([*STUDY, "--out", str(out), "--jobs", "2"]) == 0
    table = _table(out / "silo-hydrostatic.csv")
    assert [row["status"] for row in table] == ["ok: [time] end = 0.3 s reached"] * 2
    assert table == _table(serial_study / "silo-hydrostatic.csv")
    assert _rows(out / "silo-hydrostatic.json") == _rows(serial_study / "silo-hydrostatic.json")
    assert (out / "silo-hydrostatic_wall_pressure.png").is_file()
    assert all((out / label / study_runs.LOG).is_file() for label in LABELS)
    # --reuse reads both runs back: no process is started, the same table to the last digit.
    capsys.readouterr()
    written = (out / "silo-hydrostatic.csv").read_text()
    assert cli.main([*STUDY, "--out", str(out), "--jobs", "2", "--reuse"]) == 0
    assert "reused" in capsys.readouterr().out
    assert (out / "silo-hydrostatic.csv").read_text() == written


@pytest.mark.serial
def test_plan_then_xargs_then_collect_write_the_serial_table(serial_study, tmp_path):
    plan = tmp_path / "plan"
    assert cli.main([*STUDY, "--plan", str(plan)]) == 0
    lines = (plan / "commands.txt").read_text().splitlines()
    assert len(lines) == 2 and not (plan / "silo-hydrostatic.csv").exists()
    for line, label in zip(lines, LABELS):
        assert f"run {plan / label / 'case.toml'} --out {plan / label} > {plan / label / 'run.log'} 2>&1" in line
        assert line.startswith("OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 ")
    with open(plan / "commands.txt") as commands:
        subprocess.run(["xargs", "-P", "2", "-d", "\n", "-n", "1", "sh", "-c"], stdin=commands, check=True,
                       cwd=tmp_path)
    assert cli.main(["study", "silo-hydrostatic", "--collect", str(plan)]) == 0
    assert _table(plan / "silo-hydrostatic.csv") == _table(serial_study / "silo-hydrostatic.csv")
    assert _rows(plan / "silo-hydrostatic.json") == _rows(serial_study / "silo-hydrostatic.json")
    assert (plan / "silo-hydrostatic_wall_pressure.png").is_file()


def _stand_in(monkeypatch, script):
    """Each run's command is `python -c script RUNDIR` instead of a simulation; no study figures."""
    monkeypatch.setattr(study_runs, "run_command", lambda rundir, resume=False: [sys.executable, "-c", script,
                                                                                 str(rundir)])
    monkeypatch.setattr(study_figures, "study_figures", lambda study, outdir, results: [])


FAIL_FIRST = """import json, pathlib, sys
rundir = pathlib.Path(sys.argv[1])
if rundir.name == "kappa-60MPa":
    print("error: made to fail at t = 0.1 s", file=sys.stderr)
    sys.exit(1)
(rundir / "summary.json").write_text(json.dumps({"confinement": {"lateral_pressure_ratio": 0.5}, "steps": 3}))
"""


@pytest.mark.serial
def test_a_failed_run_keeps_its_row_with_its_status(tmp_path, monkeypatch):
    _stand_in(monkeypatch, FAIL_FIRST)
    out = tmp_path / "jobs"
    assert cli.main([*STUDY, "--out", str(out), "--jobs", "2"]) == 1
    table = _table(out / "silo-hydrostatic.csv")
    assert [row["status"] for row in table] == ["failed: made to fail at t = 0.1 s", "ok"]
    assert [row["lateral_pressure_ratio"] for row in table] == ["nan", "0.5"]
    with pytest.raises(SimulationError, match="1 of 2 runs failed .* kappa-60MPa: made to fail at t = 0.1 s"):
        study_runs.run_jobs("silo-hydrostatic", "silo-quick", out, TINY, [60e6, 600e6], jobs=2, echo=False)


# The first run signals the study once both runs have started, as a batch system's time limit would.
SIGNAL_THE_STUDY = """import os, pathlib, signal, sys, time
if pathlib.Path(sys.argv[1]).name == "kappa-6MPa":
    time.sleep(0.5)
    os.kill(os.getppid(), signal.SIGTERM)
time.sleep(60)
"""


@pytest.mark.serial
def test_a_signal_is_passed_on_to_the_runs_and_no_further_run_starts(tmp_path, monkeypatch):
    _stand_in(monkeypatch, SIGNAL_THE_STUDY)
    out = tmp_path / "jobs"
    start = time.perf_counter()
    with pytest.raises(Interrupted, match="SIGTERM.*not finished: kappa-6MPa, kappa-60MPa, kappa-600MPa") as info:
        study_runs.run_jobs("silo-hydrostatic", "silo-quick", out, TINY, [6e6, 60e6, 600e6], jobs=2, echo=False)
    assert info.value.signal == signal.SIGTERM
    assert time.perf_counter() - start < 20.0       # the two running stand-ins ended with the signal, not in 60 s
    assert [(out / label / study_runs.LOG).is_file() for label in ("kappa-6MPa", "kappa-60MPa", "kappa-600MPa")] \
        == [True, True, False]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL      # the study's handler is gone again


@pytest.mark.serial
def test_collect_reports_each_unfinished_run_with_its_status(tmp_path, capsys):
    plan = tmp_path / "plan"
    assert cli.main([*STUDY, "--plan", str(plan)]) == 0
    (plan / LABELS[0] / study_runs.LOG).write_text("progress\r 50%\nerror: inverted element at t = 0.2 s\n")
    capsys.readouterr()
    assert cli.main(["study", "silo-hydrostatic", "--collect", str(plan)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "2 of 2 runs failed or have not finished" in err and "kappa-600MPa: not run" in err
    assert [row["status"] for row in _table(plan / "silo-hydrostatic.csv")] == \
        ["failed: inverted element at t = 0.2 s", "not run: no run.log"]
    (plan / LABELS[1] / study_runs.LOG).write_text("progress\r 10%")
    assert study_runs.outcome(plan / LABELS[1])[1].startswith("not finished")
    assert study_runs.outcome(plan / LABELS[1], -signal.SIGKILL)[1].startswith("failed: killed by SIGKILL")


@pytest.mark.serial
def test_runs_get_one_thread_and_not_the_launchers_job(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "1")
    monkeypatch.setenv("PMIX_RANK", "0")
    env = study_runs.run_environment()
    assert (env["OPENBLAS_NUM_THREADS"], env["OMP_NUM_THREADS"]) == ("1", "1")
    assert "OMPI_COMM_WORLD_SIZE" not in env and "PMIX_RANK" not in env and "PATH" in env


def _refused(capsys, argv):
    status = cli.main(argv)
    return status, capsys.readouterr().err


@pytest.mark.serial
@pytest.mark.parametrize("options, message", [
    (["--jobs", "0", "--out", "{tmp}/o"], "--jobs 0: give the number of runs at once, 1 or more"),
    (["--jobs", "-3", "--out", "{tmp}/o"], "--jobs -3"),
    (["--plan", "{tmp}/p", "--collect", "{tmp}/c"], "--plan '{tmp}/p' and --collect '{tmp}/c': choose one"),
    (["--jobs", "2", "--plan", "{tmp}/p"], "--jobs 2 and --plan '{tmp}/p': choose one"),
    (["--plan", "{tmp}/p", "--out", "{tmp}/o"], "--out '{tmp}/o' with --plan '{tmp}/p'"),
    (["--plan", "{tmp}/p", "--reuse"], "--reuse with --plan '{tmp}/p'"),
])
def test_bad_options_exit_2_naming_the_option(options, message, tmp_path, capsys):
    options = [item.format(tmp=tmp_path) for item in options]
    status, err = _refused(capsys, [*STUDY, *options])
    assert status == 2
    assert err.startswith(f"error: {message.format(tmp=tmp_path)}"), err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


@pytest.mark.serial
def test_bad_collect_and_plan_directories_exit_2(tmp_path, capsys):
    status, err = _refused(capsys, ["study", "silo-hydrostatic", "--collect", str(tmp_path)])
    assert status == 2 and f"--collect '{tmp_path}': no plan.json there" in err
    status, err = _refused(capsys, ["study", "silo-hydrostatic", "--collect", str(tmp_path), "--values", "1e7"])
    assert status == 2 and f"--values with --collect '{tmp_path}'" in err
    plan = tmp_path / "plan"
    assert cli.main([*STUDY, "--plan", str(plan)]) == 0
    status, err = _refused(capsys, [*STUDY, "--plan", str(plan)])
    assert status == 2 and f"--plan '{plan}': holds {LABELS[0]} already" in err
    status, err = _refused(capsys, ["study", "silo-wall-pressure", "--collect", str(plan)])
    assert status == 2 and "planned for study 'silo-hydrostatic', not 'silo-wall-pressure'" in err
    (plan / "plan.json").write_text("{")
    status, err = _refused(capsys, ["study", "silo-hydrostatic", "--collect", str(plan)])
    assert status == 2 and "plan.json is not a plan" in err
    with pytest.raises(SystemExit) as info:       # argparse's own refusal, also exit 2
        cli.main([*STUDY, "--jobs", "two"])
    assert info.value.code == 2 and "argument --jobs: invalid int value: 'two'" in capsys.readouterr().err


@pytest.mark.skipif(MPI.COMM_WORLD.size == 1, reason="the refusal under mpirun with several ranks")
@pytest.mark.parametrize("option", [["--jobs", "2"], ["--plan", "{tmp}/p"], ["--collect", "{tmp}"]])
def test_under_mpirun_the_options_are_refused(option, shared_tmp, capsys):
    option = [item.format(tmp=shared_tmp) for item in option]
    argv = ["study", "silo-hydrostatic", *option] if option[0] == "--collect" else [*STUDY, *option]
    status, err = _refused(capsys, argv)
    assert status == 2
    if MPI.COMM_WORLD.rank == 0:
        assert f"{option[0]} " in err and "run it without mpirun (here 2 ranks)" in err
    assert not (shared_tmp / "p").exists()
