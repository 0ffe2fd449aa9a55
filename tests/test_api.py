"""The Python interface `dolfinx_pfem.load_case` / `run`: keyword overrides are the CLI's ``--set``, bad values
raise the CLI's errors, and importing the package loads neither MPI nor DOLFINx nor prints the JIT's compiler."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import dolfinx_pfem
from dolfinx_pfem.api import override_strings
from dolfinx_pfem.config import load_case as load_with_sets
from dolfinx_pfem.errors import ConfigError

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[1]


def test_keyword_and_nested_overrides_are_the_cli_sets():
    case = dolfinx_pfem.load_case("silo-quick", mesh__size=0.08, material={"friction": 0.85},
                                  output__marker_heights=[0.5, 1.0], solver={"petsc_options": {"ksp_type": "cg"}},
                                  case__description='a "quoted" one')
    same = load_with_sets("silo-quick", ["mesh.size=0.08", "material.friction=0.85", "output.marker_heights=[0.5, 1.0]",
                                         "solver.petsc_options.ksp_type=cg", "case.description='a \"quoted\" one'"])
    assert case == same
    assert (case.mesh.size, case.material.friction, case.output.marker_heights) == (0.08, 0.85, (0.5, 1.0))
    assert case.solver.petsc_options["ksp_type"] == "cg" and case.solver.petsc_options["pc_type"] == "lu"


def test_numpy_scalars_and_paths():
    import numpy as np

    case = dolfinx_pfem.load_case(ROOT / "dolfinx_pfem" / "cases" / "silo-quick.toml", mesh__size=np.float64(0.08),
                                  mesh__remesh_every=np.int64(3), output__fields=np.bool_(False))
    assert (case.mesh.size, case.mesh.remesh_every, case.output.fields) == (0.08, 3, False)


def test_rods_as_a_list_of_tables():
    rods = [{"diameter": 0.02, "count": 2, "density": 7850.0}]
    case = dolfinx_pfem.load_case("mill", ["mesh.size=0.008"], mill__rods=rods, mesh__fine_size=0.008)
    assert (case.mill.rods[0].count, case.mesh.size) == (2, 0.008)
    assert override_strings({"mill": {"rods": rods}}) == \
        ['mill.rods=[{"diameter" = 0.02, "count" = 2, "density" = 7850.0}]']


@pytest.mark.parametrize("settings, message", [
    ({"mesh__size": -1}, "[mesh] size = -1.0: must be > 0"),
    ({"material": {"frction": 1.0}}, "[material] frction: unknown key (did you mean 'friction'?)"),
    ({"mesh__size": "big"}, '[mesh] size = "big": expected a number, got string'),
    ({"meshh__size": 0.1}, "unknown section [meshh]"),
    ({"mesh": 0.1}, "mesh = 0.1: expected section__key=value"),
    ({"mesh__size": object}, "mesh.size = <class 'object'>: expected a number"),
])
def test_bad_values_raise_the_cli_errors(settings, message):
    with pytest.raises(ConfigError) as error:
        dolfinx_pfem.load_case("silo-quick", **settings)
    assert message in str(error.value)


def test_import_needs_neither_mpi_nor_dolfinx():
    code = "import sys, dolfinx_pfem; dolfinx_pfem.load_case('silo-quick'); " \
           "print(sorted(m for m in ('mpi4py', 'dolfinx', 'petsc4py') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


JIT = """
import dolfinx_pfem
from mpi4py import MPI
import ufl
from dolfinx import fem, mesh
space = fem.FunctionSpace(mesh.create_unit_square(MPI.COMM_SELF, 1, 1), ("CG", 1))
fem.form(fem.Function(space) * ufl.dx)
"""


def test_first_compilation_prints_no_compiler_line(tmp_path):
    """A form compiled on an empty cache (~2 s): distutils logs each gcc command on the root logger at INFO."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-c", JIT], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert list((tmp_path / "cache").rglob("*.so")), "nothing was compiled"
    assert "gcc" not in proc.stderr + proc.stdout and "INFO:root" not in proc.stderr, proc.stderr
