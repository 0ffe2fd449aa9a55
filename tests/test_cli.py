"""The command line: bad input exits 2 with one line naming key and value, leaving nothing behind.

The bad-input tests go through a real subprocess (`python -m dolfinx_pfem run ...`) and fail
before any scene is imported, so they need neither DOLFINx nor dolfinx_pfem.scenes. The
run-path tests (cleanup, exit codes) call `cli.main` in-process with a stand-in scenes module.
"""

import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

import dolfinx_pfem
from dolfinx_pfem import cli
from dolfinx_pfem.errors import ConfigError, SimulationError

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[1]
SILO = '[case]\nscene = "silo"\n'
MILL = '[case]\nscene = "mill"\n'


def run_cli(*args, cwd):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "dolfinx_pfem", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture
def case_file(tmp_path):
    def _write(text, name="case"):
        path = tmp_path / f"{name}.toml"
        path.write_text(text, encoding="utf-8")
        return path

    return _write


def assert_bad_input(proc, out, *parts):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got: {proc.stderr!r}"
    assert lines[0].startswith("error: "), lines[0]
    assert "Traceback" not in proc.stderr
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    assert not Path(out).exists(), f"{out} was created"


BAD_RUNS = {
    "unknown_section": (SILO + "[meshh]\nsize = 0.1\n", [], ["[meshh]", "unknown section"]),
    "unknown_key": (SILO + "[material]\nfrction = 1.0\n", [], ["[material] frction", "did you mean 'friction'"]),
    "wrong_type": (SILO + '[mesh]\nsize = "big"\n', [], ['[mesh] size = "big"', "expected a number, got string"]),
    "non_positive_size": (SILO + "[mesh]\nsize = 0\n", [], ["[mesh] size = 0.0", "must be > 0"]),
    "non_positive_dt": (SILO + "[time]\ndt = -0.001\n", [], ["[time] dt = -0.001: must be > 0"]),
    "negative_friction": (SILO + "[material]\nfriction = -0.5\n", [], ["[material] friction = -0.5", ">= 0"]),
    "outlet_wider_than_silo": (SILO + "[silo]\noutlet_diameter = 5.0\n", [],
                               ["[silo] outlet_diameter = 5.0 m must be smaller than [silo] diameter = 4.2 m"]),
    "filling_above_one": (MILL + "[mill]\nfilling = 1.2\n", [], ["[mill] filling = 1.2", "< 1"]),
    "filling_zero": (MILL + "[mill]\nfilling = 0\n", [], ["[mill] filling = 0.0", "> 0"]),
    "bad_enum": (SILO + '[solver]\nscheme = "explicit"\n', [], ['[solver] scheme = "explicit"', '"implex"']),
    "malformed_set": (SILO, ["--set", "mesh.size"], ["--set 'mesh.size'", "section.key=value"]),
    "malformed_set_no_section": (SILO, ["--set", "size=0.1"], ["--set 'size=0.1'", "section.key=value"]),
    "bad_set_value": (SILO, ["--set", "time.dt=-1"], ["[time] dt = -1.0", "> 0"]),
    "set_absent_scene_section": (SILO, ["--set", "mill.filling=0.5"], ["[mill]", "silo"]),
    "wrong_scene_section": (SILO + "[column]\nwidth = 1.0\n", [], ["[column]", 'scene "silo"']),
}


@pytest.mark.parametrize("kind", sorted(BAD_RUNS))
def test_run_bad_input(tmp_path, case_file, kind):
    text, extra, parts = BAD_RUNS[kind]
    path = case_file(text)
    out = tmp_path / "out" / "run"
    proc = run_cli("run", path, "--out", out, *extra, cwd=tmp_path)
    assert_bad_input(proc, out, *parts)
    assert not (tmp_path / "results").exists()


def test_run_toml_syntax_error(tmp_path, case_file):
    path = case_file(SILO + "[mesh]\nsize = = 0.1\n", name="broken")
    out = tmp_path / "out"
    proc = run_cli("run", path, "--out", out, cwd=tmp_path)
    assert_bad_input(proc, out, "broken.toml", "line 4", "invalid TOML")


def test_run_missing_file(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("run", tmp_path / "nope.toml", "--out", out, cwd=tmp_path)
    assert_bad_input(proc, out, "nope.toml", "not found")


def test_run_unknown_builtin(tmp_path):
    proc = run_cli("run", "no-such-case", cwd=tmp_path)
    assert_bad_input(proc, tmp_path / "results", "'no-such-case'", "built-in")


def test_run_default_outdir_not_created_on_error(tmp_path, case_file):
    path = case_file(SILO + "[time]\ndt = 0\n", name="named")
    proc = run_cli("run", path, cwd=tmp_path)
    assert_bad_input(proc, tmp_path / "results" / "named", "[time] dt")
    assert not (tmp_path / "results").exists()


def test_check_ok_and_print(tmp_path, case_file):
    path = case_file(SILO + "[silo]\ndiameter = 3.0\n")
    proc = run_cli("check", path, "--set", "mesh.size=0.2", "--print", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    first, rest = proc.stdout.split("\n", 1)
    assert first == f"{path}: ok (silo, axisymmetric)"
    assert "diameter = 3.0" in rest and "size = 0.2" in rest and "[material]" in rest
    assert not (tmp_path / "results").exists()


def test_check_bad_input(tmp_path, case_file):
    proc = run_cli("check", case_file(MILL + "[mill]\nfilling = 2\n"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: [mill] filling = 2.0: must be < 1"]


def test_keys_prints_markdown(tmp_path):
    proc = run_cli("keys", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("| section | key |")
    assert "| `[silo]` | `outlet_diameter` |" in proc.stdout


def test_cases_lists_builtins(tmp_path):
    from dolfinx_pfem.config import builtin_cases

    proc = run_cli("cases", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in builtin_cases():
        assert any(line.split()[0] == name for line in proc.stdout.splitlines()), name


def test_check_does_not_import_dolfinx(tmp_path, case_file):
    code = ("import sys; from dolfinx_pfem import cli; rc = cli.main(['check', sys.argv[1]]); "
            "assert 'dolfinx' not in sys.modules and 'mpi4py' not in sys.modules; sys.exit(rc)")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", code, str(case_file(SILO))], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_argparse_usage_error(tmp_path):
    proc = run_cli("frobnicate", cwd=tmp_path)
    assert proc.returncode == 2


# ---------------------------------------------------------------------- run path, stand-in scene
@pytest.fixture
def fake_scenes(monkeypatch):
    """Install a stand-in dolfinx_pfem.scenes; returns it so a test can set its behaviour."""
    mod = types.ModuleType("dolfinx_pfem.scenes")
    mod.calls = []
    mod.validate = lambda case: None

    def run(case, outdir):
        mod.calls.append((case, Path(outdir)))
        return mod.behaviour(case, Path(outdir))

    mod.run = run
    mod.behaviour = lambda case, outdir: {"ok": True}
    monkeypatch.setitem(sys.modules, "dolfinx_pfem.scenes", mod)
    monkeypatch.setattr(dolfinx_pfem, "scenes", mod, raising=False)
    return mod


def test_run_writes_resolved_case_then_calls_scene(tmp_path, case_file, fake_scenes, capsys):
    out = tmp_path / "res"
    seen = {}

    def behaviour(case, outdir):
        seen["case.toml"] = (outdir / "case.toml").read_text()
        return {"ok": True}

    fake_scenes.behaviour = behaviour
    rc = cli.main(["run", str(case_file(SILO)), "--out", str(out), "--set", "time.end=0.5"])
    assert rc == 0
    (case, outdir), = fake_scenes.calls
    assert outdir == out and case.time.end == 0.5
    assert "end = 0.5" in seen["case.toml"] and "[silo]" in seen["case.toml"]
    assert str(out) in capsys.readouterr().out


def test_run_default_outdir(tmp_path, case_file, fake_scenes, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(case_file(SILO, name="tiny"))]) == 0
    assert (tmp_path / "results" / "tiny" / "case.toml").is_file()


def test_scene_validate_error_creates_nothing(tmp_path, case_file, fake_scenes, capsys):
    def validate(case):
        raise ConfigError("[silo] diameter = 4.2 m: too big for this scene")

    fake_scenes.validate = validate
    out = tmp_path / "res"
    assert cli.main(["run", str(case_file(SILO)), "--out", str(out)]) == 2
    assert not out.exists() and not fake_scenes.calls
    assert capsys.readouterr().err == "error: [silo] diameter = 4.2 m: too big for this scene\n"


def test_config_error_in_scene_removes_created_dir(tmp_path, case_file, fake_scenes):
    def behaviour(case, outdir):
        raise ConfigError("[time] dt = 0.0002 s: cannot resolve the flow")

    fake_scenes.behaviour = behaviour
    out = tmp_path / "res"
    assert cli.main(["run", str(case_file(SILO)), "--out", str(out)]) == 2
    assert not out.exists()


def test_config_error_keeps_preexisting_dir(tmp_path, case_file, fake_scenes):
    def behaviour(case, outdir):
        raise ConfigError("bad")

    fake_scenes.behaviour = behaviour
    out = tmp_path / "res"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    assert cli.main(["run", str(case_file(SILO)), "--out", str(out)]) == 2
    assert (out / "old.txt").read_text() == "keep me"


def test_simulation_error_keeps_output(tmp_path, case_file, fake_scenes, capsys):
    def behaviour(case, outdir):
        (outdir / "timeseries.csv").write_text("t\n0\n")
        raise SimulationError("inverted element at t = 0.1 s (step 12)")

    fake_scenes.behaviour = behaviour
    out = tmp_path / "res"
    assert cli.main(["run", str(case_file(SILO)), "--out", str(out)]) == 1
    assert (out / "case.toml").is_file() and (out / "timeseries.csv").is_file()
    assert capsys.readouterr().err == "error: inverted element at t = 0.1 s (step 12)\n"


def test_keyboard_interrupt_exit_130(tmp_path, case_file, fake_scenes):
    def behaviour(case, outdir):
        raise KeyboardInterrupt

    fake_scenes.behaviour = behaviour
    assert cli.main(["run", str(case_file(SILO)), "--out", str(tmp_path / "res")]) == 130


ONE_RANK_FAILS = """
import sys, types
from mpi4py import MPI
import dolfinx_pfem
from dolfinx_pfem import cli
from dolfinx_pfem.errors import SimulationError

def run(case, outdir):
    if MPI.COMM_WORLD.rank == 0:
        raise {error}("gathered 3 rows for 2 entities")
    MPI.COMM_WORLD.barrier()   # rank 1 waits here for ever unless the job is aborted

scenes = types.ModuleType("dolfinx_pfem.scenes")
scenes.validate, scenes.run = (lambda case: None), run
sys.modules["dolfinx_pfem.scenes"] = dolfinx_pfem.scenes = scenes
sys.exit(cli.main(["run", sys.argv[1], "--out", sys.argv[2] + str(MPI.COMM_WORLD.rank)]))
"""


@pytest.mark.parametrize("error", ["SimulationError", "RuntimeError"])
def test_failure_on_one_rank_ends_the_parallel_job(tmp_path, case_file, error):
    """A rank that fails alone (a diagnosis or a bug) takes the others down instead of leaving them waiting."""
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        pytest.skip("no mpirun")
    script = tmp_path / "fails.py"
    script.write_text(ONE_RANK_FAILS.format(error=error))
    # The test process is an MPI singleton: its own OMPI_/PMIX_ variables would make the child mpirun a member of
    # this process's job (it then exits 1 silently), so the child gets the environment without them.
    env = {key: value for key, value in os.environ.items() if not key.startswith(("OMPI_", "PMIX_", "ORTE_"))}
    env.update(PYTHONPATH=str(ROOT), OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = [mpirun, "-n", "2"] + (["--oversubscribe"] if (os.cpu_count() or 1) < 2 else [])
    proc = subprocess.run(cmd + [sys.executable, str(script), str(case_file(SILO)), str(tmp_path / "res")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "gathered 3 rows for 2 entities" in proc.stderr, (proc.returncode, proc.stdout, proc.stderr)


def test_resume_needs_a_run_directory_with_a_checkpoint(tmp_path, case_file):
    """`resume DIR` refuses, with exit 2 and one line naming what is missing, a directory without case.toml, a silo
    or mill run without a checkpoint (finished, or stopped before its first), and a corrupt checkpoint."""
    missing = run_cli("resume", tmp_path / "nothing", cwd=tmp_path)
    assert missing.returncode == 2 and "no case.toml" in missing.stderr
    silo = tmp_path / "silo"
    silo.mkdir()
    (silo / "case.toml").write_text(SILO)
    none = run_cli("resume", silo, cwd=tmp_path)
    assert none.returncode == 2 and "no checkpoint" in none.stderr and "Traceback" not in none.stderr
    (silo / "checkpoint.pkl").write_bytes(b"not a pickle")
    corrupt = run_cli("resume", silo, cwd=tmp_path)
    assert corrupt.returncode == 2 and "cannot be read" in corrupt.stderr
    mill = tmp_path / "mill"
    mill.mkdir()
    (mill / "case.toml").write_text(MILL)
    refused = run_cli("resume", mill, cwd=tmp_path)
    assert refused.returncode == 2 and "no checkpoint" in refused.stderr and "Traceback" not in refused.stderr
