"""The Debian stack is what the tests run on: numpy & co. from dist-packages, DOLFINx 0.5.2."""

import importlib
import sys

import pytest
from mpi4py import MPI

DEBIAN_PREFIXES = ("/usr/lib/python3/dist-packages", "/usr/lib/petsc", "/usr/lib/petscdir")


@pytest.mark.parametrize("name", ["numpy", "scipy", "petsc4py", "mpi4py", "dolfinx"])
def test_imported_from_debian(name):
    mod = importlib.import_module(name)
    path = mod.__file__
    assert path.startswith(DEBIAN_PREFIXES), f"{name} imported from {path}, not from Debian's dist-packages"
    assert "/.venv/" not in path and "site-packages" not in path, path


def test_dolfinx_version():
    import dolfinx

    assert dolfinx.__version__ == "0.5.2"


def test_numpy_is_debian_version():
    import numpy

    assert numpy.__version__.startswith("1.24."), numpy.__version__


def test_interpreter_is_debian():
    # Debian's python (or a venv made from it): the pyenv build cannot import dolfinx.
    assert sys.version_info[:2] == (3, 11)
    assert sys.base_prefix == "/usr", sys.base_prefix


@pytest.mark.mpi
def test_mpi_allreduce():
    """Collective sanity check; runs on every rank under `mpirun -n 2`."""
    comm = MPI.COMM_WORLD
    total = comm.allreduce(comm.rank + 1, op=MPI.SUM)
    assert total == comm.size * (comm.size + 1) // 2
    assert comm.bcast("hello" if comm.rank == 0 else None, root=0) == "hello"


@pytest.mark.mpi
def test_shared_tmp_is_shared(shared_tmp):
    comm = MPI.COMM_WORLD
    paths = comm.allgather(str(shared_tmp))
    assert len(set(paths)) == 1
    assert shared_tmp.is_dir()
