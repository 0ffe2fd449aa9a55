"""`pip install .` (not editable) into a fresh venv over Debian's Python: the installed `dolfinx-pfem` finds its
built-in cases (package data) from any directory and runs a case into the run directory's layout: the VTK
snapshots in ``fields/``, their ``.pvd`` series at the top (~6 s: the venv, the install, a 0.02 s column
without figures)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[1]
DEBIAN_PYTHON = Path("/usr/bin/python3")
SHORT_COLUMN = ["column.width=0.1", "column.height=0.1", "mesh.size=0.025", "mesh.fine_size=0.025",
                "time.end=0.02", "output.every=0.01", "output.figures=false"]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The `bin` directory of a venv into which a copy of the source tree was pip-installed."""
    if not DEBIAN_PYTHON.is_file():
        pytest.skip("no Debian /usr/bin/python3")
    base = tmp_path_factory.mktemp("install")
    source = base / "source"   # a copy: building in place would leave build/ and *.egg-info in the repository
    source.mkdir()
    shutil.copy(ROOT / "pyproject.toml", source)
    shutil.copytree(ROOT / "dolfinx_pfem", source / "dolfinx_pfem", ignore=shutil.ignore_patterns("__pycache__"))
    venv = base / "venv"
    subprocess.run([DEBIAN_PYTHON, "-m", "venv", "--system-site-packages", "--without-pip", venv], check=True)
    proc = subprocess.run([venv / "bin" / "python", "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           source], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return venv / "bin"


def _environment():
    """This environment without the repository on the path (the installed package must be the one found)."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    return {**env, "XDG_CACHE_HOME": env.get("XDG_CACHE_HOME", str(ROOT / ".cache"))}


def test_installed_command_finds_its_cases_anywhere(installed, tmp_path):
    where = subprocess.run([installed / "python", "-c", "import dolfinx_pfem; print(dolfinx_pfem.__file__)"],
                           cwd=tmp_path, env=_environment(), capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(installed.parent), where.stdout
    check = subprocess.run([installed / "dolfinx-pfem", "check", "silo-quick"], cwd=tmp_path, env=_environment(),
                           capture_output=True, text=True)
    assert (check.returncode, check.stdout) == (0, "silo-quick: ok (silo, axisymmetric)\n"), check.stderr
    cases = subprocess.run([installed / "dolfinx-pfem", "cases"], cwd=tmp_path, env=_environment(),
                           capture_output=True, text=True, check=True)
    listed = [line.split()[0] for line in cases.stdout.splitlines() if not line.startswith(" ")]   # not "measured:"
    assert listed == sorted(path.stem for path in (ROOT / "dolfinx_pfem" / "cases").glob("*.toml"))
    assert "invalid" not in cases.stdout


def test_installed_command_runs_a_case(installed, tmp_path):
    sets = [arg for item in SHORT_COLUMN for arg in ("--set", item)]
    proc = subprocess.run([installed / "dolfinx-pfem", "run", "column", "--out", "run", *sets], cwd=tmp_path,
                          env=_environment(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["steps"] > 0 and summary["time_s"] == pytest.approx(0.02)
    top = sorted(path.name for path in (tmp_path / "run").iterdir())
    assert top == ["case.toml", "fields", "fields.pvd", "outlines.csv", "pressure.pvd", "summary.json",
                   "timeseries.csv"]
    snapshots = sorted(path.name for path in (tmp_path / "run" / "fields").iterdir())
    assert snapshots == [f"{series}{part}{k:06d}.{kind}" for series in ("fields", "pressure")
                         for part, kind in (("", "pvtu"), ("_p0_", "vtu")) for k in range(3)]
    assert 'file="fields/fields000002.pvtu"' in (tmp_path / "run" / "fields.pvd").read_text()
